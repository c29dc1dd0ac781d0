// sd_attitude: see sd_attitude.h (paper eqs. 2, 4-5, 7-9, 11-12).
#include "sd_attitude.h"
#include "sd_fixed.h"
#include <math.h>

void sd_norm3_16(const int32_t in[3], int16_t out[3], int16_t limit) {
  uint32_t mx = 0;
  for (uint8_t i = 0; i < 3; ++i) {
    uint32_t a = in[i] < 0 ? (uint32_t)0 - (uint32_t)in[i] : (uint32_t)in[i];
    if (a > mx) mx = a;
  }
  if (mx == 0) {
    out[0] = out[1] = out[2] = 0;
    return;
  }
  const uint32_t lim = (uint32_t)limit;
  if (mx > lim - 1) {
    // right shift until mx >> s <= limit - 1, which keeps round(x / 2^s) <= limit
    uint8_t s = 0;
    while (mx > lim - 1) {
      mx >>= 1;
      ++s;
    }
    // floor(x / 2^s + 1/2) = (floor(x / 2^(s-1)) + 1) >> 1: one variable shift per value
    const uint8_t s1 = (uint8_t)(s - 1);
    for (uint8_t i = 0; i < 3; ++i) out[i] = (int16_t)(((in[i] >> s1) + 1) >> 1);
    return;
  }
  uint8_t l = 0;                // left shift small vectors for precision
  uint16_t m16 = (uint16_t)mx;  // mx <= limit - 1 here: 16-bit shifts suffice
  while ((uint16_t)(m16 << 1) <= (uint16_t)limit && m16 < 0x8000u) {
    m16 = (uint16_t)(m16 << 1);
    ++l;
  }
  for (uint8_t i = 0; i < 3; ++i) out[i] = (int16_t)(uint16_t)((uint16_t)(int16_t)in[i] << l);
}

void sd_accel_roll_pitch(const int32_t f[3], sd_tilt_t *t) {
  // eq. 19 roll (full range form): atan2(-f_y, -f_z) on the full-resolution sums
  int32_t roll = sd_atan2_bam32(sd_sub_sat32(0, f[1]), sd_sub_sat32(0, f[2]));
  int16_t v[3];
  sd_norm3_16(f, v, 32767);
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(roll), &t->sin_roll_q15, &t->cos_roll_q15);
  // sqrt(f_y^2 + f_z^2) = -f_y sin(roll) - f_z cos(roll) (>= 0 up to rounding), Q15 scale
  int32_t horiz = -(sd_mul16_ss(v[1], t->sin_roll_q15) + sd_mul16_ss(v[2], t->cos_roll_q15));
  if (horiz < 0) horiz = 0;
  t->roll_bam32 = roll;
  t->pitch_bam32 = sd_atan2_bam32(sd_mul16_su(v[0], 32768u), horiz);  // eqs. 4 / 20
  t->sin_pitch_q15 = 0;                                               // not yet: sd_tilt_pitch_trig
  t->cos_pitch_q15 = 32767;
}

void sd_tilt_pitch_trig(sd_tilt_t *t) {
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(t->pitch_bam32), &t->sin_pitch_q15, &t->cos_pitch_q15);
}

void sd_accel_tilt(const int32_t f[3], sd_tilt_t *t) {
  sd_accel_roll_pitch(f, t);
  sd_tilt_pitch_trig(t);
}

int32_t sd_tilt_heading_bam32(const int16_t m_in[3], const sd_tilt_t *t, int16_t declination_bam16) {
  int32_t m32[3] = {m_in[0], m_in[1], m_in[2]};
  int16_t m[3];
  sd_norm3_16(m32, m, 16383);  // headroom: |m_y s + m_z c| <= 23170
  int16_t v = sd_round_q15_to_16(sd_mul16_ss(m[1], t->sin_roll_q15) + sd_mul16_ss(m[2], t->cos_roll_q15));
  int32_t xh = sd_mul16_ss(m[0], t->cos_pitch_q15) + sd_mul16_ss(v, t->sin_pitch_q15);   // eq. 7
  int32_t yh = sd_mul16_ss(m[2], t->sin_roll_q15) - sd_mul16_ss(m[1], t->cos_roll_q15);  // eq. 8
  int32_t psi = sd_atan2_bam32(yh, xh);                                                  // eq. 9
  return (int32_t)((uint32_t)psi + ((uint32_t)(uint16_t)declination_bam16 << 16));
}

void sd_euler_to_dcm_q14(int16_t roll, int16_t pitch, int16_t heading, int16_t r[9]) {
  int16_t sf, cf, st, ct, sp, cp;  // Q15
  sd_sincos_bam16((uint16_t)roll, &sf, &cf);
  sd_sincos_bam16((uint16_t)pitch, &st, &ct);
  sd_sincos_bam16((uint16_t)heading, &sp, &cp);
  int16_t sfst = sd_mul_q15(sf, st), cfst = sd_mul_q15(cf, st);
  // eq. 12, products of Q15 -> Q14 with the one rounding rule
  r[0] = (int16_t)sd_rshift_round32((int32_t)ct * cp, 16);
  r[1] = (int16_t)sd_rshift_round32(-(int32_t)cf * sp + (int32_t)sfst * cp, 16);
  r[2] = (int16_t)sd_rshift_round32((int32_t)sf * sp + (int32_t)cfst * cp, 16);
  r[3] = (int16_t)sd_rshift_round32((int32_t)ct * sp, 16);
  r[4] = (int16_t)sd_rshift_round32((int32_t)cf * cp + (int32_t)sfst * sp, 16);
  r[5] = (int16_t)sd_rshift_round32(-(int32_t)sf * cp + (int32_t)cfst * sp, 16);
  r[6] = (int16_t)sd_rshift_round32(-(int32_t)st, 1);
  r[7] = (int16_t)sd_rshift_round32((int32_t)sf * ct, 16);
  r[8] = (int16_t)sd_rshift_round32((int32_t)cf * ct, 16);
}

void sd_body_to_ned_mg(const int16_t r[9], const int16_t f[3], int16_t a[3]) {
  for (uint8_t i = 0; i < 3; ++i) {
    int32_t acc = (int32_t)r[3 * i] * f[0] + (int32_t)r[3 * i + 1] * f[1];
    acc = sd_add_sat32(acc, (int32_t)r[3 * i + 2] * f[2]);
    int32_t v = sd_rshift_round32(acc, 14) + (i == 2 ? 1000 : 0);
    a[i] = sd_sat16(v);
  }
}

// ---- references ----
static const double k_rad2deg = 57.29577951308232;
void sd_accel_tilt_ref(const double f[3], double *roll, double *pitch) {
  *roll = atan2(-f[1], -f[2]) * k_rad2deg;
  *pitch = atan2(f[0], sqrt(f[1] * f[1] + f[2] * f[2])) * k_rad2deg;
}
double sd_tilt_heading_ref(const double m[3], double roll_deg, double pitch_deg, double decl_deg) {
  double sf = sin(roll_deg / k_rad2deg), cf = cos(roll_deg / k_rad2deg);
  double st = sin(pitch_deg / k_rad2deg), ct = cos(pitch_deg / k_rad2deg);
  double xh = m[0] * ct + m[1] * sf * st + m[2] * cf * st;
  double yh = -m[1] * cf + m[2] * sf;
  return sd_wrap_deg_ref(atan2(yh, xh) * k_rad2deg + decl_deg);
}
void sd_euler_to_dcm_ref(double roll_deg, double pitch_deg, double heading_deg, double r[9]) {
  double sf = sin(roll_deg / k_rad2deg), cf = cos(roll_deg / k_rad2deg);
  double st = sin(pitch_deg / k_rad2deg), ct = cos(pitch_deg / k_rad2deg);
  double sp = sin(heading_deg / k_rad2deg), cp = cos(heading_deg / k_rad2deg);
  r[0] = ct * cp;
  r[1] = -cf * sp + sf * st * cp;
  r[2] = sf * sp + cf * st * cp;
  r[3] = ct * sp;
  r[4] = cf * cp + sf * st * sp;
  r[5] = -sf * cp + cf * st * sp;
  r[6] = -st;
  r[7] = sf * ct;
  r[8] = cf * ct;
}
void sd_body_to_ned_ref(const double r[9], const double f[3], double a[3]) {
  for (int i = 0; i < 3; ++i) a[i] = r[3 * i] * f[0] + r[3 * i + 1] * f[1] + r[3 * i + 2] * f[2];
  a[2] += 1.0;
}
