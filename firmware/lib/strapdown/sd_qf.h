// sd_qf: quaternion orientation filter (issue 7; the paper's future work, §5).
// Design: docs/quaternion-filter.md. Ideas taken from VQF (Laidig & Seel 2023, Information
// Fusion 91:187-204): strapdown gyro integration, inclination correction from acceleration
// low-pass filtered in an almost-inertial frame, heading-only magnetometer correction,
// rest-detection and motion gyro-bias estimation, magnetic disturbance rejection.
// Own fixed-point design (integer only, 16x16->32 multiplies) + double reference (_ref)
// that runs the same algorithm; tests/native/test_qf bounds their difference.
// Frames: world NED, body x forward / y right / z down; q maps body -> NED (w, x, y, z).
#ifndef SD_QF_H
#define SD_QF_H
#include <stddef.h>
#include <stdint.h>

#define SD_QF_SETTINGS_SIZE 32  // bytes of the packed settings inside the fusion settings blob

struct sd_fusion_settings_t;
struct sd_raw_sample_t;

enum {
  SD_QF_OPT_REST_BIAS   = 1,   // gyro bias estimation at rest
  SD_QF_OPT_MOTION_BIAS = 2,   // gyro bias estimation from the corrections (integral term)
  SD_QF_OPT_MAG         = 4,   // use the magnetometer for heading
  SD_QF_OPT_MAG_REJECT  = 8    // magnetic disturbance rejection
};

// Status bits (sd_qf_t::status, also sd_qf_ref_t::status).
enum {
  SD_QF_ST_TILT_INIT  = 1,     // inclination initialised from the accelerometer
  SD_QF_ST_HEAD_INIT  = 2,     // heading initialised from the magnetometer
  SD_QF_ST_REST       = 4,     // rest detected (bias is being learned)
  SD_QF_ST_MAG_DIST   = 8,     // magnetic disturbance detected (heading correction paused)
  SD_QF_ST_ACC_SAT    = 16,    // accelerometer saturated / not 0.5..1.5 g: ignored (on accel turns)
  SD_QF_ST_PHASE      = 32,    // odd sample: magnetometer turn (accelerometer on even samples)
  SD_QF_ST_NO_MAG     = 64,    // no usable magnetometer configured: heading from gyro only
  SD_QF_ST_BAD_CONFIG = 128    // settings out of range: filter off, quaternion output zero
};

// Packed little-endian in this order (32 bytes; unused bytes are zero).
struct sd_qf_settings_t {
  uint8_t  enabled;            // 0: filter off, quaternion output is zero
  uint8_t  options;            // SD_QF_OPT_*
  uint16_t acc_tau_ms;         // per-stage time constant of the 2-stage inclination low-pass
  uint16_t mag_tau_ms;         // heading correction time constant (VQF tau_mag 9 s)
  uint16_t bias_tau_s;         // motion bias estimation time constant
  uint16_t rest_th_mdps;       // rest: |gyro - bias| below this on every axis ...
  uint16_t rest_time_ms;       // ... for this long (default 0.5 deg/s, 1.5 s; VQF 2 deg/s, 1.5 s)
  uint16_t rest_tau_ms;        // bias low-pass time constant while at rest
  uint16_t bias_max_mdps;      // clamp of the bias estimate
  uint8_t  mag_norm_th_pct;    // disturbance: |m| differs from reference by more (VQF 10 %)
  uint8_t  mag_dip_th_deg;     // disturbance: dip differs from reference by more (VQF 10 deg)
  uint16_t mag_reject_max_s;   // accept a new field after this long disturbed (VQF 60 s)
  uint16_t mag_ref_tau_s;      // reference norm/dip learning time constant (VQF 20 s)
  uint8_t  reserved[SD_QF_SETTINGS_SIZE - 22];
};

// Fixed-point state (the UNO). Units in names; see docs/quaternion-filter.md §Q formats.
struct sd_qf_t {
  int32_t q_q30[4];            // body->NED quaternion, 2^30 = 1.0
  int32_t bias_q16[3];         // gyro bias in gyro LSB, 2^16 = 1 LSB
  int32_t acc1_q14[3];         // low-pass stage 1 of world-frame accel, accel LSB * 2^14
  int32_t acc2_q14[3];         // low-pass stage 2 (realigned to vertical every sample)
  int32_t mag_ref_n2;          // reference |m|^2 / 4 (scaled mag units^2)
  int16_t mag_ref_z;           // reference vertical component of the field (scaled units)
  int16_t gyro_k_mant;         // half-angle per gyro LSB: mant * 2^gyro_k_exp (see .cpp)
  int16_t bias_k_mant;         // correction -> bias LSB gain: mant * 2^bias_k_exp
  int16_t decl_cos_q15, decl_sin_q15;   // declination (sd_sincos_bam16 at init)
  uint16_t rest_count;         // consecutive samples that look like rest
  uint16_t mag_dist_count;     // samples spent disturbed
  int8_t  gyro_k_exp, bias_k_exp;
  uint8_t sh_acc, sh_mag, sh_rest, sh_mag_ref;  // low-pass gains 2^-sh
  uint8_t mag_shift;           // magnetometer LSB << mag_shift = scaled units (1 G ~ 2^14)
  uint8_t mag_age;             // samples since the last used mag reading; bit 7: one is pending
  uint8_t init_count;          // samples since tilt initialisation (saturates at 255)
  uint8_t status;              // SD_QF_ST_*
};

// Double reference with the same algorithm (same shifts, thresholds, decisions).
struct sd_qf_ref_t {
  double q[4];
  double bias_lsb[3];
  double acc1[3], acc2[3];     // world-frame accel, g
  double mag_ref_n2, mag_ref_z;
  double decl_cos, decl_sin;
  double gyro_k;               // half-angle rad per (LSB)
  double k_acc, k_mag, k_rest, k_mag_ref, bias_k;
  double rest_th_lsb, bias_max_lsb, mag_scale;
  double lsb_per_g, mag_norm_th, mag_dip_th;
  uint32_t rest_count, mag_dist_count, mag_reject_max, mag_age, init_count, mag_pending;
  uint8_t status, options;
};

void sd_qf_settings_default(sd_qf_settings_t *qs);
void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]);
void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]);
// `s` is the whole fusion settings (ranges, gains, sample rate); `calibrated` holds the
// sample after bias/offset/hard-/soft-iron correction, before the moving mean.
void sd_qf_init(sd_qf_t *qf, const sd_fusion_settings_t *s);
void sd_qf_update(sd_qf_t *qf, const sd_fusion_settings_t *s,
                  const sd_raw_sample_t *calibrated, int16_t quat_q14[4]);

void sd_qf_ref_init(sd_qf_ref_t *qf, const sd_fusion_settings_t *s);
// quat: unit quaternion (w >= 0), zero while disabled / bad configuration.
void sd_qf_ref_update(sd_qf_ref_t *qf, const sd_fusion_settings_t *s,
                      const sd_raw_sample_t *calibrated, double quat[4]);

// Host/test batch entry (ctypes): runs the filter over n samples with a settings blob of
// SD_QF_SETTINGS_SIZE bytes and the sensor configuration given explicitly.
// fixed != 0: fixed point, writes quat_q14 (n x 4); fixed == 0: reference, writes quat (n x 4).
// status (n, may be null) receives the status byte. Returns 0, or -1 on null pointers / bad blob size.
#ifdef __cplusplus
extern "C" {
#endif
int sd_qf_batch(int fixed, const uint8_t *qf_blob, size_t blob_len, uint16_t sample_rate_hz,
                uint8_t gyro_range, uint8_t accel_range, uint8_t mag_kind, uint8_t mag_gain,
                int16_t declination_bam16, size_t n, const int16_t *accel_lsb,
                const int16_t *gyro_lsb, const int16_t *mag_lsb, const uint8_t *mag_fresh,
                int16_t *quat_q14, double *quat, uint8_t *status);
int sd_qf_default_blob(uint8_t *out, size_t len);
int sd_qf_state_size(void);
// AVR: number of mismatches between the assembler helpers (hardware-multiplier multiplies,
// variable shift, saturation, clamp) and their portable C forms over n pseudo-random
// operands (+ edge cases); 0 expected (0 on the host).
int sd_qf_mul_selftest(uint16_t n);
#ifdef __cplusplus
}
#endif
#endif
