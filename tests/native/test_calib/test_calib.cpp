// Sensor calibration and scaling (sd_calib): integer unit conversions against the double
// reference, saturation, static calibration (the scale table itself: test_sensor).
#include <gtest/gtest.h>
#include <math.h>
#include <string.h>
#include <random>
#include "sd_calib.h"
#include "sd_fusion.h"
#include "sd_movmean.h"

TEST(Calib, UnitConversionsMatchReference) {
  for (int lsb = -32768; lsb < 32768; lsb += 13) {
    for (int r = 0; r < 4; ++r) {
      EXPECT_NEAR(sd_gyro_mdps((int16_t)lsb, (uint8_t)r), sd_gyro_dps_ref(lsb, (uint8_t)r) * 1000.0,
                  0.5 + fabs(sd_gyro_dps_ref(lsb, (uint8_t)r)) * 1000.0 * 1e-6);
      EXPECT_NEAR(sd_accel_mg((int16_t)lsb, (uint8_t)r),
                  std::max(-32768.0, std::min(32767.0, sd_accel_g_ref(lsb, (uint8_t)r) * 1000.0)), 0.5);
    }
    for (int g = 0; g < 8; ++g)
      EXPECT_NEAR(sd_mag_ugauss((int16_t)lsb, SD_MAG_HMC5883L, (uint8_t)g),
                  sd_mag_gauss_ref(lsb, SD_MAG_HMC5883L, (uint8_t)g) * 1e6, 0.5);
    EXPECT_NEAR(sd_mag_ugauss((int16_t)lsb, SD_MAG_QMC5883L, 1),
                sd_mag_gauss_ref(lsb, SD_MAG_QMC5883L, 1) * 1e6, 0.5);
  }
  EXPECT_EQ(sd_accel_mg(16384, SD_ACCEL_2G), 1000);
  EXPECT_EQ(sd_accel_mg(2048, SD_ACCEL_16G), 1000);
  EXPECT_EQ(sd_gyro_mdps(131, SD_GYRO_250DPS), 1000);
  EXPECT_EQ(sd_mag_ugauss(1370, SD_MAG_HMC5883L, 0), 1000000);
  EXPECT_EQ(sd_mag_ugauss(-4096, SD_MAG_HMC5883L, 7), -17808696);  // -4096/230 G
}

TEST(Calib, OffsetsSaturate) {
  int16_t raw[3] = {32767, -32768, 100}, off[3] = {-10, 10, 100}, out[3];
  sd_calib_offset3(raw, off, out);
  EXPECT_EQ(out[0], 32767);
  EXPECT_EQ(out[1], -32768);
  EXPECT_EQ(out[2], 0);
  std::mt19937 rng(7);
  for (int i = 0; i < 100000; ++i) {
    int16_t a[3], o[3], r[3];
    for (int k = 0; k < 3; ++k) {
      a[k] = (int16_t)rng();
      o[k] = (int16_t)rng();
    }
    sd_calib_offset3(a, o, r);
    for (int k = 0; k < 3; ++k) ASSERT_EQ(r[k], std::max(-32768, std::min(32767, (int)a[k] - o[k])));
  }
}

TEST(Calib, HardIronFromMinMax) {  // eq. 10
  int16_t mn[3] = {-300, -1, -32768}, mx[3] = {500, 2, 32767}, out[3];
  sd_hard_iron_from_minmax(mn, mx, out);
  EXPECT_EQ(out[0], 100);
  EXPECT_EQ(out[1], 1);  // 0.5 rounds up
  EXPECT_EQ(out[2], 0);  // -0.5 rounds up
}

TEST(Calib, SoftIronMatchesReferenceAndSaturates) {
  std::mt19937 rng(11);
  for (int i = 0; i < 50000; ++i) {
    int16_t m[3], s[9], out[3];
    double md[3], sdd[9], ref[3];
    for (int k = 0; k < 3; ++k) {
      m[k] = (int16_t)(rng() % 8192) - 4096;
      md[k] = m[k];
    }
    for (int k = 0; k < 9; ++k) {
      s[k] = (int16_t)((rng() % 16384) - 8192 + (k % 4 == 0 ? 16384 : 0));
      sdd[k] = s[k] / 16384.0;
    }
    sd_calib_soft_iron(m, s, out);
    sd_calib_soft_iron_ref(md, sdd, ref);
    for (int k = 0; k < 3; ++k)
      ASSERT_NEAR(out[k], std::max(-32768.0, std::min(32767.0, ref[k])), 0.5 + 1e-9);
  }
  int16_t big[3] = {32767, 32767, 32767}, s2[9] = {32767, 32767, 32767, -32768, -32768, -32768, 0, 0, 0},
          o2[3];
  sd_calib_soft_iron(big, s2, o2);
  EXPECT_EQ(o2[0], 32767);
  EXPECT_EQ(o2[1], -32768);
  EXPECT_EQ(o2[2], 0);
  int16_t eye[9] = {16384, 0, 0, 0, 16384, 0, 0, 0, 16384}, v[3] = {-123, 456, -32768};
  sd_calib_soft_iron(v, eye, o2);
  EXPECT_EQ(o2[0], -123);
  EXPECT_EQ(o2[1], 456);
  EXPECT_EQ(o2[2], -32768);
}

TEST(Calib, GyroIncrementScaleEveryRangeRateTaps) {
  // delta_bam32 per summed LSB = 2^32 / (360 * lsb_per_dps * fs * taps), rel. error <= 2^-16
  double worst = 0;
  const uint16_t rates[] = {50, 100, 200, 250, 500, 1000, 333};
  for (int r = 0; r < 4; ++r)
    for (uint16_t fs : rates)
      for (int taps = 1; taps <= 16; ++taps) {
        uint16_t mant;
        uint8_t pre;
        ASSERT_EQ(sd_gyro_delta_scale((uint8_t)r, fs, (uint8_t)taps, &mant, &pre), 0);
        double k = 4294967296.0 / (360.0 * sd_gyro_lsb_per_dps_x10((uint8_t)r) / 10.0 * fs * taps);
        double got = mant * pow(2.0, pre - 16);
        worst = std::max(worst, fabs(got / k - 1));
        // extreme sums stay exact (no overflow of sum << pre)
        int32_t extreme = 32767 * taps;
        double want = extreme * got;
        ASSERT_NEAR(sd_gyro_delta_bam32(extreme, mant, pre), want, 1.0);
        ASSERT_NEAR(sd_gyro_delta_bam32(-extreme - taps, mant, pre), -(extreme + taps) * got, 1.0);
      }
  printf("[bound] gyro increment scale: max relative error %.3g (2^-16 = %.3g)\n", worst, pow(2.0, -16));
  EXPECT_LE(worst, pow(2.0, -16));
  uint16_t m;
  uint8_t p;
  EXPECT_EQ(sd_gyro_delta_scale(0, 49, 10, &m, &p), -1);
  EXPECT_EQ(sd_gyro_delta_scale(0, 1001, 10, &m, &p), -1);
  EXPECT_EQ(sd_gyro_delta_scale(4, 250, 10, &m, &p), -1);
  EXPECT_EQ(sd_gyro_delta_scale(0, 250, 0, &m, &p), -1);
  EXPECT_EQ(sd_gyro_delta_scale(0, 250, 17, &m, &p), -1);
}

TEST(StaticCal, GravityRemovedOnTheDownAxisOnly) {
  // 1000 samples: gyro bias (5, -3, 1), accel at rest z up with offsets (40, -25, 16384+30)
  const uint32_t n = 1000;
  const int32_t sum[6] = {40 * 1000, -25 * 1000, (16384 + 30) * 1000, 5 * 1000, -3 * 1000, 1000 + 400};
  int16_t bias[3], off[3];
  sd_calib_static(sum, n, 16384, bias, off);
  EXPECT_EQ(bias[0], 5);
  EXPECT_EQ(bias[1], -3);
  EXPECT_EQ(bias[2], 1);  // 1.4 rounds to 1
  EXPECT_EQ(off[0], 40);
  EXPECT_EQ(off[1], -25);
  EXPECT_EQ(off[2], 30);
  // upside down on the x axis: -1 g on x
  const int32_t sum2[6] = {(-16384 - 12) * 1000, 7 * 1000, -9 * 1000, 0, 0, 0};
  sd_calib_static(sum2, n, 16384, bias, off);
  EXPECT_EQ(off[0], -12);
  EXPECT_EQ(off[1], 7);
  EXPECT_EQ(off[2], -9);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// HMC5883L overflow: -4096 on the chip, so -4096 on body x and +4096 on body y/z after the
// GY-87 flip; every axis, both signs, every gain, is the overflow code (the 12-bit ADC
// reads -2048..2047), and only for the HMC5883L.
TEST(Calib, HmcOverflowEveryAxisBothSignsEveryGain) {
  for (int gain = 0; gain < 8; ++gain) {
    for (int axis = 0; axis < 3; ++axis) {
      for (int sign = -1; sign <= 1; sign += 2) {
        int16_t m[3] = {120, -340, 560};
        m[axis] = (int16_t)(4096 * sign);
        EXPECT_EQ(sd_mag_overflow3(m, SD_MAG_HMC5883L), 1) << gain << " " << axis << " " << sign;
        EXPECT_EQ(sd_mag_overflow3(m, SD_MAG_QMC5883L), 0);
        EXPECT_EQ(sd_mag_overflow3(m, SD_MAG_NONE), 0);
        m[axis] = (int16_t)(2047 * sign);
        EXPECT_EQ(sd_mag_overflow3(m, SD_MAG_HMC5883L), 0);
        m[axis] = (int16_t)(4095 * sign);
        EXPECT_EQ(sd_mag_overflow3(m, SD_MAG_HMC5883L), 0);
      }
    }
  }
}

// The fusion input (sd_fusion.cpp calibrate) drops an overflowed magnetometer reading on
// every axis and sign: the step's output equals that of the same sample marked not fresh.
// With a 0 deg declination and a level sensor the heading is the magnetometer's alone.
TEST(Calib, FusionNeverUsesAnOverflowedReading) {
  for (int gain = 0; gain < 8; ++gain) {
    for (int axis = 0; axis < 3; ++axis) {
      for (int sign = -1; sign <= 1; sign += 2) {
        sd_fusion_settings_t s;
        sd_fusion_settings_default(&s);
        s.mag_kind = SD_MAG_HMC5883L;
        s.mag_gain = (uint8_t)gain;
        sd_fusion_t a, b;
        sd_fusion_init(&a, &s);
        sd_fusion_init(&b, &s);
        sd_raw_sample_t in;
        memset(&in, 0, sizeof in);
        in.accel_lsb[2] = 16384;  // level, 1 g down
        in.mag_lsb[0] = 300;
        in.mag_lsb[1] = -200;
        in.mag_lsb[2] = 400;
        in.mag_fresh = 1;
        sd_fused_t oa, ob;
        for (int k = 0; k < 50; ++k) {  // both settle on the same valid field
          sd_fusion_step(&a, &in, &oa);
          sd_fusion_step(&b, &in, &ob);
        }
        sd_raw_sample_t bad = in, stale = in;
        bad.mag_lsb[axis] = (int16_t)(4096 * sign);
        stale.mag_fresh = 0;
        for (int k = 0; k < 50; ++k) {
          sd_fusion_step(&a, &bad, &oa);
          sd_fusion_step(&b, &stale, &ob);
          ASSERT_EQ(0, memcmp(&oa, &ob, sizeof oa))
              << "gain " << gain << " axis " << axis << " sign " << sign;
        }
      }
    }
  }
}
