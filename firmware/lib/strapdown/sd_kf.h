// sd_kf: per-axis Kalman filter with state x = [angle, gyro bias] (paper eqs. 22-33),
// in the standard form (the paper's eq. 28 writes b*w for B*u, eq. 30 drops the prior
// state and eq. 33 uses the posterior covariance; see docs/filters.md):
//   predict  x = F x + B u, F = [1 -dt; 0 1], B = [dt; 0], u = gyro rate   (eqs. 25-28)
//            P = F P F' + Q, Q = diag(Q_angle, Q_bias)                    (eq. 29)
//   update   y = z - H x (wrapped), H = [1 0]                             (eq. 31)
//            K = P H' / (H P H' + R)                                      (eq. 33 std)
//            x = x + K y,  P = (I - K H) P                                (eqs. 30, 32 std)
// Units: angle deg, bias deg/s, R deg^2, Q_angle = q_angle * dt deg^2,
// Q_bias = q_bias * dt (deg/s)^2 (sd_fusion.h fields).
// The covariance and gain do not depend on the data, only on R, Q, dt and P0 = 0, and
// are identical for every axis that gets a measurement each step: the fixed-point
// filter therefore keeps ONE covariance (sd_kf_cov_t) shared by roll, pitch and
// heading, and stops recomputing it once both gains have stayed within a relative
// 2^-12 for SD_KF_STABLE_STEPS steps (steady-state Kalman gain). The Q30 recursion
// never reaches an exact fixed point: rounding leaves a limit cycle of ~1e-4 relative
// amplitude in P11 and Kb around the double steady state (docs/filters.md).
// Fixed-point formats: P in Q30 of deg^2, deg^2/s, (deg/s)^2; K0 and Kb = K1*dt*256 in
// Q30, applied per sample as 16-bit mantissa + exponent (relative precision 2^-16);
// the bias state is kept per sample (bias*dt) in bam32/256 so the prediction needs no
// multiply.
#ifndef SD_KF_H
#define SD_KF_H
#include <stdint.h>

struct sd_kf_cov_t {
  int32_t p00_q30, p01_q30, p11_q30;  // posterior covariance
  int32_t k0_q30;                     // angle gain
  int32_t kb_q30;                     // bias-per-sample gain: K1*dt*256 (bias state units)
  // the gains as used per sample: |K| = mant * 2^-(16 + exp), mant in [2^15, 2^16)
  // (16-bit mantissa, relative precision 2^-16), applied as one 32x16 multiply + shift
  uint16_t k0_mant, kb_mant;
  uint8_t k0_exp, kb_exp;
  uint8_t kb_neg;                  // sign of Kb (normally negative)
  int32_t r_q30, qa_q30, qb_q30;   // R, Q_angle, Q_bias (per step)
  int32_t dt_q32;                  // 2^32 / sample rate
  int32_t k0_ref_q30, kb_ref_q30;  // gains at the start of the stability window
  uint16_t stable_steps;           // steps the gains stayed within 2^-12 of the refs
  uint8_t converged;               // 1 once the gains are stationary (see above)
};
#define SD_KF_STABLE_STEPS 1024  // gains within 2^-12 this long => steady state

struct sd_kf_axis_t {
  int32_t angle_bam32;
  int32_t bias_q8;  // gyro bias * dt in bam32 / 256 per sample
};

// r_udeg2: R in micro-deg^2; q_*_per_s: Q per second of dt in micro units (sd_fusion.h).
void sd_kf_cov_init(sd_kf_cov_t *c, uint32_t r_udeg2, uint32_t q_angle_udeg2_per_s,
                    uint32_t q_bias_udps2_per_s, uint16_t sample_rate_hz);
// One predict+update of the shared covariance (eqs. 29, 32, 33); no-op once converged.
void sd_kf_cov_step(sd_kf_cov_t *c);
void sd_kf_axis_init(sd_kf_axis_t *a, int32_t angle_bam32);
// predict with the gyro increment (eq. 28), then update with meas (eqs. 30-31).
void sd_kf_axis_step(sd_kf_axis_t *a, const sd_kf_cov_t *c, int32_t delta_bam32, int32_t meas_bam32);
// predict only (no measurement available)
void sd_kf_axis_predict(sd_kf_axis_t *a, int32_t delta_bam32);
// bias estimate in micro-deg/s (for tests / diagnostics)
int32_t sd_kf_bias_udps(const sd_kf_axis_t *a, uint16_t sample_rate_hz);

// double reference: one axis with its own covariance, degrees
struct sd_kf_ref_t {
  double angle_deg, bias_dps;
  double p00, p01, p11;
  double r, q_angle, q_bias, dt;  // R deg^2, Q per step, dt s
};
void sd_kf_ref_init(sd_kf_ref_t *k, double angle_deg, double r_deg2, double q_angle_deg2_per_s,
                    double q_bias_dps2_per_s, double dt_s);
void sd_kf_ref_step(sd_kf_ref_t *k, double rate_dps, double meas_deg);  // meas wrapped
void sd_kf_ref_predict(sd_kf_ref_t *k, double rate_dps);
#endif
