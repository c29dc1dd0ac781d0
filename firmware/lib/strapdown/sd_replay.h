// sd_replay: the core's extern "C" entry points for the host's ctypes binding
// (strapdown.core, strapdown.qf_eval): the fusion replay, the quaternion filter alone, the
// BMP180 compensation and the sensor scale table. The replay runs sd_fusion (fixed point,
// bit-exact with the firmware) or its double reference over n samples. Arrays are C-contiguous, row-major: accel/gyro/mag are n x 3 int16 (raw LSB),
// mag_fresh is n uint8. Returns 0, or a negative error (bad settings blob, null pointer).
#ifndef SD_REPLAY_H
#define SD_REPLAY_H
#include <stddef.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif
int sd_replay_fixed(const uint8_t *settings_blob, size_t blob_len, size_t n, const int16_t *accel_lsb,
                    const int16_t *gyro_lsb, const int16_t *mag_lsb, const uint8_t *mag_fresh,
                    int16_t *cf_bam16, int16_t *kf_bam16, int16_t *quat_q14);
// Same inputs; outputs in double: degrees (n x 3) and unit quaternion (n x 4).
int sd_replay_ref(const uint8_t *settings_blob, size_t blob_len, size_t n, const int16_t *accel_lsb,
                  const int16_t *gyro_lsb, const int16_t *mag_lsb, const uint8_t *mag_fresh, double *cf_deg,
                  double *kf_deg, double *quat);
int sd_settings_blob_size(void);  // SD_FUSION_SETTINGS_SIZE
// BMP180 datasheet §3.5 integer compensation (sd_bmp180_compensate) over n raw readings:
// calib = the 11 header words AC1..MD as stored (uint16), ut/up raw, oss 0..3. Writes
// 0.1 degC and Pa. Returns 0, or -1 for a null pointer.
int sd_bmp180_batch(const uint16_t *calib11, uint8_t oss, size_t n, const int32_t *ut, const int32_t *up,
                    int16_t *temp_c10, int32_t *pressure_pa);
// Writes the default (paper) settings blob; returns its size.
int sd_settings_default_blob(uint8_t *out, size_t len);
// Writes the settings of `preset recommended` (sd_params_preset_recommended); returns its size.
int sd_settings_recommended_blob(uint8_t *out, size_t len);

// The core's one scale table (sd_sensor.h; MPU-6050 and HMC5883L/QMC5883L datasheets):
// gyro LSB per 0.1 deg/s by FS_SEL (1310, 655, 328, 164), accel LSB per g by AFS_SEL
// (16384 .. 2048), magnetometer LSB per gauss by sd_mag_kind_t and gain code. 0 for a code
// outside the table.
int sd_scale_gyro_lsb_per_dps_x10(int gyro_range);
int sd_scale_accel_lsb_per_g(int accel_range);
int sd_scale_mag_lsb_per_gauss(int mag_kind, int mag_gain);

// The quaternion filter alone (sd_qf, sd_qf_ref).
// Host/test batch entry (ctypes): runs the filter over n samples with a settings blob of
// SD_QF_SETTINGS_SIZE bytes and the sensor configuration given explicitly.
// fixed != 0: fixed point, writes quat_q14 (n x 4); fixed == 0: reference, writes quat (n x 4).
// status (n, may be null) receives the status byte, gyro_bias_dps (n x 3, may be null) the
// filter's gyro-bias estimate after each sample in deg/s (body axes). Returns 0, or -1 on
// null pointers / bad blob size.
int sd_qf_batch(int fixed, const uint8_t *qf_blob, size_t blob_len, uint16_t sample_rate_hz,
                uint8_t gyro_range, uint8_t accel_range, uint8_t mag_kind, uint8_t mag_gain,
                int16_t declination_bam16, size_t n, const int16_t *accel_lsb, const int16_t *gyro_lsb,
                const int16_t *mag_lsb, const uint8_t *mag_fresh, int16_t *quat_q14, double *quat,
                uint8_t *status, double *gyro_bias_dps);
int sd_qf_default_blob(uint8_t *out, size_t len);
int sd_qf_state_size(void);

// The firmware's own card check (sd_fat32_mount, then sd_fat32_suits) on a card image read
// through read_sector(ctx, lba, buf512) -> 1 on success. Nothing is written. Returns 0
// (the logger accepts the card) or a negative sd_fat32_status_t (sd_fat32.h).
int sd_card_check(int (*read_sector)(void *ctx, uint32_t lba, uint8_t *buf512), void *ctx);
#ifdef __cplusplus
}
#endif
#endif
