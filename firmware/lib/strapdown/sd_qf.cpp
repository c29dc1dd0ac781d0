// sd_qf: quaternion orientation filter, fixed point (UNO); settings and the gain rules
// shared with the reference (sd_qf_ref.cpp); arithmetic in sd_qf_kit.
// Algorithm and Q formats: docs/quaternion-filter.md. Per sample:
//  0. attitude matrix R(q), renormalise q (on accelerometer turns)
//  1. (even samples) world-frame accel a_w = R(q) a, two cascaded first-order low-passes
//     (acc1, acc2, 2 s each) of every sample, whatever |a|; the correction d rotates acc2
//     onto the vertical, acc1 turns with it, i.e. the low-pass runs in an almost-inertial
//     frame where linear acceleration averages out (VQF, Laidig & Seel 2023)
//  2. (odd samples) heading-only magnetometer correction about the world vertical, gain
//     age/tau_mag, paused while |m| or its dip deviate from a learned reference and until
//     the field has been undisturbed for 0.5 s
//  3. gyro bias: a low-pass of the gyro at rest; rest = gyro and accel close to their
//     low-passes and the accel where it was when still began (independent of the bias
//     estimate); an estimate that disagrees is replaced after bias_forget_ms of rest
//  4. strapdown integration q <- q (x) (1, h), h = (gyro - bias) dt/2 + R^T d  (eqs. 13-18)
// Exact alignments at start (first tilt, first heading) use the shared sd_fixed atan2 /
// sincos; the gains come from sd_div_q30 at init (both already in the UNO image for CF/KF).
// Sensor scales come in sd_qf_sensor_t (datasheet sources: sd_calib.h).
#include "sd_qf.h"
#include "sd_fixed.h"
#include "sd_qf_kit.h"
#include <stddef.h>
#include <string.h>

// ---------------------------------------------------------------------------------
// shared tables and settings
// Sensor scales (LSB per 10 deg/s, LSB per gauss): the one table in sd_calib.

void sd_qf_settings_default(sd_qf_settings_t *qs) {
  memset(qs, 0, sizeof(*qs));
  qs->enabled = 1;
  qs->options = SD_QF_OPT_REST_BIAS | SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT;
  qs->acc_tau_ms = 2000;  // per stage (2^8 samples at 125 Hz): -3 dB near VQF's tau_acc 3 s
  qs->mag_tau_ms = 9000;  // VQF default tau_mag
  qs->bias_forget_ms = 4000;
  qs->rest_th_mdps = 500;   // tighter than VQF's 2 deg/s: slow rotations are not rest
  qs->rest_time_ms = 1500;  // VQF default restMinT 1.5 s
  qs->rest_tau_ms = 2000;
  qs->bias_max_mdps = 10000;
  qs->mag_norm_th_pct = 10;   // VQF default magNormTh 0.1
  qs->mag_dip_th_deg = 10;    // VQF default magDipTh 10 deg
  qs->mag_reject_max_s = 60;  // VQF default magMaxRejectionTime 60 s
  qs->mag_ref_tau_s = 20;     // VQF default magRefTau 20 s
}

// The packed layout is the struct's own on little-endian targets without padding (AVR,
// x86/ARM hosts): a copy of the 22 used bytes, unused bytes zero (smaller on the UNO).
#define QF_SET_USED 22
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
static_assert(sizeof(sd_qf_settings_t) == SD_QF_SETTINGS_SIZE, "packed layout");
static_assert(offsetof(sd_qf_settings_t, mag_ref_tau_s) == 20, "packed layout");
static void qf_set_copy(void *dst, const void *src) {
  memcpy(dst, src, QF_SET_USED);
  memset((uint8_t *)dst + QF_SET_USED, 0, SD_QF_SETTINGS_SIZE - QF_SET_USED);
}
void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]) {
  qf_set_copy(out, qs);
}
void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]) {
  qf_set_copy(qs, in);
}
#else
static void put16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
}
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }

void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]) {
  memset(out, 0, SD_QF_SETTINGS_SIZE);
  out[0] = qs->enabled;
  out[1] = qs->options;
  put16(out + 2, qs->acc_tau_ms);
  put16(out + 4, qs->mag_tau_ms);
  put16(out + 6, qs->bias_forget_ms);
  put16(out + 8, qs->rest_th_mdps);
  put16(out + 10, qs->rest_time_ms);
  put16(out + 12, qs->rest_tau_ms);
  put16(out + 14, qs->bias_max_mdps);
  out[16] = qs->mag_norm_th_pct;
  out[17] = qs->mag_dip_th_deg;
  put16(out + 18, qs->mag_reject_max_s);
  put16(out + 20, qs->mag_ref_tau_s);
}

void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]) {
  memset(qs, 0, sizeof(*qs));
  qs->enabled = in[0];
  qs->options = in[1];
  qs->acc_tau_ms = get16(in + 2);
  qs->mag_tau_ms = get16(in + 4);
  qs->bias_forget_ms = get16(in + 6);
  qs->rest_th_mdps = get16(in + 8);
  qs->rest_time_ms = get16(in + 10);
  qs->rest_tau_ms = get16(in + 12);
  qs->bias_max_mdps = get16(in + 14);
  qs->mag_norm_th_pct = in[16];
  qs->mag_dip_th_deg = in[17];
  qs->mag_reject_max_s = get16(in + 18);
  qs->mag_ref_tau_s = get16(in + 20);
}
#endif

// Low-pass gain 2^-sh with 2^sh ~ tau * fs (nearest power of two in the log domain).
// x >= 2^n sqrt(2) <=> x^2 >= 2^(2n + 1): n = (floor(log2 x^2) + 1) / 2.
uint8_t sd_qf_tau_shift(uint32_t tau_ms, uint16_t fs_hz) {
  uint32_t x = tau_ms * fs_hz / 1000u;
  if (x > 65535u) x = 65535u;
  uint8_t l = 0;
  for (x *= x; x > 1; x >>= 1) l++;
  return (uint8_t)((l + 1) >> 1);
}

// The inclination and heading gains: tau_shift clamped so that the start-up ends (sd_qf.h).
uint8_t sd_qf_incl_shift(uint16_t acc_tau_ms, uint16_t fs_hz) {
  uint8_t sh = sd_qf_tau_shift(acc_tau_ms, fs_hz / 2);
  return sh < SD_QF_ACC_SH_MAX ? sh : SD_QF_ACC_SH_MAX;
}
uint8_t sd_qf_heading_shift(uint16_t mag_tau_ms, uint16_t fs_hz) {
  uint8_t sh = sd_qf_tau_shift(mag_tau_ms, fs_hz);
  return sh < SD_QF_MAG_SH_MAX ? sh : SD_QF_MAG_SH_MAX;
}

// Magnetometer scaling 2^mag_shift so that 1 G is 12000..24000 units (0.2..1.3 G fit int16).
uint8_t sd_qf_mag_shift(uint16_t lsb_per_gauss) {
  uint8_t sh = 0;
  for (; sh < 8 && lsb_per_gauss <= 12000u; sh++) lsb_per_gauss = (uint16_t)(lsb_per_gauss * 2);
  return sh;
}

// Disturbance thresholds: norm fraction in Q8 (VQF magNormTh), dip^2 in rad^2 * 2^16
// ((pi/180)^2 * 65536 = 19.96 ~ 20 per deg^2).
uint16_t sd_qf_norm_th_q8(uint8_t pct) { return pct > 50 ? 128 : (uint16_t)(pct * 256u / 100u); }
uint16_t sd_qf_dip2_q16(uint8_t deg) {
  if (deg > 45) deg = 45;
  return (uint16_t)(deg * deg * 20u);
}

// Bias clamp in gyro LSB * 2^16: mdps * S10 / 10000 * 65536 ~ (mdps * S10 / 16) * 105 / 2^0
// (65536 / 10000 = 6.5536 ~ 105 / 16, 0.15 % low).
uint32_t sd_qf_bias_max_q16(uint16_t mdps, uint16_t s10) { return (((uint32_t)mdps * s10) >> 4) * 105u; }

// Rest threshold in gyro LSB: mdps * S10 / 10000 rounded, in [1, 2^14] (qf_near16).
int16_t sd_qf_rest_th_lsb(uint16_t mdps, uint16_t s10) {
  uint32_t t = ((uint32_t)mdps * s10 + 5000u) / 10000u;
  return (int16_t)(t < 1 ? 1 : (t > 16384u ? 16384u : t));
}

// Start-up: after tilt initialisation a low-pass gain 2^-sh is raised to
// 2^-floor(log2 n) (1 for n = 0) while that is larger: about a running mean over the first
// 2^sh updates (1/n rounded up to a power of two), as VQF initialises its filters;
// n = accelerometer turns for the inclination, samples for the heading, whose gain stays
// at most 2^-4.
uint8_t sd_qf_boost_shift(uint16_t n) {
  uint8_t l = 0;
  while (n >>= 1) l++;
  return l;
}

int sd_qf_sensor_ok(const sd_qf_sensor_t *sn) {
  return sn->sample_rate_hz >= 25 && sn->sample_rate_hz <= 1000 && sn->gyro_lsb_per_dps_x10 != 0 &&
         sn->accel_lsb_per_g_log2 >= 11 && sn->accel_lsb_per_g_log2 <= 14;
}

// ---------------------------------------------------------------------------------
// fixed point

static inline uint8_t qf_next3(uint8_t i) { return i == 2 ? 0 : (uint8_t)(i + 1); }

// mant * 2^exp = r * 2^e with mant in [2^14, 2^15) (r >= 2^14)
static void qf_mant_exp(int32_t r, int8_t e, int16_t *mant, int8_t *exp) {
  for (; r >= 32768; r >>= 1) e++;
  *mant = (int16_t)r;
  *exp = e;
}

static QF_CALL void qf_to_q14(const int32_t q[4], int16_t q16[4]) {
  for (uint8_t i = 0; i < 4; i++) q16[i] = qf_q30_to_q14(q[i]);
}

// q += (0, v) (x) q16 (left = 1, a small world-frame rotation) or q16 (x) (0, v) (left = 0,
// body-frame rate); v Q30, q16 Q14, products Q28. The Hamilton product r = a (x) b is
// r_i = sum_j s_ij a_j b_(i xor j) with s_ij = -1 where bit 4 i + j of 0x428E is set.
static QF_CALL void qf_add_vq(int32_t q[4], const int16_t q16[4], const int32_t v[3], uint8_t left) {
  uint16_t sign = 0x428Eu;
  for (uint8_t i = 0; i < 4; i++) {
    int32_t acc = 0;
    for (uint8_t j = 0; j < 4; j++, sign >>= 1) {
      uint8_t k = (uint8_t)(i ^ j);
      uint8_t n = left ? j : k;  // component of (0, v); 0 is the zero
      if (!n) continue;
      int32_t t = qf_mulhi(v[n - 1], q16[left ? k : j]);
      if (sign & 1)
        acc -= t;
      else
        acc += t;
    }
    q[i] += acc * 4;  // Q28 -> Q30
  }
}

// sin and cos (Q15) of a bam32 angle (sd_fixed: bam16 resolution, <= 2 LSB).
static QF_CALL void qf_sincos32(int32_t a_bam32, int16_t sc[2]) {
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(a_bam32), &sc[0], &sc[1]);
}
// Exact alignment (initialisation): q <- (cos a, sin a * u) (x) q for the half-angle
// a_bam32 and the world-frame unit axis u (Q15), any angle up to 180 deg (a = 90 deg).
static QF_CALL void qf_turn(int32_t q[4], int32_t a_bam32, const int16_t u[3]) {
  int16_t sc[2], q16[4];
  int32_t d[3];
  qf_sincos32(a_bam32, sc);
  for (uint8_t i = 0; i < 3; i++) d[i] = qf_mul16(sc[0], u[i]);  // Q30
  qf_to_q14(q, q16);
  for (uint8_t i = 0; i < 4; i++) q[i] = qf_mulhi(q[i], sc[1]) * 2;
  qf_add_vq(q, q16, d, 1);
}

// Scratch shared by the steps of one update (on the stack of sd_qf_update).
struct qf_work_t {
  int16_t q16[4];  // q in Q14 (products)
  int16_t R[9];    // R(q16), body -> world, Q14
  int32_t d[3];    // small world-frame correction, Q30 half-angle
  uint8_t large;   // an exact alignment was applied (q changed a lot)
};

// 0. q16 = q in Q14, optionally renormalise q (one Newton step on |q|^2:
// q (1 + (1 - |q|^2) / 2)), and the rotation matrix body->world R(q16) in Q14. With the
// squares S_i = q_i^2, C_k = q_i1 q_i2 and W_k = q_w q_k (Q28, (k, i1, i2) cyclic):
// R_kk = 1 - 2 (S_i1 + S_i2), R_i1i2 = 2 (C_k - W_k), R_i2i1 = 2 (C_k + W_k);
// entries P * 8 / 2^16 rounded (diagonal (2^27 - S_i1 - S_i2) * 8), saturated to int16.
static QF_CALL int16_t qf_r14(int32_t p) { return qf_sat16((p * 8 + 0x8000) >> 16); }
static QF_CALL void qf_attitude(sd_qf_t *qf, qf_work_t *w, uint8_t renorm) {
  int32_t *q = qf->q_q30;
  int16_t *p = w->q16, *R = w->R;
  qf_to_q14(q, p);
  int16_t v[5] = {p[1], p[2], p[3], p[1], p[2]};  // x y z x y: v + k = (q_k, q_i1, q_i2)
  int32_t T = (int32_t)qf_sumsq(v, 3);            // x^2 + y^2 + z^2, Q28
  if (renorm) {
    int32_t en = qf_clamp(((int32_t)1 << 28) - (T + qf_mul16(p[0], p[0])), (int32_t)1 << 27);  // Q28
    int16_t e = (int16_t)((en * 8) >> 16);                                                     // Q15
    for (uint8_t i = 0; i < 4; i++) q[i] += qf_mul16(p[i], e);  // q e / 2 in Q30
  }
  for (uint8_t k = 0; k < 3; k++) {
    const int16_t *u = v + k;
    int32_t c = qf_mul16(u[1], u[2]), wk = qf_mul16(p[0], u[0]);
    uint8_t i1 = qf_next3(k), i2 = qf_next3(i1);
    R[4 * k] = qf_r14(((int32_t)1 << 27) - T + qf_mul16(u[0], u[0]));
    R[3 * i1 + i2] = qf_r14(c - wk);
    R[3 * i2 + i1] = qf_r14(c + wk);
  }
}

// The low-pass shift sh lowered to max(floor, sd_qf_boost_shift(n)) (running mean start).
static QF_CALL uint8_t qf_gain_shift(uint16_t n, uint8_t sh, uint8_t floor_sh) {
  uint8_t b = sd_qf_boost_shift(n);
  if (b < floor_sh) b = floor_sh;
  return b < sh ? b : sh;
}

void sd_qf_init(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn) {
  memset(qf, 0, sizeof(*qf));
  qf->q_q30[0] = (int32_t)1 << 30;
  if (!sd_qf_sensor_ok(sn)) {
    qf->status = SD_QF_ST_BAD_CONFIG;
    return;
  }
  uint16_t fs = sn->sample_rate_hz;
  uint16_t s10 = sn->gyro_lsb_per_dps_x10;
  // Gains as mant * 2^(exp - 16) (qf_mulhi_shl), from sd_div_q30 (Q30 quotient, init only).
  // half-angle per Q12 gyro LSB in Q30: K = pi 2^18 / (36 fs S10) = 355 2^16 / (1017 fs S10)
  // (pi ~ 355/113, 36 * 113 = 4 * 1017); the quotient is K / 8 in Q30 = K 2^27.
  uint32_t fs_s10 = qf_mulu16(fs, s10);
  qf_mant_exp(sd_div_q30((int32_t)355 << 13, (int32_t)(fs_s10 * 1017u)), -27 + 16, &qf->gyro_k_mant,
              &qf->gyro_k_exp);
  qf->sh_acc = sd_qf_incl_shift(qs->acc_tau_ms, fs);  // updated every 2nd sample
  qf->sh_mag = sd_qf_heading_shift(qs->mag_tau_ms, fs);
  qf->sh_rest = sd_qf_tau_shift(qs->rest_tau_ms, fs);
  qf->sh_mag_ref = sd_qf_tau_shift((uint32_t)qs->mag_ref_tau_s * 1000u, fs);
  qf->rest_th_lsb = sd_qf_rest_th_lsb(qs->rest_th_mdps, s10);
  sd_sincos_bam16((uint16_t)sn->declination_bam16, &qf->decl_sin_q15, &qf->decl_cos_q15);
  uint16_t lpg = sn->mag_lsb_per_gauss;
  qf->mag_shift = lpg ? sd_qf_mag_shift(lpg) : 0;
  if (!lpg) qf->status |= SD_QF_ST_NO_MAG;
}

// 1. inclination (accelerometer turn): world-frame specific force a_w = R a, two cascaded
// low-passes acc1, acc2; d rotates acc2 onto the vertical (small angle) or the exact
// shortest arc is applied (start, > 7.1 deg off). Returns the new status.
// Every sample is used, whatever |a| (VQF): linear acceleration averages out in the low-pass
// (its integral is a bounded velocity change); rejecting samples by |a| would bias the mean.
// Saturated axes (|a_i| >= 32000: taps, > 2 g) are flagged and used clipped, except while the
// low-pass starts (raised gains, second stage bypassed: one tap would set the tilt).
static QF_CALL uint8_t qf_acc_step(sd_qf_t *qf, const int16_t a[3], uint8_t g_log2, uint8_t st,
                                   qf_work_t *w) {
  uint8_t sat = 0;
  for (uint8_t i = 0; i < 3; i++)
    if ((uint16_t)(a[i] + 31999) >= 63999u) sat = SD_QF_ST_ACC_SAT;
  st |= sat;
  // gain 1 (shift 0) before the tilt is initialised: acc1 = acc2 = a_w. While the first
  // stage starts (a running mean, raised gain) the second is bypassed (acc2 = acc1): the
  // tilt follows one running mean, as VQF starts its filter (two cascaded means would weight
  // the first samples and converge only as log n). For the next 2^sh turns (settling) the
  // second stage runs at twice the first's gain: what the running mean left (a start in
  // motion) is taken out sooner, while in steady state sustained linear acceleration meets the
  // full cascade.
  uint8_t sh = (st & SD_QF_ST_TILT_INIT) ? qf_gain_shift(qf->init_count >> 1, qf->sh_acc, 0) : 0;
  uint8_t start = sh < qf->sh_acc;
  uint8_t sh2 = start ? 0 : sh;
  if (!start && sh && sd_qf_boost_shift(qf->init_count >> 1) == qf->sh_acc) sh2--;
  if (sat && start) return st;
  if (!(st & SD_QF_ST_TILT_INIT)) {
    // the first tilt is set exactly from one sample: only from one within 0.75..1.25 g
    // (|a|^2 in g^2 / 256, 1 g = 2^g_log2 LSB: [144, 400))
    int32_t a2 = qf_sar((int32_t)(qf_sumsq(a, 3) >> 1), (uint8_t)(2 * g_log2 - 9));
    if (a2 < 144 || a2 >= 400) return st;
  }
  int32_t *s1 = qf->acc1_q14, *s2 = qf->acc2_q14;
  int32_t aw[3];
  qf_rot(w->R, a, aw);
  for (uint8_t i = 0; i < 3; i++) {
    s1[i] = qf_lp(s1[i], aw[i], sh);
    s2[i] = qf_lp(s2[i], s1[i], sh2);
  }
  int16_t v16[3];
  qf_narrow(v16, s2, 3, g_log2, 0);  // 1 g -> 2^14
  uint32_t h2 = qf_sumsq(v16, 2);
  uint32_t z2 = (uint32_t)qf_mul16(v16[2], v16[2]);
  if ((st & SD_QF_ST_TILT_INIT) && s2[2] < 0 && h2 <= (z2 >> 6)) {
    // within 7.1 deg of vertical: small-angle alignment with |acc2| taken as 1 g,
    // d = (-vy, vx, 0) / 2 with v = acc2 / g  ->  Q30: acc2 * 2^(15 - g_log2)
    int32_t *d = w->d;
    for (uint8_t i = 0; i < 2; i++) d[i] = qf_shl(s2[1 - i], (int8_t)(15 - g_log2));
    d[0] = -d[0];
    s2[0] = s2[1] = 0;
    int16_t u[3];
    qf_narrow(u, s1, 3, 14, 0);
    // s1 <- s1 + 2 d x s1 (the filter state turns with the frame; d_z = 0)
    s1[0] += 2 * qf_mulhi(d[1], u[2]);
    s1[1] -= 2 * qf_mulhi(d[0], u[2]);
    s1[2] += 2 * (qf_mulhi(d[0], u[1]) - qf_mulhi(d[1], u[0]));
    return st;
  }
  // exact shortest arc (start, > 7.1 deg off) from acc2 to the vertical (0, 0, -1):
  // about the horizontal axis u = (-a_y, a_x, 0) / |a_h| = (cos phi, sin phi, 0) by
  // theta = atan2(|a_h|, -a_z), |a_h| = u . (-a_y, a_x)  (sd_fixed atan2 / sincos).
  // Up to 180 deg in one turn (the half-angle stays within 90 deg).
  int32_t ay = s2[1], az = s2[2];  // (both zero: atan2 0, no turn)
  int16_t u[3] = {32767, 0, 0};
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(sd_atan2_bam32(s2[0], -ay)), &u[1],
                  &u[0]);  // u = (cos, sin, 0)
  int32_t ah = (qf_mulhi(s2[0], u[1]) - qf_mulhi(ay, u[0])) * 2;
  qf_turn(qf->q_q30, (int32_t)((uint32_t)sd_atan2_bam32(ah, -az) >> 1), u);
  memset(s1, 0, 6 * sizeof(int32_t));  // acc1, acc2 = (0, 0, -1 g)
  s1[2] = s2[2] = qf_shl(-1, (int8_t)(14 + g_log2));
  w->large = 1;
  return (uint8_t)(st | SD_QF_ST_TILT_INIT);
}

// Magnetic disturbance test against the learned reference (n2 = |m|^2 / 4, mz = vertical
// component, scaled units): |m|^2 / ref outside [(1 - p)^2, (1 + p)^2] (Q8; n2 < 2^30, so
// n2 / 2^14 fits 16 bits) or the dip moved by more than dip_th, i.e. the vertical component by
// more than dip_th |h_ref| (d dip = d m_z / |h| at a constant norm; |h_ref|^2 / 4 =
// ref_n2 - ref_z^2 / 4; VQF compares the dip angles).
static QF_CALL uint8_t qf_mag_disturbed(const sd_qf_t *qf, const sd_qf_settings_t *qs, int32_t n2,
                                        int16_t mz) {
  uint16_t r14 = (uint16_t)(qf->mag_ref_n2 >> 14);
  uint16_t z14 = (uint16_t)((uint32_t)qf_mul16(qf->mag_ref_z, qf->mag_ref_z) >> 16);
  uint16_t h14 = r14 > z14 ? (uint16_t)(r14 - z14) : 0;  // (a vertical field: every change is one)
  uint32_t n_q8 = (uint32_t)(uint16_t)(n2 >> 14) << 8;
  uint16_t p = sd_qf_norm_th_q8(qs->mag_norm_th_pct);
  int16_t dz = qf_sat16((int32_t)mz - qf->mag_ref_z);
  return n_q8 < qf_mulu16(r14, (uint16_t)(qf_mulu16(256 - p, 256 - p) >> 8)) ||
         n_q8 > qf_mulu16(r14, (uint16_t)(qf_mulu16(256 + p, 256 + p) >> 8)) ||
         (uint32_t)qf_mul16(dz, dz) > qf_mulu16(h14, sd_qf_dip2_q16(qs->mag_dip_th_deg));
}

// 2. heading (magnetometer turn, `age` samples since the last reading): disturbance test
// against the learned reference, then the exact first heading or the heading-only
// correction d_z. Returns the new status.
static QF_CALL uint8_t qf_mag_step(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                                   const int16_t mag[3], uint8_t age, uint8_t st, qf_work_t *w) {
  if (w->large) qf_attitude(qf, w, 0);  // tilt just initialised: new R
  int16_t m[3], mw[3];
  int32_t t[3];
  for (uint8_t i = 0; i < 3; i++) m[i] = qf_sat16(qf_shl(mag[i], (int8_t)qf->mag_shift));
  uint32_t n2u = qf_sumsq(m, 3);
  int32_t n2 = (int32_t)(n2u >> 2);
  if (n2 < 65536) return st;
  qf_rot(w->R, m, t);
  qf_narrow(mw, t, 3, 14, 8192);
  // the reference follows the field while the filter starts (the first 255 samples: the
  // tilt, hence the dip, is still converging)
  uint8_t fresh_ref = !(st & SD_QF_ST_HEAD_INIT);
  if (!fresh_ref && (qs->options & SD_QF_OPT_MAG_REJECT)) {
    uint8_t dist = qf_mag_disturbed(qf, qs, n2, mw[2]);
    st &= (uint8_t)~SD_QF_ST_MAG_DIST;
    if (!dist) {
      // the rejection budget comes back at twice the rate it is spent (VQF); the field is
      // used and learnt again once undisturbed for 0.5 s (fs >> SD_QF_MAG_MIN_UNDIST_SH)
      uint16_t back = (uint16_t)(2 * age);
      qf->mag_dist_count = qf->mag_dist_count > back ? (uint16_t)(qf->mag_dist_count - back) : 0;
      uint16_t u = (uint16_t)(qf->mag_undist_count + age);
      qf->mag_undist_count = u < age ? (uint16_t)65535u : u;  // saturating
      if (qf->mag_ref_ok && qf->mag_undist_count < (sn->sample_rate_hz >> SD_QF_MAG_MIN_UNDIST_SH))
        return (uint8_t)(st | SD_QF_ST_MAG_DIST);
      if (qf->mag_undist_count >= qf_mulu16(SD_QF_MAG_CONFIRM_S, sn->sample_rate_hz)) qf->mag_ref_ok = 1;
      qf->mag_ref_n2 = qf_lp(qf->mag_ref_n2, n2, qf->sh_mag_ref);
      qf->mag_ref_z = (int16_t)qf_lp(qf->mag_ref_z, mw[2], qf->sh_mag_ref);
    } else {
      qf->mag_undist_count = 0;
      uint16_t cnt = (uint16_t)(qf->mag_dist_count + age);
      qf->mag_dist_count = cnt < age ? (uint16_t)65535u : cnt;  // saturating
      if (qf->mag_dist_count >=
          qf_mulu16(qf->mag_ref_ok ? qs->mag_reject_max_s : SD_QF_MAG_NEW_FIRST_S, sn->sample_rate_hz)) {
        fresh_ref = 1;  // disturbed too long: a new field
        qf->mag_dist_count = 0;
      } else {
        st |= SD_QF_ST_MAG_DIST;
        if (qf->mag_ref_ok) return st;  // (a provisional reference: used anyway)
      }
    }
  }
  if (fresh_ref) {
    qf->mag_ref_ok = 0;
    qf->mag_ref_n2 = n2;
    qf->mag_ref_z = mw[2];
  }
  // horizontal field rotated by -declination: (hx, hy) should be (+, 0)
  int16_t dsin = qf->decl_sin_q15, dcos = qf->decl_cos_q15;
  int16_t hxy[2];
  t[0] = qf_mul16(mw[0], dcos) + qf_mul16(mw[1], dsin);
  t[1] = qf_mul16(mw[1], dcos) - qf_mul16(mw[0], dsin);
  qf_narrow(hxy, t, 2, 15, 0);
  uint32_t h2 = qf_sumsq(hxy, 2);
  if (h2 < n2u / 64u) return st;               // (n2u >= 2^18: h2 = 0 included)
  int32_t e = sd_atan2_bam32(hxy[1], hxy[0]);  // heading error, bam32
  if (!(st & SD_QF_ST_HEAD_INIT)) {            // exact: rotate by -e about z
    int16_t u[3] = {0, 0, 32767};
    qf_turn(qf->q_q30, -(e >> 1), u);
    w->large = 1;
    return (uint8_t)(st | SD_QF_ST_HEAD_INIT);
  }
  // theta = -k age e: half-angle Q30 = -age e16 pi 2^(14 - shm), pi ~ 201 / 64 (0.03 %); a
  // late reading counts for at most 16 samples (|e16 * 201 * age| < 2^27: no overflow)
  uint8_t shm = qf_gain_shift(qf->init_count, qf->sh_mag, 4);
  if (age > 16) age = 16;
  w->d[2] = qf_shl(qf_mul16(sd_bam32_to_bam16(e), (int16_t)(-201 * age)), (int8_t)(8 - shm));
  return st;
}

// 1 if every |x[i] - ref[i]| < th (i < 3, LSB, 0 < th <= 2^14). 16-bit differences: a
// wrong answer needs x and ref at opposite ends of the range (a full-scale reversal).
static QF_CALL uint8_t qf_near16(const int16_t *x, const int16_t *ref, int16_t th) {
  uint8_t ok = 1;
  for (uint8_t i = 0; i < 3; i++) {
    uint16_t e = (uint16_t)((uint16_t)x[i] - (uint16_t)ref[i]);
    if ((uint16_t)(e + th - 1) >= (uint16_t)(2 * th - 1)) ok = 0;
  }
  return ok;
}

// 3a. rest test (accelerometer turns): the gyro and the accelerometer close to their
// low-passes (VQF's test: independent of the bias estimate, so that a wrong bias cannot
// hide the rest), and lp(gyro), lp(a) where they were when the sensors became still (a slow
// turn about a horizontal axis moves lp(a), the turning point of a slow swing moves
// lp(gyro); a wrong bias moves neither). Until bias_forget_ms still, only a
// bias within rest_th of lp(gyro) is refined; after it, the gyro replaces a disagreeing one.
static QF_CALL uint8_t qf_rest_step(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                                    const sd_raw_sample_t *c, uint8_t st, uint8_t opt) {
  static_assert(offsetof(sd_raw_sample_t, gyro_lsb) == offsetof(sd_raw_sample_t, accel_lsb) + 6, "layout");
  int16_t *lp = qf->rest_lp, b16[3], x[6];
  memcpy(x, c->accel_lsb, sizeof(x));  // accel 0..2, gyro 3..5 (as rest_lp)
  int16_t th = qf->rest_th_lsb;
  uint8_t gl = sn->accel_lsb_per_g_log2;
  uint8_t still = qf_near16(x + 3, lp + 3, (int16_t)(th * SD_QF_REST_DEV_X)) &
                  qf_near16(x, lp, (int16_t)(1 << (gl - SD_QF_REST_ACC_DEV_SH)));
  if (!qf->init_count) memcpy(lp, x, sizeof(x));  // the first sample starts them
  for (uint8_t i = 0; i < 6; i++)                 // lp += x / 32 - lp / 32 (floors)
    lp[i] = (int16_t)(lp[i] + (x[i] >> SD_QF_REST_LP_SH) - (lp[i] >> SD_QF_REST_LP_SH));
  uint16_t n = qf->rest_count;
  if (n)
    still &= qf_near16(lp + 3, qf->rest_ref + 3, th) &
             qf_near16(lp, qf->rest_ref, (int16_t)(1 << (gl - SD_QF_REST_LATCH_ACC_SH)));
  if (!still)
    n = 0;
  else {
    if (!n) memcpy(qf->rest_ref, lp, sizeof(qf->rest_ref));  // latch lp(a), lp(gyro)
    if (n < 65534u) n = (uint16_t)(n + 2);                   // samples (tested every 2nd)
  }
  qf->rest_count = n;
  uint32_t n1000 = qf_mulu16(n, 1000);
  uint16_t fs = sn->sample_rate_hz;
  st &= (uint8_t)~SD_QF_ST_REST;
  if (n1000 >= qf_mulu16(qs->rest_time_ms, fs) && (opt & SD_QF_OPT_REST_BIAS)) {
    for (uint8_t i = 0; i < 3; i++) b16[i] = (int16_t)((qf->bias_q16[i] + 0x8000) >> 16);  // round(bias)
    if (n1000 >= qf_mulu16(qs->bias_forget_ms, fs) || qf_near16(lp + 3, b16, th)) st |= SD_QF_ST_REST;
  }
  return st;
}

// 3b. corrections in body axes (eb = R^T d, Q28), gyro bias (low-pass at rest),
// 4. strapdown integration q += q (x) (0, h), h = (gyro - bias) dt/2 + eb (eqs. 13-18).
// Returns the new status.
static QF_CALL uint8_t qf_gyro_step(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                                    const int16_t g[3], uint8_t st, qf_work_t *w) {
  int32_t eb[3] = {0, 0, 0};
  int32_t *bias = qf->bias_q16;
  if (!w->large)
    for (uint8_t i = 0; i < 3; i++) {
      int32_t di = w->d[i];
      const int16_t *r = w->R + 3 * i;
      if (di)
        for (uint8_t j = 0; j < 3; j++) eb[j] += qf_mulhi(di, r[j]);
    }
  uint8_t rest = st & SD_QF_ST_REST;
  int32_t bmax = (int32_t)sd_qf_bias_max_q16(qs->bias_max_mdps, sn->gyro_lsb_per_dps_x10);
  for (uint8_t i = 0; i < 3; i++) {
    int32_t g16 = (int32_t)g[i] * 65536;
    if (rest) bias[i] = qf_lp(bias[i], g16, qf->sh_rest);
    bias[i] = qf_clamp(bias[i], bmax);
    int32_t r_q12 = qf_sar(g16, 4) - qf_sar(bias[i], 4);
    eb[i] = qf_mulhi_shl(r_q12, qf->gyro_k_mant, qf->gyro_k_exp) + eb[i] * 4;  // h, Q30 half-angle
  }
  if (w->large) qf_to_q14(qf->q_q30, w->q16);
  qf_add_vq(qf->q_q30, w->q16, eb, 0);  // q += q (x) (0, h)
  return st;
}

void sd_qf_update(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn, const sd_raw_sample_t *c,
                  int16_t quat_q14[4]) {
  if (!qs->enabled || (qf->status & SD_QF_ST_BAD_CONFIG)) {
    memset(quat_q14, 0, 4 * sizeof(int16_t));
    return;
  }
  qf_work_t w;
  memset(&w, 0, sizeof(w));
  uint8_t st = qf->status & (uint8_t)~SD_QF_ST_ACC_SAT;  // REST holds between rest tests
  uint8_t opt = qs->options;
  if (st & SD_QF_ST_NO_MAG) opt &= (uint8_t) ~(SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT);
  // The accelerometer is used on even samples, the magnetometer on odd ones (a reading
  // that arrives on an even sample waits one sample): halves the worst-case cycles.
  // q is renormalised on the accelerometer turns (the norm error of one first-order
  // step is ~|h|^2 / 2 < 1e-4 at 400 deg/s).
  uint8_t acc_turn = !(st & SD_QF_ST_TILT_INIT) || !(st & SD_QF_ST_PHASE);
  qf_attitude(qf, &w, acc_turn);
  if (acc_turn) st = qf_acc_step(qf, c->accel_lsb, sn->accel_lsb_per_g_log2, st, &w);
  if (opt & SD_QF_OPT_MAG) {  // held between 75 Hz readings: gain x age
    uint8_t a = qf->mag_age;  // bit 7: a reading is pending
    if ((a & 0x7F) != 127) a++;
    if (c->mag_fresh) a |= 0x80;
    qf->mag_age = a;
    if ((a & 0x80) && (st & SD_QF_ST_TILT_INIT) && (!(st & SD_QF_ST_HEAD_INIT) || !acc_turn)) {
      qf->mag_age = 0;
      st = qf_mag_step(qf, qs, sn, c->mag_lsb, (uint8_t)(a & 0x7F), st, &w);
    }
  }
  if (acc_turn) st = qf_rest_step(qf, qs, sn, c, st, opt);
  st = qf_gyro_step(qf, qs, sn, c->gyro_lsb, st, &w);
  if (st & SD_QF_ST_TILT_INIT) {
    if (qf->init_count != 65535u) qf->init_count++;
    st ^= SD_QF_ST_PHASE;
  }
  qf->status = st;
  qf_to_q14(qf->q_q30, quat_q14);
  if (qf->q_q30[0] < 0)
    for (uint8_t i = 0; i < 4; i++) quat_q14[i] = (int16_t)-quat_q14[i];
}
