// sd_kf: see sd_kf.h (paper eqs. 22-33, standard forms).
#include "sd_kf.h"
#include "sd_fixed.h"

static int32_t micro_to_q30(uint32_t v_micro, uint16_t per_hz) {
  // round(v * 2^30 / (1e6 * per_hz)), saturated (init only); per_hz <= 1000 (settings check)
  if (per_hz > 2000) per_hz = 2000;  // keeps 1e6 * per_hz <= 2^31
  const uint32_t q = sd_udiv_round_shl(v_micro, 1000000ul * per_hz, 30);
  return q > (uint32_t)INT32_MAX ? INT32_MAX : (int32_t)q;
}

void sd_kf_cov_init(sd_kf_cov_t *c, uint32_t r, uint32_t qa, uint32_t qb, uint16_t fs) {
  if (fs == 0) fs = 1;
  c->p00_q30 = c->p01_q30 = c->p11_q30 = 0;  // P0 = 0: angles start from eq. 4-9
  c->k0_q30 = c->kb_q30 = 0;
  c->k0_mant = c->kb_mant = 0;
  c->k0_exp = c->kb_exp = 0;
  c->kb_neg = 0;
  c->r_q30 = micro_to_q30(r, 1);
  c->qa_q30 = micro_to_q30(qa, fs);
  c->qb_q30 = micro_to_q30(qb, fs);
  // round(2^32 / fs) in 32 bits: 2^32 = q fs + r + 1 with q, r of 0xFFFFFFFF / fs
  const uint32_t dq = 0xFFFFFFFFul / fs, dr = 0xFFFFFFFFul % fs;
  c->dt_q32 = (int32_t)(dq + (dr + 1u + fs / 2u >= fs ? 1u : 0u));
  c->k0_ref_q30 = c->kb_ref_q30 = 0;
  c->stable_steps = 0;
  c->converged = 0;
}

// |K| (Q30, >= 0) -> mant * 2^-(16 + exp), mant in [2^15, 2^16) (0 for K == 0);
// gains >= 1 saturate to mant 65535, exp 0 (0.99998). Transient only.
__attribute__((noinline)) static void split_gain(int32_t k_q30, uint16_t *mant, uint8_t *exp) {
  if (k_q30 <= 0) {
    *mant = 0;
    *exp = 0;
    return;
  }
  if (k_q30 >= (1l << 30)) {
    *mant = 0xFFFFu;
    *exp = 0;
    return;
  }
  uint8_t e = 0;
  uint32_t v = (uint32_t)k_q30;  // K * 2^30
  while (v < (1ul << 29) && e < 31) {
    v <<= 1;
    ++e;
  }
  // now v = K * 2^(30 + e) in [2^29, 2^30): mant = round(v / 2^14)
  uint32_t m = (v + (1ul << 13)) >> 14;
  if (m > 0xFFFFu) {
    m >>= 1;
    --e;
  }
  *mant = (uint16_t)m;
  *exp = e;
}

// round(y * mant / 2^16) then round(. / 2^exp) (round half up: floor((v/2^(exp-1) + 1) / 2))
SD_INLINE int32_t apply_gain(int32_t y, uint16_t mant, uint8_t exp) {
  int32_t v = sd_mul_s32_u16_q16(y, mant);
  if (exp == 0) return v;
  return ((v >> (exp - 1)) + 1) >> 1;
}

// |a - ref| <= |ref| / 4096 + 1
__attribute__((noinline)) static bool near(int32_t a, int32_t ref) {
  uint32_t d = a > ref ? (uint32_t)a - (uint32_t)ref : (uint32_t)ref - (uint32_t)a;
  uint32_t m = ref < 0 ? (uint32_t)0 - (uint32_t)ref : (uint32_t)ref;
  return d <= (m >> 12) + 1;
}

// The covariance runs only until the gains are stationary (the first seconds of a run):
// out-of-line saturating helpers keep it small (flash, not cycles, is scarce here).
__attribute__((noinline)) static int32_t add_sat(int32_t a, int32_t b) { return sd_add_sat32(a, b); }
__attribute__((noinline)) static int32_t sub_sat(int32_t a, int32_t b) { return sd_sub_sat32(a, b); }

void sd_kf_cov_step(sd_kf_cov_t *c) {
  if (c->converged) return;
  const int32_t dt = c->dt_q32;
  // predict, eq. 29 with F = [1 -dt; 0 1]
  int32_t dtp11 = sd_mulhi_s32(c->p11_q30, dt);
  int32_t p00 = add_sat(c->p00_q30, sd_mulhi_s32(dtp11, dt));
  p00 = sub_sat(p00, sd_mulhi_s32(c->p01_q30, dt));
  p00 = sub_sat(p00, sd_mulhi_s32(c->p01_q30, dt));
  p00 = add_sat(p00, c->qa_q30);
  int32_t p01 = sub_sat(c->p01_q30, dtp11);
  int32_t p11 = add_sat(c->p11_q30, c->qb_q30);
  // gain, eq. 33 (standard form: prior covariance)
  int32_t s = add_sat(p00, c->r_q30);
  int32_t k0 = sd_div_q30(p00, s);
  int32_t k1 = sd_div_q30(p01, s);  // 1/s, Q30
  // posterior, eq. 32
  int32_t n00 = sub_sat(p00, sd_mul_q30(k0, p00));
  int32_t n01 = sub_sat(p01, sd_mul_q30(k0, p01));
  int32_t n11 = sub_sat(p11, sd_mul_q30(k1, p01));
  // bias gain in state units: K1 * dt * 256 (Q30)
  const int32_t kb = sd_mul_s32_q24(k1, dt);
  if (near(k0, c->k0_ref_q30) && near(kb, c->kb_ref_q30)) {
    if (++c->stable_steps >= SD_KF_STABLE_STEPS) c->converged = 1;
  } else {
    c->stable_steps = 0;
    c->k0_ref_q30 = k0;
    c->kb_ref_q30 = kb;
  }
  c->p00_q30 = n00;
  c->p01_q30 = n01;
  c->p11_q30 = n11;
  c->k0_q30 = k0;
  c->kb_q30 = kb;
  split_gain(k0, &c->k0_mant, &c->k0_exp);
  c->kb_neg = kb < 0;
  split_gain(kb < 0 ? -kb : kb, &c->kb_mant, &c->kb_exp);
}

void sd_kf_axis_init(sd_kf_axis_t *a, int32_t angle) {
  a->angle_bam32 = angle;
  a->bias_q8 = 0;
}

void sd_kf_axis_predict(sd_kf_axis_t *a, int32_t delta) {
  // eq. 28: angle + (w - b) dt
  a->angle_bam32 = sd_bam32_add(a->angle_bam32, sd_bam32_diff(delta, sd_rshift8_round32(a->bias_q8)));
}

void sd_kf_axis_step(sd_kf_axis_t *a, const sd_kf_cov_t *c, int32_t delta, int32_t meas) {
  sd_kf_axis_predict(a, delta);
  int32_t y = sd_bam32_diff(meas, a->angle_bam32);  // eq. 31, wrapped innovation
  a->angle_bam32 = sd_bam32_add(a->angle_bam32, apply_gain(y, c->k0_mant, c->k0_exp));  // eq. 30 std
  int32_t db = apply_gain(y, c->kb_mant, c->kb_exp);
  a->bias_q8 = c->kb_neg ? sd_sub_sat32(a->bias_q8, db) : sd_add_sat32(a->bias_q8, db);
}

int32_t sd_kf_bias_udps(const sd_kf_axis_t *a, uint16_t fs) {
  // bias_q8 / 256 bam32 per sample * fs * 360e6 / 2^32 udeg/s
  int64_t v = (int64_t)a->bias_q8 * fs * 360000000ll;
  return (int32_t)(v / (1ll << 40));
}

// ---- reference ----
#include "sd_fixed.h"
void sd_kf_ref_init(sd_kf_ref_t *k, double angle, double r, double qa, double qb, double dt) {
  k->angle_deg = angle;
  k->bias_dps = 0;
  k->p00 = k->p01 = k->p11 = 0;
  k->r = r;
  k->q_angle = qa * dt;
  k->q_bias = qb * dt;
  k->dt = dt;
}
void sd_kf_ref_predict(sd_kf_ref_t *k, double rate) {
  const double dt = k->dt;
  k->angle_deg = sd_wrap_deg_ref(k->angle_deg + (rate - k->bias_dps) * dt);
  k->p00 = k->p00 - 2 * dt * k->p01 + dt * dt * k->p11 + k->q_angle;
  k->p01 = k->p01 - dt * k->p11;
  k->p11 = k->p11 + k->q_bias;
}
void sd_kf_ref_step(sd_kf_ref_t *k, double rate, double meas) {
  sd_kf_ref_predict(k, rate);
  double y = sd_wrap_deg_ref(meas - k->angle_deg);
  double s = k->p00 + k->r;
  double k0 = k->p00 / s, k1 = k->p01 / s;
  k->angle_deg = sd_wrap_deg_ref(k->angle_deg + k0 * y);
  k->bias_dps += k1 * y;
  double p00 = k->p00, p01 = k->p01;
  k->p00 = p00 - k0 * p00;
  k->p01 = p01 - k0 * p01;
  k->p11 = k->p11 - k1 * p01;
}
