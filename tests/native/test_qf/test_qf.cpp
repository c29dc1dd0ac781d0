// Native tests of sd_qf: quaternion filter, fixed point vs its double reference
// and vs ground truth on synthetic motions (slow rotation, fast rotation, magnetic
// disturbance, taps/saturation, gyro bias, start in any orientation). The synthetic
// sensor follows the MPU-6050 / HMC5883L models (noise per datasheet, 250 Hz, mag 75 Hz
// held, quantisation and saturation), generated here from a known true attitude.
#include <gtest/gtest.h>
#include <cmath>
#include <cstring>
#include <vector>
#include "sd_fusion.h"
#include "sd_qf.h"
#include "sd_qf_ref.h"

namespace {

const double kPi = 3.14159265358979323846;
const double kD2R = kPi / 180.0;

struct Quat { double w, x, y, z; };
Quat qmul(const Quat &a, const Quat &b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}
Quat qnorm(Quat q) {
  double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  return {q.w / n, q.x / n, q.y / n, q.z / n};
}
// v_body = R^T v_world for q body->world
void rot_inv(const Quat &q, const double v[3], double out[3]) {
  Quat p = {0, v[0], v[1], v[2]}, c = {q.w, -q.x, -q.y, -q.z};
  Quat r = qmul(qmul(c, p), q);
  out[0] = r.x; out[1] = r.y; out[2] = r.z;
}
Quat euler_quat(double roll_deg, double pitch_deg, double yaw_deg) {   // ZYX
  double r = roll_deg * kD2R / 2, p = pitch_deg * kD2R / 2, y = yaw_deg * kD2R / 2;
  Quat qz = {std::cos(y), 0, 0, std::sin(y)}, qy = {std::cos(p), 0, std::sin(p), 0},
       qx = {std::cos(r), std::sin(r), 0, 0};
  return qmul(qmul(qz, qy), qx);
}
double angle_deg(const Quat &a, const double b[4]) {
  double n = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2] + b[3] * b[3]);
  if (n == 0) return 180.0;
  double d = std::fabs(a.w * b[0] + a.x * b[1] + a.y * b[2] + a.z * b[3]) / n;
  return 2 * std::acos(d > 1 ? 1 : d) / kD2R;
}
double tilt_deg(const Quat &a, const double b[4]) {   // angle between the true and estimated down axes
  Quat e = qnorm({b[0], b[1], b[2], b[3]});
  double dn[3] = {0, 0, 1}, zt[3], ze[3];
  rot_inv(a, dn, zt);
  rot_inv(e, dn, ze);
  double c = zt[0] * ze[0] + zt[1] * ze[1] + zt[2] * ze[2];
  return std::acos(c > 1 ? 1 : (c < -1 ? -1 : c)) / kD2R;
}

struct Rng {   // deterministic normal noise (LCG + Box-Muller)
  uint64_t s;
  explicit Rng(uint64_t seed) : s(seed * 2654435761u + 1) {}
  double uni() { s = s * 6364136223846793005ull + 1442695040888963407ull; return ((s >> 11) + 0.5) / 9007199254740992.0; }
  double normal() { return std::sqrt(-2 * std::log(uni())) * std::cos(2 * kPi * uni()); }
};

int16_t q16(double v, double lo, double hi) {
  double r = std::floor(v + 0.5);
  return (int16_t)(r < lo ? lo : (r > hi ? hi : r));
}

// A run: truth + raw samples; rate(t) in body deg/s, optional mag disturbance, taps, bias.
struct SimRun {
  std::vector<Quat> truth;
  std::vector<sd_raw_sample_t> raw;
};
struct Motion {
  Quat q0 = {1, 0, 0, 0};
  double seconds = 30;
  double amp_dps[3] = {0, 0, 0};
  double freq_hz[3] = {0.05, 0.07, 0.04};
  double gyro_bias_dps[3] = {0, 0, 0};
  double gyro_bias_ramp_dps_per_s[3] = {0, 0, 0};   // temperature drift
  double dist_start_s = -1, dist_len_s = 0, dist_gauss[3] = {0, 0, 0};
  double tap_every_s = 0;                           // saturating accel taps
  uint64_t seed = 1;
};
const double kField[3] = {0.229 * std::cos(-37 * kD2R), 0.0, 0.229 * std::sin(-37 * kD2R)};

SimRun simulate(const Motion &m) {
  SimRun run;
  const int fs = 250, sub = 8;
  Rng rng(m.seed);
  Quat q = m.q0;
  int n = (int)(m.seconds * fs);
  int16_t mag_hold[3] = {0, 0, 0};
  for (int k = 0; k < n; k++) {
    double t = (double)k / fs;
    double w[3];
    for (int j = 0; j < 3; j++) w[j] = m.amp_dps[j] * std::sin(2 * kPi * m.freq_hz[j] * t + j);
    sd_raw_sample_t s;
    double g_ned[3] = {0, 0, -1}, f[3], mb[3], mn[3];
    rot_inv(q, g_ned, f);
    for (int j = 0; j < 3; j++) {
      double bias = m.gyro_bias_dps[j] + m.gyro_bias_ramp_dps_per_s[j] * t;
      s.gyro_lsb[j] = q16((w[j] + bias + 0.05 * rng.normal()) * 131.0, -32768, 32767);
      s.accel_lsb[j] = q16((f[j] + 0.004 * rng.normal()) * 16384.0, -32768, 32767);
    }
    if (m.tap_every_s > 0 && std::fmod(t, m.tap_every_s) < 0.008) {
      for (int j = 0; j < 3; j++) s.accel_lsb[j] = (int16_t)(j == 0 ? 32767 : -32768);
    }
    int km = (int)std::floor(t * 75 + 1e-9), kp = k ? (int)std::floor((t - 1.0 / fs) * 75 + 1e-9) : -1;
    s.mag_fresh = (uint8_t)(km != kp);
    if (s.mag_fresh) {
      for (int j = 0; j < 3; j++) mn[j] = kField[j];
      if (m.dist_start_s >= 0 && t >= m.dist_start_s && t < m.dist_start_s + m.dist_len_s)
        for (int j = 0; j < 3; j++) mn[j] += m.dist_gauss[j];
      rot_inv(q, mn, mb);
      for (int j = 0; j < 3; j++) mag_hold[j] = q16((mb[j] + 0.002 * rng.normal()) * 1090.0, -2048, 2047);
    }
    for (int j = 0; j < 3; j++) s.mag_lsb[j] = mag_hold[j];
    run.truth.push_back(q);
    run.raw.push_back(s);
    // advance the truth with sub-steps (body rate, exact exponential per sub-step)
    for (int i = 0; i < sub; i++) {
      double ts = t + (i + 0.5) / (fs * sub), wv[3];
      for (int j = 0; j < 3; j++) wv[j] = m.amp_dps[j] * std::sin(2 * kPi * m.freq_hz[j] * ts + j) * kD2R;
      double a = std::sqrt(wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]) / (fs * sub);
      if (a > 0) {
        double sa = std::sin(a / 2) / (a * fs * sub);
        q = qnorm(qmul(q, {std::cos(a / 2), wv[0] * sa, wv[1] * sa, wv[2] * sa}));
      }
    }
  }
  return run;
}

sd_fusion_settings_t settings(int16_t decl_bam16 = 0) {
  sd_fusion_settings_t s;
  std::memset(&s, 0, sizeof(s));
  s.sample_rate_hz = 250;
  s.gyro_range = SD_GYRO_250DPS;
  s.accel_range = SD_ACCEL_2G;
  s.mag_kind = SD_MAG_HMC5883L;
  s.mag_gain = 1;                 // 1090 LSB/G
  s.declination_bam16 = decl_bam16;
  sd_qf_settings_default(&s.qf);
  return s;
}

// The filter's sensor configuration for fusion settings, as sd_fusion_init derives it.
sd_qf_sensor_t sensor_of(const sd_fusion_settings_t &s) {
  sd_qf_sensor_t sn;
  sd_fusion_qf_sensor(&s, &sn);
  return sn;
}

struct Result {
  std::vector<double> fixed_err, ref_err, fixed_vs_ref, tilt_err;
  std::vector<uint8_t> status;
  int32_t bias_q16[3];
};
Result run_filters(const SimRun &run, const sd_fusion_settings_t &s) {
  sd_qf_t fx;
  sd_qf_ref_t fr;
  const sd_qf_sensor_t sn = sensor_of(s);
  sd_qf_init(&fx, &s.qf, &sn);
  sd_qf_ref_init(&fr, &s.qf, &sn);
  Result r;
  for (size_t k = 0; k < run.raw.size(); k++) {
    int16_t q14[4];
    double qd[4], qf[4];
    sd_qf_update(&fx, &s.qf, &sn, &run.raw[k], q14);
    sd_qf_ref_update(&fr, &s.qf, &sn, &run.raw[k], qd);
    for (int i = 0; i < 4; i++) qf[i] = q14[i] / 16384.0;
    r.fixed_err.push_back(angle_deg(run.truth[k], qf));
    r.ref_err.push_back(angle_deg(run.truth[k], qd));
    r.tilt_err.push_back(tilt_deg(run.truth[k], qf));
    Quat qdq = {qd[0], qd[1], qd[2], qd[3]};
    r.fixed_vs_ref.push_back(angle_deg(qdq, qf));
    r.status.push_back(fx.status);
  }
  std::memcpy(r.bias_q16, fx.bias_q16, sizeof(r.bias_q16));
  return r;
}
double rms(const std::vector<double> &v, size_t from = 0, size_t to = 0) {
  if (!to || to > v.size()) to = v.size();
  double s = 0;
  for (size_t i = from; i < to; i++) s += v[i] * v[i];
  return std::sqrt(s / (double)(to - from));
}
double vmax(const std::vector<double> &v, size_t from = 0) {
  double m = 0;
  for (size_t i = from; i < v.size(); i++) m = v[i] > m ? v[i] : m;
  return m;
}

}  // namespace

TEST(Qf, SettingsPackUnpackRoundTrip) {
  sd_qf_settings_t a, b;
  sd_qf_settings_default(&a);
  a.acc_tau_ms = 0x1234;
  a.mag_reject_max_s = 77;
  uint8_t blob[SD_QF_SETTINGS_SIZE];
  sd_qf_settings_pack(&a, blob);
  EXPECT_EQ(blob[0], 1);               // enabled by default
  EXPECT_EQ(blob[2], 0x34);            // little endian
  EXPECT_EQ(blob[3], 0x12);
  for (int i = 22; i < SD_QF_SETTINGS_SIZE; i++) EXPECT_EQ(blob[i], 0);
  sd_qf_settings_unpack(&b, blob);
  EXPECT_EQ(b.acc_tau_ms, 0x1234);
  EXPECT_EQ(b.mag_reject_max_s, 77);
  EXPECT_EQ(b.mag_tau_ms, a.mag_tau_ms);
  EXPECT_EQ(b.options, a.options);
  EXPECT_LE(sizeof(sd_qf_t), 80u);     // UNO RAM target (AVR size is printed by make bench-qf)
}

TEST(Qf, DisabledAndBadConfigGiveZeroQuaternion) {
  Motion m;
  m.seconds = 1;
  SimRun run = simulate(m);
  sd_fusion_settings_t s = settings();
  s.qf.enabled = 0;
  sd_qf_t fx;
  sd_qf_sensor_t sn = sensor_of(s);
  sd_qf_init(&fx, &s.qf, &sn);
  int16_t q14[4] = {1, 1, 1, 1};
  sd_qf_update(&fx, &s.qf, &sn, &run.raw[0], q14);
  for (int i = 0; i < 4; i++) EXPECT_EQ(q14[i], 0);
  s = settings();
  s.sample_rate_hz = 10;               // out of range: flagged, output zero, no crash
  sn = sensor_of(s);
  sd_qf_init(&fx, &s.qf, &sn);
  EXPECT_TRUE(fx.status & SD_QF_ST_BAD_CONFIG);
  sd_qf_update(&fx, &s.qf, &sn, &run.raw[0], q14);
  for (int i = 0; i < 4; i++) EXPECT_EQ(q14[i], 0);
  sd_qf_ref_t fr;
  double qd[4];
  sd_qf_ref_init(&fr, &s.qf, &sn);
  sd_qf_ref_update(&fr, &s.qf, &sn, &run.raw[0], qd);
  for (int i = 0; i < 4; i++) EXPECT_EQ(qd[i], 0.0);
}

TEST(Qf, StartsInAnyOrientation) {
  const double rolls[] = {0, 45, 90, 135, 180, -90};
  const double pitches[] = {0, 60, -75, 89};
  const double yaws[] = {0, 170, -100};
  for (double r : rolls)
    for (double p : pitches)
      for (double y : yaws) {
        Motion m;
        m.seconds = 3;
        m.q0 = euler_quat(r, p, y);
        SimRun run = simulate(m);
        Result res = run_filters(run, settings());
        SCOPED_TRACE(testing::Message() << "roll " << r << " pitch " << p << " yaw " << y);
        EXPECT_LT(vmax(res.fixed_err, 250), 1.0);       // within 1 deg after 1 s
        EXPECT_LT(vmax(res.ref_err, 250), 1.0);
        EXPECT_TRUE(res.status.back() & SD_QF_ST_TILT_INIT);
        EXPECT_TRUE(res.status.back() & SD_QF_ST_HEAD_INIT);
      }
}

struct Case { const char *name; Motion m; double max_rms_deg; };

TEST(Qf, FixedWithinTenthDegreeOfReferenceAndAccurate) {
  std::vector<Case> cases;
  Case slow = {"slow rotation", Motion(), 1.0};
  slow.m.seconds = 60; slow.m.amp_dps[0] = 10; slow.m.amp_dps[1] = 8; slow.m.amp_dps[2] = 15;
  slow.m.q0 = euler_quat(20, -10, 40);
  Case fast = {"fast rotation", Motion(), 1.5};
  fast.m.seconds = 30; fast.m.amp_dps[0] = 150; fast.m.amp_dps[1] = 120; fast.m.amp_dps[2] = 200;
  fast.m.freq_hz[0] = 0.7; fast.m.freq_hz[1] = 1.1; fast.m.freq_hz[2] = 0.5; fast.m.seed = 7;
  Case mag = {"magnetic disturbance", Motion(), 1.0};
  mag.m.seconds = 60; mag.m.amp_dps[0] = 10; mag.m.amp_dps[2] = 20;
  mag.m.dist_start_s = 20; mag.m.dist_len_s = 10;
  mag.m.dist_gauss[0] = 0.2; mag.m.dist_gauss[1] = -0.25; mag.m.dist_gauss[2] = 0.1; mag.m.seed = 3;
  Case taps = {"taps + bias drift", Motion(), 1.0};
  taps.m.seconds = 40; taps.m.amp_dps[0] = 20; taps.m.amp_dps[1] = 15; taps.m.tap_every_s = 0.5;
  taps.m.gyro_bias_ramp_dps_per_s[0] = 0.005; taps.m.gyro_bias_ramp_dps_per_s[2] = -0.005; taps.m.seed = 11;
  cases.push_back(slow); cases.push_back(fast); cases.push_back(mag); cases.push_back(taps);
  for (const Case &c : cases) {
    SCOPED_TRACE(c.name);
    SimRun run = simulate(c.m);
    Result res = run_filters(run, settings());
    size_t skip = 5 * 250;
    double fx_ref = rms(res.fixed_vs_ref, skip);
    EXPECT_LT(fx_ref, 0.1) << "fixed vs double reference, RMS deg";
    EXPECT_LT(rms(res.fixed_err, skip), c.max_rms_deg);
    EXPECT_LT(rms(res.ref_err, skip), c.max_rms_deg);
    EXPECT_LT(rms(res.tilt_err, skip), 0.7 * c.max_rms_deg);
    std::printf("[ %-22s ] RMS error fixed %.3f deg, ref %.3f deg, fixed vs ref %.4f deg\n", c.name,
                rms(res.fixed_err, skip), rms(res.ref_err, skip), fx_ref);
  }
}

TEST(Qf, MagneticDisturbanceCannotTiltAndIsRejected) {
  Motion m;
  m.seconds = 40;
  m.q0 = euler_quat(5, -3, 60);
  m.dist_start_s = 15; m.dist_len_s = 10;
  m.dist_gauss[0] = 0.3; m.dist_gauss[1] = 0.3; m.dist_gauss[2] = -0.2;   // larger than the Earth field
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  int flagged = 0;
  for (size_t k = 16 * 250; k < 25 * 250; k++) flagged += (res.status[k] & SD_QF_ST_MAG_DIST) != 0;
  EXPECT_GT(flagged, 8 * 250);                     // detected almost all the time
  EXPECT_LT(vmax(res.tilt_err, 5 * 250), 0.5);     // heading-only: tilt untouched
  EXPECT_LT(vmax(res.fixed_err, 5 * 250), 1.0);    // heading held by the gyro meanwhile
  EXPECT_FALSE(res.status.back() & SD_QF_ST_MAG_DIST);
  // without rejection the disturbance turns the heading far away (the test is meaningful)
  sd_fusion_settings_t s = settings();
  s.qf.options &= (uint8_t)~SD_QF_OPT_MAG_REJECT;
  Result raw = run_filters(run, s);
  EXPECT_GT(vmax(raw.fixed_err, 5 * 250), 10.0);
  EXPECT_LT(vmax(raw.tilt_err, 5 * 250), 0.5);     // still no tilt
}

TEST(Qf, SaturatedAccelerometerSamplesAreIgnored) {
  Motion m;
  m.seconds = 20;
  m.amp_dps[0] = 20;
  m.tap_every_s = 0.25;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  int sat = 0;
  for (uint8_t st : res.status) sat += (st & SD_QF_ST_ACC_SAT) != 0;
  EXPECT_GT(sat, 50);     // flagged on accelerometer turns (every 2nd sample)
  EXPECT_LT(vmax(res.fixed_err, 250), 1.0);
}

TEST(Qf, LearnsGyroBiasAtRestAndInMotion) {
  // rest: 0.3 deg/s bias on every axis (below the 0.5 deg/s rest threshold)
  Motion m;
  m.seconds = 30;
  m.gyro_bias_dps[0] = 0.3; m.gyro_bias_dps[1] = -0.3; m.gyro_bias_dps[2] = 0.3;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  for (int j = 0; j < 3; j++)
    EXPECT_NEAR(res.bias_q16[j] / 65536.0 / 131.0, m.gyro_bias_dps[j], 0.02);
  EXPECT_TRUE(res.status.back() & SD_QF_ST_REST);
  EXPECT_LT(vmax(res.fixed_err, 250), 1.0);
  // motion: 1 deg/s bias (above the rest threshold) while rotating, learnt by the integral term
  Motion mm;
  mm.seconds = 120;
  mm.amp_dps[0] = 15; mm.amp_dps[1] = 10; mm.amp_dps[2] = 25;
  mm.gyro_bias_dps[0] = 1.0; mm.gyro_bias_dps[1] = -0.7; mm.gyro_bias_dps[2] = 0.8;
  SimRun r2 = simulate(mm);
  Result res2 = run_filters(r2, settings());
  for (int j = 0; j < 3; j++)
    EXPECT_NEAR(res2.bias_q16[j] / 65536.0 / 131.0, mm.gyro_bias_dps[j], 0.2);   // measured 0.11 after 120 s
  EXPECT_LT(rms(res2.fixed_err, 60 * 250), 1.0);
}

TEST(Qf, DeclinationRotatesHeading) {
  Motion m;
  m.seconds = 5;
  SimRun run = simulate(m);   // the field has declination 0: with -20 deg set, truth is yawed by -20
  int16_t decl = (int16_t)std::lround(-20.0 / 180.0 * 32768);
  sd_fusion_settings_t s = settings(decl);
  sd_qf_t fx;
  const sd_qf_sensor_t sn = sensor_of(s);
  sd_qf_init(&fx, &s.qf, &sn);
  int16_t q14[4];
  for (const sd_raw_sample_t &r : run.raw) sd_qf_update(&fx, &s.qf, &sn, &r, q14);
  Quat want = euler_quat(0, 0, -20);
  double qf[4] = {q14[0] / 16384.0, q14[1] / 16384.0, q14[2] / 16384.0, q14[3] / 16384.0};
  EXPECT_LT(angle_deg(want, qf), 0.5);
  double n = std::sqrt(qf[0] * qf[0] + qf[1] * qf[1] + qf[2] * qf[2] + qf[3] * qf[3]);
  EXPECT_NEAR(n, 1.0, 5e-4);          // output is a unit quaternion in Q14
  EXPECT_GE(q14[0], 0);               // canonical sign w >= 0
}

TEST(Qf, WithoutMagnetometerTiltStillConverges) {
  Motion m;
  m.seconds = 10;
  m.q0 = euler_quat(30, 20, 0);
  SimRun run = simulate(m);
  sd_fusion_settings_t s = settings();
  s.mag_kind = SD_MAG_NONE;
  Result res = run_filters(run, s);
  EXPECT_LT(vmax(res.tilt_err, 250), 0.5);
  EXPECT_TRUE(res.status.back() & SD_QF_ST_NO_MAG);
}

int main(int argc, char **argv) {
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
