// BMP180 arithmetic (sd_bmp180): the datasheet's worked example, the integer algorithm
// against its double reference, blank calibration words.
#include <gtest/gtest.h>
#include <math.h>
#include <stdint.h>
#include "sd_bmp180.h"

namespace {

// Datasheet BST-BMP180-DS000-09 §3.5 worked example.
static const uint8_t kDatasheetCalib[22] = {0x01, 0x98,   // AC1 408
                                            0xFF, 0xB8,   // AC2 -72
                                            0xC7, 0xD1,   // AC3 -14383
                                            0x7F, 0xE5,   // AC4 32741
                                            0x7F, 0xF5,   // AC5 32757
                                            0x5A, 0x71,   // AC6 23153
                                            0x18, 0x2E,   // B1 6190
                                            0x00, 0x04,   // B2 4
                                            0x80, 0x00,   // MB -32768
                                            0xDD, 0xF9,   // MC -8711
                                            0x0B, 0x34};  // MD 2868

TEST(Bmp180, DatasheetWorkedExample) {
  sd_bmp180_calib_t c;
  ASSERT_EQ(sd_bmp180_parse_calib(&c, kDatasheetCalib), 0);
  EXPECT_EQ(c.ac1, 408);
  EXPECT_EQ(c.ac3, -14383);
  EXPECT_EQ(c.ac4, 32741u);
  EXPECT_EQ(c.mc, -8711);
  int16_t t = 0;
  int32_t p = 0;
  sd_bmp180_compensate(&c, 27898, 23843, 0, &t, &p);
  EXPECT_EQ(t, 150);    // 15.0 degC
  EXPECT_EQ(p, 69964);  // Pa
}

TEST(Bmp180, IntegerMatchesReferenceWithinBound) {
  sd_bmp180_calib_t c;
  ASSERT_EQ(sd_bmp180_parse_calib(&c, kDatasheetCalib), 0);
  // physically meaningful inputs for this calibration: about -10..+60 degC and
  // 30..110 kPa (outside, the formulas approach their pole at X1 + MD = 0)
  double max_dp = 0, max_dt = 0;
  int checked = 0;
  for (uint8_t oss = 0; oss < 4; oss++) {
    for (int32_t ut = 25000; ut <= 36000; ut += 500) {
      for (int32_t up0 = 8000; up0 <= 40000; up0 += 700) {
        const int32_t up = up0 << oss;
        int16_t t;
        int32_t p;
        double tr, pr;
        sd_bmp180_compensate(&c, ut, up, oss, &t, &p);
        sd_bmp180_compensate_ref(&c, ut, up, oss, &tr, &pr);
        if (pr < 30000.0 || pr > 110000.0 || tr < -10.0 || tr > 60.0) continue;
        checked++;
        max_dt = std::max(max_dt, std::fabs(t / 10.0 - tr));
        max_dp = std::max(max_dp, std::fabs((double)p - pr));
      }
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_LE(max_dt, 0.1);  // 0.1 degC: one LSB of the integer output
  EXPECT_LE(max_dp, 8.0);  // Pa: truncations of the datasheet integer algorithm
}

TEST(Bmp180, RejectsBlankCalibration) {
  uint8_t raw[22];
  for (auto &b : raw) b = 0xFF;
  sd_bmp180_calib_t c;
  EXPECT_EQ(sd_bmp180_parse_calib(&c, raw), -1);
  for (auto &b : raw) b = 0x00;
  EXPECT_EQ(sd_bmp180_parse_calib(&c, raw), -1);
}

}  // namespace

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
