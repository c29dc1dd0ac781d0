// The whole fusion step (sd_fusion) and the host batch API (sd_replay): settings blob,
// initialisation, convergence, wrap, gyro-only heading, bias, fixed vs double reference.
#include <gtest/gtest.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <random>
#include <vector>
#include "sd_fixed.h"
#include "sd_fusion.h"
#include "sd_replay.h"
#include "sd_test_sim.h"

using sdtest::bam16_deg;
using sdtest::wrapdiff;

static sd_fusion_settings_t paper() {
  sd_fusion_settings_t s;
  sd_fusion_settings_default(&s);
  return s;
}

TEST(Settings, DefaultIsThePaperPreset) {
  sd_fusion_settings_t s = paper();
  EXPECT_EQ(s.sample_rate_hz, 250);
  EXPECT_EQ(s.gyro_range, SD_GYRO_250DPS);
  EXPECT_EQ(s.accel_range, SD_ACCEL_2G);
  EXPECT_EQ(s.movmean_taps, 10);
  EXPECT_NEAR(s.cf_alpha_q16 / 65536.0, 0.95, 1e-4);
  EXPECT_EQ(s.kf_r_udeg2, 30000u);
  EXPECT_EQ(s.kf_q_angle_udeg2_per_s, 1000u);
  EXPECT_EQ(s.declination_bam16, 0);
  EXPECT_EQ(sd_fusion_settings_check(&s), 0);
}

TEST(Settings, PackUnpackRoundTrip) {
  EXPECT_EQ(sd_settings_blob_size(), SD_FUSION_SETTINGS_SIZE);
  std::mt19937 rng(21);
  for (int i = 0; i < 2000; ++i) {
    sd_fusion_settings_t s = paper();
    s.sample_rate_hz = (uint16_t)(50 + rng() % 951);
    s.gyro_range = (uint8_t)(rng() % 4);
    s.accel_range = (uint8_t)(rng() % 4);
    s.mag_kind = (uint8_t)(rng() % 3);
    s.mag_gain = (uint8_t)(s.mag_kind == SD_MAG_QMC5883L ? rng() % 2 : rng() % 8);
    s.movmean_taps = (uint8_t)(1 + rng() % 16);
    s.flags = (uint8_t)(rng() % 2);
    s.cf_alpha_q16 = (uint16_t)rng();
    s.kf_r_udeg2 = 1 + rng() % 1000000;
    s.kf_q_angle_udeg2_per_s = rng() % 1000001;
    s.kf_q_bias_udps2_per_s = rng() % 1000001;
    s.declination_bam16 = (int16_t)rng();
    for (int k = 0; k < 3; ++k) {
      s.gyro_bias_lsb[k] = (int16_t)rng();
      s.accel_offset_lsb[k] = (int16_t)rng();
      s.mag_hard_iron_lsb[k] = (int16_t)rng();
    }
    for (int k = 0; k < 9; ++k) s.mag_soft_iron_q14[k] = (int16_t)rng();
    uint8_t blob[SD_FUSION_SETTINGS_SIZE];
    memset(blob, 0xAA, sizeof(blob));
    sd_fusion_settings_pack(&s, blob);
    for (int k = 92; k < SD_FUSION_SETTINGS_SIZE; ++k) ASSERT_EQ(blob[k], 0);  // reserved
    sd_fusion_settings_t t;
    memset(&t, 0x55, sizeof(t));
    ASSERT_EQ(sd_fusion_settings_unpack(&t, blob), 0);
    uint8_t blob2[SD_FUSION_SETTINGS_SIZE];
    sd_fusion_settings_pack(&t, blob2);
    ASSERT_EQ(memcmp(blob, blob2, sizeof(blob)), 0);
    ASSERT_EQ(t.kf_r_udeg2, s.kf_r_udeg2);
    ASSERT_EQ(t.declination_bam16, s.declination_bam16);
    ASSERT_EQ(memcmp(t.mag_soft_iron_q14, s.mag_soft_iron_q14, sizeof(s.mag_soft_iron_q14)), 0);
  }
}

TEST(Settings, LittleEndianLayout) {
  sd_fusion_settings_t s = paper();
  uint8_t b[SD_FUSION_SETTINGS_SIZE];
  sd_fusion_settings_pack(&s, b);
  EXPECT_EQ(b[0], 250);
  EXPECT_EQ(b[1], 0);
  EXPECT_EQ(b[6], 10);
  EXPECT_EQ(b[8] | (b[9] << 8), 62259);
  EXPECT_EQ((uint32_t)(b[10] | (b[11] << 8) | (b[12] << 16) | ((uint32_t)b[13] << 24)), 30000u);
  EXPECT_EQ((int16_t)(b[42] | (b[43] << 8)), 16384);  // soft iron identity
  uint8_t d[SD_FUSION_SETTINGS_SIZE];
  EXPECT_EQ(sd_settings_default_blob(d, sizeof(d)), SD_FUSION_SETTINGS_SIZE);
  EXPECT_EQ(memcmp(b, d, sizeof(d)), 0);
  EXPECT_LT(sd_settings_default_blob(d, 10), 0);
}

TEST(Settings, UnpackRejectsInvalidValues) {
  uint8_t good[SD_FUSION_SETTINGS_SIZE];
  sd_fusion_settings_t s = paper();
  sd_fusion_settings_pack(&s, good);
  struct {
    int off;
    uint8_t val;
    int code;
  } bad[] = {
      {0, 49, SD_FUSION_E_RATE},      {1, 0x04, SD_FUSION_E_RATE},  // 49 Hz; 1073 Hz
      {2, 4, SD_FUSION_E_GYRO_RANGE}, {3, 4, SD_FUSION_E_ACCEL_RANGE},
      {4, 3, SD_FUSION_E_MAG},        {5, 8, SD_FUSION_E_MAG},  // unknown kind; HMC gain 8
      {6, 0, SD_FUSION_E_TAPS},       {6, 17, SD_FUSION_E_TAPS},
      {7, 2, SD_FUSION_E_FLAGS},      {10, 0, SD_FUSION_E_KF},  // R = 0x7500 -> ok? (see below)
  };
  for (auto &c : bad) {
    uint8_t b[SD_FUSION_SETTINGS_SIZE];
    memcpy(b, good, sizeof(b));
    if (c.off == 10)
      memset(b + 10, 0, 4);  // R = 0
    else
      b[c.off] = c.val;
    sd_fusion_settings_t t = paper();
    t.sample_rate_hz = 1234;  // marker: untouched on error
    EXPECT_EQ(sd_fusion_settings_unpack(&t, b), c.code) << "offset " << c.off;
    EXPECT_EQ(t.sample_rate_hz, 1234);
  }
  uint8_t b[SD_FUSION_SETTINGS_SIZE];
  memcpy(b, good, sizeof(b));
  b[4] = SD_MAG_QMC5883L;
  b[5] = 2;
  EXPECT_EQ(sd_fusion_settings_unpack(&s, b), SD_FUSION_E_MAG);
  memcpy(b, good, sizeof(b));
  b[14] = 0xFF;
  b[15] = 0xFF;
  b[16] = 0xFF;
  b[17] = 0x00;  // Q_angle 16.7e6 > 1e6
  EXPECT_EQ(sd_fusion_settings_unpack(&s, b), SD_FUSION_E_KF);
  memset(b, 0xFF, sizeof(b));  // erased EEPROM
  EXPECT_LT(sd_fusion_settings_unpack(&s, b), 0);
  EXPECT_EQ(sd_fusion_settings_unpack(nullptr, good), SD_FUSION_E_NULL);
  EXPECT_EQ(sd_fusion_settings_unpack(&s, nullptr), SD_FUSION_E_NULL);
}

TEST(Fusion, InvalidSettingsFallBackWithAFlag) {
  sd_fusion_settings_t s = paper();
  s.movmean_taps = 0;
  sd_fusion_t f;
  sd_fusion_init(&f, &s);
  EXPECT_TRUE(f.status & SD_FUSION_ST_BAD_SETTINGS);
  EXPECT_EQ(f.settings.movmean_taps, 10);
  sd_fusion_init(&f, nullptr);
  EXPECT_TRUE(f.status & SD_FUSION_ST_BAD_SETTINGS);
}

TEST(Fusion, ReinitInPlaceKeepsTheSettings) {
  sd_fusion_settings_t s = paper();
  s.movmean_taps = 4;
  s.cf_alpha_q16 = 64880;  // 0.99
  sd_fusion_t f;
  sd_fusion_init(&f, &s);
  sd_fusion_init(&f, &f.settings);  // the firmware re-starts a run this way
  EXPECT_FALSE(f.status & SD_FUSION_ST_BAD_SETTINGS);
  EXPECT_EQ(f.settings.movmean_taps, 4);
  EXPECT_EQ(f.settings.cf_alpha_q16, 64880);
}

// Runs fixed + reference over a generated motion; returns max |fixed - ref| in deg.
struct Motion {
  double roll, pitch, heading;  // deg
  double rate[3];               // body rates, deg/s
};
static double run_compare(const sd_fusion_settings_t &st, const std::vector<Motion> &m, int mag_every,
                          double noise, const double *bias, std::vector<sd_fused_t> *outs = nullptr,
                          std::vector<sd_fused_ref_t> *routs = nullptr, double *worst_kf_out = nullptr,
                          int skip = 0) {
  sd_fusion_t f;
  sd_fusion_ref_t r;
  sd_fusion_init(&f, &st);
  sd_fusion_ref_init(&r, &st);
  std::mt19937 rng(99);
  double worst_cf = 0, worst_kf = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    sd_raw_sample_t in;
    sdtest::make_sample(st, m[i].roll, m[i].pitch, m[i].heading, m[i].rate, &in,
                        mag_every > 0 && i % mag_every == 0, &rng, noise, bias);
    sd_fused_t o;
    sd_fused_ref_t ro;
    sd_fusion_step(&f, &in, &o);
    sd_fusion_ref_step(&r, &in, &ro);
    if ((int)i >= skip)
      for (int k = 0; k < 3; ++k) {
        worst_cf = std::max(worst_cf, fabs(wrapdiff(bam16_deg(o.cf_bam16[k]), ro.cf_deg[k])));
        worst_kf = std::max(worst_kf, fabs(wrapdiff(bam16_deg(o.kf_bam16[k]), ro.kf_deg[k])));
      }
    if (outs) outs->push_back(o);
    if (routs) routs->push_back(ro);
  }
  if (worst_kf_out) *worst_kf_out = worst_kf;
  return std::max(worst_cf, worst_kf);
}

// a body turning smoothly; angles are the integral of the rates (Euler rates ~ body
// rates for the per-axis filters, so amplitudes stay moderate)
static std::vector<Motion> smooth_motion(int n, double fs, double amp_r, double amp_p, double yaw_rate,
                                         double h0) {
  std::vector<Motion> v(n);
  for (int i = 0; i < n; ++i) {
    double t = i / fs;
    Motion &m = v[i];
    m.roll = amp_r * sin(2 * M_PI * 0.2 * t);
    m.pitch = amp_p * sin(2 * M_PI * 0.13 * t + 1);
    m.heading = sd_wrap_deg_ref(h0 + yaw_rate * t);
    m.rate[0] = amp_r * 2 * M_PI * 0.2 * cos(2 * M_PI * 0.2 * t);
    m.rate[1] = amp_p * 2 * M_PI * 0.13 * cos(2 * M_PI * 0.13 * t + 1);
    m.rate[2] = yaw_rate;
  }
  return v;
}

TEST(Fusion, FixedWithinBoundOfReferenceOnRandomisedRuns) {
  std::mt19937 rng(31);
  double worst = 0;
  for (int run = 0; run < 24; ++run) {
    sd_fusion_settings_t st = paper();
    st.gyro_range = (uint8_t)(run % 4);
    st.accel_range = (uint8_t)((run / 4) % 4);
    st.mag_kind = (uint8_t)(run % 3);
    st.mag_gain = st.mag_kind == SD_MAG_QMC5883L ? 0 : (uint8_t)(run % 8);
    st.movmean_taps = (uint8_t)(1 + run % 16);
    st.sample_rate_hz = (uint16_t)(run % 3 == 0 ? 250 : run % 3 == 1 ? 100 : 500);
    st.declination_bam16 = (int16_t)rng();
    std::uniform_real_distribution<double> u(-180, 180);
    auto m =
        smooth_motion(st.sample_rate_hz * 30, st.sample_rate_hz, 25, 20, (run % 2 ? 12.0 : -7.0), u(rng));
    double bias[3] = {0.5, -0.3, 0.2};
    worst = std::max(worst, run_compare(st, m, 3, 4.0, bias));
  }
  printf("[bound] sd_fusion fixed vs double reference (CF and KF, 24 randomised 30 s runs): %.4f deg\n",
         worst);
  EXPECT_LE(worst, 0.05);
}

TEST(Fusion, FirstSampleInitialisesFromAccelAndMag) {  // paper §3.1.1
  sd_fusion_settings_t st = paper();
  sd_fusion_t f;
  sd_fusion_init(&f, &st);
  sd_raw_sample_t in;
  double zero[3] = {0, 0, 0};
  sdtest::make_sample(st, 20.0, -10.0, 135.0, zero, &in, true);
  sd_fused_t o;
  sd_fusion_step(&f, &in, &o);
  EXPECT_NEAR(bam16_deg(o.cf_bam16[0]), 20.0, 0.1);
  EXPECT_NEAR(bam16_deg(o.cf_bam16[1]), -10.0, 0.1);
  EXPECT_NEAR(bam16_deg(o.cf_bam16[2]), 135.0, 0.3);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(o.kf_bam16[k], o.cf_bam16[k]);
  EXPECT_TRUE(f.status & SD_FUSION_ST_INIT);
  EXPECT_TRUE(f.status & SD_FUSION_ST_HEADING);
}

TEST(Fusion, StaticInputConvergesToAccelMagAngles) {
  sd_fusion_settings_t st = paper();
  // start from a wrong state: first sample level/north, then the body sits at (15, -25, -120)
  std::vector<Motion> m(250 * 40);
  for (auto &x : m) {
    x.roll = 15;
    x.pitch = -25;
    x.heading = -120;
    x.rate[0] = x.rate[1] = x.rate[2] = 0;
  }
  m[0].roll = 0;
  m[0].pitch = 0;
  m[0].heading = 0;
  std::vector<sd_fused_t> outs;
  std::vector<sd_fused_ref_t> routs;
  run_compare(st, m, 3, 0.0, nullptr, &outs, &routs);
  const sd_fused_t &o = outs.back();
  const double want[3] = {15, -25, -120};
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(wrapdiff(bam16_deg(o.cf_bam16[k]), want[k]), 0, 0.3) << k;
    EXPECT_NEAR(wrapdiff(bam16_deg(o.kf_bam16[k]), want[k]), 0, 0.3) << k;
  }
}

TEST(Fusion, HeadingWrapsAcross180) {
  // constant yaw rate through +-180: outputs stay continuous modulo 360 (no 360 jumps
  // that would appear as a spin through 0)
  sd_fusion_settings_t st = paper();
  auto m = smooth_motion(250 * 20, 250, 0, 0, 30.0, 150.0);  // 150 -> 750 deg
  std::vector<sd_fused_t> outs;
  std::vector<sd_fused_ref_t> routs;
  double worst = run_compare(st, m, 3, 2.0, nullptr, &outs, &routs);
  EXPECT_LE(worst, 0.05);
  double max_step_cf = 0, max_step_kf = 0, max_err = 0;
  for (size_t i = 1; i < outs.size(); ++i) {
    max_step_cf = std::max(
        max_step_cf, fabs(wrapdiff(bam16_deg(outs[i].cf_bam16[2]), bam16_deg(outs[i - 1].cf_bam16[2]))));
    max_step_kf = std::max(
        max_step_kf, fabs(wrapdiff(bam16_deg(outs[i].kf_bam16[2]), bam16_deg(outs[i - 1].kf_bam16[2]))));
    if (i > 250 * 5)
      max_err = std::max(max_err, fabs(wrapdiff(bam16_deg(outs[i].kf_bam16[2]), m[i].heading)));
  }
  EXPECT_LT(max_step_cf, 1.0);
  EXPECT_LT(max_step_kf, 1.0);
  EXPECT_LT(max_err, 3.0);  // KF lag at 30 deg/s with the paper's tuning
}

TEST(Fusion, NoMagnetometerHeadingFromGyroOnly) {
  sd_fusion_settings_t st = paper();
  st.mag_kind = SD_MAG_NONE;
  auto m = smooth_motion(250 * 10, 250, 5, 5, 9.0, 40.0);  // 90 deg of yaw in 10 s
  std::vector<sd_fused_t> outs;
  std::vector<sd_fused_ref_t> routs;
  double worst = run_compare(st, m, 1, 0.0, nullptr, &outs, &routs);
  EXPECT_LE(worst, 0.05);
  // starts at 0 (no magnetometer), integrates the yaw rate: +90 deg after 10 s
  EXPECT_NEAR(bam16_deg(outs.front().cf_bam16[2]), 0.0, 1e-9);
  EXPECT_NEAR(bam16_deg(outs.back().cf_bam16[2]), 90.0 - 9.0 * 4.5 / 250,
              0.3);  // moving-mean lag 4.5 samples
  EXPECT_NEAR(bam16_deg(outs.back().kf_bam16[2]), bam16_deg(outs.back().cf_bam16[2]), 0.05);
}

TEST(Fusion, MagnetometerNotFreshHoldsHeadingMeasurement) {
  sd_fusion_settings_t st = paper();
  std::vector<Motion> m(250 * 20);
  for (auto &x : m) {
    x.roll = 5;
    x.pitch = 5;
    x.heading = 60;
    x.rate[0] = x.rate[1] = x.rate[2] = 0;
  }
  std::vector<sd_fused_t> outs;
  std::vector<sd_fused_ref_t> routs;
  run_compare(st, m, 16, 0.0, nullptr, &outs, &routs);  // 15.6 Hz magnetometer
  EXPECT_NEAR(bam16_deg(outs.back().kf_bam16[2]), 60.0, 0.3);
  // magnetometer present but never fresh: heading stays at 0 and follows the gyro
  std::vector<sd_fused_t> outs2;
  run_compare(st, m, 0, 0.0, nullptr, &outs2, &routs);
  EXPECT_NEAR(bam16_deg(outs2.back().kf_bam16[2]), 0.0, 0.01);
}

TEST(Fusion, KalmanRemovesConstantGyroBias) {
  sd_fusion_settings_t st = paper();
  std::vector<Motion> m(250 * 60);
  for (auto &x : m) {
    x.roll = -8;
    x.pitch = 12;
    x.heading = 100;
    x.rate[0] = x.rate[1] = x.rate[2] = 0;
  }
  double bias[3] = {2.0, -1.0, 1.5};  // uncalibrated gyro
  sd_fusion_t f;
  sd_fusion_init(&f, &st);
  std::mt19937 rng(5);
  sd_fused_t o;
  double mean_bias[3] = {0, 0, 0};
  int nmean = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    sd_raw_sample_t in;
    sdtest::make_sample(st, m[i].roll, m[i].pitch, m[i].heading, m[i].rate, &in, i % 3 == 0, &rng, 3.0, bias);
    sd_fusion_step(&f, &in, &o);
    if (i >= m.size() / 2) {  // the estimate wanders with the heading noise: average 30 s
      for (int k = 0; k < 3; ++k) mean_bias[k] += sd_kf_bias_udps(&f.kf[k], 250) * 1e-6;
      ++nmean;
    }
  }
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(mean_bias[k] / nmean, bias[k], 0.1) << k;
  EXPECT_NEAR(bam16_deg(o.kf_bam16[0]), -8, 0.2);
  EXPECT_NEAR(bam16_deg(o.kf_bam16[1]), 12, 0.2);
  EXPECT_NEAR(bam16_deg(o.kf_bam16[2]), 100, 0.3);
  // the CF has the standing error (1 - alpha)/alpha * bias * dt / (1 - alpha) ~ bias * dt * alpha / (1 - alpha)
  EXPECT_GT(fabs(bam16_deg(o.cf_bam16[0]) + 8), 0.1);
}

TEST(Fusion, SaturatedInputGivesNoOverflow) {
  // Full-scale square waves on every axis with extreme calibration values: the sanitizer
  // build (make test-native-asan) aborts on any signed overflow or out-of-bounds access;
  // both builds check that two runs from a fresh init agree sample by sample (no state
  // read before it is written) and that the quaternion stays a unit quaternion or zero.
  sd_fusion_settings_t st = paper();
  st.accel_offset_lsb[0] = -32768;
  st.gyro_bias_lsb[2] = 32767;
  sd_fusion_t f1, f2;
  sd_fusion_init(&f1, &st);
  sd_fusion_init(&f2, &st);
  int nonzero_quat = 0;
  for (int i = 0; i < 3000; ++i) {
    sd_raw_sample_t in;
    for (int k = 0; k < 3; ++k) {
      in.accel_lsb[k] = (int16_t)(i & 1 ? 32767 : -32768);
      in.gyro_lsb[k] = (int16_t)(i & 2 ? 32767 : -32768);
      in.mag_lsb[k] = (int16_t)(i & 4 ? 32767 : -32768);
    }
    in.mag_fresh = 1;
    sd_fused_t o1, o2;
    sd_fusion_step(&f1, &in, &o1);
    sd_fusion_step(&f2, &in, &o2);
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(o1.cf_bam16[k], o2.cf_bam16[k]) << "sample " << i;
      ASSERT_EQ(o1.kf_bam16[k], o2.kf_bam16[k]) << "sample " << i;
    }
    double n2 = 0;
    for (int k = 0; k < 4; ++k) {
      ASSERT_EQ(o1.quat_q14[k], o2.quat_q14[k]) << "sample " << i;
      n2 += (double)o1.quat_q14[k] * o1.quat_q14[k];
    }
    if (n2 > 0) {
      ++nonzero_quat;
      EXPECT_NEAR(sqrt(n2) / 16384.0, 1.0, 0.02) << "sample " << i;
    }
  }
  RecordProperty("nonzero_quat_samples", nonzero_quat);
}

TEST(Replay, BatchMatchesStepByStepAndValidates) {
  sd_fusion_settings_t st = paper();
  auto m = smooth_motion(2500, 250, 20, 10, 5, 10);
  size_t n = m.size();
  std::vector<int16_t> a(3 * n), g(3 * n), mg(3 * n);
  std::vector<uint8_t> fr(n);
  std::mt19937 rng(1);
  for (size_t i = 0; i < n; ++i) {
    sd_raw_sample_t in;
    sdtest::make_sample(st, m[i].roll, m[i].pitch, m[i].heading, m[i].rate, &in, i % 3 == 0, &rng, 3.0);
    for (int k = 0; k < 3; ++k) {
      a[3 * i + k] = in.accel_lsb[k];
      g[3 * i + k] = in.gyro_lsb[k];
      mg[3 * i + k] = in.mag_lsb[k];
    }
    fr[i] = in.mag_fresh;
  }
  uint8_t blob[SD_FUSION_SETTINGS_SIZE];
  sd_fusion_settings_pack(&st, blob);
  std::vector<int16_t> cf(3 * n), kf(3 * n), q(4 * n);
  ASSERT_EQ(sd_replay_fixed(blob, sizeof(blob), n, a.data(), g.data(), mg.data(), fr.data(), cf.data(),
                            kf.data(), q.data()),
            0);
  std::vector<double> cfd(3 * n), kfd(3 * n), qd(4 * n);
  ASSERT_EQ(sd_replay_ref(blob, sizeof(blob), n, a.data(), g.data(), mg.data(), fr.data(), cfd.data(),
                          kfd.data(), qd.data()),
            0);
  sd_fusion_t f;
  sd_fusion_init(&f, &st);
  for (size_t i = 0; i < n; ++i) {
    sd_raw_sample_t in;
    for (int k = 0; k < 3; ++k) {
      in.accel_lsb[k] = a[3 * i + k];
      in.gyro_lsb[k] = g[3 * i + k];
      in.mag_lsb[k] = mg[3 * i + k];
    }
    in.mag_fresh = fr[i];
    sd_fused_t o;
    sd_fusion_step(&f, &in, &o);
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(o.cf_bam16[k], cf[3 * i + k]);
      ASSERT_EQ(o.kf_bam16[k], kf[3 * i + k]);
      ASSERT_LE(fabs(wrapdiff(bam16_deg(kf[3 * i + k]), kfd[3 * i + k])), 0.05);
    }
    for (int k = 0; k < 4; ++k) ASSERT_EQ(o.quat_q14[k], q[4 * i + k]);
  }
  // errors
  EXPECT_EQ(
      sd_replay_fixed(blob, 10, n, a.data(), g.data(), mg.data(), fr.data(), cf.data(), kf.data(), q.data()),
      -10);
  EXPECT_EQ(sd_replay_fixed(nullptr, sizeof(blob), n, a.data(), g.data(), mg.data(), fr.data(), cf.data(),
                            kf.data(), q.data()),
            SD_FUSION_E_NULL);
  EXPECT_EQ(sd_replay_fixed(blob, sizeof(blob), n, nullptr, g.data(), mg.data(), fr.data(), cf.data(),
                            kf.data(), q.data()),
            SD_FUSION_E_NULL);
  blob[6] = 0;
  EXPECT_EQ(sd_replay_ref(blob, sizeof(blob), n, a.data(), g.data(), mg.data(), fr.data(), cfd.data(),
                          kfd.data(), qd.data()),
            SD_FUSION_E_TAPS);
  // mag == NULL: no magnetometer data at all
  blob[6] = 10;
  EXPECT_EQ(sd_replay_fixed(blob, sizeof(blob), n, a.data(), g.data(), nullptr, nullptr, cf.data(), kf.data(),
                            q.data()),
            0);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
