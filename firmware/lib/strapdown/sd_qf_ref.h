// sd_qf_ref: the double reference of the quaternion filter (sd_qf): the same algorithm,
// shifts, thresholds and decisions, no quantisation. tests/native/test_qf bounds the
// difference of the fixed point from it; the host replays it (sd_replay).
#ifndef SD_QF_REF_H
#define SD_QF_REF_H
#include <stdint.h>
#include "sd_qf.h"

// Double reference with the same algorithm (same shifts, thresholds, decisions).
struct sd_qf_ref_t {
  double q[4];
  double bias_lsb[3];
  double acc1[3], acc2[3];         // world-frame accel, g
  double rest_lp[6], rest_ref[6];  // as sd_qf_t, but gyro 0..2, accel 3..5 (integer values, LSB)
  double mag_ref_n2, mag_ref_z;
  double decl_cos, decl_sin;
  double gyro_k;  // half-angle rad per (LSB)
  double k_acc, k_mag, k_rest, k_mag_ref;
  double rest_th_lsb, bias_max_lsb, mag_scale;
  double lsb_per_g, mag_norm_th, mag_dip_th;
  uint32_t rest_count, mag_dist_count, mag_undist_count, mag_reject_max, mag_age, init_count, mag_pending;
  uint32_t mag_ref_ok;
  uint8_t status, options, sh_acc;  // sh_acc: k_acc = 2^-sh_acc (start-up rule, as sd_qf)
};

void sd_qf_ref_init(sd_qf_ref_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn);
// quat: unit quaternion (w >= 0), zero while disabled / bad configuration.
void sd_qf_ref_update(sd_qf_ref_t *qf, const sd_qf_settings_t *qs, const sd_qf_sensor_t *sn,
                      const sd_raw_sample_t *calibrated, double quat[4]);
#endif
