// sd_acq: acquisition bookkeeping (see sd_acq.h, docs/firmware.md).
#include "sd_acq.h"
#include "sd_flash.h"
#include <string.h>

void sd_acq_init(sd_acq_t *a) {
  a->next_index = 0;
  a->lost_samples = 0;
  a->overflows = 0;
  a->pending = 0;
  a->reset_packets = 0;
  a->synced = 0;
  a->started = 0;
  a->events = 0;
}

__attribute__((noinline)) static void acq_lose(sd_acq_t *a, uint32_t n, uint8_t ev) {
  a->lost_samples += n;
  a->next_index += n;
  a->events |= (uint8_t)(SD_ACQ_EV_LOST | ev);
}

sd_acq_action_t sd_acq_on_fifo_count(sd_acq_t *a, uint16_t fifo_bytes, uint8_t overflow,
                                     uint32_t produced, uint8_t produced_valid) {
  const uint16_t n = (uint16_t)(fifo_bytes / SD_ACQ_PACKET_BYTES);
  a->pending = 0;
  // The FIFO writes whole packets; 1024 is not a multiple of 12, so once more than 85
  // packets were written the oldest bytes are overwritten and the packet boundaries are
  // lost (register map §4.30 FIFO_OFLOW_INT): only a reset recovers alignment.
  if (overflow || fifo_bytes > SD_ACQ_FIFO_PACKETS * SD_ACQ_PACKET_BYTES) {
    if (a->overflows != 0xFFFFu) a->overflows++;
    a->events |= SD_ACQ_EV_OVERFLOW;
    a->reset_packets = n > SD_ACQ_FIFO_PACKETS ? (uint16_t)SD_ACQ_FIFO_PACKETS : n;
    return SD_ACQ_RESET_FIFO;
  }
  if (n == 0) return SD_ACQ_NONE;
  const uint32_t est_first = produced - n;     // index of the oldest packet per INT count
  if (!a->synced) {
    if (!a->started) {
      // first data: the edge counter was zeroed with the first FIFO reset; a race of one
      // sample may make the estimate -1
      a->next_index = (produced_valid && (int32_t)est_first > 0) ? est_first : 0;
      a->started = 1;
    } else if (produced_valid) {
      const int32_t d = (int32_t)(est_first - a->next_index);
      if (d > 0) acq_lose(a, (uint32_t)d, SD_ACQ_EV_RESYNC);
      else a->events |= SD_ACQ_EV_RESYNC;
    } else {
      // no data-ready count: the discarded packets plus at least the one overwritten
      acq_lose(a, (uint32_t)a->reset_packets + 1u, SD_ACQ_EV_LOST_BOUND);
    }
    a->synced = 1;
  } else if (produced_valid) {
    const int32_t d = (int32_t)(est_first - a->next_index);
    if (d > 1) acq_lose(a, (uint32_t)d, 0);   // +-1: race between FIFO_COUNT and INT count
  }
  a->pending = n;
  return SD_ACQ_READ;
}

void sd_acq_fifo_was_reset(sd_acq_t *a) {
  a->synced = 0;
  a->pending = 0;
}

uint32_t sd_acq_outage(sd_acq_t *a, uint32_t last_us, uint32_t restart_us, uint16_t period_us) {
  // index next_index - 1 was sampled at last_us (the FIFO start: "index -1" before the
  // first sample); ticks every period_us until the restart are gone
  a->started = 1;
  a->synced = 0;
  if (period_us) {
    const uint32_t n = ((restart_us - last_us) + (period_us >> 1)) / period_us;
    if (n) acq_lose(a, n, SD_ACQ_EV_RESYNC);
  }
  return a->next_index;
}

uint32_t sd_acq_take(sd_acq_t *a) {
  if (a->pending) a->pending--;
  return a->next_index++;
}

uint8_t sd_acq_take_events(sd_acq_t *a) {
  const uint8_t e = a->events;
  a->events = 0;
  return e;
}

void sd_acq_divider_init(sd_acq_divider_t *d, uint16_t slow_hz, uint16_t sample_hz) {
  d->slow_hz = slow_hz;
  d->sample_hz = sample_hz ? sample_hz : 1;
  d->acc = 0;
}

uint8_t sd_acq_divider_tick(sd_acq_divider_t *d) {
  if (d->slow_hz >= d->sample_hz) return 1;         // slow part at least as fast: every sample
  d->acc = (uint16_t)(d->acc + d->slow_hz);
  if (d->acc >= d->sample_hz) {
    d->acc = (uint16_t)(d->acc - d->sample_hz);
    return 1;
  }
  return 0;
}

void sd_acq_health_init(sd_acq_health_t *h, uint8_t present, uint32_t now_us) {
  h->present = present;
  h->fails = 0;
  h->errors = 0;
  h->backoff = SD_ACQ_RETRY_BACKOFF_MAX;
  h->retry_us = now_us + SD_ACQ_RETRY_US;
}



uint8_t sd_acq_health_result(sd_acq_health_t *h, uint8_t ok, uint32_t now_us) {
  if (ok) {
    h->fails = 0;
    return 0;
  }
  if (h->errors != 0xFFFFu) h->errors++;
  if (!h->present) return 0;
  if (++h->fails >= SD_ACQ_HEALTH_FAILS_TO_DROP) {
    h->present = 0;
    h->fails = 0;
    h->backoff = 0;
    h->retry_us = now_us + SD_ACQ_RETRY_FIRST_US;
    return 1;
  }
  return 0;
}

uint8_t sd_acq_health_retry_due(sd_acq_health_t *h, uint32_t now_us) {
  if (h->present || !sd_acq_due(now_us, h->retry_us)) return 0;
  // 20 << 1..4 = 40..320 ms, then 500 ms (SD_ACQ_RETRY_BACKOFF_MAX: 20 << 5 > 500)
  uint32_t interval_us = SD_ACQ_RETRY_US;
  if (h->backoff < SD_ACQ_RETRY_BACKOFF_MAX && ++h->backoff < SD_ACQ_RETRY_BACKOFF_MAX) {
    interval_us = SD_ACQ_RETRY_FIRST_US;
    for (uint8_t i = h->backoff; i; i--) interval_us += interval_us;
  }
  h->retry_us = now_us + interval_us;
  return 1;
}

void sd_acq_health_found(sd_acq_health_t *h) {
  h->present = 1;
  h->fails = 0;
}

// Mean rounded half away from zero; a mean of int16 values is an int16. Not inlined: six
// copies of a 32-bit signed division cost ~250 bytes of AVR flash.
__attribute__((noinline)) static int16_t mean_round(int32_t sum, uint32_t n) {
  const int32_t h = (int32_t)(n >> 1);
  return (int16_t)((sum >= 0 ? sum + h : sum - h) / (int32_t)n);
}

void sd_acq_static_calibration(const int32_t sum[6], uint32_t n, uint16_t lsb_per_g,
                               int16_t gyro_bias_lsb[3], int16_t accel_offset_lsb[3]) {
  if (n == 0) return;
  uint8_t down = 0;
  int32_t best = -1;
  for (uint8_t i = 0; i < 3; i++) {
    gyro_bias_lsb[i] = mean_round(sum[3 + i], n);
    const int16_t m = mean_round(sum[i], n);
    accel_offset_lsb[i] = m;
    const int32_t mag = m < 0 ? -(int32_t)m : m;
    if (mag > best) {
      best = mag;
      down = i;
    }
  }
  const int32_t off = accel_offset_lsb[down] < 0 ? accel_offset_lsb[down] + (int32_t)lsb_per_g
                                                 : accel_offset_lsb[down] - (int32_t)lsb_per_g;
  accel_offset_lsb[down] = (int16_t)off;
}

// ---- BMP180 ----
// Conversion times, datasheet §3.3.1 table: temperature 4.5 ms; pressure oss 0..3:
// 4.5, 7.5, 13.5, 25.5 ms. 0.5 ms margin for the internal oscillator.
static const uint16_t kBaroConvP_us[4] SD_FLASH = {5000, 8000, 14000, 26000};
static const uint16_t kBaroConvT_us = 5000;

uint32_t sd_acq_baro_conv_us(uint8_t oss) { return sd_flash_u16(&kBaroConvP_us[oss & 3]); }

void sd_acq_baro_init(sd_acq_baro_t *b, uint8_t oss, uint32_t now_us) {
  b->state = SD_ACQ_BARO_START_T;
  b->oss = (uint8_t)(oss & 3);
  b->due_us = now_us;
}

sd_acq_baro_action_t sd_acq_baro_poll(sd_acq_baro_t *b, uint32_t now_us) {
  if (!sd_acq_due(now_us, b->due_us)) return SD_ACQ_BARO_NONE;
  return (sd_acq_baro_action_t)b->state;
}

void sd_acq_baro_done(sd_acq_baro_t *b, uint8_t ok, uint32_t now_us) {
  if (!ok) {                      // start over after a bus error, retry soon
    b->state = SD_ACQ_BARO_START_T;
    b->due_us = now_us + kBaroConvT_us;
    return;
  }
  switch (b->state) {
    case SD_ACQ_BARO_START_T:
      b->state = SD_ACQ_BARO_READ_T;
      b->due_us = now_us + kBaroConvT_us;
      break;
    case SD_ACQ_BARO_READ_T:      // the glue started the pressure conversion right after
      b->state = SD_ACQ_BARO_READ_P;
      b->due_us = now_us + sd_flash_u16(&kBaroConvP_us[b->oss & 3]);
      break;
    default:                      // READ_P; the glue started the next temperature conversion
      b->state = SD_ACQ_BARO_READ_T;
      b->due_us = now_us + kBaroConvT_us;
      break;
  }
}

int sd_bmp180_parse_calib(sd_bmp180_calib_t *c, const uint8_t raw[22]) {
  // AC1..MD are 11 big-endian words in struct order (no padding: 11 x 16 bit)
  uint16_t w[11];
  for (uint8_t i = 0; i < 11; i++) {
    w[i] = (uint16_t)(((uint16_t)raw[2 * i] << 8) | raw[2 * i + 1]);
    if (w[i] == 0x0000u || w[i] == 0xFFFFu) return -1;
  }
  memcpy(c, w, sizeof(w));
  return 0;
}

// (a * b) >> sh with an arithmetic shift, as the datasheet's "/ 2^n" steps are coded in
// Bosch's reference driver. Not inlined (9 uses).
__attribute__((noinline)) static int32_t mul_shr(int32_t a, int32_t b, uint8_t sh) {
  return (a * b) >> sh;
}

// Datasheet §3.5 "Calculating pressure and temperature", integer version.
void sd_bmp180_compensate(const sd_bmp180_calib_t *c, int32_t ut, int32_t up, uint8_t oss,
                          int16_t *temp_c10, int32_t *pressure_pa) {
  oss &= 3;
  int32_t x1 = mul_shr(ut - (int32_t)c->ac6, (int32_t)c->ac5, 15);
  const int32_t den = x1 + (int32_t)c->md;
  int32_t x2 = den != 0 ? ((int32_t)c->mc * 2048) / den : 0;
  const int32_t b5 = x1 + x2;
  *temp_c10 = (int16_t)((b5 + 8) >> 4);
  const int32_t b6 = b5 - 4000;
  const int32_t b6sq = mul_shr(b6, b6, 12);
  x1 = mul_shr(c->b2, b6sq, 11);
  x2 = mul_shr(c->ac2, b6, 11);
  int32_t x3 = x1 + x2;
  const int32_t b3 = ((((int32_t)c->ac1 * 4 + x3) << oss) + 2) / 4;
  x1 = mul_shr(c->ac3, b6, 13);
  x2 = mul_shr(c->b1, b6sq, 16);
  x3 = ((x1 + x2) + 2) >> 2;
  const uint32_t b4 = ((uint32_t)c->ac4 * (uint32_t)(x3 + 32768)) >> 15;
  const uint32_t b7 = ((uint32_t)up - (uint32_t)b3) * (uint32_t)(50000u >> oss);
  int32_t p;
  if (b4 == 0) p = 0;
  else if (b7 < 0x80000000u) p = (int32_t)((b7 * 2u) / b4);
  else p = (int32_t)((b7 / b4) * 2u);
  x1 = mul_shr(p >> 8, p >> 8, 0);
  x1 = mul_shr(x1, 3038, 16);
  x2 = mul_shr(-7357, p, 16);
  *pressure_pa = p + ((x1 + x2 + 3791) >> 4);
}

void sd_bmp180_compensate_ref(const sd_bmp180_calib_t *c, double ut, double up, uint8_t oss,
                              double *temp_c, double *pressure_pa) {
  oss &= 3;
  double x1 = (ut - c->ac6) * c->ac5 / 32768.0;
  double x2 = c->mc * 2048.0 / (x1 + c->md);
  const double b5 = x1 + x2;
  *temp_c = b5 / 16.0 / 10.0;
  const double b6 = b5 - 4000.0;
  x1 = c->b2 * (b6 * b6 / 4096.0) / 2048.0;
  x2 = c->ac2 * b6 / 2048.0;
  double x3 = x1 + x2;
  const double b3 = ((c->ac1 * 4.0 + x3) * (double)(1 << oss) + 2.0) / 4.0;
  x1 = c->ac3 * b6 / 8192.0;
  x2 = c->b1 * (b6 * b6 / 4096.0) / 65536.0;
  x3 = (x1 + x2 + 2.0) / 4.0;
  const double b4 = c->ac4 * (x3 + 32768.0) / 32768.0;
  const double b7 = (up - b3) * (50000.0 / (double)(1 << oss));
  double p = b7 * 2.0 / b4;
  x1 = (p / 256.0) * (p / 256.0);
  x1 = x1 * 3038.0 / 65536.0;
  x2 = -7357.0 * p / 65536.0;
  *pressure_pa = p + (x1 + x2 + 3791.0) / 16.0;
}
