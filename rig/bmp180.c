/* BMP180 (Bosch BST-BMP180-DS000-09, "DS"): address 0x77, chip id 0x55 at 0xD0
 * (DS 5 "Global memory map"), calibration EEPROM 0xAA..0xBF big-endian (DS 3.4), ctrl_meas 0xF4 with
 * SCO (bit 5) set while converting, out_msb/lsb/xlsb 0xF6..0xF8, soft reset 0xE0 = 0xB6.
 * Conversion times (DS 3.3, maximum values): temperature 4.5 ms; pressure oss 0..3:
 * 4.5, 7.5, 13.5, 25.5 ms. UT/UP are found by inverting the DS 3.5 compensation so
 * the firmware's compensation returns the scenario's temperature and pressure
 * (binary search, both are monotonic). Calibration = the DS 3.5 worked example.
 * Not modelled: noise, the exact internal sampling instant (the scenario is sampled
 * when the conversion completes), reading data mid-conversion returns the old result.
 */
#include "rig.h"
#include <math.h>
#include <string.h>

const bmp180_calib_t bmp180_datasheet_calib = {408,  -72, -14383, 32741, 32757, 23153,
                                               6190, 4,   -32768, -8711, 2868};

/* DS 3.5; "/ 2^n" as arithmetic shift, other divisions as C division (as the DS code) */
static int32_t comp_b5(const bmp180_calib_t *c, int32_t ut) {
  int32_t x1 = ((ut - (int32_t)c->ac6) * (int32_t)c->ac5) >> 15;
  int32_t x2 = ((int32_t)c->mc * 2048) / (x1 + c->md);
  return x1 + x2;
}

static int32_t comp_p(const bmp180_calib_t *c, int32_t b5, int32_t up, int oss) {
  int32_t b6 = b5 - 4000;
  int32_t x1 = (c->b2 * ((b6 * b6) >> 12)) >> 11;
  int32_t x2 = (c->ac2 * b6) >> 11;
  int32_t x3 = x1 + x2;
  int32_t b3 = ((((int32_t)c->ac1 * 4 + x3) << oss) + 2) / 4;
  x1 = (c->ac3 * b6) >> 13;
  x2 = (c->b1 * ((b6 * b6) >> 12)) >> 16;
  x3 = ((x1 + x2) + 2) >> 2;
  uint32_t b4 = ((uint32_t)c->ac4 * (uint32_t)(x3 + 32768)) >> 15;
  uint32_t b7 = ((uint32_t)up - (uint32_t)b3) * (uint32_t)(50000 >> oss);
  int32_t p;
  if (b4 == 0) return 0;
  if (b7 < 0x80000000u)
    p = (int32_t)((b7 * 2) / b4);
  else
    p = (int32_t)((b7 / b4) * 2);
  x1 = (p >> 8) * (p >> 8);
  x1 = (x1 * 3038) >> 16;
  x2 = (-7357 * p) >> 16;
  return p + ((x1 + x2 + 3791) >> 4);
}

void bmp180_compensate(const bmp180_calib_t *c, int32_t ut, int32_t up, int oss, int32_t *t_c10,
                       int32_t *p_pa) {
  int32_t b5 = comp_b5(c, ut);
  *t_c10 = (b5 + 8) >> 4;
  *p_pa = comp_p(c, b5, up, oss);
}

void bmp180_invert(const bmp180_calib_t *c, double temp_c, double pressure_pa, int oss, int32_t *ut_out,
                   int32_t *up_out) {
  /* temperature: T10 = (B5 + 8) >> 4, aim at the centre of the bin */
  double b5_target = 160.0 * temp_c - 0.5;
  int32_t lo = 0, hi = 65535;
  while (lo < hi) { /* first UT with B5 >= target */
    int32_t mid = lo + (hi - lo) / 2;
    if (comp_b5(c, mid) >= b5_target)
      hi = mid;
    else
      lo = mid + 1;
  }
  int32_t ut = lo;
  if (ut > 0 && fabs(comp_b5(c, ut - 1) - b5_target) < fabs(comp_b5(c, ut) - b5_target)) ut--;
  int32_t b5 = comp_b5(c, ut);
  int32_t up_max = (1 << (16 + oss)) - 1;
  lo = 0;
  hi = up_max;
  while (lo < hi) {
    int32_t mid = lo + (hi - lo) / 2;
    if (comp_p(c, b5, mid, oss) >= pressure_pa)
      hi = mid;
    else
      lo = mid + 1;
  }
  int32_t up = lo;
  if (up > 0 && fabs(comp_p(c, b5, up - 1, oss) - pressure_pa) < fabs(comp_p(c, b5, up, oss) - pressure_pa))
    up--;
  *ut_out = ut;
  *up_out = up;
}

static struct {
  rig_t *rig;
  avr_t *avr;
  i2c_dev_t dev;
  uint8_t ctrl, out[3], calib[22];
  uint8_t ptr;
  int first_write;
  int converting;
  uint8_t pending_cmd;
  uint64_t temp_conversions, pressure_conversions, conversions_interrupted;
} b;

static avr_cycle_count_t conv_done(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  (void)p;
  rig_row_t row;
  rigin_sample(rig_input(b.rig), rig_time_s(b.rig), &row);
  int oss = b.pending_cmd >> 6;
  int32_t ut, up;
  bmp180_invert(&bmp180_datasheet_calib, row.temp_c, row.pressure_pa, oss, &ut, &up);
  if ((b.pending_cmd & 0x3F) == 0x2E) {
    b.out[0] = (uint8_t)(ut >> 8);
    b.out[1] = (uint8_t)ut;
    b.out[2] = 0;
    b.temp_conversions++;
  } else {
    uint32_t raw = (uint32_t)up << (8 - oss); /* DS 3.5: UP = raw >> (8 - oss) */
    b.out[0] = (uint8_t)(raw >> 16);
    b.out[1] = (uint8_t)(raw >> 8);
    b.out[2] = (uint8_t)raw;
    b.pressure_conversions++;
  }
  b.ctrl &= (uint8_t)~0x20; /* SCO cleared: conversion complete */
  b.converting = 0;
  return 0;
}

static void start_conversion(uint8_t cmd) {
  static const uint32_t p_us[4] = {4500, 7500, 13500, 25500};
  uint32_t us;
  if (cmd == 0x2E)
    us = 4500;
  else if ((cmd & 0x3F) == 0x34)
    us = p_us[cmd >> 6];
  else {
    b.ctrl = cmd & (uint8_t)~0x20;
    return;
  } /* not a measurement command */
  if (b.converting) b.conversions_interrupted++;
  b.pending_cmd = cmd;
  b.ctrl = cmd | 0x20;
  b.converting = 1;
  rig_timer_register_usec(us, conv_done, NULL);
}

static int bmp_start(i2c_dev_t *d, int is_read) {
  (void)d;
  if (!is_read) b.first_write = 1;
  return 1;
}

static int bmp_write(i2c_dev_t *d, uint8_t v) {
  (void)d;
  if (b.first_write) {
    b.ptr = v;
    b.first_write = 0;
    return 1;
  }
  if (b.ptr == 0xF4)
    start_conversion(v);
  else if (b.ptr == 0xE0 && v == 0xB6) { /* soft reset */
    rig_timer_cancel(conv_done, NULL);
    b.converting = 0;
    b.ctrl = 0;
  }
  b.ptr++;
  return 1;
}

static uint8_t bmp_read(i2c_dev_t *d, int master_acks) {
  (void)d;
  (void)master_acks;
  uint8_t r = b.ptr++, v = 0;
  if (r >= 0xAA && r <= 0xBF)
    v = b.calib[r - 0xAA];
  else if (r == 0xD0)
    v = 0x55;
  else if (r == 0xF4)
    v = b.ctrl;
  else if (r >= 0xF6 && r <= 0xF8)
    v = b.out[r - 0xF6];
  return v;
}

static void bmp_por(i2c_dev_t *d) {
  (void)d;
  rig_timer_cancel(conv_done, NULL);
  b.converting = 0;
  b.ctrl = 0;
  b.out[0] = 0x80;
  b.out[1] = b.out[2] = 0;
}

i2c_dev_t *bmp180_create(rig_t *rig) {
  memset(&b, 0, sizeof b);
  b.rig = rig;
  b.avr = rig_avr(rig);
  const bmp180_calib_t *c = &bmp180_datasheet_calib;
  uint16_t w[11] = {(uint16_t)c->ac1, (uint16_t)c->ac2, (uint16_t)c->ac3, c->ac4,
                    c->ac5,           c->ac6,           (uint16_t)c->b1,  (uint16_t)c->b2,
                    (uint16_t)c->mb,  (uint16_t)c->mc,  (uint16_t)c->md};
  for (int i = 0; i < 11; i++) {
    b.calib[2 * i] = (uint8_t)(w[i] >> 8);
    b.calib[2 * i + 1] = (uint8_t)w[i];
  }
  b.out[0] = 0x80; /* DS: out_msb reset value */
  b.dev.name = "baro";
  b.dev.part = "BMP180";
  b.dev.addr7 = 0x77;
  b.dev.start = bmp_start;
  b.dev.write = bmp_write;
  b.dev.read = bmp_read;
  b.dev.power_on_reset = bmp_por;
  i2c_attach(&b.dev);
  return &b.dev;
}

void bmp180_report(FILE *f) {
  if (!b.dev.name) {
    fprintf(f, "null");
    return;
  }
  fprintf(f,
          "{\"temperature_conversions\": %llu, \"pressure_conversions\": %llu, "
          "\"conversions_restarted\": %llu}",
          (unsigned long long)b.temp_conversions, (unsigned long long)b.pressure_conversions,
          (unsigned long long)b.conversions_interrupted);
}
