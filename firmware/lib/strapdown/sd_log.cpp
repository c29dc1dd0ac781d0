// sd_log: packing/unpacking of the log blocks (byte layout: docs/log-format.md).
// All multi-byte fields are written byte by byte, little-endian, so the layout does not
// depend on the compiler's struct padding or the host's byte order.
#include "sd_log.h"
#include <stddef.h>
#include <string.h>
#include "sd_calib.h"
#include "sd_crc.h"

namespace {
inline void put16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
}
inline void put32(uint8_t *p, uint32_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
  p[2] = (uint8_t)(v >> 16);
  p[3] = (uint8_t)(v >> 24);
}
inline uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
inline uint32_t get32(const uint8_t *p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
inline void put_i16s(uint8_t *p, const int16_t *v, uint8_t n) {
  for (uint8_t i = 0; i < n; ++i) put16(p + 2 * i, (uint16_t)v[i]);
}
inline void get_i16s(const uint8_t *p, int16_t *v, uint8_t n) {
  for (uint8_t i = 0; i < n; ++i) v[i] = (int16_t)get16(p + 2 * i);
}
inline bool magic_is(const uint8_t *b, const char *m) { return memcmp(b, m, 4) == 0; }
inline uint32_t stored_crc(const uint8_t *b) { return get32(b + SD_LOG_CRC_OFFSET); }
inline void write_crc(uint8_t *b) { put32(b + SD_LOG_CRC_OFFSET, sd_crc32(b, SD_LOG_CRC_OFFSET)); }

// Header block offsets (docs/log-format.md §3).
enum {
  H_MAGIC = 0,
  H_VER_MAJOR = 4,
  H_VER_MINOR = 5,
  H_BLOCK_SIZE = 6,
  H_FW_VERSION = 8,
  H_RUN = 24,
  H_RESET = 28,
  H_BACKEND = 29,
  H_RECS_PER_BLOCK = 30,
  H_REC_SIZE = 31,
  H_START_US = 32,
  H_START_MS = 36,
  H_RATE = 40,
  H_SMPLRT_DIV = 42,
  H_DLPF = 43,
  H_GYRO_RANGE = 44,
  H_ACCEL_RANGE = 45,
  H_MAG_KIND = 46,
  H_MAG_GAIN = 47,
  H_GYRO_SCALE = 48,
  H_ACCEL_SCALE = 52,
  H_MAG_SCALE = 56,
  H_TEMP_SCALE = 60,
  H_TEMP_OFFSET = 62,
  H_WHOAMI = 64,
  H_MAG_ID = 65,
  H_BARO_PRESENT = 68,
  H_BARO_ID = 69,
  H_BARO_OSS = 70,
  H_BMP_CALIB = 72,
  H_SETTINGS = 96,
  H_SETTINGS_SIZE = 192,
  H_RUN_ID = 196,
  H_BOOT_COUNT = 200,
};
// Data block header offsets (docs/log-format.md §4).
enum {
  B_MAGIC = 0,
  B_SEQ = 4,
  B_FIRST = 8,
  B_TIME = 12,
  B_COUNT = 16,
  B_TYPE = 17,
  B_STATUS = 18,
  B_LOST = 20,
  B_RUN_ID = 24,
};
// Record offsets (docs/log-format.md §5).
enum {
  R_ACCEL = 0,
  R_TEMP = 6,
  R_GYRO = 8,
  R_MAG = 14,
  R_BARO_PA = 20,
  R_BARO_T = 24,
  R_FLAGS = 26,
  R_CF = 28,
  R_KF = 34,
  R_QUAT = 40,
};
}  // namespace

#if defined(__AVR__)
#define SD_LOG_INFO_AT(f, h) \
  (offsetof(sd_log_header_info_t, f) - offsetof(sd_log_header_info_t, firmware_version) == (h)-H_FW_VERSION)
static_assert(
    offsetof(sd_log_header_info_t, firmware_version) == 0 && SD_LOG_INFO_AT(run_number, H_RUN) &&
        SD_LOG_INFO_AT(reset_cause, H_RESET) && SD_LOG_INFO_AT(storage_backend, H_BACKEND) &&
        offsetof(sd_log_header_info_t, start_uptime_ms) - offsetof(sd_log_header_info_t, start_mcu_time_us) ==
            H_START_MS - H_START_US &&
        offsetof(sd_log_header_info_t, dlpf_cfg) - offsetof(sd_log_header_info_t, start_mcu_time_us) ==
            H_DLPF - H_START_US &&
        offsetof(sd_log_header_info_t, mag_lsb_per_gauss) -
                offsetof(sd_log_header_info_t, gyro_lsb_per_kdps) ==
            H_MAG_SCALE - H_GYRO_SCALE &&
        offsetof(sd_log_header_info_t, mag_id) - offsetof(sd_log_header_info_t, gyro_lsb_per_kdps) ==
            H_MAG_ID - H_GYRO_SCALE &&
        offsetof(sd_log_header_info_t, baro_oss) - offsetof(sd_log_header_info_t, gyro_lsb_per_kdps) ==
            H_BARO_OSS - H_GYRO_SCALE,
    "AVR header info struct must match the header block runs");
#undef SD_LOG_INFO_AT
#endif
int sd_log_build_header(uint8_t *b, const sd_log_header_info_t *in) {
  if (!b || !in) return SD_LOG_ERR_NULL;
  memset(b, 0, SD_LOG_BLOCK_SIZE);
  memcpy(b + H_MAGIC, SD_LOG_MAGIC_HEADER, 4);
  b[H_VER_MAJOR] = SD_LOG_VERSION_MAJOR;
  b[H_VER_MINOR] = SD_LOG_VERSION_MINOR;
  put16(b + H_BLOCK_SIZE, SD_LOG_BLOCK_SIZE);
  b[H_RECS_PER_BLOCK] = SD_LOG_RECORDS_PER_BLOCK;
  b[H_REC_SIZE] = SD_LOG_RECORD_SIZE;
#if defined(__AVR__)
  // AVR: no padding, little-endian: the info struct lies in four runs exactly as the header
  // stores it (offsets asserted above); four copies instead of ~25 stores (~200 B flash).
  const uint8_t *src = (const uint8_t *)in;
  memcpy(b + H_FW_VERSION, src, H_RECS_PER_BLOCK - H_FW_VERSION);
  memcpy(b + H_START_US, src + offsetof(sd_log_header_info_t, start_mcu_time_us), H_GYRO_RANGE - H_START_US);
  memcpy(b + H_GYRO_SCALE, src + offsetof(sd_log_header_info_t, gyro_lsb_per_kdps),
         H_BARO_OSS + 1 - H_GYRO_SCALE);
  memcpy(b + H_BMP_CALIB, src + offsetof(sd_log_header_info_t, bmp180_calib), 2 * SD_LOG_BMP180_CALIB_WORDS);
#else
  memcpy(b + H_FW_VERSION, in->firmware_version, SD_LOG_FW_VERSION_LEN);
  put32(b + H_RUN, in->run_number);
  b[H_RESET] = in->reset_cause;
  b[H_BACKEND] = in->storage_backend;
  put32(b + H_START_US, in->start_mcu_time_us);
  put32(b + H_START_MS, in->start_uptime_ms);
  put16(b + H_RATE, in->sample_rate_hz);
  b[H_SMPLRT_DIV] = in->smplrt_div;
  b[H_DLPF] = in->dlpf_cfg;
#endif
  if (in->settings) {
    b[H_GYRO_RANGE] = in->settings->gyro_range;
    b[H_ACCEL_RANGE] = in->settings->accel_range;
    b[H_MAG_KIND] = in->settings->mag_kind;
    b[H_MAG_GAIN] = in->settings->mag_gain;
    sd_fusion_settings_pack(in->settings, b + H_SETTINGS);
    put16(b + H_SETTINGS_SIZE, SD_FUSION_SETTINGS_SIZE);
  }
#if !defined(__AVR__)
  put32(b + H_GYRO_SCALE, in->gyro_lsb_per_kdps);
  put32(b + H_ACCEL_SCALE, in->accel_lsb_per_g);
  put32(b + H_MAG_SCALE, in->mag_lsb_per_gauss);
  put16(b + H_TEMP_SCALE, in->temp_lsb_per_c100);
  put16(b + H_TEMP_OFFSET, (uint16_t)in->temp_offset_c100);
  b[H_WHOAMI] = in->mpu_whoami;
  memcpy(b + H_MAG_ID, in->mag_id, 3);
  b[H_BARO_PRESENT] = in->baro_present;
  b[H_BARO_ID] = in->baro_chip_id;
  b[H_BARO_OSS] = in->baro_oss;
  for (uint8_t i = 0; i < SD_LOG_BMP180_CALIB_WORDS; ++i) put16(b + H_BMP_CALIB + 2 * i, in->bmp180_calib[i]);
#endif
  write_crc(b);
  return SD_LOG_OK;
}

int sd_log_parse_header(const uint8_t *b, sd_log_header_info_t *o, sd_fusion_settings_t *settings) {
  if (!b || !o) return SD_LOG_ERR_NULL;
  if (!magic_is(b, SD_LOG_MAGIC_HEADER)) return SD_LOG_ERR_MAGIC;
  if (stored_crc(b) != sd_crc32(b, SD_LOG_CRC_OFFSET)) return SD_LOG_ERR_CRC;
  if (b[H_VER_MAJOR] != SD_LOG_VERSION_MAJOR) return SD_LOG_ERR_VERSION;
  if (get16(b + H_BLOCK_SIZE) != SD_LOG_BLOCK_SIZE || b[H_RECS_PER_BLOCK] != SD_LOG_RECORDS_PER_BLOCK ||
      b[H_REC_SIZE] != SD_LOG_RECORD_SIZE || get16(b + H_SETTINGS_SIZE) != SD_FUSION_SETTINGS_SIZE)
    return SD_LOG_ERR_FIELD;
  memset(o, 0, sizeof(*o));
  memcpy(o->firmware_version, b + H_FW_VERSION, SD_LOG_FW_VERSION_LEN);
  o->run_number = get32(b + H_RUN);
  o->reset_cause = b[H_RESET];
  o->storage_backend = b[H_BACKEND];
  o->start_mcu_time_us = get32(b + H_START_US);
  o->start_uptime_ms = get32(b + H_START_MS);
  o->sample_rate_hz = get16(b + H_RATE);
  o->smplrt_div = b[H_SMPLRT_DIV];
  o->dlpf_cfg = b[H_DLPF];
  o->gyro_lsb_per_kdps = get32(b + H_GYRO_SCALE);
  o->accel_lsb_per_g = get32(b + H_ACCEL_SCALE);
  o->mag_lsb_per_gauss = get32(b + H_MAG_SCALE);
  o->temp_lsb_per_c100 = get16(b + H_TEMP_SCALE);
  o->temp_offset_c100 = (int16_t)get16(b + H_TEMP_OFFSET);
  o->mpu_whoami = b[H_WHOAMI];
  memcpy(o->mag_id, b + H_MAG_ID, 3);
  o->baro_present = b[H_BARO_PRESENT];
  o->baro_chip_id = b[H_BARO_ID];
  o->baro_oss = b[H_BARO_OSS];
  for (uint8_t i = 0; i < SD_LOG_BMP180_CALIB_WORDS; ++i) o->bmp180_calib[i] = get16(b + H_BMP_CALIB + 2 * i);
  if (b[H_VER_MINOR] >= SD_LOG_MINOR_RUN_ID) {  // reserved 0 before minor 2
    o->run_id = get32(b + H_RUN_ID);
    o->boot_count = get32(b + H_BOOT_COUNT);
  }
  o->settings = settings;
  if (settings && sd_fusion_settings_unpack(settings, b + H_SETTINGS) < 0) return SD_LOG_ERR_SETTINGS;
  return SD_LOG_OK;
}

void sd_log_block_begin(uint8_t *b, uint32_t seq, uint32_t first_sample_index, uint32_t mcu_time_us,
                        uint32_t run_id) {
  memcpy(b + B_MAGIC, SD_LOG_MAGIC_DATA, 4);
  put32(b + B_SEQ, seq);
  put32(b + B_FIRST, first_sample_index);
  put32(b + B_TIME, mcu_time_us);
  b[B_COUNT] = 0;
  b[B_TYPE] = SD_LOG_BLOCK_DATA;
  put16(b + B_STATUS, 0);
  put32(b + B_LOST, 0);
  put32(b + B_RUN_ID, run_id);
}

#if defined(__AVR__)
static_assert(offsetof(sd_raw_sample_t, mag_lsb) == offsetof(sd_raw_sample_t, gyro_lsb) + 6 &&
                  offsetof(sd_log_record_t, baro_temp_c10) == offsetof(sd_log_record_t, baro_pa) + 4 &&
                  offsetof(sd_fused_t, kf_bam16) == 6 && offsetof(sd_fused_t, quat_q14) == 12 &&
                  sizeof(sd_fused_t) == 20 && R_MAG == R_GYRO + 6 && R_BARO_T == R_BARO_PA + 4 &&
                  R_KF == R_CF + 6 && R_QUAT == R_CF + 12,
              "AVR record struct runs must match the record layout");
#endif
uint8_t sd_log_block_append(uint8_t *b, const sd_log_record_t *rec) {
  uint8_t n = b[B_COUNT];
  if (n >= SD_LOG_RECORDS_PER_BLOCK || !rec) return 0;
  uint8_t *p = b + SD_LOG_BLOCK_HEADER_SIZE + (size_t)n * SD_LOG_RECORD_SIZE;
#if defined(__AVR__)
  // AVR (no padding, little-endian): five runs of the struct are the record's bytes
  memcpy(p + R_ACCEL, rec->raw.accel_lsb, 6);
  memcpy(p + R_TEMP, &rec->temp_lsb, 2);
  memcpy(p + R_GYRO, rec->raw.gyro_lsb, 12);  // gyro[3], mag[3]
  memcpy(p + R_BARO_PA, &rec->baro_pa, 6);    // baro_pa, baro_temp_c10
  memcpy(p + R_CF, &rec->fused, 20);          // cf[3], kf[3], quat[4]
#else
  put_i16s(p + R_ACCEL, rec->raw.accel_lsb, 3);
  put16(p + R_TEMP, (uint16_t)rec->temp_lsb);
  put_i16s(p + R_GYRO, rec->raw.gyro_lsb, 3);
  put_i16s(p + R_MAG, rec->raw.mag_lsb, 3);
  put32(p + R_BARO_PA, (uint32_t)rec->baro_pa);
  put16(p + R_BARO_T, (uint16_t)rec->baro_temp_c10);
  put_i16s(p + R_CF, rec->fused.cf_bam16, 3);
  put_i16s(p + R_KF, rec->fused.kf_bam16, 3);
  put_i16s(p + R_QUAT, rec->fused.quat_q14, 4);
#endif
  put16(p + R_FLAGS, (uint16_t)(rec->flags | (rec->raw.mag_fresh ? SD_REC_MAG_FRESH : 0)));
  b[B_COUNT] = (uint8_t)(n + 1);
  return (uint8_t)(n + 1);
}

void sd_log_block_finish(uint8_t *b, uint8_t block_type, uint16_t status, uint32_t lost_samples,
                         uint16_t fifo_overflows) {
  uint8_t n = b[B_COUNT];
  if (n > SD_LOG_RECORDS_PER_BLOCK) n = b[B_COUNT] = SD_LOG_RECORDS_PER_BLOCK;
  size_t used = SD_LOG_BLOCK_HEADER_SIZE + (size_t)n * SD_LOG_RECORD_SIZE;
  memset(b + used, 0, SD_LOG_CRC_OFFSET - used);
  b[B_TYPE] = block_type;
  b[B_STATUS] = (uint8_t)(status & SD_LOG_STATUS_FLAGS_MASK);
  b[B_STATUS + 1] = (uint8_t)fifo_overflows;  // modulo 256 (bits 8..15)
  put32(b + B_LOST, lost_samples);
  write_crc(b);
}

uint32_t sd_log_header_seal(uint8_t *b, uint32_t boot_count, uint32_t entropy) {
  put32(b + H_BOOT_COUNT, boot_count);  // run_id: still 0 (sd_log_build_header)
  uint32_t id = sd_crc32(b, SD_LOG_CRC_OFFSET) ^ entropy;
  if (!id) id = 1;
  put32(b + H_RUN_ID, id);
  write_crc(b);
  return id;
}

int sd_log_block_check(const uint8_t *b) {
  if (!b) return SD_LOG_ERR_NULL;
  if (!magic_is(b, SD_LOG_MAGIC_DATA)) return SD_LOG_ERR_MAGIC;
  if (stored_crc(b) != sd_crc32(b, SD_LOG_CRC_OFFSET)) return SD_LOG_ERR_CRC;
  if (b[B_COUNT] > SD_LOG_RECORDS_PER_BLOCK) return SD_LOG_ERR_FIELD;
  if (b[B_TYPE] != SD_LOG_BLOCK_DATA && b[B_TYPE] != SD_LOG_BLOCK_END) return SD_LOG_ERR_FIELD;
  return SD_LOG_OK;
}

int sd_log_block_parse(const uint8_t *b, sd_log_block_header_t *h) {
  int st = sd_log_block_check(b);
  if (st != SD_LOG_OK) return st;
  if (!h) return SD_LOG_ERR_NULL;
  h->seq = get32(b + B_SEQ);
  h->first_sample_index = get32(b + B_FIRST);
  h->mcu_time_us = get32(b + B_TIME);
  h->record_count = b[B_COUNT];
  h->block_type = b[B_TYPE];
  h->status = get16(b + B_STATUS);
  h->lost_samples = get32(b + B_LOST);
  h->fifo_overflows = b[B_STATUS + 1];
  h->run_id = get32(b + B_RUN_ID);
  return SD_LOG_OK;
}

int sd_log_record_unpack(const uint8_t *b, uint8_t i, sd_log_record_t *r) {
  if (!b || !r) return SD_LOG_ERR_NULL;
  if (i >= b[B_COUNT] || i >= SD_LOG_RECORDS_PER_BLOCK) return SD_LOG_ERR_FIELD;
  const uint8_t *p = b + SD_LOG_BLOCK_HEADER_SIZE + (size_t)i * SD_LOG_RECORD_SIZE;
  get_i16s(p + R_ACCEL, r->raw.accel_lsb, 3);
  r->temp_lsb = (int16_t)get16(p + R_TEMP);
  get_i16s(p + R_GYRO, r->raw.gyro_lsb, 3);
  get_i16s(p + R_MAG, r->raw.mag_lsb, 3);
  r->baro_pa = (int32_t)get32(p + R_BARO_PA);
  r->baro_temp_c10 = (int16_t)get16(p + R_BARO_T);
  r->flags = get16(p + R_FLAGS);
  r->raw.mag_fresh = (r->flags & SD_REC_MAG_FRESH) ? 1 : 0;
  get_i16s(p + R_CF, r->fused.cf_bam16, 3);
  get_i16s(p + R_KF, r->fused.kf_bam16, 3);
  get_i16s(p + R_QUAT, r->fused.quat_q14, 4);
  return SD_LOG_OK;
}

uint16_t sd_log_sample_flags(const sd_raw_sample_t *raw, uint8_t mag_kind) {
  uint16_t f = 0;
  if (!raw) return 0;
  if (sd_mag_overflow3(raw->mag_lsb, mag_kind)) f |= SD_REC_MAG_OVERFLOW;
  if (raw->mag_fresh) f |= SD_REC_MAG_FRESH;
  return f;
}

uint8_t sd_log_chip_to_body(int16_t v[3]) {
  uint8_t sat = 0;
  for (uint8_t i = 0; i < 3; ++i) {
    uint16_t c = (uint16_t)v[i];
    if ((uint16_t)(c - 0x7FFFu) <= 1u) sat = 1;  // +32767 or -32768: the rails
    if (i) {
      if (c == 0x8000u) c = 0x8001u;  // -(-32768) saturates to +32767
      v[i] = (int16_t)(uint16_t)(0u - c);
    }
  }
  return sat;
}
