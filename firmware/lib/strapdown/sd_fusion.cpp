// sd_fusion: the per-sample fusion step (docs/filters.md; paper §3.1 - §3.1.4).
// calibrate (eqs. 1, 3, 10) -> quaternion filter (sd_qf) -> moving mean (§3.1) -> accel roll/pitch
// (eqs. 4-5/19-20) + tilt-compensated heading (eqs. 7-9, when the magnetometer is fresh;
// held otherwise) -> complementary filter (eqs. 19-21) -> Kalman filter (eqs. 22-33)
// -> bam16 outputs (docs/architecture.md rounding rule).
#include "sd_fusion.h"
#include "sd_attitude.h"
#include "sd_calib.h"
#include "sd_cf.h"
#include "sd_fixed.h"
#include <math.h>
#include <stddef.h>
#include <string.h>

// ---- settings -----------------------------------------------------------------------
void sd_fusion_settings_default(sd_fusion_settings_t *s) {
  // zero: gyro_range SD_GYRO_250DPS and accel_range SD_ACCEL_2G (paper Table 1), mag_gain 0
  // (1370 LSB/gauss, the factor the paper used, §4.1), flags, declination, calibration
  memset(s, 0, sizeof(*s));
  static_assert(SD_GYRO_250DPS == 0 && SD_ACCEL_2G == 0, "the paper's ranges are code 0");
  s->sample_rate_hz = 250;  // paper §4.1
  s->mag_kind = SD_MAG_HMC5883L;
  s->movmean_taps = 10;              // paper §3.1
  s->cf_alpha_q16 = 62259;           // 0.95 (paper §3.1.3, §4.2.1)
  s->kf_r_udeg2 = 30000;             // R = 0.03 deg^2 (§4.2.1)
  s->kf_q_angle_udeg2_per_s = 1000;  // Q_angle = 0.001 * dt (§4.2.1)
  s->kf_q_bias_udps2_per_s = 3000;   // Q_bias = 0.003 * dt (our choice, docs/filters.md)
  for (int i = 0; i < 3; ++i) s->mag_soft_iron_q14[4 * i] = 16384;  // identity
  sd_qf_settings_default(&s->qf);
}

int sd_fusion_settings_check(const sd_fusion_settings_t *s) {
  if (!s) return SD_FUSION_E_NULL;
  if (s->sample_rate_hz < 50 || s->sample_rate_hz > 1000) return SD_FUSION_E_RATE;
  if (s->gyro_range > SD_GYRO_2000DPS) return SD_FUSION_E_GYRO_RANGE;
  if (s->accel_range > SD_ACCEL_16G) return SD_FUSION_E_ACCEL_RANGE;
  if (s->mag_kind > SD_MAG_QMC5883L) return SD_FUSION_E_MAG;
  if (s->mag_kind != SD_MAG_NONE && sd_mag_lsb_per_gauss(s->mag_kind, s->mag_gain) == 0)
    return SD_FUSION_E_MAG;
  if (s->movmean_taps < 1 || s->movmean_taps > SD_MOVMEAN_MAX_TAPS) return SD_FUSION_E_TAPS;
  if (s->flags & ~SD_FUSION_FLAG_SOFT_IRON) return SD_FUSION_E_FLAGS;
  if (s->kf_r_udeg2 < 1 || s->kf_r_udeg2 > 1000000ul) return SD_FUSION_E_KF;
  if (s->kf_q_angle_udeg2_per_s > 1000000ul || s->kf_q_bias_udps2_per_s > 1000000ul) return SD_FUSION_E_KF;
  return 0;
}

#define SD_FUSION_BLOB_QF_OFFSET 60  // blob offset of the qf settings
#if !defined(__AVR__)
static void put16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
}
static void put32(uint8_t *p, uint32_t v) {
  put16(p, (uint16_t)v);
  put16(p + 2, (uint16_t)(v >> 16));
}
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static uint32_t get32(const uint8_t *p) { return get16(p) | ((uint32_t)get16(p + 2) << 16); }
#endif

// Layout (little-endian, docs/filters.md "Settings blob"):
//  0 u16 sample_rate_hz   2 u8 gyro_range   3 u8 accel_range  4 u8 mag_kind  5 u8 mag_gain
//  6 u8 movmean_taps      7 u8 flags        8 u16 cf_alpha_q16
// 10 u32 kf_r_udeg2      14 u32 kf_q_angle 18 u32 kf_q_bias  22 i16 declination_bam16
// 24 i16[3] gyro_bias    30 i16[3] accel_offset              36 i16[3] mag_hard_iron
// 42 i16[9] mag_soft_iron_q14                                60 qf (SD_QF_SETTINGS_SIZE = 32)
// 92..95 reserved, written as zero, ignored on unpack (room for added fields).
void sd_fusion_settings_pack(const sd_fusion_settings_t *s, uint8_t out[SD_FUSION_SETTINGS_SIZE]) {
  memset(out, 0, SD_FUSION_SETTINGS_SIZE);
#if defined(__AVR__)
  // AVR: no padding and little-endian, so bytes 0..59 are the struct as it lies in RAM
  // (offsets asserted below; the rig's header decode checks it end to end). Saves ~250 B.
  memcpy(out, s, SD_FUSION_BLOB_QF_OFFSET);
#else
  put16(out + 0, s->sample_rate_hz);
  out[2] = s->gyro_range;
  out[3] = s->accel_range;
  out[4] = s->mag_kind;
  out[5] = s->mag_gain;
  out[6] = s->movmean_taps;
  out[7] = s->flags;
  put16(out + 8, s->cf_alpha_q16);
  put32(out + 10, s->kf_r_udeg2);
  put32(out + 14, s->kf_q_angle_udeg2_per_s);
  put32(out + 18, s->kf_q_bias_udps2_per_s);
  put16(out + 22, (uint16_t)s->declination_bam16);
  for (int i = 0; i < 3; ++i) {
    put16(out + 24 + 2 * i, (uint16_t)s->gyro_bias_lsb[i]);
    put16(out + 30 + 2 * i, (uint16_t)s->accel_offset_lsb[i]);
    put16(out + 36 + 2 * i, (uint16_t)s->mag_hard_iron_lsb[i]);
  }
  for (int i = 0; i < 9; ++i) put16(out + 42 + 2 * i, (uint16_t)s->mag_soft_iron_q14[i]);
#endif
  sd_qf_settings_pack(&s->qf, out + SD_FUSION_BLOB_QF_OFFSET);
}
typedef char sd_settings_layout_fits[(60 + SD_QF_SETTINGS_SIZE <= SD_FUSION_SETTINGS_SIZE) ? 1 : -1];

#if defined(__AVR__)
static_assert(offsetof(sd_fusion_settings_t, cf_alpha_q16) == 8 &&
                  offsetof(sd_fusion_settings_t, kf_r_udeg2) == 10 &&
                  offsetof(sd_fusion_settings_t, declination_bam16) == 22 &&
                  offsetof(sd_fusion_settings_t, mag_soft_iron_q14) == 42 &&
                  offsetof(sd_fusion_settings_t, qf) == SD_FUSION_BLOB_QF_OFFSET,
              "AVR settings struct must equal the blob layout");
#endif
int sd_fusion_settings_unpack(sd_fusion_settings_t *s, const uint8_t in[SD_FUSION_SETTINGS_SIZE]) {
  if (!s || !in) return SD_FUSION_E_NULL;
  sd_fusion_settings_t t;
  memset(&t, 0, sizeof(t));
#if defined(__AVR__)
  memcpy(&t, in, SD_FUSION_BLOB_QF_OFFSET);
#else
  t.sample_rate_hz = get16(in + 0);
  t.gyro_range = in[2];
  t.accel_range = in[3];
  t.mag_kind = in[4];
  t.mag_gain = in[5];
  t.movmean_taps = in[6];
  t.flags = in[7];
  t.cf_alpha_q16 = get16(in + 8);
  t.kf_r_udeg2 = get32(in + 10);
  t.kf_q_angle_udeg2_per_s = get32(in + 14);
  t.kf_q_bias_udps2_per_s = get32(in + 18);
  t.declination_bam16 = (int16_t)get16(in + 22);
  for (int i = 0; i < 3; ++i) {
    t.gyro_bias_lsb[i] = (int16_t)get16(in + 24 + 2 * i);
    t.accel_offset_lsb[i] = (int16_t)get16(in + 30 + 2 * i);
    t.mag_hard_iron_lsb[i] = (int16_t)get16(in + 36 + 2 * i);
  }
  for (int i = 0; i < 9; ++i) t.mag_soft_iron_q14[i] = (int16_t)get16(in + 42 + 2 * i);
#endif
  sd_qf_settings_unpack(&t.qf, in + SD_FUSION_BLOB_QF_OFFSET);
  int rc = sd_fusion_settings_check(&t);
  if (rc) return rc;  // *s untouched on error
  *s = t;
  return 0;
}

// ---- calibration shared by the fixed step and the reference ------------------------
static uint8_t calibrate(const sd_fusion_settings_t *s, const sd_raw_sample_t *in, sd_raw_sample_t *cal) {
  sd_calib_offset3(in->accel_lsb, s->accel_offset_lsb, cal->accel_lsb);  // eq. 3
  sd_calib_offset3(in->gyro_lsb, s->gyro_bias_lsb, cal->gyro_lsb);       // eq. 1
  uint8_t fresh = 0;
  if (s->mag_kind != SD_MAG_NONE) {
    fresh = in->mag_fresh ? 1 : 0;
    // an HMC5883L overflow (-4096 on a chip axis, +-4096 in body axes: sd_mag_overflow3)
    // is never used as a heading
    if (sd_mag_overflow3(in->mag_lsb, s->mag_kind)) fresh = 0;
    sd_calib_offset3(in->mag_lsb, s->mag_hard_iron_lsb, cal->mag_lsb);  // eq. 10
    if (s->flags & SD_FUSION_FLAG_SOFT_IRON)
      sd_calib_soft_iron(cal->mag_lsb, s->mag_soft_iron_q14, cal->mag_lsb);
    if ((cal->mag_lsb[0] | cal->mag_lsb[1] | cal->mag_lsb[2]) == 0) fresh = 0;
  } else {
    cal->mag_lsb[0] = cal->mag_lsb[1] = cal->mag_lsb[2] = 0;
  }
  cal->mag_fresh = fresh;
  return fresh;
}

// ---- the quaternion filter's sensor configuration ---------------------------------
void sd_fusion_qf_sensor(const sd_fusion_settings_t *s, sd_qf_sensor_t *out) {
  out->sample_rate_hz = s->sample_rate_hz;
  out->gyro_lsb_per_dps_x10 = sd_gyro_lsb_per_dps_x10(s->gyro_range);       // 0: invalid range
  out->mag_lsb_per_gauss = sd_mag_lsb_per_gauss(s->mag_kind, s->mag_gain);  // 0: none
  out->declination_bam16 = s->declination_bam16;
  // 1 g = 16384 >> AFS_SEL LSB (sd_accel_lsb_per_g); 0 (invalid) for another range
  out->accel_lsb_per_g_log2 = s->accel_range <= SD_ACCEL_16G ? (uint8_t)(14 - s->accel_range) : 0;
}

// ---- fixed-point step ---------------------------------------------------------------
void sd_fusion_init(sd_fusion_t *f, const sd_fusion_settings_t *s) {
  // `s` may point at f->settings (re-init in place): settings are the first member, so
  // clear only the state behind them, and copy only from elsewhere.
  const bool ok = sd_fusion_settings_check(s) == 0;
  if (!ok)
    sd_fusion_settings_default(&f->settings);
  else if (s != &f->settings)
    f->settings = *s;
  memset(reinterpret_cast<uint8_t *>(f) + sizeof(f->settings), 0, sizeof(*f) - sizeof(f->settings));
  if (!ok) f->status = SD_FUSION_ST_BAD_SETTINGS;
  const sd_fusion_settings_t *st = &f->settings;
  sd_movmean3_init(&f->accel_mm, st->movmean_taps);
  sd_movmean3_init(&f->gyro_mm, st->movmean_taps);
  sd_gyro_delta_scale(st->gyro_range, st->sample_rate_hz, st->movmean_taps, &f->gyro_mant, &f->gyro_shift);
  uint32_t g = 65536ul - st->cf_alpha_q16;
  f->cf_gain_q16 = g > 65535ul ? (uint16_t)65535u : (uint16_t)g;
  sd_kf_cov_init(&f->kf_cov, st->kf_r_udeg2, st->kf_q_angle_udeg2_per_s, st->kf_q_bias_udps2_per_s,
                 st->sample_rate_hz);
#if SD_FUSION_QF
  sd_fusion_qf_sensor(st, &f->qf_sensor);
  sd_qf_init(&f->qf, &st->qf, &f->qf_sensor);
#else
  f->settings.qf.enabled = 0;  // not in this build (sd_fusion.h)
#endif
}

void sd_fusion_step(sd_fusion_t *f, const sd_raw_sample_t *in, sd_fused_t *out) {
  const sd_fusion_settings_t *s = &f->settings;
  sd_raw_sample_t cal;
  uint8_t mag_fresh = calibrate(s, in, &cal);
#if SD_FUSION_QF
  sd_qf_update(&f->qf, &s->qf, &f->qf_sensor, &cal, out->quat_q14);  // before the mean
#else
  out->quat_q14[0] = out->quat_q14[1] = out->quat_q14[2] = out->quat_q14[3] = 0;
#endif

  sd_movmean3_push(&f->accel_mm, cal.accel_lsb);  // §3.1
  sd_movmean3_push(&f->gyro_mm, cal.gyro_lsb);

  sd_tilt_t tilt;
  sd_accel_roll_pitch(f->accel_mm.sum, &tilt);  // eqs. 4-5 / 19-20 (scale free)
  uint8_t new_heading = 0;
  if (mag_fresh) {
    sd_tilt_pitch_trig(&tilt);  // only the heading needs it
    f->heading_meas_bam32 = sd_tilt_heading_bam32(cal.mag_lsb, &tilt, s->declination_bam16);  // eqs. 7-9
    new_heading = 1;
  }

  if (!(f->status & SD_FUSION_ST_INIT)) {  // §3.1.1 initialisation
    f->cf_bam32[0] = tilt.roll_bam32;
    f->cf_bam32[1] = tilt.pitch_bam32;
    f->cf_bam32[2] = new_heading ? f->heading_meas_bam32 : 0;
    for (int i = 0; i < 3; ++i) sd_kf_axis_init(&f->kf[i], f->cf_bam32[i]);
    f->status |= (uint8_t)(SD_FUSION_ST_INIT | (new_heading ? SD_FUSION_ST_HEADING : 0));
  } else {
    if (new_heading && !(f->status & SD_FUSION_ST_HEADING)) {  // first magnetometer reading
      f->cf_bam32[2] = f->heading_meas_bam32;
      sd_kf_axis_init(&f->kf[2], f->heading_meas_bam32);
      f->status |= SD_FUSION_ST_HEADING;
    }
    int32_t delta[3];
    for (int i = 0; i < 3; ++i)
      delta[i] = sd_gyro_delta_bam32(f->gyro_mm.sum[i], f->gyro_mant, f->gyro_shift);
    const uint8_t have_heading = (f->status & SD_FUSION_ST_HEADING) != 0;
    // complementary filter, eqs. 19-21
    f->cf_bam32[0] = sd_cf_step_bam32(f->cf_bam32[0], delta[0], tilt.roll_bam32, f->cf_gain_q16);
    f->cf_bam32[1] = sd_cf_step_bam32(f->cf_bam32[1], delta[1], tilt.pitch_bam32, f->cf_gain_q16);
    f->cf_bam32[2] = have_heading
                         ? sd_cf_step_bam32(f->cf_bam32[2], delta[2], f->heading_meas_bam32, f->cf_gain_q16)
                         : sd_cf_predict_bam32(f->cf_bam32[2], delta[2]);
    // Kalman filter, eqs. 22-33
    sd_kf_cov_step(&f->kf_cov);
    sd_kf_axis_step(&f->kf[0], &f->kf_cov, delta[0], tilt.roll_bam32);
    sd_kf_axis_step(&f->kf[1], &f->kf_cov, delta[1], tilt.pitch_bam32);
    if (have_heading)
      sd_kf_axis_step(&f->kf[2], &f->kf_cov, delta[2], f->heading_meas_bam32);
    else
      sd_kf_axis_predict(&f->kf[2], delta[2]);
  }
  for (int i = 0; i < 3; ++i) {
    out->cf_bam16[i] = sd_bam32_to_bam16(f->cf_bam32[i]);
    out->kf_bam16[i] = sd_bam32_to_bam16(f->kf[i].angle_bam32);
  }
}

// ---- reference (double; float on AVR) ---------------------------------------------
void sd_fusion_ref_init(sd_fusion_ref_t *f, const sd_fusion_settings_t *s) {
  // `s` may point at f->settings (re-init in place): settings are the first member, so
  // clear only the state behind them, and copy only from elsewhere.
  const bool ok = sd_fusion_settings_check(s) == 0;
  if (!ok)
    sd_fusion_settings_default(&f->settings);
  else if (s != &f->settings)
    f->settings = *s;
  memset(reinterpret_cast<uint8_t *>(f) + sizeof(f->settings), 0, sizeof(*f) - sizeof(f->settings));
  if (!ok) f->status = SD_FUSION_ST_BAD_SETTINGS;
  sd_movmean3_ref_init(&f->accel_mm, f->settings.movmean_taps);
  sd_movmean3_ref_init(&f->gyro_mm, f->settings.movmean_taps);
#if SD_FUSION_QF
  sd_fusion_qf_sensor(&f->settings, &f->qf_sensor);
  sd_qf_ref_init(&f->qf, &f->settings.qf, &f->qf_sensor);
#else
  f->settings.qf.enabled = 0;  // not in this build (sd_fusion.h)
#endif
}

void sd_fusion_ref_step(sd_fusion_ref_t *f, const sd_raw_sample_t *in, sd_fused_ref_t *out) {
  const sd_fusion_settings_t *s = &f->settings;
  sd_raw_sample_t cal;
  uint8_t mag_fresh = calibrate(s, in, &cal);  // validity rules shared
#if SD_FUSION_QF
  sd_qf_ref_update(&f->qf, &s->qf, &f->qf_sensor, &cal, out->quat);
#else
  out->quat[0] = out->quat[1] = out->quat[2] = out->quat[3] = 0.0;
#endif

  double a[3], g[3], m[3], am[3], gm[3];
  for (int i = 0; i < 3; ++i) {
    a[i] = (double)in->accel_lsb[i] - s->accel_offset_lsb[i];
    g[i] = (double)in->gyro_lsb[i] - s->gyro_bias_lsb[i];
    m[i] = (double)in->mag_lsb[i] - s->mag_hard_iron_lsb[i];
  }
  if (s->flags & SD_FUSION_FLAG_SOFT_IRON) {
    double sm[9];
    for (int i = 0; i < 9; ++i) sm[i] = s->mag_soft_iron_q14[i] / 16384.0;
    sd_calib_soft_iron_ref(m, sm, m);
  }
  sd_movmean3_ref_push(&f->accel_mm, a, am);
  sd_movmean3_ref_push(&f->gyro_mm, g, gm);
  double roll, pitch;
  sd_accel_tilt_ref(am, &roll, &pitch);
  const double decl = s->declination_bam16 * (180.0 / 32768.0);
  uint8_t new_heading = 0;
  if (mag_fresh) {
    f->heading_meas_deg = sd_tilt_heading_ref(m, roll, pitch, decl);
    new_heading = 1;
  }
  const double dt = 1.0 / s->sample_rate_hz;
  const double r = s->kf_r_udeg2 * 1e-6, qa = s->kf_q_angle_udeg2_per_s * 1e-6,
               qb = s->kf_q_bias_udps2_per_s * 1e-6;
  if (!(f->status & SD_FUSION_ST_INIT)) {
    f->cf_deg[0] = roll;
    f->cf_deg[1] = pitch;
    f->cf_deg[2] = new_heading ? f->heading_meas_deg : 0.0;
    for (int i = 0; i < 3; ++i) sd_kf_ref_init(&f->kf[i], f->cf_deg[i], r, qa, qb, dt);
    f->status |= (uint8_t)(SD_FUSION_ST_INIT | (new_heading ? SD_FUSION_ST_HEADING : 0));
  } else {
    if (new_heading && !(f->status & SD_FUSION_ST_HEADING)) {
      f->cf_deg[2] = f->heading_meas_deg;
      f->kf[2].angle_deg = f->heading_meas_deg;
      f->kf[2].bias_dps = 0;
      f->status |= SD_FUSION_ST_HEADING;
    }
    const double lsb_per_dps = sd_gyro_lsb_per_dps_x10(s->gyro_range) / 10.0;
    double rate[3];
    for (int i = 0; i < 3; ++i) rate[i] = gm[i] / lsb_per_dps;
    const double alpha = s->cf_alpha_q16 / 65536.0;
    const uint8_t have_heading = (f->status & SD_FUSION_ST_HEADING) != 0;
    f->cf_deg[0] = sd_cf_step_ref(f->cf_deg[0], rate[0] * dt, roll, alpha);
    f->cf_deg[1] = sd_cf_step_ref(f->cf_deg[1], rate[1] * dt, pitch, alpha);
    f->cf_deg[2] = have_heading ? sd_cf_step_ref(f->cf_deg[2], rate[2] * dt, f->heading_meas_deg, alpha)
                                : sd_wrap_deg_ref(f->cf_deg[2] + rate[2] * dt);
    sd_kf_ref_step(&f->kf[0], rate[0], roll);
    sd_kf_ref_step(&f->kf[1], rate[1], pitch);
    if (have_heading)
      sd_kf_ref_step(&f->kf[2], rate[2], f->heading_meas_deg);
    else
      sd_kf_ref_predict(&f->kf[2], rate[2]);
  }
  for (int i = 0; i < 3; ++i) {
    out->cf_deg[i] = f->cf_deg[i];
    out->kf_deg[i] = f->kf[i].angle_deg;
  }
}
