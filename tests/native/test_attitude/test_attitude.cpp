// Attitude from sensors (eqs. 4-5, 7-9, 11-12): analytic cases, and fixed point against
// the double reference over random orientations across the full range.
#include <gtest/gtest.h>
#include <math.h>
#include <stdio.h>
#include <random>
#include "../test_fusion/sd_test_sim.h"
#include "sd_attitude.h"
#include "sd_fixed.h"

using sdtest::wrapdiff;
static double deg(int32_t b) { return sd_bam32_to_deg_ref(b); }

// specific force (scaled by `g_lsb`) of a body at roll/pitch
static void force(double roll, double pitch, double g_lsb, int32_t f[3], double fd[3]) {
  double r[9];
  sd_euler_to_dcm_ref(roll, pitch, 0, r);
  for (int i = 0; i < 3; ++i) {
    fd[i] = -r[6 + i] * g_lsb;
    f[i] = (int32_t)llround(fd[i]);
    fd[i] = f[i];
  }
}

TEST(Attitude, AccelTiltAnalytic) {
  sd_tilt_t t;
  int32_t level[3] = {0, 0, -16384};
  sd_accel_tilt(level, &t);
  EXPECT_EQ(t.roll_bam32, 0);
  EXPECT_NEAR(deg(t.pitch_bam32), 0, 1e-6);
  int32_t nose_up[3] = {16384, 0, 0};  // pitch +90: x forward points up
  sd_accel_tilt(nose_up, &t);
  EXPECT_NEAR(deg(t.pitch_bam32), 90, 0.002);
  int32_t right_down[3] = {0, -16384, 0};  // roll +90: right wing down
  sd_accel_tilt(right_down, &t);
  EXPECT_NEAR(deg(t.roll_bam32), 90, 0.002);
  int32_t upside_down[3] = {0, 0, 16384};
  sd_accel_tilt(upside_down, &t);
  EXPECT_NEAR(fabs(deg(t.roll_bam32)), 180, 0.002);
  int32_t zero[3] = {0, 0, 0};  // free fall / no data: defined, no crash
  sd_accel_tilt(zero, &t);
  EXPECT_EQ(t.roll_bam32, 0);
  EXPECT_EQ(t.pitch_bam32, 0);
}

TEST(Attitude, AccelTiltMatchesReferenceFullRange) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ur(-180, 180), up(-89, 89), sc(0.05, 16.0);
  double worst_roll = 0, worst_pitch = 0;
  for (int i = 0; i < 200000; ++i) {
    double roll = ur(rng), pitch = up(rng);
    int32_t f[3];
    double fd[3];
    force(roll, pitch, 16384 * 10 * sc(rng), f, fd);  // moving-mean sums up to 16 g * 10
    sd_tilt_t t;
    sd_accel_tilt(f, &t);
    double rr, rp;
    sd_accel_tilt_ref(fd, &rr, &rp);
    if (fabs(pitch) < 85) worst_roll = std::max(worst_roll, fabs(wrapdiff(deg(t.roll_bam32), rr)));
    worst_pitch = std::max(worst_pitch, fabs(wrapdiff(deg(t.pitch_bam32), rp)));
    EXPECT_NEAR(t.sin_roll_q15 / 32768.0, sin(rr * sdtest::kDeg), 2e-4);
    EXPECT_NEAR(t.cos_pitch_q15 / 32768.0, cos(rp * sdtest::kDeg), 2e-4);
  }
  printf("[bound] sd_accel_tilt vs double: roll %.5f deg (|pitch| < 85), pitch %.5f deg\n", worst_roll,
         worst_pitch);
  EXPECT_LE(worst_roll, 0.005);
  EXPECT_LE(worst_pitch, 0.005);
}

TEST(Attitude, TiltHeadingMatchesReferenceAndTruth) {
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> ur(-180, 180), up(-60, 60), uh(-180, 180);
  double worst_ref = 0, worst_truth = 0;
  const double gains[] = {1370, 230, 12000};
  for (int i = 0; i < 200000; ++i) {
    double roll = ur(rng) * 0.4, pitch = up(rng), heading = uh(rng), decl = ur(rng) * 0.1;
    double lsb = gains[i % 3];
    double r[9];
    sd_euler_to_dcm_ref(roll, pitch, heading, r);
    const double fn = 0.2, fdn = 0.4;  // field N, D (gauss)
    int16_t m[3];
    double md[3];
    int32_t f[3];
    double fd[3];
    for (int k = 0; k < 3; ++k) {
      md[k] = floor((r[k] * fn + r[6 + k] * fdn) * lsb + 0.5);
      m[k] = (int16_t)md[k];
      fd[k] = floor(-r[6 + k] * 163840 + 0.5);
      f[k] = (int32_t)fd[k];
    }
    sd_tilt_t t;
    sd_accel_tilt(f, &t);
    int16_t decl_bam16 = (int16_t)lround(decl / 180.0 * 32768.0);
    double rr, rp;
    sd_accel_tilt_ref(fd, &rr, &rp);
    double want = sd_tilt_heading_ref(md, rr, rp, decl_bam16 * 180.0 / 32768.0);
    double got = deg(sd_tilt_heading_bam32(m, &t, decl_bam16));
    worst_ref = std::max(worst_ref, fabs(wrapdiff(got, want)));
    if (lsb > 1000)
      worst_truth = std::max(worst_truth, fabs(wrapdiff(want, heading + decl_bam16 * 180.0 / 32768.0)));
  }
  printf("[bound] sd_tilt_heading vs double: %.5f deg; double vs true heading (quantised field): %.4f deg\n",
         worst_ref, worst_truth);
  EXPECT_LE(worst_ref, 0.02);
  EXPECT_LE(worst_truth, 0.2);
}

TEST(Attitude, HeadingCardinalPointsAndWrap) {
  sd_tilt_t t;
  int32_t level[3] = {0, 0, -16384};
  sd_accel_tilt(level, &t);
  // level body: m = (N cos psi, -N sin psi, D)
  for (int h = -180; h <= 180; h += 15) {
    double c = cos(h * sdtest::kDeg), s = sin(h * sdtest::kDeg);
    int16_t m[3] = {(int16_t)lround(300 * c), (int16_t)lround(-300 * s), 400};
    double got = deg(sd_tilt_heading_bam32(m, &t, 0));
    EXPECT_NEAR(wrapdiff(got, h), 0, 0.2) << h;
  }
  int16_t south[3] = {-300, 0, 400};
  // declination +10 deg from 175 deg magnetic wraps to -175 deg true
  int16_t m175[3] = {(int16_t)lround(300 * cos(175 * sdtest::kDeg)),
                     (int16_t)lround(-300 * sin(175 * sdtest::kDeg)), 400};
  EXPECT_NEAR(deg(sd_tilt_heading_bam32(m175, &t, (int16_t)(10 * 32768 / 180))), -175, 0.3);
  EXPECT_NEAR(fabs(deg(sd_tilt_heading_bam32(south, &t, 0))), 180, 0.01);
}

TEST(Attitude, DcmAndBodyToNed) {  // eqs. 11-12
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-180, 180), up(-90, 90);
  int worst = 0;
  for (int i = 0; i < 100000; ++i) {
    double roll = u(rng), pitch = up(rng), heading = u(rng);
    int16_t rb = (int16_t)lround(roll / 180 * 32768), pb = (int16_t)lround(pitch / 180 * 32768),
            hb = (int16_t)lround(heading / 180 * 32768);
    if (roll >= 179.99) rb = 32767;
    if (heading >= 179.99) hb = 32767;
    int16_t r[9];
    sd_euler_to_dcm_q14(rb, pb, hb, r);
    double rr[9];
    sd_euler_to_dcm_ref(rb * 180.0 / 32768, pb * 180.0 / 32768, hb * 180.0 / 32768, rr);
    for (int k = 0; k < 9; ++k) worst = std::max(worst, (int)ceil(fabs(r[k] - rr[k] * 16384) - 0.5));
    // body at rest: specific force R^T (0,0,-1 g) maps back to zero NED acceleration
    int16_t f[3];
    for (int k = 0; k < 3; ++k) f[k] = (int16_t)lround(-rr[6 + k] * 1000);
    int16_t a[3];
    sd_body_to_ned_mg(r, f, a);
    double fd[3] = {f[0] / 1000.0, f[1] / 1000.0, f[2] / 1000.0}, ad[3];
    sd_body_to_ned_ref(rr, fd, ad);
    for (int k = 0; k < 3; ++k) {
      ASSERT_LE(abs(a[k]), 2) << i;
      ASSERT_NEAR(a[k], ad[k] * 1000, 2.0);
    }
  }
  printf("[bound] sd_euler_to_dcm_q14: max |error| = %d LSB (Q14)\n", worst);
  EXPECT_LE(worst, 3);
  int16_t r[9];
  sd_euler_to_dcm_q14(0, 0, 0, r);
  EXPECT_NEAR(r[0], 16384, 1);  // cos(0) is 32767 in Q15
  EXPECT_NEAR(r[4], 16384, 1);
  EXPECT_NEAR(r[8], 16384, 1);
  EXPECT_EQ(r[1], 0);
  int16_t big[3] = {32767, 32767, 32767}, out[3];  // saturates, no wrap
  sd_body_to_ned_mg(r, big, out);
  EXPECT_EQ(out[2], 32767);
}

TEST(Attitude, GyroDeadReckoningWraps) {  // eq. 2
  int32_t a = sd_deg_to_bam32_ref(179.0);
  a = sd_gyro_integrate_bam32(a, sd_deg_to_bam32_ref(2.0));
  EXPECT_NEAR(deg(a), -179.0, 1e-6);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// The split form the fusion step uses (sin/cos of pitch only with a fresh magnetometer
// sample) gives exactly what sd_accel_tilt gives; before sd_tilt_pitch_trig the pitch
// trig fields hold the documented neutral values, never stale data.
TEST(Attitude, SplitTiltEqualsFullTilt) {
  std::mt19937 g(4242);
  for (int i = 0; i < 20000; ++i) {
    int32_t f[3];
    for (int k = 0; k < 3; ++k) f[k] = (int32_t)(g() % 524289u) - 262144;  // 16-tap sums
    sd_tilt_t full, split;
    sd_accel_tilt(f, &full);
    sd_accel_roll_pitch(f, &split);
    ASSERT_EQ(split.roll_bam32, full.roll_bam32);
    ASSERT_EQ(split.pitch_bam32, full.pitch_bam32);
    ASSERT_EQ(split.sin_roll_q15, full.sin_roll_q15);
    ASSERT_EQ(split.cos_roll_q15, full.cos_roll_q15);
    ASSERT_EQ(split.sin_pitch_q15, 0);
    ASSERT_EQ(split.cos_pitch_q15, 32767);
    sd_tilt_pitch_trig(&split);
    ASSERT_EQ(split.sin_pitch_q15, full.sin_pitch_q15);
    ASSERT_EQ(split.cos_pitch_q15, full.cos_pitch_q15);
  }
}
