// sd_fusion: the whole per-sample fusion step used by the firmware, the AVR bench,
// the native tests and the host's bit-exact replay (docs/architecture.md §1).
// The settings struct below is a contract with the log header, the EEPROM
// parameter store and the host: fields may be ADDED (keep SD_FUSION_SETTINGS_SIZE),
// never renamed or re-typed without updating all of them.
#ifndef SD_FUSION_H
#define SD_FUSION_H
#include <stdint.h>
#include "sd_kf.h"
#include "sd_movmean.h"
#include "sd_qf.h"
#include "sd_qf_ref.h"
#include "sd_sensor.h"

#define SD_FUSION_SETTINGS_SIZE 96  // packed little-endian bytes (log header, EEPROM)

enum { SD_FUSION_FLAG_SOFT_IRON = 1 };

struct sd_fusion_settings_t {
  uint16_t sample_rate_hz;          // nominal sample rate of the MPU sample clock (250)
  uint8_t gyro_range;               // sd_gyro_range_t, MPU-6050 GYRO_CONFIG FS_SEL (paper Table 1: 250)
  uint8_t accel_range;              // sd_accel_range_t, ACCEL_CONFIG AFS_SEL (paper Table 1: 2 g)
  uint8_t mag_kind;                 // sd_mag_kind_t
  uint8_t mag_gain;                 // HMC5883L CRB GN 0..7 (1370..230 LSB/gauss); QMC5883L 0: 2 G, 1: 8 G
  uint8_t movmean_taps;             // moving-mean length, 1 = off (paper §3.1: 10 at 250 Hz)
  uint8_t flags;                    // SD_FUSION_FLAG_*
  uint16_t cf_alpha_q16;            // complementary-filter alpha * 65536 (eqs. 19-21; paper 0.95)
  uint32_t kf_r_udeg2;              // Kalman measurement noise R in micro-deg^2 (paper 0.03)
  uint32_t kf_q_angle_udeg2_per_s;  // Kalman angle process noise: Q_angle = value*1e-6 * dt (paper 0.001*dt)
  uint32_t kf_q_bias_udps2_per_s;   // Kalman gyro-bias process noise: Q_bias = value*1e-6 * dt
  int16_t declination_bam16;        // magnetic declination (eq. 9 text; paper's site -0.34 rad)
  int16_t gyro_bias_lsb[3];         // subtracted from raw gyro (eq. 1)
  int16_t accel_offset_lsb[3];      // subtracted from raw accel (eq. 3)
  int16_t mag_hard_iron_lsb[3];     // subtracted from raw mag (eq. 10)
  int16_t mag_soft_iron_q14[9];     // row-major 3x3, 16384 = 1.0, used when FLAG_SOFT_IRON
  sd_qf_settings_t qf;              // quaternion filter tuning, SD_QF_SETTINGS_SIZE bytes packed
};

struct sd_fused_t {
  int16_t cf_bam16[3];  // complementary filter roll, pitch, heading
  int16_t kf_bam16[3];  // Kalman filter roll, pitch, heading
  int16_t quat_q14[4];  // quaternion filter w, x, y, z (zero while disabled)
};

// The fixed-point state. RAM: see docs/filters.md ("State size"); the two 16-tap
// moving-mean windows (accel + gyro, 2 x 111 bytes) dominate.
enum {
  SD_FUSION_ST_INIT = 1,         // first sample seen, angles initialised (paper §3.1.1)
  SD_FUSION_ST_HEADING = 2,      // a magnetometer heading has been measured
  SD_FUSION_ST_BAD_SETTINGS = 4  // sd_fusion_init got invalid settings: defaults used
};
// SD_FUSION_QF = 0 builds the fusion without the quaternion filter (the UNO images that
// have no flash for it, firmware.mk): no filter state (89 B of RAM), quaternion output zero
// (the reference's too),
// and the run's settings say "qf disabled" (settings.qf.enabled = 0), so the header blob
// tells the host's replay the same. Default 1: host, tests, the qf image.
#ifndef SD_FUSION_QF
#define SD_FUSION_QF 1
#endif
struct sd_fusion_t {
  sd_fusion_settings_t settings;
#if SD_FUSION_QF
  sd_qf_t qf;
  sd_qf_sensor_t qf_sensor;  // the filter's rate and scales (from the settings at init)
#endif
  sd_movmean3_t accel_mm;      // moving mean of calibrated accel (paper §3.1)
  sd_movmean3_t gyro_mm;       // moving mean of calibrated gyro
  sd_kf_cov_t kf_cov;          // shared KF covariance/gains (sd_kf.h)
  sd_kf_axis_t kf[3];          // roll, pitch, heading
  int32_t cf_bam32[3];         // roll, pitch, heading
  int32_t heading_meas_bam32;  // last tilt-compensated magnetic heading (held)
  uint16_t gyro_mant;          // delta_bam32 = gyro_sum * mant >> shift (eq. 2)
  uint16_t cf_gain_q16;        // 1 - alpha
  uint8_t gyro_shift;
  uint8_t status;  // SD_FUSION_ST_*
};

// Float (double on the host, float on AVR) reference of the whole step.
struct sd_fused_ref_t {
  double cf_deg[3];  // roll, pitch, heading in (-180, 180]
  double kf_deg[3];
  double quat[4];  // w, x, y, z (quaternion filter reference, sd_qf_ref_update)
};
struct sd_fusion_ref_t {
  sd_fusion_settings_t settings;
#if SD_FUSION_QF
  sd_qf_ref_t qf;
  sd_qf_sensor_t qf_sensor;
#endif
  sd_movmean3_ref_t accel_mm, gyro_mm;
  sd_kf_ref_t kf[3];
  double cf_deg[3];
  double heading_meas_deg;
  uint8_t status;
};

// 0 if every field is valid, else a negative code (SD_FUSION_E_*).
enum {
  SD_FUSION_E_RATE = -1,
  SD_FUSION_E_GYRO_RANGE = -2,
  SD_FUSION_E_ACCEL_RANGE = -3,
  SD_FUSION_E_MAG = -4,
  SD_FUSION_E_TAPS = -5,
  SD_FUSION_E_FLAGS = -6,
  SD_FUSION_E_KF = -7,
  SD_FUSION_E_NULL = -8
};
int sd_fusion_settings_check(const sd_fusion_settings_t *s);

void sd_fusion_settings_default(sd_fusion_settings_t *s);  // the paper's values (`paper` preset)
void sd_fusion_settings_pack(const sd_fusion_settings_t *s, uint8_t out[SD_FUSION_SETTINGS_SIZE]);
// Returns 0 on success, negative if the blob holds invalid values (ranges, taps...).
int sd_fusion_settings_unpack(sd_fusion_settings_t *s, const uint8_t in[SD_FUSION_SETTINGS_SIZE]);

void sd_fusion_init(sd_fusion_t *f, const sd_fusion_settings_t *s);
void sd_fusion_step(sd_fusion_t *f, const sd_raw_sample_t *in, sd_fused_t *out);

void sd_fusion_ref_init(sd_fusion_ref_t *f, const sd_fusion_settings_t *s);
// The quaternion filter's rate and scales for these settings (the sd_sensor scales of
// the ranges and the magnetometer; the declination).
void sd_fusion_qf_sensor(const sd_fusion_settings_t *s, sd_qf_sensor_t *out);
void sd_fusion_ref_step(sd_fusion_ref_t *f, const sd_raw_sample_t *in, sd_fused_ref_t *out);
#endif
