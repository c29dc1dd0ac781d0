// sd_bmp180: see sd_bmp180.h.
#include "sd_bmp180.h"
#include <string.h>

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
__attribute__((noinline)) static int32_t mul_shr(int32_t a, int32_t b, uint8_t sh) { return (a * b) >> sh; }

// Datasheet §3.5 "Calculating pressure and temperature", integer version.
void sd_bmp180_compensate(const sd_bmp180_calib_t *c, int32_t ut, int32_t up, uint8_t oss, int16_t *temp_c10,
                          int32_t *pressure_pa) {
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
  if (b4 == 0)
    p = 0;
  else if (b7 < 0x80000000u)
    p = (int32_t)((b7 * 2u) / b4);
  else
    p = (int32_t)((b7 / b4) * 2u);
  x1 = mul_shr(p >> 8, p >> 8, 0);
  x1 = mul_shr(x1, 3038, 16);
  x2 = mul_shr(-7357, p, 16);
  *pressure_pa = p + ((x1 + x2 + 3791) >> 4);
}

void sd_bmp180_compensate_ref(const sd_bmp180_calib_t *c, double ut, double up, uint8_t oss, double *temp_c,
                              double *pressure_pa) {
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
