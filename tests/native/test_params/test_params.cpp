// sd_params: EEPROM image round trip, blank/corrupt/foreign images give defaults + a
// status, invalid values are refused on save and on load.
#include <gtest/gtest.h>
#include <stdint.h>
#include <string.h>
#include <random>
#include "sd_crc.h"
#include "sd_log.h"
#include "sd_params.h"

namespace {
bool same(const sd_params_t &a, const sd_params_t &b) {
  uint8_t ia[SD_PARAMS_IMAGE_SIZE], ib[SD_PARAMS_IMAGE_SIZE];
  if (sd_params_save(&a, ia) || sd_params_save(&b, ib)) return false;
  return memcmp(ia, ib, sizeof ia) == 0;
}
void fix_crc(uint8_t *img) {
  uint32_t c = sd_crc32(img, SD_PARAMS_IMAGE_SIZE - 4);
  for (int i = 0; i < 4; ++i) img[SD_PARAMS_IMAGE_SIZE - 4 + i] = (uint8_t)(c >> (8 * i));
}
sd_params_t custom() {
  sd_params_t p;
  sd_params_default(&p);
  p.fusion.sample_rate_hz = 500;
  p.fusion.cf_alpha_q16 = 64225;
  p.fusion.gyro_bias_lsb[1] = -37;
  p.fusion.mag_hard_iron_lsb[2] = 123;
  p.fusion.declination_bam16 = -3546;
  p.fw.backend = SD_BACKEND_BOTH;
  p.fw.autostart_s = 30;
  p.fw.sd_cs_pin = 9;
  p.fw.serial_baud = 1000000;
  p.fw.max_duration_s = 0x1234;
  return p;
}
}  // namespace

TEST(Params, DefaultsAreValidAndThePapersValues) {
  sd_params_t p;
  sd_params_default(&p);
  EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_OK);
  EXPECT_EQ(p.fusion.sample_rate_hz, 250);
  EXPECT_EQ(p.fusion.cf_alpha_q16, 62259);  // 0.95
  EXPECT_EQ(p.fusion.kf_r_udeg2, 30000u);   // 0.03
  EXPECT_EQ(p.fusion.movmean_taps, 10);
  EXPECT_EQ(p.fw.sd_cs_pin, 10);
  EXPECT_EQ(p.fw.backend, SD_BACKEND_SD);
}

TEST(Params, SaveLoadRoundTrip) {
  sd_params_t p = custom(), q;
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  EXPECT_EQ(0, memcmp(img, SD_PARAMS_MAGIC, 4));
  ASSERT_EQ(sd_params_load(&q, img), SD_PARAMS_OK);
  EXPECT_TRUE(same(p, q));
  EXPECT_EQ(q.fw.serial_baud, 1000000u);
  EXPECT_EQ(q.fusion.gyro_bias_lsb[1], -37);
}

TEST(Params, ImageLayoutIsTheDocumentedOne) {
  // docs/commands.md §4, byte by byte (little-endian), for a non-default parameter set
  sd_params_t p = custom();
  p.fw.stream = 1;
  p.fw.dlpf_cfg = 5;
  uint8_t img[SD_PARAMS_IMAGE_SIZE], blob[SD_FUSION_SETTINGS_SIZE];
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  const uint8_t head[8] = {'S', 'D', 'P', 'M', SD_PARAMS_VERSION, 0, SD_PARAMS_IMAGE_SIZE, 0};
  EXPECT_EQ(0, memcmp(img, head, 8));
  sd_fusion_settings_pack(&p.fusion, blob);
  EXPECT_EQ(0, memcmp(img + 8, blob, SD_FUSION_SETTINGS_SIZE));
  const uint8_t fw[20] = {SD_BACKEND_BOTH,
                          1,
                          30,
                          0,
                          9,
                          5,
                          0x34,
                          0x12,
                          0x40,
                          0x42,
                          0x0F,
                          0x00,  // 1000000 baud
                          0,
                          0,
                          0,
                          0,
                          0,
                          0,
                          0,
                          0};
  EXPECT_EQ(0, memcmp(img + 104, fw, sizeof fw));
  const uint32_t crc = sd_crc32(img, SD_PARAMS_IMAGE_SIZE - 4);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(img[124 + i], (uint8_t)(crc >> (8 * i))) << i;
}

TEST(Params, ReservedHeaderByteIsIgnoredOnLoad) {
  // byte 5 is reserved: written 0, not checked (an image of a later minor revision loads)
  sd_params_t p = custom(), q;
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  img[5] = 0x5A;
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_OK);
  EXPECT_TRUE(same(p, q));
  img[6] = 64;  // another image size: another version
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_VERSION);
}

TEST(Params, Version1ImagesLoadWithMaxDurationOff) {
  // version 1 had bytes 110..111 reserved (written 0): it loads, max_duration_s = 0, and
  // the next save writes version 2 with everything else kept
  sd_params_t p = custom(), q;
  p.fw.max_duration_s = 0;
  uint8_t img[SD_PARAMS_IMAGE_SIZE], again[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  EXPECT_EQ(img[4], SD_PARAMS_VERSION);
  img[4] = 1;
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_OK);
  EXPECT_TRUE(same(p, q));
  EXPECT_EQ(q.fw.max_duration_s, 0);
  ASSERT_EQ(sd_params_save(&q, again), SD_PARAMS_OK);
  EXPECT_EQ(again[4], 2);
  img[4] = 0;  // versions other than 1 and 2: defaults
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_VERSION);
}

TEST(Params, BlankEepromGivesDefaults) {
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  memset(img, 0xFF, sizeof img);
  sd_params_t p = custom(), d;
  sd_params_default(&d);
  EXPECT_EQ(sd_params_load(&p, img), SD_PARAMS_BLANK);
  EXPECT_TRUE(same(p, d));
  EXPECT_EQ(sd_params_load(&p, nullptr), SD_PARAMS_BLANK);
}

TEST(Params, ForeignVersionAndCorruptImagesGiveDefaultsWithAStatus) {
  sd_params_t p = custom(), q, d;
  sd_params_default(&d);
  uint8_t good[SD_PARAMS_IMAGE_SIZE], img[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&p, good), SD_PARAMS_OK);

  memset(img, 0, sizeof img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_MAGIC);
  EXPECT_TRUE(same(q, d));

  memcpy(img, good, sizeof img);
  img[4] = SD_PARAMS_VERSION + 1;
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_VERSION);
  EXPECT_TRUE(same(q, d));

  for (int i = 8; i < SD_PARAMS_IMAGE_SIZE; ++i) {  // every single-byte corruption past the version
    memcpy(img, good, sizeof img);
    img[i] ^= 0x04;
    EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_CRC) << i;
    EXPECT_TRUE(same(q, d));
  }

  memcpy(img, good, sizeof img);  // torn write: tail still erased
  memset(img + 60, 0xFF, SD_PARAMS_IMAGE_SIZE - 60);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_BAD_CRC);
}

TEST(Params, InvalidValuesWithAGoodCrcAreRejected) {
  sd_params_t p = custom(), q, d;
  sd_params_default(&d);
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  img[104] = 7;  // backend
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_INVALID);
  EXPECT_TRUE(same(q, d));
  ASSERT_EQ(sd_params_save(&p, img), SD_PARAMS_OK);
  img[8 + 6] = 0;  // movmean taps = 0 inside the blob
  fix_crc(img);
  EXPECT_EQ(sd_params_load(&q, img), SD_PARAMS_INVALID);
}

TEST(Params, SaveRefusesInvalidParamsAndLeavesImageUntouched) {
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  memset(img, 0xAB, sizeof img);
  sd_params_t p;
  const struct {
    void (*mutate)(sd_params_t *);
  } cases[] = {
      {[](sd_params_t *q) { q->fusion.sample_rate_hz = 333; }},
      {[](sd_params_t *q) { q->fusion.gyro_range = 4; }},
      {[](sd_params_t *q) { q->fusion.movmean_taps = SD_MOVMEAN_MAX_TAPS + 1; }},
      {[](sd_params_t *q) { q->fusion.kf_r_udeg2 = 0; }},
      {[](sd_params_t *q) { q->fw.sd_cs_pin = 13; }},
      {[](sd_params_t *q) { q->fw.serial_baud = 9600; }},
      {[](sd_params_t *q) { q->fw.dlpf_cfg = 0; }},
      {[](sd_params_t *q) { q->fw.autostart_s = 3601; }},
      {[](sd_params_t *q) { q->fw.stream = 2; }},
  };
  for (const auto &c : cases) {
    sd_params_default(&p);
    c.mutate(&p);
    EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_INVALID);
    EXPECT_EQ(sd_params_save(&p, img), SD_PARAMS_INVALID);
    for (uint8_t b : img) ASSERT_EQ(b, 0xAB);
  }
}

TEST(Params, PresetsChangeFiltersButKeepCalibrationAndFirmwareSettings) {
  sd_params_t p = custom();
  sd_params_preset_recommended(&p);
  EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_OK);
  EXPECT_EQ(p.fusion.gyro_bias_lsb[1], -37);
  EXPECT_EQ(p.fusion.mag_hard_iron_lsb[2], 123);
  EXPECT_EQ(p.fusion.declination_bam16, -3546);  // site property, not a filter choice
  EXPECT_EQ(p.fw.autostart_s, 30);
  sd_params_preset_paper(&p);
  EXPECT_EQ(p.fusion.sample_rate_hz, 250);
  EXPECT_EQ(p.fusion.cf_alpha_q16, 62259);
  EXPECT_EQ(p.fusion.movmean_taps, 10);
  EXPECT_EQ(p.fusion.gyro_bias_lsb[1], -37);
}

TEST(Params, PresetResetsEveryFilterSettingAndKeepsEveryBoardSetting) {
  sd_params_t p, d;
  sd_params_default(&d);
  sd_params_default(&p);
  // filter settings away from the defaults ...
  p.fusion.sample_rate_hz = 500;
  p.fusion.gyro_range = 3;
  p.fusion.accel_range = 2;
  p.fusion.mag_gain = 1;
  p.fusion.movmean_taps = 3;
  p.fusion.cf_alpha_q16 = 1000;
  p.fusion.kf_r_udeg2 = 7;
  p.fusion.kf_q_angle_udeg2_per_s = 8;
  p.fusion.kf_q_bias_udps2_per_s = 9;
  p.fusion.qf.enabled = !d.fusion.qf.enabled;
  // ... and board / site settings
  p.fusion.mag_kind = SD_MAG_QMC5883L;
  p.fusion.flags = SD_FUSION_FLAG_SOFT_IRON;
  p.fusion.declination_bam16 = -3546;
  for (int i = 0; i < 3; ++i) {
    p.fusion.gyro_bias_lsb[i] = (int16_t)(10 + i);
    p.fusion.accel_offset_lsb[i] = (int16_t)(20 + i);
    p.fusion.mag_hard_iron_lsb[i] = (int16_t)(30 + i);
  }
  for (int i = 0; i < 9; ++i) p.fusion.mag_soft_iron_q14[i] = (int16_t)(100 * i - 400);
  p.fw.autostart_s = 0;
  sd_params_t kept = p;
  sd_params_preset_paper(&p);
  sd_fusion_settings_t want = d.fusion;  // the defaults with the board settings
  want.mag_kind = kept.fusion.mag_kind;
  want.flags = kept.fusion.flags;
  want.declination_bam16 = kept.fusion.declination_bam16;
  memcpy(want.gyro_bias_lsb, kept.fusion.gyro_bias_lsb, sizeof want.gyro_bias_lsb);
  memcpy(want.accel_offset_lsb, kept.fusion.accel_offset_lsb, sizeof want.accel_offset_lsb);
  memcpy(want.mag_hard_iron_lsb, kept.fusion.mag_hard_iron_lsb, sizeof want.mag_hard_iron_lsb);
  memcpy(want.mag_soft_iron_q14, kept.fusion.mag_soft_iron_q14, sizeof want.mag_soft_iron_q14);
  uint8_t a[SD_FUSION_SETTINGS_SIZE], b[SD_FUSION_SETTINGS_SIZE];
  sd_fusion_settings_pack(&p.fusion, a);
  sd_fusion_settings_pack(&want, b);
  EXPECT_EQ(0, memcmp(a, b, sizeof a));
  EXPECT_EQ(p.fw.autostart_s, 0);
  EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_OK);
  sd_params_preset_recommended(&p);
  // the riser case (docs/tuning.md): alpha 0.998, R 1 deg^2, Q_angle 0.0003 dt
  want.cf_alpha_q16 = 65405;
  want.kf_r_udeg2 = 1000000;
  want.kf_q_angle_udeg2_per_s = 300;
  sd_fusion_settings_pack(&p.fusion, a);
  sd_fusion_settings_pack(&want, b);
  EXPECT_EQ(0, memcmp(a, b, sizeof a));
}

TEST(Params, RandomImagesNeverLoadInvalidParams) {
  std::mt19937 rng(5);
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  for (int n = 0; n < 2000; ++n) {
    for (auto &b : img) b = (uint8_t)rng();
    if (n % 2) {
      memcpy(img, SD_PARAMS_MAGIC, 4);
      img[4] = 1;
      img[6] = SD_PARAMS_IMAGE_SIZE;
      img[7] = 0;
      fix_crc(img);
    }
    sd_params_t p;
    int st = sd_params_load(&p, img);
    EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_OK) << "status " << st;
  }
}

TEST(Params, PinRateAndBaudRules) {
  EXPECT_TRUE(sd_params_rate_ok(250));
  EXPECT_TRUE(sd_params_rate_ok(1000));
  EXPECT_FALSE(sd_params_rate_ok(300));  // 1 kHz / 300 is not an integer
  EXPECT_FALSE(sd_params_rate_ok(0));
  EXPECT_TRUE(sd_params_cs_pin_ok(10));
  EXPECT_FALSE(sd_params_cs_pin_ok(13));  // SPI SCK
  EXPECT_FALSE(sd_params_cs_pin_ok(2));   // MPU INT
  EXPECT_TRUE(sd_params_baud_ok(500000));
  EXPECT_FALSE(sd_params_baud_ok(9600));  // too slow for 250 Hz blocks
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
