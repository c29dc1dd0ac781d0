// sd_attitude: attitude from the accelerometer, tilt-compensated magnetic heading, gyro
// dead reckoning and Euler -> DCM / body -> NED (paper eqs. 2, 4-5, 7-9, 11-12).
// Frames (docs/filters.md): NED navigation frame; body x forward, y right, z down (FRD).
// The accelerometer sample is the specific force f (what the MPU-6050 reports: +1 g
// "up" at rest), so a level body at rest reads f = (0, 0, -1 g). Euler angles are ZYX
// (heading psi, pitch theta, roll phi); R = Rz(psi) Ry(theta) Rx(phi) maps body -> NED.
#ifndef SD_ATTITUDE_H
#define SD_ATTITUDE_H
#include <stdint.h>

struct sd_tilt_t {
  int32_t roll_bam32;
  int32_t pitch_bam32;
  int16_t sin_roll_q15, cos_roll_q15;
  int16_t sin_pitch_q15, cos_pitch_q15;
};

// Roll and pitch from specific force f (any common scale, e.g. a moving-mean sum in LSB):
//   roll  = atan2(-f_y, -f_z)                 (eq. 19's roll; full +-180 deg, see docs)
//   pitch = atan2( f_x, sqrt(f_y^2 + f_z^2))  (eqs. 4 / 20)
// The sqrt is computed without a square root as -f_y sin(roll) - f_z cos(roll).
// f = 0 gives roll = pitch = 0.
void sd_accel_tilt(const int32_t f[3], sd_tilt_t *t);
// The same in two parts (identical results): roll, pitch and sin/cos(roll) first; the
// sin/cos of pitch, which only the heading (eq. 7) needs, when the magnetometer is fresh.
// Until sd_tilt_pitch_trig runs, sin_pitch = 0 and cos_pitch = 1.
void sd_accel_roll_pitch(const int32_t f[3], sd_tilt_t *t);
void sd_tilt_pitch_trig(sd_tilt_t *t);

// Tilt-compensated magnetic heading (eqs. 7-9), plus declination (true heading,
// psi_nb = psi_m + alpha_m). m: body-frame field in any common scale.
//   X_h = m_x cos(theta) + (m_y sin(phi) + m_z cos(phi)) sin(theta)
//   Y_h = m_z sin(phi) - m_y cos(phi)        psi = atan2(Y_h, X_h)
int32_t sd_tilt_heading_bam32(const int16_t m[3], const sd_tilt_t *t, int16_t declination_bam16);

// Gyro dead reckoning (eq. 2): angle + rate*dt with the increment already in bam32
// (sd_gyro_delta_bam32); wraps at +-180 deg.
static inline int32_t sd_gyro_integrate_bam32(int32_t angle_bam32, int32_t delta_bam32) {
  return (int32_t)((uint32_t)angle_bam32 + (uint32_t)delta_bam32);
}

// Euler (roll, pitch, heading as bam16) -> body-to-NED rotation matrix, eq. 12, Q14
// row-major (16384 = 1.0). |error| <= 3 LSB per element.
void sd_euler_to_dcm_q14(int16_t roll_bam16, int16_t pitch_bam16, int16_t heading_bam16, int16_t r_q14[9]);
// Body specific force (milli-g) -> NED kinematic acceleration (milli-g), eq. 11:
// a_ned = R f_body + g, g = (0, 0, +1000 mg) in NED (at rest a_ned = 0). Saturated.
void sd_body_to_ned_mg(const int16_t r_q14[9], const int16_t f_body_mg[3], int16_t a_ned_mg[3]);

// Normalise three int32 values by one common power of two (rounded) so the largest
// magnitude lies in [limit/2, limit] (limit <= 32767); zeros stay zeros.
void sd_norm3_16(const int32_t in[3], int16_t out[3], int16_t limit);

// ---- float/double references (degrees) ----
void sd_accel_tilt_ref(const double f[3], double *roll_deg, double *pitch_deg);
double sd_tilt_heading_ref(const double m[3], double roll_deg, double pitch_deg, double declination_deg);
void sd_euler_to_dcm_ref(double roll_deg, double pitch_deg, double heading_deg, double r[9]);
void sd_body_to_ned_ref(const double r[9], const double f_body_g[3], double a_ned_g[3]);
#endif
