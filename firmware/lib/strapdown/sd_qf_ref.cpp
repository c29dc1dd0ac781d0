// sd_qf_ref: see sd_qf_ref.h. Per sample the steps of sd_qf.cpp in double.
#include "sd_qf_ref.h"
#include <math.h>
#include <string.h>

void sd_qf_ref_init(sd_qf_ref_t *f, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn) {
  memset(f, 0, sizeof(*f));
  f->q[0] = 1.0;
  if (!sd_qf_sensor_ok(sn)) {
    f->status = SD_QF_ST_BAD_CONFIG;
    return;
  }
  uint16_t fs = sn->sample_rate_hz;
  const uint16_t s10 = sn->gyro_lsb_per_dps_x10;
  double sens = s10 / 10.0;
  f->gyro_k = M_PI / (360.0 * fs * sens);
  f->sh_acc = sd_qf_incl_shift(qs->acc_tau_ms, fs);
  f->k_acc = ldexp(1.0, -f->sh_acc);
  f->k_mag = ldexp(1.0, -sd_qf_heading_shift(qs->mag_tau_ms, fs));
  f->k_rest = ldexp(1.0, -sd_qf_tau_shift(qs->rest_tau_ms, fs));
  f->k_mag_ref = ldexp(1.0, -sd_qf_tau_shift((uint32_t)qs->mag_ref_tau_s * 1000u, fs));
  f->rest_th_lsb = sd_qf_rest_th_lsb(qs->rest_th_mdps, s10);
  f->bias_max_lsb = sd_qf_bias_max_q16(qs->bias_max_mdps, s10) / 65536.0;
  f->mag_reject_max = (uint32_t)qs->mag_reject_max_s * fs;
  double p = sd_qf_norm_th_q8(qs->mag_norm_th_pct) / 256.0;
  f->mag_norm_th = p;
  f->mag_dip_th = sd_qf_dip2_q16(qs->mag_dip_th_deg) / 65536.0;  // (dip in rad)^2, as the fixed point
  uint16_t lpg = sn->mag_lsb_per_gauss;
  f->mag_scale = lpg ? (double)(1 << sd_qf_mag_shift(lpg)) : 0.0;
  f->lsb_per_g = (double)(1L << sn->accel_lsb_per_g_log2);
  f->options = qs->options;
  if (!lpg) f->options &= (uint8_t) ~(SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT);
  double decl = sn->declination_bam16 * (M_PI / 32768.0);
  f->decl_cos = cos(decl);
  f->decl_sin = sin(decl);
}

static void ref_left_small(double q[4], const double p[4], const double d[3]) {
  double w = -(d[0] * p[1] + d[1] * p[2] + d[2] * p[3]);
  double x = d[0] * p[0] + d[1] * p[3] - d[2] * p[2];
  double y = d[1] * p[0] + d[2] * p[1] - d[0] * p[3];
  double z = d[2] * p[0] + d[0] * p[2] - d[1] * p[1];
  q[0] += w;
  q[1] += x;
  q[2] += y;
  q[3] += z;
}
static void ref_left_large(double q[4], double dw, const double d[3]) {
  double p[4] = {q[0], q[1], q[2], q[3]};
  for (int i = 0; i < 4; i++) q[i] = dw * p[i];
  ref_left_small(q, p, d);
}
// Exact alignment: q <- (cos a/2, sin a/2 u) (x) q for the angle a with cos a = c about the
// world-frame axis u, given as s = sin a u: half-angle (r, s / 2r), r = sqrt((1 + c) / 2);
// near 180 deg (r ~ 0, s ~ 0) the turn is about world axis `fallback`, as the fixed point.
static void ref_turn(double q[4], double c, const double s[3], int fallback) {
  double W = (1 + c) / 2, dw = 0, dl[3] = {0, 0, 0};
  if (W < 1024.0 / 1073741824.0) {
    dl[fallback] = 1;
  } else {
    dw = sqrt(W);
    for (int i = 0; i < 3; i++) dl[i] = s[i] / (2 * dw);
  }
  ref_left_large(q, dw, dl);
}
static void ref_dcm(const double q[4], double R[9]) {
  double xx = q[1] * q[1], yy = q[2] * q[2], zz = q[3] * q[3], xy = q[1] * q[2], xz = q[1] * q[3];
  double yz = q[2] * q[3], wx = q[0] * q[1], wy = q[0] * q[2], wz = q[0] * q[3];
  R[0] = 1 - 2 * (yy + zz);
  R[1] = 2 * (xy - wz);
  R[2] = 2 * (xz + wy);
  R[3] = 2 * (xy + wz);
  R[4] = 1 - 2 * (xx + zz);
  R[5] = 2 * (yz - wx);
  R[6] = 2 * (xz - wy);
  R[7] = 2 * (yz + wx);
  R[8] = 1 - 2 * (xx + yy);
}
static double ref_clamp(double x, double lim) { return x > lim ? lim : (x < -lim ? -lim : x); }

void sd_qf_ref_update(sd_qf_ref_t *f, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                      const sd_raw_sample_t *c, double quat[4]) {
  if (!qs->enabled || (f->status & SD_QF_ST_BAD_CONFIG)) {
    quat[0] = quat[1] = quat[2] = quat[3] = 0.0;
    return;
  }
  double *q = f->q;
  uint8_t st = f->status & (uint8_t)~SD_QF_ST_ACC_SAT;
  double R[9];
  ref_dcm(q, R);
  double d[3] = {0, 0, 0};
  int large = 0;
  int acc_turn = !(st & SD_QF_ST_TILT_INIT) || !(st & SD_QF_ST_PHASE);
  if (acc_turn) {
    const int16_t *a = c->accel_lsb;
    int sat = 0;
    for (int i = 0; i < 3; i++)
      if (a[i] >= 32000 || a[i] <= -32000) sat = 1;
    if (sat) st |= SD_QF_ST_ACC_SAT;
    double a2 =
        ((double)a[0] * a[0] + (double)a[1] * a[1] + (double)a[2] * a[2]) / (f->lsb_per_g * f->lsb_per_g);
    int first_ok = (st & SD_QF_ST_TILT_INIT) || (a2 >= 0.5625 && a2 < 1.5625);  // 0.75..1.25 g
    // gain shifts as the fixed point: start = running mean (first stage), second bypassed;
    // saturated samples are skipped while the second stage is bypassed
    int sha = f->sh_acc, b = sd_qf_boost_shift((uint16_t)(f->init_count >> 1));
    int sh = (st & SD_QF_ST_TILT_INIT) ? (b < sha ? b : sha) : 0, start = sh < sha;
    int sh2 = start ? 0 : sh;
    if (!start && sh && b == sha) sh2--;  // settling: second stage at twice the gain
    if ((!sat || !start) && first_ok) {
      double aw[3], *s1 = f->acc1, *s2 = f->acc2;
      for (int i = 0; i < 3; i++)
        aw[i] = (R[3 * i] * a[0] + R[3 * i + 1] * a[1] + R[3 * i + 2] * a[2]) / f->lsb_per_g;
      if (!(st & SD_QF_ST_TILT_INIT)) {
        for (int i = 0; i < 3; i++) s1[i] = s2[i] = aw[i];
      } else {
        double k = ldexp(1.0, -sh), k2 = ldexp(1.0, -sh2);
        for (int i = 0; i < 3; i++) {
          s1[i] += k * (aw[i] - s1[i]);
          s2[i] += k2 * (s1[i] - s2[i]);
        }
      }
      double h2 = s2[0] * s2[0] + s2[1] * s2[1], z2 = s2[2] * s2[2];
      if ((st & SD_QF_ST_TILT_INIT) && s2[2] < 0 && h2 * 64 <= z2) {
        d[0] = -s2[1] / 2;  // |acc2| taken as 1 g, as the fixed point
        d[1] = s2[0] / 2;
        s2[0] = s2[1] = 0;
        double x = s1[0], y = s1[1], z = s1[2];
        s1[0] += 2 * d[1] * z;
        s1[1] -= 2 * d[0] * z;
        s1[2] += 2 * (d[0] * y - d[1] * x);
      } else if (h2 + z2 > 0) {
        double n = sqrt(h2 + z2), vx = s2[0] / n, vy = s2[1] / n, vz = s2[2] / n;
        const double s[3] = {-vy, vx, 0};  // the shortest arc from acc2 to (0, 0, -1)
        ref_turn(q, -vz, s, 0);
        s1[0] = s1[1] = s2[0] = s2[1] = 0;
        s1[2] = s2[2] = -1;
        st |= SD_QF_ST_TILT_INIT;
        large = 1;
      }
    }
  }
  if (f->options & SD_QF_OPT_MAG) {
    if (c->mag_fresh) f->mag_pending = 1;
    if (f->mag_age < 127) f->mag_age++;
    if (f->mag_pending && (st & SD_QF_ST_TILT_INIT) && (!(st & SD_QF_ST_HEAD_INIT) || !acc_turn)) {
      f->mag_pending = 0;
      if (large) ref_dcm(q, R);
      double m[3], n2u = 0;
      for (int i = 0; i < 3; i++) {
        m[i] = ref_clamp(c->mag_lsb[i] * f->mag_scale, 32767);
        n2u += m[i] * m[i];
      }
      double n2 = n2u / 4;
      uint32_t age = f->mag_age;
      f->mag_age = 0;
      if (n2 >= 65536) {
        double mw[3];
        for (int i = 0; i < 3; i++)
          mw[i] = ref_clamp(R[3 * i] * m[0] + R[3 * i + 1] * m[1] + R[3 * i + 2] * m[2], 32767);
        int use = 1;
        if (!(st & SD_QF_ST_HEAD_INIT)) {
          f->mag_ref_ok = 0;
          f->mag_ref_n2 = n2;
          f->mag_ref_z = mw[2];
        } else if (f->options & SD_QF_OPT_MAG_REJECT) {
          double ratio = n2 / f->mag_ref_n2, p1 = 1 - f->mag_norm_th, p2 = 1 + f->mag_norm_th;
          double dz = ref_clamp(mw[2] - f->mag_ref_z, 32767);
          int dist = ratio < p1 * p1 || ratio > p2 * p2 ||
                     dz * dz > (4 * f->mag_ref_n2 - f->mag_ref_z * f->mag_ref_z) * f->mag_dip_th;
          if (!dist) {
            f->mag_dist_count = f->mag_dist_count > 2 * age ? f->mag_dist_count - 2 * age : 0;
            f->mag_undist_count = f->mag_undist_count + age > 65535ul ? 65535ul : f->mag_undist_count + age;
            if (f->mag_ref_ok &&
                f->mag_undist_count < (uint32_t)(sn->sample_rate_hz >> SD_QF_MAG_MIN_UNDIST_SH)) {
              st |= SD_QF_ST_MAG_DIST;
              use = 0;
            } else {
              if (f->mag_undist_count >= (uint32_t)SD_QF_MAG_CONFIRM_S * sn->sample_rate_hz)
                f->mag_ref_ok = 1;
              st &= (uint8_t)~SD_QF_ST_MAG_DIST;
              f->mag_ref_n2 += f->k_mag_ref * (n2 - f->mag_ref_n2);
              f->mag_ref_z += f->k_mag_ref * (mw[2] - f->mag_ref_z);
            }
          } else {
            f->mag_undist_count = 0;
            f->mag_dist_count = f->mag_dist_count + age > 65535ul ? 65535ul : f->mag_dist_count + age;
            if (f->mag_dist_count >=
                (f->mag_ref_ok ? f->mag_reject_max : (uint32_t)SD_QF_MAG_NEW_FIRST_S * sn->sample_rate_hz)) {
              f->mag_ref_ok = 0;
              f->mag_ref_n2 = n2;
              f->mag_ref_z = mw[2];
              f->mag_dist_count = 0;
              st &= (uint8_t)~SD_QF_ST_MAG_DIST;
            } else {
              st |= SD_QF_ST_MAG_DIST;
              use = !f->mag_ref_ok;
            }
          }
        }
        double hx = ref_clamp(mw[0] * f->decl_cos + mw[1] * f->decl_sin, 32767);
        double hy = ref_clamp(mw[1] * f->decl_cos - mw[0] * f->decl_sin, 32767);
        double h2 = hx * hx + hy * hy;
        if (use && h2 >= n2u / 64 && h2 > 0) {
          double hn = sqrt(h2), sin_e = hy / hn, cos_e = hx / hn;
          if (!(st & SD_QF_ST_HEAD_INIT)) {
            if (cos_e < 0) {
              double t0 = q[0];
              q[0] = -q[3];
              q[3] = t0;
              t0 = q[1];
              q[1] = -q[2];
              q[2] = t0;
              cos_e = -cos_e;
              sin_e = -sin_e;
            }
            const double s[3] = {0, 0, -sin_e};  // by -e about the vertical
            ref_turn(q, cos_e, s, 2);
            st |= SD_QF_ST_HEAD_INIT;
            large = 1;
          } else {
            double e = atan2(sin_e, cos_e);
            double k = f->k_mag;
            if (age > 16) age = 16;  // a late reading: at most 16 samples
            uint8_t b = sd_qf_boost_shift((uint16_t)f->init_count);
            k = fmax(k, ldexp(1.0, -(b < 4 ? 4 : b)));
            d[2] = -e * age * k / 2;
          }
        }
      }
    }
  }
  double eb[3] = {0, 0, 0};
  if (!large && (d[0] != 0 || d[1] != 0 || d[2] != 0)) {
    for (int j = 0; j < 3; j++) eb[j] = d[0] * R[j] + d[1] * R[3 + j] + d[2] * R[6 + j];
  }
  if (acc_turn) {  // rest test, as the fixed point (integer low-passes in LSB)
    const int16_t *x[2] = {c->gyro_lsb, c->accel_lsb};
    double *lp = f->rest_lp;
    double th[2] = {(double)(int16_t)(f->rest_th_lsb * SD_QF_REST_DEV_X),
                    ldexp(f->lsb_per_g, -SD_QF_REST_ACC_DEV_SH)};
    int still = 1;
    for (int k = 0; k < 2; k++)
      for (int i = 0; i < 3; i++) {
        double e = x[k][i] - lp[3 * k + i];
        if (e >= th[k] || e <= -th[k]) still = 0;
      }
    for (int k = 0; k < 2; k++)
      for (int i = 0; i < 3; i++)
        lp[3 * k + i] = f->init_count ? lp[3 * k + i] + floor(ldexp(x[k][i], -SD_QF_REST_LP_SH)) -
                                            floor(ldexp(lp[3 * k + i], -SD_QF_REST_LP_SH))
                                      : x[k][i];
    if (f->rest_count)
      for (int i = 0; i < 3; i++) {
        if (fabs(lp[i] - f->rest_ref[i]) >= f->rest_th_lsb) still = 0;
        if (fabs(lp[3 + i] - f->rest_ref[3 + i]) >= ldexp(f->lsb_per_g, -SD_QF_REST_LATCH_ACC_SH)) still = 0;
      }
    if (!still)
      f->rest_count = 0;
    else {
      if (!f->rest_count)
        for (int i = 0; i < 6; i++) f->rest_ref[i] = lp[i];
      if (f->rest_count < 65534u) f->rest_count += 2;
    }
    uint32_t n1000 = f->rest_count * 1000u;
    st &= (uint8_t)~SD_QF_ST_REST;
    if (n1000 >= (uint32_t)qs->rest_time_ms * sn->sample_rate_hz && (f->options & SD_QF_OPT_REST_BIAS)) {
      int agree = 1;
      for (int i = 0; i < 3; i++) {
        double dev = lp[i] - floor(f->bias_lsb[i] + 0.5);
        if (dev >= f->rest_th_lsb || dev <= -f->rest_th_lsb) agree = 0;
      }
      if (agree || n1000 >= (uint32_t)qs->bias_forget_ms * sn->sample_rate_hz) st |= SD_QF_ST_REST;
    }
  }
  {
    if (st & SD_QF_ST_REST)
      for (int i = 0; i < 3; i++) f->bias_lsb[i] += f->k_rest * (c->gyro_lsb[i] - f->bias_lsb[i]);
    for (int i = 0; i < 3; i++) f->bias_lsb[i] = ref_clamp(f->bias_lsb[i], f->bias_max_lsb);
  }
  {
    double h[3], p[4] = {q[0], q[1], q[2], q[3]};
    for (int i = 0; i < 3; i++) h[i] = (c->gyro_lsb[i] - f->bias_lsb[i]) * f->gyro_k + eb[i];
    q[0] += -(h[0] * p[1] + h[1] * p[2] + h[2] * p[3]);
    q[1] += h[0] * p[0] + h[2] * p[2] - h[1] * p[3];
    q[2] += h[1] * p[0] + h[0] * p[3] - h[2] * p[1];
    q[3] += h[2] * p[0] + h[1] * p[1] - h[0] * p[2];
  }
  double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (int i = 0; i < 4; i++) q[i] /= n;
  if ((st & SD_QF_ST_TILT_INIT) && f->init_count < 65535) f->init_count++;
  if (st & SD_QF_ST_TILT_INIT) st ^= SD_QF_ST_PHASE;
  f->status = st;
  double sign = q[0] < 0 ? -1.0 : 1.0;
  for (int i = 0; i < 4; i++) quat[i] = sign * q[i];
}
