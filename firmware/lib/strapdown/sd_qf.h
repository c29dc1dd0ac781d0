// sd_qf: quaternion orientation filter (the paper's future work, §5), fixed point for the
// UNO. The double reference is sd_qf_ref, the arithmetic sd_qf_kit, the host's batch entry
// sd_qf_batch in sd_replay. The filter reads only its own settings: the tuning
// (sd_qf_settings_t, packed in the fusion settings blob) and the sensor rate and scales
// (sd_qf_sensor_t, which the caller derives from the fusion settings: sd_fusion_qf_sensor).
// Design: docs/quaternion-filter.md. Ideas taken from VQF (Laidig & Seel 2023, Information
// Fusion 91:187-204): strapdown gyro integration, inclination correction from acceleration
// low-pass filtered in an almost-inertial frame, heading-only magnetometer correction,
// rest detection independent of the bias estimate, bias learning at rest, magnetic
// disturbance rejection against a learned reference.
// Own fixed-point design (integer only, 16x16->32 multiplies) + double reference (_ref)
// that runs the same algorithm; tests/native/test_qf bounds their difference.
// Frames: world NED, body x forward / y right / z down; q maps body -> NED (w, x, y, z).
#ifndef SD_QF_H
#define SD_QF_H
#include <stdint.h>
#include "sd_sensor.h"

#define SD_QF_SETTINGS_SIZE 32  // bytes of the packed settings inside the fusion settings blob

enum {
  SD_QF_OPT_REST_BIAS = 1,  // gyro bias estimation at rest
  // 2: unused (no in-motion bias estimate: docs/quaternion-filter.md "Design")
  SD_QF_OPT_MAG = 4,        // use the magnetometer for heading
  SD_QF_OPT_MAG_REJECT = 8  // magnetic disturbance rejection
};

// Status bits (sd_qf_t::status, also sd_qf_ref_t::status).
enum {
  SD_QF_ST_TILT_INIT = 1,    // inclination initialised from the accelerometer
  SD_QF_ST_HEAD_INIT = 2,    // heading initialised from the magnetometer
  SD_QF_ST_REST = 4,         // rest detected (bias is being learned)
  SD_QF_ST_MAG_DIST = 8,     // magnetic disturbance detected (heading correction paused)
  SD_QF_ST_ACC_SAT = 16,     // an accelerometer axis saturated (used after the start-up; on accel turns)
  SD_QF_ST_PHASE = 32,       // odd sample: magnetometer turn (accelerometer on even samples)
  SD_QF_ST_NO_MAG = 64,      // no usable magnetometer configured: heading from gyro only
  SD_QF_ST_BAD_CONFIG = 128  // settings out of range: filter off, quaternion output zero
};

// Rest test (docs/quaternion-filter.md "Gyro bias and rest"), on accelerometer turns:
#define SD_QF_REST_LP_SH      5  // low-passes of gyro and accel for the test: gain 2^-5 per test (0.26 s)
#define SD_QF_REST_DEV_X      4  // |gyro - lp(gyro)| < 4 rest_th (2 deg/s, VQF restThGyr): real gyro noise
#define SD_QF_REST_ACC_DEV_SH 4  // |a - lp(a)| < 1 g / 2^4 = 0.0625 g on every axis (VQF restThAcc 0.5 m/s^2)
// lp(a) within 1 g / 2^5 (1.8 deg of tilt: a turn faster than rest_th for bias_forget_ms,
// not a sway of 0.02 g) of its value when still began (and lp(gyro) within rest_th of it)
#define SD_QF_REST_LATCH_ACC_SH 5
// Magnetometer: undisturbed for fs / 2^1 samples (0.5 s) before it is used again (VQF magMinUndisturbedTime).
#define SD_QF_MAG_MIN_UNDIST_SH 1
// A new reference (the first, or one accepted after the rejection limit) is provisional until
// undisturbed for 4 s; meanwhile disagreeing readings are used and a field that disagrees
// with it for 5 s is accepted instead (VQF magNewFirstTime 5 s): a reference taken while the
// tilt was still wrong would otherwise reject the true field for a minute.
#define SD_QF_MAG_CONFIRM_S   4
#define SD_QF_MAG_NEW_FIRST_S 5
// Longest inclination / heading time constants (gain shifts), so that the start-up (gain
// about 1/n, n counted to 65535 samples: 2^14 accelerometer turns, 2^15 samples) always ends
// and the settling turn range [2^sh, 2^(sh+1)) lies below the count's limit: 2^13 turns
// (65 s at 250 Hz, 16 s at 1000 Hz), 2^15 samples (131 s at 250 Hz, 33 s at 1000 Hz).
#define SD_QF_ACC_SH_MAX 13
#define SD_QF_MAG_SH_MAX 15

// Packed little-endian in this order (32 bytes; unused bytes are zero).
struct sd_qf_settings_t {
  uint8_t enabled;            // 0: filter off, quaternion output is zero
  uint8_t options;            // SD_QF_OPT_*
  uint16_t acc_tau_ms;        // per-stage time constant of the 2-stage inclination low-pass
  uint16_t mag_tau_ms;        // heading correction time constant (VQF tau_mag 9 s)
  uint16_t bias_forget_ms;    // still this long: a bias estimate that disagrees with the gyro is replaced
  uint16_t rest_th_mdps;      // rest: |gyro - lp(gyro)| and |lp(gyro) - bias| below this on every axis ...
  uint16_t rest_time_ms;      // ... for this long (0.5 deg/s, 1.5 s; VQF 2 deg/s on |gyro - lp|, 1.5 s)
  uint16_t rest_tau_ms;       // bias low-pass time constant while at rest
  uint16_t bias_max_mdps;     // clamp of the bias estimate
  uint8_t mag_norm_th_pct;    // disturbance: |m| differs from reference by more (VQF 10 %)
  uint8_t mag_dip_th_deg;     // disturbance: dip differs from reference by more (VQF 10 deg)
  uint16_t mag_reject_max_s;  // accept a new field after this long disturbed (VQF 60 s)
  uint16_t mag_ref_tau_s;     // reference norm/dip learning time constant (VQF 20 s)
  uint8_t reserved[SD_QF_SETTINGS_SIZE - 22];
};

// The sensors as the filter sees them: sample rate and scales (set at init, read on every
// update; 9 bytes on the AVR).
struct sd_qf_sensor_t {
  uint16_t sample_rate_hz;        // 25..1000
  uint16_t gyro_lsb_per_dps_x10;  // 1310 .. 164 (sd_sensor); 0: invalid
  uint16_t mag_lsb_per_gauss;     // 0: no magnetometer (heading from the gyro only)
  int16_t declination_bam16;      // magnetic declination (heading reference = true north)
  uint8_t accel_lsb_per_g_log2;   // 1 g = 2^n LSB, 11..14 (the MPU-6050's ranges: 14 - AFS_SEL)
};

// Fixed-point state (the UNO). Units in names; see docs/quaternion-filter.md §Q formats.
struct sd_qf_t {
  int32_t q_q30[4];                    // body->NED quaternion, 2^30 = 1.0
  int32_t bias_q16[3];                 // gyro bias in gyro LSB, 2^16 = 1 LSB
  int32_t acc1_q14[3];                 // low-pass stage 1 of world-frame accel, accel LSB * 2^14
  int32_t acc2_q14[3];                 // low-pass stage 2 (realigned to vertical every sample)
  int32_t mag_ref_n2;                  // reference |m|^2 / 4 (scaled mag units^2)
  int16_t rest_lp[6];                  // rest test low-passes (LSB): accel 0..2, gyro 3..5 (body axes)
  int16_t rest_ref[6];                 // rest_lp when the sensors became still (LSB)
  int16_t rest_th_lsb;                 // rest_th_mdps in gyro LSB (>= 1)
  int16_t mag_ref_z;                   // reference vertical component of the field (scaled units)
  int16_t gyro_k_mant;                 // half-angle per gyro LSB: mant * 2^gyro_k_exp (see .cpp)
  int16_t decl_cos_q15, decl_sin_q15;  // declination (sd_sincos_bam16 at init)
  uint16_t rest_count;                 // consecutive samples that look like rest
  uint16_t mag_dist_count;             // samples disturbed (rejection budget: -2 per undisturbed sample)
  uint16_t mag_undist_count;           // samples undisturbed since the last disturbance (saturates)
  uint16_t init_count;                 // samples since tilt initialisation (saturates at 65535)
  int8_t gyro_k_exp;
  uint8_t sh_acc, sh_mag, sh_rest, sh_mag_ref;  // low-pass gains 2^-sh
  uint8_t mag_shift;                            // magnetometer LSB << mag_shift = scaled units (1 G ~ 2^14)
  uint8_t mag_age;     // samples since the last used mag reading; bit 7: one is pending
  uint8_t mag_ref_ok;  // the reference was undisturbed for SD_QF_MAG_CONFIRM_S
  uint8_t status;      // SD_QF_ST_*
};

void sd_qf_settings_default(sd_qf_settings_t *qs);
void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]);
void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]);
// `calibrated` holds the sample after bias/offset/hard-/soft-iron correction, before the
// moving mean. quat_q14: body->NED, w >= 0, zero while disabled / bad configuration.
void sd_qf_init(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn);
void sd_qf_update(sd_qf_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                  const sd_raw_sample_t *calibrated, int16_t quat_q14[4]);

// The rules that turn the settings into gains and thresholds, shared by the fixed point
// and the reference (one rule, two number types).
int sd_qf_sensor_ok(const sd_qf_sensor_t *sn);                     // rate and scales supported
uint8_t sd_qf_tau_shift(uint32_t tau_ms, uint16_t fs_hz);          // gain 2^-sh, 2^sh ~ tau fs
uint8_t sd_qf_incl_shift(uint16_t acc_tau_ms, uint16_t fs_hz);     // per accel turn, <= SD_QF_ACC_SH_MAX
uint8_t sd_qf_heading_shift(uint16_t mag_tau_ms, uint16_t fs_hz);  // per sample, <= SD_QF_MAG_SH_MAX
uint8_t sd_qf_mag_shift(uint16_t lsb_per_gauss);                   // mag LSB << sh: 1 G ~ 2^14
uint16_t sd_qf_norm_th_q8(uint8_t pct);                            // disturbance: norm fraction, Q8
uint16_t sd_qf_dip2_q16(uint8_t deg);                              // disturbance: dip^2, rad^2 2^16
uint32_t sd_qf_bias_max_q16(uint16_t mdps, uint16_t s10);          // bias clamp, gyro LSB 2^16
int16_t sd_qf_rest_th_lsb(uint16_t mdps, uint16_t s10);            // rest threshold, gyro LSB, 1..2^14
uint8_t sd_qf_boost_shift(uint16_t n);                             // start-up gain shift
#endif
