// sd_log: block/record packing, header block, validation, run identity, flags, and the
// golden file shared with the Python reader (tests/data/golden_v12.bin, format 1.2: the
// reader checks it against golden_v12.json and bytes computed by hand; tests/data/golden_v1.*
// are the frozen format 1.1 files the reader still reads). Regenerate the binary after an
// intended format change: SD_GOLDEN_REGEN=1 build/native/test_log (then review the diff,
// update golden_v12.json, bump the version!)
#include <gtest/gtest.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <algorithm>
#include <random>
#include <string>
#include <vector>
#include "sd_crc.h"
#include "sd_log.h"

namespace {

std::string data_dir() {
  std::string f = __FILE__;  // .../tests/native/test_log/test_log.cpp
  for (int i = 0; i < 3; ++i) f = f.substr(0, f.find_last_of('/'));
  return f + "/data/";
}

uint32_t le32(const uint8_t *p) { return p[0] | (p[1] << 8) | (p[2] << 16) | ((uint32_t)p[3] << 24); }

// Settings filled field by field (not from the defaults, so tuning the defaults does not
// change the golden bytes).
sd_fusion_settings_t golden_settings() {
  sd_fusion_settings_t s;
  memset(&s, 0, sizeof(s));
  s.sample_rate_hz = 250;
  s.gyro_range = SD_GYRO_500DPS;
  s.accel_range = SD_ACCEL_4G;
  s.mag_kind = SD_MAG_HMC5883L;
  s.mag_gain = 1;
  s.movmean_taps = 10;
  s.flags = SD_FUSION_FLAG_SOFT_IRON;
  s.cf_alpha_q16 = 62259;
  s.kf_r_udeg2 = 30000;
  s.kf_q_angle_udeg2_per_s = 1000;
  s.kf_q_bias_udps2_per_s = 3000;
  s.declination_bam16 = -3546;  // -19.48 deg (paper: -0.34 rad)
  for (int i = 0; i < 3; ++i) {
    s.gyro_bias_lsb[i] = (int16_t)(-12 + 7 * i);
    s.accel_offset_lsb[i] = (int16_t)(150 - 100 * i);
    s.mag_hard_iron_lsb[i] = (int16_t)(-40 + 33 * i);
  }
  for (int i = 0; i < 9; ++i) s.mag_soft_iron_q14[i] = (int16_t)((i % 4 == 0) ? 16384 + 100 * i : -50 * i);
  return s;
}

sd_log_header_info_t golden_info(const sd_fusion_settings_t *s) {
  sd_log_header_info_t h;
  memset(&h, 0, sizeof(h));
  strncpy(h.firmware_version, "strapdown-1.0.0", SD_LOG_FW_VERSION_LEN);
  h.run_number = 42;
  h.reset_cause = SD_RESET_WATCHDOG | SD_RESET_POWER_ON;
  h.storage_backend = SD_BACKEND_BOTH;
  h.start_mcu_time_us = 4294900000UL;
  h.start_uptime_ms = 5123;
  h.sample_rate_hz = 250;
  h.smplrt_div = 3;
  // the header's scales from the one table (sd_sensor), as the firmware's logger fills them
  h.dlpf_cfg = 2;
  h.gyro_lsb_per_kdps = (uint32_t)sd_gyro_lsb_per_dps_x10(s->gyro_range) * 100u;
  h.accel_lsb_per_g = sd_accel_lsb_per_g(s->accel_range);
  h.mag_lsb_per_gauss = sd_mag_lsb_per_gauss(s->mag_kind, s->mag_gain);
  h.temp_lsb_per_c100 = 34000;
  h.temp_offset_c100 = 3653;
  h.mpu_whoami = 0x70;
  h.mag_id[0] = 'H';
  h.mag_id[1] = '4';
  h.mag_id[2] = '3';
  h.baro_present = 1;
  h.baro_chip_id = 0x55;
  h.baro_oss = 3;
  // BMP180 datasheet §3.5 example calibration values.
  const int32_t cal[11] = {408, -72, -14383, 32741, 32757, 23153, 6190, 4, -32768, -8711, 2868};
  for (int i = 0; i < 11; ++i)
    h.bmp180_calib[i] = (uint16_t)(int16_t)(cal[i] > 32767 ? cal[i] - 65536 : cal[i]);
  for (int i = 3; i < 6; ++i) h.bmp180_calib[i] = (uint16_t)cal[i];
  h.settings = s;
  return h;
}

const uint32_t kGoldenBootCount = 7, kGoldenEntropy = 0x5EED1234u;

// The golden header block: built, then sealed with its identity (as the firmware does).
uint32_t golden_header(uint8_t block[SD_LOG_BLOCK_SIZE], const sd_log_header_info_t *info) {
  sd_log_build_header(block, info);
  return sd_log_header_seal(block, kGoldenBootCount, kGoldenEntropy);
}

sd_log_record_t golden_record(uint32_t k) {
  sd_log_record_t r;
  memset(&r, 0, sizeof(r));
  int32_t t = (int32_t)k;
  for (int i = 0; i < 3; ++i) {
    r.raw.accel_lsb[i] = (int16_t)(t * 37 * (i + 1) - 500 + (i == 2 ? 8192 : 0));
    r.raw.gyro_lsb[i] = (int16_t)(t * 11 - 100 * i);
    r.raw.mag_lsb[i] = (int16_t)(300 - t * 5 * (i + 1));
    r.fused.cf_bam16[i] = (int16_t)(t * 1000 * (i + 1) - 20000);
    r.fused.kf_bam16[i] = (int16_t)(t * 999 * (i + 1) - 19000);
  }
  if (k == 7) {
    r.raw.accel_lsb[0] = 32767;
    r.raw.mag_lsb[1] = -4096;
  }  // saturation / overflow
  for (int i = 0; i < 4; ++i) r.fused.quat_q14[i] = (int16_t)(16384 - 300 * t * (i + 1));
  r.raw.mag_fresh = (k % 3 == 0) ? 1 : 0;
  r.temp_lsb = (int16_t)(-1200 + t);
  r.baro_pa = 100000 + t * 3 - 40;
  r.baro_temp_c10 = (int16_t)(231 + t / 5);
  r.flags = sd_log_sample_flags(&r.raw, SD_MAG_HMC5883L) | SD_REC_BARO_VALID |
            ((k % 20 == 0) ? SD_REC_BARO_FRESH : 0);
  if (k == 7) r.flags |= SD_REC_ACCEL_SAT;  // x is not flipped: chip +32767
  return r;
}

// Golden log: header, a full block, a block after a 5-sample gap (FIFO overflow), a
// partial END block whose MCU timestamps wrap through 2^32.
struct Golden {
  std::vector<uint8_t> bytes;
  std::vector<sd_log_record_t> recs;
  std::vector<uint32_t> index;
};

Golden make_golden() {
  Golden g;
  sd_fusion_settings_t s = golden_settings();
  sd_log_header_info_t info = golden_info(&s);
  uint8_t block[SD_LOG_BLOCK_SIZE];
  const uint32_t run_id = golden_header(block, &info);
  g.bytes.insert(g.bytes.end(), block, block + SD_LOG_BLOCK_SIZE);
  struct Plan {
    uint32_t first;
    uint8_t n;
    uint8_t type;
    uint16_t status;
    uint32_t lost;
    uint16_t ovf;
  };
  // overflows 257 in the last block: the status byte holds the count modulo 256
  const Plan plan[3] = {{0, 10, SD_LOG_BLOCK_DATA, 0, 0, 0},
                        {15, 10, SD_LOG_BLOCK_DATA, SD_BLK_FIFO_OVERFLOW | SD_BLK_BARO_MISSING, 5, 1},
                        {25, 4, SD_LOG_BLOCK_END, 0, 5, 257}};
  uint32_t k = 0;
  for (uint32_t b = 0; b < 3; ++b) {
    uint32_t t_us = info.start_mcu_time_us + plan[b].first * 4000u;  // 250 Hz, wraps in block 2
    sd_log_block_begin(block, b, plan[b].first, t_us, run_id);
    for (uint8_t i = 0; i < plan[b].n; ++i, ++k) {
      sd_log_record_t r = golden_record(k);
      if (b == 1 && i == 0) r.flags |= SD_REC_AFTER_GAP;
      EXPECT_EQ(sd_log_block_append(block, &r), i + 1);
      g.recs.push_back(r);
      g.index.push_back(plan[b].first + i);
    }
    sd_log_block_finish(block, plan[b].type, plan[b].status, plan[b].lost, plan[b].ovf);
    g.bytes.insert(g.bytes.end(), block, block + SD_LOG_BLOCK_SIZE);
  }
  return g;
}

std::vector<uint8_t> read_file(const std::string &path) {
  std::vector<uint8_t> out;
  FILE *f = fopen(path.c_str(), "rb");
  if (!f) return out;
  uint8_t tmp[4096];
  size_t n;
  while ((n = fread(tmp, 1, sizeof tmp, f)) > 0) out.insert(out.end(), tmp, tmp + n);
  fclose(f);
  return out;
}

}  // namespace

TEST(LogLayout, SizesAddUp) {
  EXPECT_EQ(SD_LOG_BLOCK_HEADER_SIZE + SD_LOG_RECORDS_PER_BLOCK * SD_LOG_RECORD_SIZE, SD_LOG_CRC_OFFSET);
  EXPECT_EQ(SD_LOG_CRC_OFFSET + 4, SD_LOG_BLOCK_SIZE);
}

TEST(LogBlock, BuildParseRoundTrip) {
  uint8_t block[SD_LOG_BLOCK_SIZE];
  memset(block, 0xEE, sizeof block);  // stale content must not leak
  sd_log_block_begin(block, 7, 12345, 0xFFFFFF00u, 0xDEADBEEFu);
  EXPECT_EQ(sd_log_block_count(block), 0);
  for (uint32_t k = 0; k < 6; ++k) {
    sd_log_record_t r = golden_record(k);
    EXPECT_EQ(sd_log_block_append(block, &r), k + 1);
  }
  sd_log_block_finish(block, SD_LOG_BLOCK_END, SD_BLK_MAG_MISSING | 0xFF80u, 77, 259);
  sd_log_block_header_t h;
  ASSERT_EQ(sd_log_block_parse(block, &h), SD_LOG_OK);
  EXPECT_EQ(h.seq, 7u);
  EXPECT_EQ(h.first_sample_index, 12345u);
  EXPECT_EQ(h.mcu_time_us, 0xFFFFFF00u);
  EXPECT_EQ(h.record_count, 6);
  EXPECT_EQ(h.block_type, SD_LOG_BLOCK_END);
  // bits 7..15 of the given status are not flags: dropped; overflows 259 -> 3 (mod 256)
  EXPECT_EQ(h.status, SD_BLK_MAG_MISSING | (3u << SD_LOG_STATUS_OVF_SHIFT));
  EXPECT_EQ(h.lost_samples, 77u);
  EXPECT_EQ(h.fifo_overflows, 3);
  EXPECT_EQ(h.run_id, 0xDEADBEEFu);
  EXPECT_EQ(le32(block + 24), 0xDEADBEEFu) << "run_id at block offset 24";
  for (uint8_t i = 0; i < 6; ++i) {
    sd_log_record_t in = golden_record(i), out;
    ASSERT_EQ(sd_log_record_unpack(block, i, &out), SD_LOG_OK);
    EXPECT_EQ(0, memcmp(in.raw.accel_lsb, out.raw.accel_lsb, sizeof in.raw.accel_lsb));
    EXPECT_EQ(0, memcmp(in.raw.gyro_lsb, out.raw.gyro_lsb, sizeof in.raw.gyro_lsb));
    EXPECT_EQ(0, memcmp(in.raw.mag_lsb, out.raw.mag_lsb, sizeof in.raw.mag_lsb));
    EXPECT_EQ(in.raw.mag_fresh, out.raw.mag_fresh);
    EXPECT_EQ(in.temp_lsb, out.temp_lsb);
    EXPECT_EQ(in.baro_pa, out.baro_pa);
    EXPECT_EQ(in.baro_temp_c10, out.baro_temp_c10);
    EXPECT_EQ(in.flags | (in.raw.mag_fresh ? SD_REC_MAG_FRESH : 0), out.flags);
    EXPECT_EQ(0, memcmp(&in.fused, &out.fused, sizeof in.fused));
  }
  sd_log_record_t out;
  EXPECT_EQ(sd_log_record_unpack(block, 6, &out), SD_LOG_ERR_FIELD);  // past the count
  for (int i = SD_LOG_BLOCK_HEADER_SIZE + 6 * SD_LOG_RECORD_SIZE; i < SD_LOG_CRC_OFFSET; ++i)
    ASSERT_EQ(block[i], 0) << "unused record slots are zeroed";
}

TEST(LogBlock, FullBlockRefusesMoreRecords) {
  uint8_t block[SD_LOG_BLOCK_SIZE];
  sd_log_block_begin(block, 0, 0, 0, 1);
  sd_log_record_t r = golden_record(1);
  for (int i = 0; i < SD_LOG_RECORDS_PER_BLOCK; ++i) EXPECT_NE(sd_log_block_append(block, &r), 0);
  EXPECT_TRUE(sd_log_block_full(block));
  EXPECT_EQ(sd_log_block_append(block, &r), 0);
  EXPECT_EQ(sd_log_block_count(block), SD_LOG_RECORDS_PER_BLOCK);
}

TEST(LogBlock, CheckRejectsDamage) {
  uint8_t block[SD_LOG_BLOCK_SIZE];
  sd_log_block_begin(block, 1, 10, 40000, 1);
  sd_log_record_t r = golden_record(3);
  sd_log_block_append(block, &r);
  sd_log_block_finish(block, SD_LOG_BLOCK_DATA, 0, 0, 0);
  ASSERT_EQ(sd_log_block_check(block), SD_LOG_OK);
  EXPECT_EQ(le32(block + SD_LOG_CRC_OFFSET), sd_crc32(block, SD_LOG_CRC_OFFSET));
  for (int i = 0; i < SD_LOG_BLOCK_SIZE; i += 13) {
    uint8_t copy[SD_LOG_BLOCK_SIZE];
    memcpy(copy, block, sizeof copy);
    copy[i] ^= 0x10;
    EXPECT_NE(sd_log_block_check(copy), SD_LOG_OK) << "byte " << i;
  }
  uint8_t copy[SD_LOG_BLOCK_SIZE];
  memcpy(copy, block, sizeof copy);
  copy[16] = 11;  // record count out of range, CRC fixed up
  uint32_t c = sd_crc32(copy, SD_LOG_CRC_OFFSET);
  for (int i = 0; i < 4; ++i) copy[SD_LOG_CRC_OFFSET + i] = (uint8_t)(c >> (8 * i));
  EXPECT_EQ(sd_log_block_check(copy), SD_LOG_ERR_FIELD);
  memset(copy, 0xFF, sizeof copy);
  EXPECT_EQ(sd_log_block_check(copy), SD_LOG_ERR_MAGIC);
  EXPECT_EQ(sd_log_block_check(nullptr), SD_LOG_ERR_NULL);
}

TEST(LogHeader, BuildParseRoundTripAndVersionCheck) {
  sd_fusion_settings_t s = golden_settings();
  sd_log_header_info_t in = golden_info(&s);
  uint8_t block[SD_LOG_BLOCK_SIZE];
  ASSERT_EQ(sd_log_build_header(block, &in), SD_LOG_OK);
  EXPECT_EQ(le32(block + 196), 0u) << "built without an identity";
  ASSERT_EQ(sd_log_parse_header(block, &in, nullptr), SD_LOG_OK);  // valid before the seal too
  in = golden_info(&s);
  // the seal: CRC-32 of the block with run_id 0, XOR the entropy; the header CRC rewritten
  uint8_t plain[SD_LOG_BLOCK_SIZE];
  memcpy(plain, block, sizeof plain);
  plain[200] = (uint8_t)kGoldenBootCount;
  const uint32_t sealed = sd_log_header_seal(block, kGoldenBootCount, kGoldenEntropy);
  in.run_id = sealed;
  EXPECT_EQ(sealed, sd_crc32(plain, SD_LOG_CRC_OFFSET) ^ kGoldenEntropy);
  EXPECT_EQ(0, memcmp(block, SD_LOG_MAGIC_HEADER, 4));
  sd_log_header_info_t out;
  sd_fusion_settings_t s_out;
  ASSERT_EQ(sd_log_parse_header(block, &out, &s_out), SD_LOG_OK);
  EXPECT_EQ(0, memcmp(out.firmware_version, in.firmware_version, SD_LOG_FW_VERSION_LEN));
  EXPECT_EQ(out.run_number, 42u);
  EXPECT_EQ(out.run_id, sealed);
  EXPECT_NE(out.run_id, 0u);
  EXPECT_EQ(out.boot_count, 7u);
  EXPECT_EQ(le32(block + 196), sealed) << "run_id at header offset 196";
  EXPECT_EQ(le32(block + 200), 7u) << "boot_count at header offset 200";
  EXPECT_EQ(block[5], 2) << "format minor 2";
  for (int i = 194; i < 196; ++i) EXPECT_EQ(block[i], 0) << i;
  for (int i = 204; i < SD_LOG_CRC_OFFSET; ++i) ASSERT_EQ(block[i], 0) << i;
  EXPECT_EQ(out.start_mcu_time_us, in.start_mcu_time_us);
  EXPECT_EQ(out.gyro_lsb_per_kdps, 65500u);
  EXPECT_EQ(out.accel_lsb_per_g, 8192u);
  EXPECT_EQ(out.mag_lsb_per_gauss, 1090u);
  EXPECT_EQ(out.mpu_whoami, 0x70);
  EXPECT_EQ(0, memcmp(out.bmp180_calib, in.bmp180_calib, sizeof in.bmp180_calib));
  uint8_t a[SD_FUSION_SETTINGS_SIZE], b[SD_FUSION_SETTINGS_SIZE];
  sd_fusion_settings_pack(&s, a);
  sd_fusion_settings_pack(&s_out, b);
  EXPECT_EQ(0, memcmp(a, b, sizeof a));
  EXPECT_EQ(0, memcmp(block + 96, a, sizeof a)) << "settings blob at offset 96";

  block[4] = 2;  // unknown major version, CRC fixed up
  uint32_t c = sd_crc32(block, SD_LOG_CRC_OFFSET);
  for (int i = 0; i < 4; ++i) block[SD_LOG_CRC_OFFSET + i] = (uint8_t)(c >> (8 * i));
  EXPECT_EQ(sd_log_parse_header(block, &out, nullptr), SD_LOG_ERR_VERSION);
  block[100] ^= 1;
  EXPECT_EQ(sd_log_parse_header(block, &out, nullptr), SD_LOG_ERR_CRC);
  uint8_t data[SD_LOG_BLOCK_SIZE];
  sd_log_block_begin(data, 0, 0, 0, 0);
  sd_log_block_finish(data, SD_LOG_BLOCK_DATA, 0, 0, 0);
  EXPECT_EQ(sd_log_parse_header(data, &out, nullptr), SD_LOG_ERR_MAGIC);
  EXPECT_EQ(sd_log_block_check(data), SD_LOG_OK);  // an empty data block is valid
}

TEST(LogFlags, HmcOverflowOnEveryAxisAndSign) {
  sd_raw_sample_t raw;
  memset(&raw, 0, sizeof raw);
  EXPECT_EQ(sd_log_sample_flags(&raw, SD_MAG_HMC5883L), 0);
  raw.mag_fresh = 1;
  EXPECT_EQ(sd_log_sample_flags(&raw, SD_MAG_HMC5883L), SD_REC_MAG_FRESH);
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign = -1; sign <= 1; sign += 2) {
      memset(&raw, 0, sizeof raw);
      raw.mag_lsb[axis] = (int16_t)(sign * 4096);
      EXPECT_EQ(sd_log_sample_flags(&raw, SD_MAG_HMC5883L), SD_REC_MAG_OVERFLOW) << axis << " " << sign;
      EXPECT_FALSE(sd_log_sample_flags(&raw, SD_MAG_QMC5883L) & SD_REC_MAG_OVERFLOW);  // valid on the QMC
      raw.mag_lsb[axis] = (int16_t)(sign * 2047);                                      // ADC range edge
      EXPECT_EQ(sd_log_sample_flags(&raw, SD_MAG_HMC5883L), 0) << axis << " " << sign;
    }
  }
}

// The chip reading -4096 (HMC5883L overflow) on each chip axis, through the board flip:
// flagged on every axis (-4096 on x, +4096 on y/z).
TEST(LogFlags, HmcOverflowSurvivesTheAxisFlip) {
  for (int axis = 0; axis < 3; ++axis) {
    sd_raw_sample_t raw;
    memset(&raw, 0, sizeof raw);
    raw.mag_lsb[axis] = -4096;
    EXPECT_EQ(sd_log_chip_to_body(raw.mag_lsb), 0);
    EXPECT_EQ(raw.mag_lsb[axis], axis ? 4096 : -4096);
    EXPECT_EQ(sd_log_sample_flags(&raw, SD_MAG_HMC5883L), SD_REC_MAG_OVERFLOW) << axis;
  }
}

// Saturation is the chip value at a rail, judged before the flip: every axis, both signs,
// and the one LSB inside each rail is not saturation. The range code does not change the
// rails (16-bit two's complement at every FS_SEL / AFS_SEL), so every range gives the same.
TEST(LogFlags, SaturationOnTheChipValueEveryAxisBothSigns) {
  const int16_t rails[2] = {-32768, 32767};
  const int16_t inside[2] = {-32767, 32766};
  for (int range = 0; range < 4; ++range) {
    for (int axis = 0; axis < 3; ++axis) {
      for (int sgn = 0; sgn < 2; ++sgn) {
        int16_t v[3] = {100, -200, 300};
        v[axis] = rails[sgn];
        EXPECT_EQ(sd_log_chip_to_body(v), 1)
            << "range " << range << " axis " << axis << " rail " << rails[sgn];
        // the flip: x kept, y/z negated with saturation (-32768 -> +32767, +32767 -> -32767)
        const int16_t want =
            axis == 0 ? rails[sgn] : (rails[sgn] == -32768 ? (int16_t)32767 : (int16_t)-32767);
        EXPECT_EQ(v[axis], want);
        int16_t w[3] = {0, 0, 0};
        w[axis] = inside[sgn];
        EXPECT_EQ(sd_log_chip_to_body(w), 0) << "range " << range << " axis " << axis << " " << inside[sgn];
        EXPECT_EQ(w[axis], axis ? (int16_t)-inside[sgn] : inside[sgn]);
      }
    }
  }
  int16_t z[3] = {0, 0, 0};
  EXPECT_EQ(sd_log_chip_to_body(z), 0);
  EXPECT_EQ(z[0] | z[1] | z[2], 0);
}

TEST(LogRunId, DistinctPerBootRunAndStartTimeNeverZero) {
  sd_fusion_settings_t s = golden_settings();
  sd_log_header_info_t h = golden_info(&s);
  uint8_t block[SD_LOG_BLOCK_SIZE];
  std::vector<uint32_t> ids;
  // one boot, one run number (serial runs), 5000 start times; then other boots, run
  // numbers and entropy: all distinct, none 0, every sealed block valid
  for (uint32_t t = 0; t < 5000; ++t) {
    h.start_mcu_time_us = 250000u + 977u * t;
    sd_log_build_header(block, &h);
    ids.push_back(sd_log_header_seal(block, 5, 0xABCDu));
    ASSERT_EQ(sd_log_parse_header(block, &h, nullptr), SD_LOG_OK);
    h = golden_info(&s);
  }
  for (uint32_t k = 0; k < 300; ++k) {
    sd_log_build_header(block, &h);
    ids.push_back(sd_log_header_seal(block, 6 + k, 0xABCDu));  // other boots
    h.run_number = 1000 + k;
    sd_log_build_header(block, &h);
    ids.push_back(sd_log_header_seal(block, 5, 0xABCDu));  // other run numbers
    h = golden_info(&s);
    sd_log_build_header(block, &h);
    ids.push_back(sd_log_header_seal(block, 5, 0x10000u + k));  // erased EEPROM: entropy
  }
  std::vector<uint32_t> sorted = ids;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::unique(sorted.begin(), sorted.end()), sorted.end());
  for (uint32_t id : ids) ASSERT_NE(id, 0u);
  // a seal that would be 0 becomes 1: entropy = the plain CRC
  sd_log_build_header(block, &h);
  uint8_t plain[SD_LOG_BLOCK_SIZE];
  memcpy(plain, block, sizeof plain);
  plain[200] = 9;
  EXPECT_EQ(sd_log_header_seal(block, 9, sd_crc32(plain, SD_LOG_CRC_OFFSET)), 1u);
  EXPECT_EQ(le32(block + 196), 1u);
}

// The frozen format 1.1 golden file still validates block by block (its layout is the
// same; only the meaning of data block bytes 18..27 changed).
TEST(LogGolden, Format11FileStillValidates) {
  std::vector<uint8_t> bin = read_file(data_dir() + "golden_v1.bin");
  ASSERT_FALSE(bin.empty());
  sd_log_header_info_t h;
  ASSERT_EQ(sd_log_parse_header(bin.data(), &h, nullptr), SD_LOG_OK);
  EXPECT_EQ(h.run_id, 0u);  // minor 1: no identity
  for (size_t o = SD_LOG_BLOCK_SIZE; o + SD_LOG_BLOCK_SIZE <= bin.size(); o += SD_LOG_BLOCK_SIZE)
    EXPECT_EQ(sd_log_block_check(&bin[o]), SD_LOG_OK);
}

TEST(LogGolden, CheckedInFilesMatchTheBuilderByteForByte) {
  Golden g = make_golden();
  std::string dir = data_dir();
  if (getenv("SD_GOLDEN_REGEN")) {
    FILE *f = fopen((dir + "golden_v12.bin").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    fwrite(g.bytes.data(), 1, g.bytes.size(), f);
    fclose(f);
  }
  std::vector<uint8_t> bin = read_file(dir + "golden_v12.bin");
  ASSERT_FALSE(bin.empty()) << "missing " << dir << "golden_v12.bin (SD_GOLDEN_REGEN=1 writes it)";
  EXPECT_EQ(bin, g.bytes) << "the block builder no longer produces tests/data/golden_v12.bin";
  // Every block of the golden file validates.
  for (size_t o = SD_LOG_BLOCK_SIZE; o + SD_LOG_BLOCK_SIZE <= bin.size(); o += SD_LOG_BLOCK_SIZE)
    EXPECT_EQ(sd_log_block_check(&bin[o]), SD_LOG_OK);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
