// Complementary filter (eqs. 19-21): convergence, +-180 deg wrap, fixed vs double.
#include <gtest/gtest.h>
#include <math.h>
#include <random>
#include "../test_fusion/sd_test_sim.h"
#include "sd_cf.h"
#include "sd_fixed.h"

static const uint16_t kGain = 65536 - 62259;  // alpha 0.95 (paper)
static double deg(int32_t b) { return sd_bam32_to_deg_ref(b); }

TEST(Cf, ConvergesToMeasurementOnStaticInput) {
  int32_t a = sd_deg_to_bam32_ref(30.0);
  const int32_t z = sd_deg_to_bam32_ref(-12.5);
  for (int i = 0; i < 1000; ++i) a = sd_cf_step_bam32(a, 0, z, kGain);  // 4 s at 250 Hz
  EXPECT_NEAR(deg(a), -12.5, 1e-4);
}

TEST(Cf, FollowsGyroShortTerm) {
  // with alpha = 0.95 one step moves 95 % with the gyro increment, 5 % to the measurement
  int32_t a = 0;
  a = sd_cf_step_bam32(a, sd_deg_to_bam32_ref(1.0), 0, kGain);
  EXPECT_NEAR(deg(a), 1.0 * 62259 / 65536, 1e-5);
}

TEST(Cf, HeadingWrapsAcross180) {
  // state 179 deg, measurement -179 deg: the short way is through +-180, not through 0
  int32_t a = sd_deg_to_bam32_ref(179.0);
  double ref = 179.0;
  for (int i = 0; i < 2000; ++i) {
    a = sd_cf_step_bam32(a, 0, sd_deg_to_bam32_ref(-179.0), kGain);
    ref = sd_cf_step_ref(ref, 0, -179.0, 62259 / 65536.0);
    double d = deg(a);
    ASSERT_TRUE(fabs(d) > 178.9) << i << " " << d;  // never passes through 0
  }
  EXPECT_NEAR(deg(a), -179.0, 1e-4);
  EXPECT_NEAR(ref, -179.0, 1e-9);
}

TEST(Cf, FixedMatchesReferenceOnRandomInput) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-180, 180), ud(-2, 2);
  double worst = 0;
  for (int run = 0; run < 50; ++run) {
    double ref = u(rng);
    int32_t a = sd_deg_to_bam32_ref(ref);
    ref = deg(a);
    double z = u(rng);
    for (int i = 0; i < 5000; ++i) {
      if (i % 500 == 0) z = u(rng);  // jumps of up to 360 deg
      double zn = sd_wrap_deg_ref(z + ud(rng));
      int32_t zb = sd_deg_to_bam32_ref(zn);
      int32_t db = sd_deg_to_bam32_ref(ud(rng));
      a = sd_cf_step_bam32(a, db, zb, kGain);
      ref = sd_cf_step_ref(ref, deg(db), deg(zb), 62259 / 65536.0);
      worst = std::max(worst, fabs(sdtest::wrapdiff(deg(a), ref)));
    }
  }
  printf("[bound] sd_cf vs double: %.2g deg\n", worst);
  EXPECT_LE(worst, 1e-4);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
