// Kalman filter (eqs. 22-33, standard forms): covariance and gains against the double
// recursion, convergence to the measurement, gyro-bias estimation, heading wrap.
#include <gtest/gtest.h>
#include <math.h>
#include <stdio.h>
#include <random>
#include "../test_fusion/sd_test_sim.h"
#include "sd_fixed.h"
#include "sd_kf.h"

static double deg(int32_t b) { return sd_bam32_to_deg_ref(b); }
static const uint16_t kFs = 250;
static const double kDt = 1.0 / kFs;

// bam32 per-sample increment for a rate in deg/s
static int32_t inc(double dps) { return (int32_t)llround(dps * kDt * 4294967296.0 / 360.0); }

TEST(Kf, GainsMatchDoubleRecursionAndBecomeStationary) {
  sd_kf_cov_t c;
  sd_kf_cov_init(&c, 30000, 1000, 3000, kFs);  // paper: R 0.03, Q 0.001 dt; Q_bias 0.003 dt
  sd_kf_ref_t r;
  sd_kf_ref_init(&r, 0, 0.03, 0.001, 0.003, kDt);
  double worst_k0 = 0, worst_kb = 0;
  int converged_at = -1;
  for (int i = 0; i < 5000; ++i) {
    sd_kf_cov_step(&c);
    // the double recursion (predict + update of P only)
    double p00 = r.p00 - 2 * kDt * r.p01 + kDt * kDt * r.p11 + r.q_angle, p01 = r.p01 - kDt * r.p11,
           p11 = r.p11 + r.q_bias;
    double s = p00 + r.r, k0 = p00 / s, k1 = p01 / s;
    r.p00 = (1 - k0) * p00;
    r.p01 = (1 - k0) * p01;
    r.p11 = p11 - k1 * p01;
    worst_k0 = std::max(worst_k0, fabs(c.k0_q30 / 1073741824.0 - k0));
    worst_kb = std::max(worst_kb, fabs(c.kb_q30 / 1073741824.0 / 256.0 / kDt - k1));
    if (c.converged && converged_at < 0) converged_at = i;
  }
  printf(
      "[bound] KF gains vs double: |dK0| %.2g, |dK1| %.2g 1/s; stationary after %d steps; "
      "steady K0 %.5f K1 %.5f 1/s\n",
      worst_k0, worst_kb, converged_at, c.k0_q30 / 1073741824.0, c.kb_q30 / 1073741824.0 / 256.0 / kDt);
  EXPECT_LE(worst_k0, 2e-6);
  EXPECT_LE(worst_kb, 2e-5);
  EXPECT_GT(converged_at, 100);
  EXPECT_LT(converged_at, 4000);
  // once stationary the step is a no-op
  sd_kf_cov_t before = c;
  sd_kf_cov_step(&c);
  EXPECT_EQ(before.k0_q30, c.k0_q30);
  EXPECT_EQ(before.p11_q30, c.p11_q30);
}

TEST(Kf, ConvergesToMeasurementOnStaticInput) {
  sd_kf_cov_t c;
  sd_kf_cov_init(&c, 30000, 1000, 3000, kFs);
  sd_kf_axis_t a;
  sd_kf_axis_init(&a, sd_deg_to_bam32_ref(20.0));
  for (int i = 0; i < 5000; ++i) {  // 20 s
    sd_kf_cov_step(&c);
    sd_kf_axis_step(&a, &c, 0, sd_deg_to_bam32_ref(-5.0));
  }
  EXPECT_NEAR(deg(a.angle_bam32), -5.0, 0.01);
}

TEST(Kf, EstimatesConstantGyroBias) {
  // the gyro reads +1.5 deg/s while the body is still at 10 deg
  sd_kf_cov_t c;
  sd_kf_cov_init(&c, 30000, 1000, 3000, kFs);
  sd_kf_axis_t a;
  sd_kf_axis_init(&a, sd_deg_to_bam32_ref(10.0));
  sd_kf_ref_t r;
  sd_kf_ref_init(&r, 10.0, 0.03, 0.001, 0.003, kDt);
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0, 0.1);
  for (int i = 0; i < 250 * 60; ++i) {  // 60 s
    double z = 10.0 + noise(rng);
    sd_kf_cov_step(&c);
    sd_kf_axis_step(&a, &c, inc(1.5), sd_deg_to_bam32_ref(z));
    sd_kf_ref_step(&r, deg(inc(1.5)) / kDt, deg(sd_deg_to_bam32_ref(z)));
  }
  double bias = sd_kf_bias_udps(&a, kFs) * 1e-6;
  printf("[bound] KF bias after 60 s: fixed %.4f deg/s, double %.4f deg/s (true 1.5)\n", bias, r.bias_dps);
  EXPECT_NEAR(bias, 1.5, 0.05);
  EXPECT_NEAR(r.bias_dps, 1.5, 0.05);
  EXPECT_NEAR(deg(a.angle_bam32), 10.0, 0.1);  // no standing error from the bias
  EXPECT_NEAR(bias, r.bias_dps, 0.005);
}

TEST(Kf, HeadingInnovationWraps) {
  sd_kf_cov_t c;
  sd_kf_cov_init(&c, 30000, 1000, 3000, kFs);
  sd_kf_axis_t a;
  sd_kf_axis_init(&a, sd_deg_to_bam32_ref(178.0));
  sd_kf_ref_t r;
  sd_kf_ref_init(&r, 178.0, 0.03, 0.001, 0.003, kDt);
  for (int i = 0; i < 3000; ++i) {
    sd_kf_cov_step(&c);
    sd_kf_axis_step(&a, &c, 0, sd_deg_to_bam32_ref(-178.0));
    sd_kf_ref_step(&r, 0, -178.0);
    ASSERT_GT(fabs(deg(a.angle_bam32)), 170.0)
        << i;  // moves through 180, not through 0 (small bias overshoot)
    ASSERT_GT(fabs(r.angle_deg), 170.0) << i;
  }
  EXPECT_NEAR(deg(a.angle_bam32), -178.0, 0.05);
  EXPECT_NEAR(r.angle_deg, -178.0, 0.05);
}

TEST(Kf, FixedMatchesReferenceOnRandomInput) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(-180, 180);
  std::normal_distribution<double> n(0, 1.0);
  double worst = 0;
  for (int run = 0; run < 10; ++run) {
    sd_kf_cov_t c;
    sd_kf_cov_init(&c, 30000, 1000, 3000, kFs);
    double z0 = u(rng);
    sd_kf_axis_t a;
    sd_kf_axis_init(&a, sd_deg_to_bam32_ref(z0));
    sd_kf_ref_t r;
    sd_kf_ref_init(&r, deg(sd_deg_to_bam32_ref(z0)), 0.03, 0.001, 0.003, kDt);
    double truth = z0, rate = 0;
    for (int i = 0; i < 20000; ++i) {
      if (i % 2000 == 0) rate = n(rng) * 30;  // deg/s segments
      truth = sd_wrap_deg_ref(truth + rate * kDt);
      int32_t d = inc(rate + 0.7 + n(rng) * 0.2);  // biased, noisy gyro
      int32_t z = sd_deg_to_bam32_ref(truth + n(rng) * 0.3);
      sd_kf_cov_step(&c);
      sd_kf_axis_step(&a, &c, d, z);
      sd_kf_ref_step(&r, deg(d) / kDt, deg(z));
      worst = std::max(worst, fabs(sdtest::wrapdiff(deg(a.angle_bam32), r.angle_deg)));
    }
  }
  printf("[bound] sd_kf vs double, 10 x 80 s random motion: %.2g deg\n", worst);
  EXPECT_LE(worst, 0.01);
}

TEST(Kf, PredictOnlyIntegratesGyro) {
  sd_kf_axis_t a;
  sd_kf_axis_init(&a, 0);
  for (int i = 0; i < 250; ++i) sd_kf_axis_predict(&a, inc(90.0));
  EXPECT_NEAR(deg(a.angle_bam32), 90.0, 1e-4);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
