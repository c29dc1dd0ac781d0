// sd_calib: see sd_calib.h.
#include "sd_calib.h"
#include "sd_fixed.h"
#include "sd_movmean.h"

uint8_t sd_mag_overflow3(const int16_t m[3], uint8_t kind) {
  if (kind != SD_MAG_HMC5883L) return 0;
  for (uint8_t i = 0; i < 3; ++i)
    if ((((uint16_t)m[i] + 4096u) & 0xDFFFu) == 0) return 1;  // m + 4096 is 0 or 8192
  return 0;
}

void sd_calib_offset3(const int16_t raw[3], const int16_t off[3], int16_t out[3]) {
  for (uint8_t i = 0; i < 3; ++i) {
    // 16-bit subtraction with overflow detection (cheaper than widening on the AVR)
    uint16_t a = (uint16_t)raw[i], b = (uint16_t)off[i], r = (uint16_t)(a - b);
    if ((a ^ b) & (a ^ r) & 0x8000u) r = (a & 0x8000u) ? 0x8000u : 0x7FFFu;
    out[i] = (int16_t)r;
  }
}

void sd_calib_soft_iron(const int16_t m[3], const int16_t s[9], int16_t out[3]) {
  int16_t in[3] = {m[0], m[1], m[2]};  // allows out == m
  for (uint8_t i = 0; i < 3; ++i) {
    int32_t acc = 0;  // |each product| <= 2^30: add saturating
    for (uint8_t j = 0; j < 3; ++j) acc = sd_add_sat32(acc, (int32_t)s[3 * i + j] * in[j]);
    out[i] = sd_sat16(sd_rshift_round32(acc, 14));
  }
}

void sd_hard_iron_from_minmax(const int16_t mn[3], const int16_t mx[3], int16_t out[3]) {
  for (uint8_t i = 0; i < 3; ++i) out[i] = (int16_t)(((int32_t)mn[i] + mx[i] + 1) >> 1);
}

// Mean rounded half away from zero; a mean of int16 values is an int16. Not inlined: six
// copies of a 32-bit signed division cost ~250 bytes of AVR flash.
__attribute__((noinline)) static int16_t mean_round(int32_t sum, uint32_t n) {
  const int32_t h = (int32_t)(n >> 1);
  return (int16_t)((sum >= 0 ? sum + h : sum - h) / (int32_t)n);
}

void sd_calib_static(const int32_t sum[6], uint32_t n, uint16_t lsb_per_g, int16_t gyro_bias_lsb[3],
                     int16_t accel_offset_lsb[3]) {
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

int32_t sd_gyro_mdps(int16_t lsb, uint8_t r) {
  // 10000/lsb_x10 in Q16 (rel. error <= 1e-6)
  static const int32_t k_mdps_q16[4] = {500275, 1000550, 1998049, 3996098};
  if (r > 3) return 0;
  return sd_mul_s32_s16(k_mdps_q16[r], lsb, 16);
}
int16_t sd_accel_mg(int16_t lsb, uint8_t r) {
  if (r > 3) return 0;
  return sd_sat16(sd_rshift_round32((int32_t)lsb * 1000, (uint8_t)(14 - r)));  // 2^14 >> r LSB/g
}
int32_t sd_mag_ugauss(int16_t lsb, uint8_t kind, uint8_t gain) {
  uint16_t k = sd_mag_lsb_per_gauss(kind, gain);
  if (!k) return 0;
  // floor((lsb * 1e6 + k/2) / k): rounded half up (not on the per-sample path, so a
  // division is fine here)
  int64_t nn = (int64_t)lsb * 1000000LL + k / 2;
  int64_t q = nn / k;
  if ((nn % k) != 0 && nn < 0) --q;
  return (int32_t)q;
}

int sd_gyro_delta_scale(uint8_t gyro_range, uint16_t fs, uint8_t taps, uint16_t *mant, uint8_t *pre_shift) {
  uint16_t lx10 = sd_gyro_lsb_per_dps_x10(gyro_range);
  if (!lx10 || fs < 50 || fs > 1000 || taps < 1 || taps > SD_MOVMEAN_MAX_TAPS) return -1;
  // K = 2^32 * 10 / (360 * lsb_x10 * fs * taps) bam32 per summed LSB = mant * 2^-s,
  // mant in [2^15, 2^16); delta = (sum << (16 - s)) * mant >> 16.
  // mant = round(10 * 2^(32+s) / den), den = 360 * lsb_x10 * fs * taps = 8 * d2, is the
  // same as round(10 * 2^(30+s) / (2 * d2)) (half up): sd_udiv_round_shl, a long division
  // with a 32-bit remainder, no 64-bit code (init only).
  const uint32_t e = 90ul * taps * lx10 * fs;  // 2 * d2 <= 1.9e9 < 2^31
  uint8_t s = 0;
  uint32_t q;
  while ((q = sd_udiv_round_shl(10u, e, (uint8_t)(30 + s))) < 32768u && s < 40) ++s;
  if (q > 65535u) {
    q = (q + 1) >> 1;
    --s;
  }
  if (q > 65535u || s < 2 || s > 16) return -1;
  *mant = (uint16_t)q;
  *pre_shift = (uint8_t)(16 - s);
  return 0;
}

double sd_gyro_dps_ref(double lsb, uint8_t r) {
  uint16_t k = sd_gyro_lsb_per_dps_x10(r);
  return k ? lsb * 10.0 / k : 0.0;
}
double sd_accel_g_ref(double lsb, uint8_t r) {
  uint16_t k = sd_accel_lsb_per_g(r);
  return k ? lsb / k : 0.0;
}
double sd_mag_gauss_ref(double lsb, uint8_t kind, uint8_t gain) {
  uint16_t k = sd_mag_lsb_per_gauss(kind, gain);
  return k ? lsb / k : 0.0;
}
void sd_calib_soft_iron_ref(const double m[3], const double s[9], double out[3]) {
  double in[3] = {m[0], m[1], m[2]};
  for (int i = 0; i < 3; ++i) out[i] = s[3 * i] * in[0] + s[3 * i + 1] * in[1] + s[3 * i + 2] * in[2];
}
