// sd_replay: batch entry points for the host's ctypes binding (sd_replay.h).
#include "sd_replay.h"
#include "sd_bmp180.h"
#include "sd_fat32.h"
#include "sd_fusion.h"
#include "sd_params.h"
#include "sd_qf.h"
#include "sd_qf_ref.h"
#include "sd_sensor.h"
#include <string.h>

static int load_settings(const uint8_t *blob, size_t len, sd_fusion_settings_t *s) {
  if (!blob) return SD_FUSION_E_NULL;
  if (len != SD_FUSION_SETTINGS_SIZE) return -10;
  return sd_fusion_settings_unpack(s, blob);
}

static void load_sample(size_t i, const int16_t *a, const int16_t *g, const int16_t *m, const uint8_t *fresh,
                        sd_raw_sample_t *in) {
  for (int k = 0; k < 3; ++k) {
    in->accel_lsb[k] = a[3 * i + k];
    in->gyro_lsb[k] = g[3 * i + k];
    in->mag_lsb[k] = m ? m[3 * i + k] : 0;
  }
  in->mag_fresh = (m && fresh) ? fresh[i] : 0;
}

extern "C" int sd_replay_fixed(const uint8_t *blob, size_t blob_len, size_t n, const int16_t *accel,
                               const int16_t *gyro, const int16_t *mag, const uint8_t *mag_fresh, int16_t *cf,
                               int16_t *kf, int16_t *quat) {
  sd_fusion_settings_t s;
  int rc = load_settings(blob, blob_len, &s);
  if (rc) return rc;
  if (n && (!accel || !gyro || !cf || !kf || !quat)) return SD_FUSION_E_NULL;
  sd_fusion_t local;  // thread safe: no static state
  sd_fusion_t *fp = &local;
  sd_fusion_init(fp, &s);
  for (size_t i = 0; i < n; ++i) {
    sd_raw_sample_t in;
    sd_fused_t out;
    load_sample(i, accel, gyro, mag, mag_fresh, &in);
    sd_fusion_step(fp, &in, &out);
    for (int k = 0; k < 3; ++k) {
      cf[3 * i + k] = out.cf_bam16[k];
      kf[3 * i + k] = out.kf_bam16[k];
    }
    for (int k = 0; k < 4; ++k) quat[4 * i + k] = out.quat_q14[k];
  }
  return 0;
}

extern "C" int sd_replay_ref(const uint8_t *blob, size_t blob_len, size_t n, const int16_t *accel,
                             const int16_t *gyro, const int16_t *mag, const uint8_t *mag_fresh, double *cf,
                             double *kf, double *quat) {
  sd_fusion_settings_t s;
  int rc = load_settings(blob, blob_len, &s);
  if (rc) return rc;
  if (n && (!accel || !gyro || !cf || !kf || !quat)) return SD_FUSION_E_NULL;
  sd_fusion_ref_t f;
  sd_fusion_ref_init(&f, &s);
  for (size_t i = 0; i < n; ++i) {
    sd_raw_sample_t in;
    sd_fused_ref_t out;
    load_sample(i, accel, gyro, mag, mag_fresh, &in);
    sd_fusion_ref_step(&f, &in, &out);
    for (int k = 0; k < 3; ++k) {
      cf[3 * i + k] = out.cf_deg[k];
      kf[3 * i + k] = out.kf_deg[k];
    }
    for (int k = 0; k < 4; ++k) quat[4 * i + k] = out.quat[k];
  }
  return 0;
}

extern "C" int sd_settings_blob_size(void) { return SD_FUSION_SETTINGS_SIZE; }

extern "C" int sd_settings_default_blob(uint8_t *out, size_t len) {
  if (!out || len < SD_FUSION_SETTINGS_SIZE) return -10;
  sd_fusion_settings_t s;
  sd_fusion_settings_default(&s);
  sd_fusion_settings_pack(&s, out);
  return SD_FUSION_SETTINGS_SIZE;
}

extern "C" int sd_settings_recommended_blob(uint8_t *out, size_t len) {
  if (!out || len < SD_FUSION_SETTINGS_SIZE) return -10;
  sd_params_t p;
  sd_params_default(&p);
  sd_params_preset_recommended(&p);
  sd_fusion_settings_pack(&p.fusion, out);
  return SD_FUSION_SETTINGS_SIZE;
}

static bool code_ok(int c) { return c >= 0 && c <= 255; }
extern "C" int sd_scale_gyro_lsb_per_dps_x10(int r) {
  return code_ok(r) ? sd_gyro_lsb_per_dps_x10((uint8_t)r) : 0;
}
extern "C" int sd_scale_accel_lsb_per_g(int r) { return code_ok(r) ? sd_accel_lsb_per_g((uint8_t)r) : 0; }
extern "C" int sd_scale_mag_lsb_per_gauss(int kind, int gain) {
  return code_ok(kind) && code_ok(gain) ? sd_mag_lsb_per_gauss((uint8_t)kind, (uint8_t)gain) : 0;
}

extern "C" int sd_bmp180_batch(const uint16_t *calib11, uint8_t oss, size_t n, const int32_t *ut,
                               const int32_t *up, int16_t *temp_c10, int32_t *pressure_pa) {
  if (n && (!calib11 || !ut || !up || !temp_c10 || !pressure_pa)) return -1;
  sd_bmp180_calib_t c;
  const uint16_t *w = calib11;
  c.ac1 = (int16_t)w[0];
  c.ac2 = (int16_t)w[1];
  c.ac3 = (int16_t)w[2];
  c.ac4 = w[3];
  c.ac5 = w[4];
  c.ac6 = w[5];
  c.b1 = (int16_t)w[6];
  c.b2 = (int16_t)w[7];
  c.mb = (int16_t)w[8];
  c.mc = (int16_t)w[9];
  c.md = (int16_t)w[10];
  for (size_t i = 0; i < n; ++i) sd_bmp180_compensate(&c, ut[i], up[i], oss, &temp_c10[i], &pressure_pa[i]);
  return 0;
}

// ---- the quaternion filter alone (host evaluation, tests) ---------------------------
extern "C" int sd_qf_default_blob(uint8_t *out, size_t len) {
  if (!out || len < SD_QF_SETTINGS_SIZE) return -1;
  sd_qf_settings_t qs;
  sd_qf_settings_default(&qs);
  sd_qf_settings_pack(&qs, out);
  return SD_QF_SETTINGS_SIZE;
}

extern "C" int sd_qf_state_size(void) { return (int)sizeof(sd_qf_t); }

extern "C" int sd_qf_batch(int fixed, const uint8_t *qf_blob, size_t blob_len, uint16_t sample_rate_hz,
                           uint8_t gyro_range, uint8_t accel_range, uint8_t mag_kind, uint8_t mag_gain,
                           int16_t declination_bam16, size_t n, const int16_t *accel_lsb,
                           const int16_t *gyro_lsb, const int16_t *mag_lsb, const uint8_t *mag_fresh,
                           int16_t *quat_q14, double *quat, uint8_t *status, double *gyro_bias_dps) {
  if (!qf_blob || blob_len != SD_QF_SETTINGS_SIZE ||
      (n && (!accel_lsb || !gyro_lsb || !mag_lsb || !mag_fresh)))
    return -1;
  if (fixed ? !quat_q14 : !quat) return -1;
  sd_fusion_settings_t s;
  memset(&s, 0, sizeof(s));
  s.sample_rate_hz = sample_rate_hz;
  s.gyro_range = gyro_range;
  s.accel_range = accel_range;
  s.mag_kind = mag_kind;
  s.mag_gain = mag_gain;
  s.declination_bam16 = declination_bam16;
  sd_qf_settings_unpack(&s.qf, qf_blob);
  sd_qf_sensor_t sn;
  sd_fusion_qf_sensor(&s, &sn);
  const double lsb_per_dps = sn.gyro_lsb_per_dps_x10 / 10.0;
  sd_qf_t fx;
  sd_qf_ref_t fr;
  if (fixed)
    sd_qf_init(&fx, &s.qf, &sn);
  else
    sd_qf_ref_init(&fr, &s.qf, &sn);
  for (size_t k = 0; k < n; k++) {
    sd_raw_sample_t c;
    for (int i = 0; i < 3; i++) {
      c.accel_lsb[i] = accel_lsb[3 * k + i];
      c.gyro_lsb[i] = gyro_lsb[3 * k + i];
      c.mag_lsb[i] = mag_lsb[3 * k + i];
    }
    c.mag_fresh = mag_fresh[k];
    if (fixed) {
      sd_qf_update(&fx, &s.qf, &sn, &c, quat_q14 + 4 * k);
      if (status) status[k] = fx.status;
      if (gyro_bias_dps && lsb_per_dps > 0)
        for (int i = 0; i < 3; i++) gyro_bias_dps[3 * k + i] = fx.bias_q16[i] / 65536.0 / lsb_per_dps;
    } else {
      sd_qf_ref_update(&fr, &s.qf, &sn, &c, quat + 4 * k);
      if (status) status[k] = fr.status;
      if (gyro_bias_dps && lsb_per_dps > 0)
        for (int i = 0; i < 3; i++) gyro_bias_dps[3 * k + i] = fr.bias_lsb[i] / lsb_per_dps;
    }
  }
  return 0;
}

// ---- card check (sd_fat32, read-only) ----
namespace {
struct card_reader_t {
  int (*read_sector)(void *ctx, uint32_t lba, uint8_t *buf512);
  void *ctx;
};
bool card_read(void *ctx, uint32_t lba, uint8_t *buf512) {
  const card_reader_t *r = (const card_reader_t *)ctx;
  return r->read_sector(r->ctx, lba, buf512) != 0;
}
bool card_no_write(void *, uint32_t, const uint8_t *) { return false; }
}  // namespace

int sd_card_check(int (*read_sector)(void *ctx, uint32_t lba, uint8_t *buf512), void *ctx) {
  if (!read_sector) return SD_FAT32_E_READ;
  card_reader_t r = {read_sector, ctx};
  sd_fat32_t vol;
  uint8_t buf[512];
  const int8_t rc = sd_fat32_mount(&vol, card_read, card_no_write, &r, buf);
  return rc != SD_FAT32_OK ? rc : sd_fat32_suits(&vol);
}
