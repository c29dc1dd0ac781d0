// sd_calib: sensor calibration and scaling to units (paper eqs. 1, 3, 6, 10 and §3.1's
// static calibration); the scale factors are sd_sensor's table.
// Corrections subtract in raw LSB with saturation (never wrap).
#ifndef SD_CALIB_H
#define SD_CALIB_H
#include <stdint.h>
#include "sd_fixed.h"
#include "sd_sensor.h"

// HMC5883L overflow (datasheet "Data Output X Registers": -4096 on an ADC over/underflow)
// in BODY axes: the board flip (body = diag(1, -1, -1) chip) turns it into +4096 on y and z;
// the 12-bit ADC's readings are -2048..2047, so +-4096 on any axis is the code, never a
// field. 1 when an axis of m holds it and mag_kind is SD_MAG_HMC5883L (the QMC5883L has
// its OVL bit instead). The fusion never uses such a reading; the record is flagged.
uint8_t sd_mag_overflow3(const int16_t m_lsb[3], uint8_t mag_kind);

// raw - offset per axis, saturated to int16 (gyro bias eq. 1, accel offset eq. 3,
// magnetometer hard iron eq. 10).
void sd_calib_offset3(const int16_t raw_lsb[3], const int16_t offset_lsb[3], int16_t out_lsb[3]);
// out = S * m, S row-major 3x3 in Q14 (16384 = 1.0), saturated (soft iron, eq. 6 M^s).
void sd_calib_soft_iron(const int16_t m_lsb[3], const int16_t s_q14[9], int16_t out_lsb[3]);
// Hard-iron offset from the min/max seen while rotating the sensor (eq. 10),
// (max + min) / 2 rounded half up.
void sd_hard_iron_from_minmax(const int16_t min_lsb[3], const int16_t max_lsb[3], int16_t out_lsb[3]);

// Static calibration (paper §3.1: 60 s at rest on a level surface).
// sum[0..2]: accel LSB sums, sum[3..5]: gyro LSB sums over n samples (the order of
// sd_raw_sample_t). Gyro bias = mean;
// accelerometer offset = mean, minus 1 g (lsb_per_g) on the axis that points down (the
// axis with the largest mean magnitude, sign kept). Means rounded half away from zero.
void sd_calib_static(const int32_t sum[6], uint32_t n, uint16_t lsb_per_g, int16_t gyro_bias_lsb[3],
                     int16_t accel_offset_lsb[3]);

// Physical units in integers (rounded half up, saturated):
int32_t sd_gyro_mdps(int16_t lsb, uint8_t gyro_range);                   // milli-deg/s (+-0.5 + 1e-6 rel.)
int16_t sd_accel_mg(int16_t lsb, uint8_t accel_range);                   // milli-g
int32_t sd_mag_ugauss(int16_t lsb, uint8_t mag_kind, uint8_t mag_gain);  // micro-gauss

// Gyro LSB sum -> bam32 angle increment per sample (eq. 2: phi_k = phi_{k-1} + w dt):
// delta_bam32 = round((sum_lsb << pre_shift) * mant / 2^16), with mant in [2^15, 2^16)
// and pre_shift in [0, 14] for a given range, sample rate and number of summed samples
// (moving-mean taps): scale relative error <= 2^-16. For every valid setting
// |sum << pre_shift| < 2^30 (|sum| <= taps * 32768 and taps * K <= 14549).
// Returns 0, or -1 if the combination is out of the supported range (50..1000 Hz).
int sd_gyro_delta_scale(uint8_t gyro_range, uint16_t sample_rate_hz, uint8_t taps, uint16_t *mant,
                        uint8_t *pre_shift);
static inline int32_t sd_gyro_delta_bam32(int32_t sum_lsb, uint16_t mant, uint8_t pre_shift) {
  return sd_mul_s32_u16_q16((int32_t)((uint32_t)sum_lsb << pre_shift), mant);  // no overflow: see above
}

// float references
double sd_gyro_dps_ref(double lsb, uint8_t gyro_range);
double sd_accel_g_ref(double lsb, uint8_t accel_range);
double sd_mag_gauss_ref(double lsb, uint8_t mag_kind, uint8_t mag_gain);
void sd_calib_soft_iron_ref(const double m[3], const double s[9], double out[3]);
#endif
