// Native tests of sd_qf: quaternion filter, fixed point vs its double reference and vs
// ground truth on synthetic motions (slow rotation, fast rotation, magnetic disturbance,
// taps/saturation, gyro bias, start in any orientation, strong linear acceleration, rest and
// bias after motion, a wrong bias, a magnet that approaches and stays). The synthetic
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

struct Quat {
  double w, x, y, z;
};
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
  out[0] = r.x;
  out[1] = r.y;
  out[2] = r.z;
}
Quat euler_quat(double roll_deg, double pitch_deg, double yaw_deg) {  // ZYX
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
double tilt_deg(const Quat &a, const double b[4]) {  // angle between the true and estimated down axes
  Quat e = qnorm({b[0], b[1], b[2], b[3]});
  double dn[3] = {0, 0, 1}, zt[3], ze[3];
  rot_inv(a, dn, zt);
  rot_inv(e, dn, ze);
  double c = zt[0] * ze[0] + zt[1] * ze[1] + zt[2] * ze[2];
  return std::acos(c > 1 ? 1 : (c < -1 ? -1 : c)) / kD2R;
}

struct Rng {  // deterministic normal noise (LCG + Box-Muller)
  uint64_t s;
  explicit Rng(uint64_t seed) : s(seed * 2654435761u + 1) {}
  double uni() {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    return ((s >> 11) + 0.5) / 9007199254740992.0;
  }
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
  double gyro_bias_ramp_dps_per_s[3] = {0, 0, 0};  // temperature drift
  double dist_start_s = -1, dist_len_s = 0, dist_gauss[3] = {0, 0, 0};
  double tap_every_s = 0;                                 // saturating accel taps (alternating sign)
  double lin_start_s = -1, lin_end_s = 0;                 // linear acceleration (NED x, y) in this window:
  double lin_g[2] = {0, 0}, lin_hz[2] = {1.0, 0.75};      //   lin_g cos(2 pi lin_hz (t - start)): back and
                                                          //   forth, at rest again after whole periods
  double rate_start_s = 0, rate_end_s = 1e9;              // the rotation is on in this window only
  double bias_step_s = -1, bias_step_dps[3] = {0, 0, 0};  // gyro bias jumps by this at bias_step_s
  double dist_ramp_s = 0;                                 // disturbance ramps in / out over this time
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
    int on = t >= m.rate_start_s && t < m.rate_end_s;
    for (int j = 0; j < 3; j++) w[j] = on ? m.amp_dps[j] * std::sin(2 * kPi * m.freq_hz[j] * t + j) : 0.0;
    sd_raw_sample_t s;
    double g_ned[3] = {0, 0, -1}, f[3], mb[3], mn[3];
    if (t >= m.lin_start_s && t < m.lin_end_s)
      for (int j = 0; j < 2; j++)
        g_ned[j] += m.lin_g[j] * std::cos(2 * kPi * m.lin_hz[j] * (t - m.lin_start_s));
    rot_inv(q, g_ned, f);  // specific force = C^T (a - g), in g (NED, g = (0, 0, 1))
    for (int j = 0; j < 3; j++) {
      double bias = m.gyro_bias_dps[j] + m.gyro_bias_ramp_dps_per_s[j] * t;
      if (m.bias_step_s >= 0 && t >= m.bias_step_s) bias += m.bias_step_dps[j];
      s.gyro_lsb[j] = q16((w[j] + bias + 0.05 * rng.normal()) * 131.0, -32768, 32767);
      s.accel_lsb[j] = q16((f[j] + 0.004 * rng.normal()) * 16384.0, -32768, 32767);
    }
    if (m.tap_every_s > 0 && std::fmod(t, m.tap_every_s) < 0.008) {  // knocks from alternating sides
      int odd = (int)std::floor(t / m.tap_every_s) & 1;
      for (int j = 0; j < 3; j++) s.accel_lsb[j] = (int16_t)((j == 0) != (odd != 0) ? 32767 : -32768);
    }
    int km = (int)std::floor(t * 75 + 1e-9), kp = k ? (int)std::floor((t - 1.0 / fs) * 75 + 1e-9) : -1;
    s.mag_fresh = (uint8_t)(km != kp);
    if (s.mag_fresh) {
      for (int j = 0; j < 3; j++) mn[j] = kField[j];
      if (m.dist_start_s >= 0 && t >= m.dist_start_s && t < m.dist_start_s + m.dist_len_s) {
        double u = 1.0, r = m.dist_ramp_s, a = t - m.dist_start_s, b = m.dist_start_s + m.dist_len_s - t;
        if (r > 0) u = std::fmin(1.0, std::fmin(a, b) / r);  // approaches and leaves slowly
        for (int j = 0; j < 3; j++) mn[j] += u * m.dist_gauss[j];
      }
      rot_inv(q, mn, mb);
      for (int j = 0; j < 3; j++) mag_hold[j] = q16((mb[j] + 0.002 * rng.normal()) * 1090.0, -2048, 2047);
    }
    for (int j = 0; j < 3; j++) s.mag_lsb[j] = mag_hold[j];
    run.truth.push_back(q);
    run.raw.push_back(s);
    // advance the truth with sub-steps (body rate, exact exponential per sub-step)
    for (int i = 0; i < sub; i++) {
      double ts = t + (i + 0.5) / (fs * sub), wv[3];
      int on2 = ts >= m.rate_start_s && ts < m.rate_end_s;
      for (int j = 0; j < 3; j++)
        wv[j] = on2 ? m.amp_dps[j] * std::sin(2 * kPi * m.freq_hz[j] * ts + j) * kD2R : 0.0;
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
  s.mag_gain = 1;  // 1090 LSB/G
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

// The start-up gain (about 1/n) counts n to 65535 samples; the inclination and heading time
// constants are clamped so that it always ends (2^13 accelerometer turns, 2^15 samples), and
// the defaults are not touched by the clamp.
TEST(Qf, GainShiftsAreClampedSoThatTheStartUpEnds) {
  EXPECT_EQ(sd_qf_incl_shift(2000, 250), sd_qf_tau_shift(2000, 125));
  EXPECT_EQ(sd_qf_incl_shift(2000, 250), 8);
  EXPECT_EQ(sd_qf_heading_shift(9000, 250), sd_qf_tau_shift(9000, 250));
  EXPECT_EQ(sd_qf_incl_shift(65535, 1000), SD_QF_ACC_SH_MAX);
  EXPECT_EQ(sd_qf_heading_shift(65535, 1000), SD_QF_MAG_SH_MAX);
  EXPECT_GT(sd_qf_tau_shift(65535, 500), SD_QF_ACC_SH_MAX);  // what the clamp is for
  EXPECT_GT(sd_qf_tau_shift(65535, 1000), SD_QF_MAG_SH_MAX);
  // the start-up shift reaches both limits before the sample count saturates
  EXPECT_GT(sd_qf_boost_shift(65535 >> 1), SD_QF_ACC_SH_MAX);
  EXPECT_GE(sd_qf_boost_shift(65535), SD_QF_MAG_SH_MAX);
}

TEST(Qf, SettingsPackUnpackRoundTrip) {
  sd_qf_settings_t a, b;
  sd_qf_settings_default(&a);
  a.acc_tau_ms = 0x1234;
  a.mag_reject_max_s = 77;
  uint8_t blob[SD_QF_SETTINGS_SIZE];
  sd_qf_settings_pack(&a, blob);
  EXPECT_EQ(blob[0], 1);     // enabled by default
  EXPECT_EQ(blob[2], 0x34);  // little endian
  EXPECT_EQ(blob[3], 0x12);
  for (int i = 22; i < SD_QF_SETTINGS_SIZE; i++) EXPECT_EQ(blob[i], 0);
  sd_qf_settings_unpack(&b, blob);
  EXPECT_EQ(b.acc_tau_ms, 0x1234);
  EXPECT_EQ(b.mag_reject_max_s, 77);
  EXPECT_EQ(b.mag_tau_ms, a.mag_tau_ms);
  EXPECT_EQ(b.options, a.options);
  EXPECT_LE(sizeof(sd_qf_t), 108u);  // UNO RAM target (AVR size is printed by make bench-qf)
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
  s.sample_rate_hz = 10;  // out of range: flagged, output zero, no crash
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
        EXPECT_LT(vmax(res.fixed_err, 250), 1.0);  // within 1 deg after 1 s
        EXPECT_LT(vmax(res.ref_err, 250), 1.0);
        EXPECT_TRUE(res.status.back() & SD_QF_ST_TILT_INIT);
        EXPECT_TRUE(res.status.back() & SD_QF_ST_HEAD_INIT);
      }
}

struct Case {
  const char *name;
  Motion m;
  double max_rms_deg;
};

TEST(Qf, FixedWithinTenthDegreeOfReferenceAndAccurate) {
  std::vector<Case> cases;
  Case slow = {"slow rotation", Motion(), 1.0};
  slow.m.seconds = 60;
  slow.m.amp_dps[0] = 10;
  slow.m.amp_dps[1] = 8;
  slow.m.amp_dps[2] = 15;
  slow.m.q0 = euler_quat(20, -10, 40);
  Case fast = {"fast rotation", Motion(), 1.5};
  fast.m.seconds = 30;
  fast.m.amp_dps[0] = 150;
  fast.m.amp_dps[1] = 120;
  fast.m.amp_dps[2] = 200;
  fast.m.freq_hz[0] = 0.7;
  fast.m.freq_hz[1] = 1.1;
  fast.m.freq_hz[2] = 0.5;
  fast.m.seed = 7;
  Case mag = {"magnetic disturbance", Motion(), 1.0};
  mag.m.seconds = 60;
  mag.m.amp_dps[0] = 10;
  mag.m.amp_dps[2] = 20;
  mag.m.dist_start_s = 20;
  mag.m.dist_len_s = 10;
  mag.m.dist_gauss[0] = 0.2;
  mag.m.dist_gauss[1] = -0.25;
  mag.m.dist_gauss[2] = 0.1;
  mag.m.seed = 3;
  Case taps = {"taps + bias drift", Motion(), 1.0};
  taps.m.seconds = 40;
  taps.m.amp_dps[0] = 20;
  taps.m.amp_dps[1] = 15;
  taps.m.tap_every_s = 0.5;
  taps.m.gyro_bias_ramp_dps_per_s[0] = 0.005;
  taps.m.gyro_bias_ramp_dps_per_s[2] = -0.005;
  taps.m.seed = 11;
  cases.push_back(slow);
  cases.push_back(fast);
  cases.push_back(mag);
  cases.push_back(taps);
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
  m.dist_start_s = 15;
  m.dist_len_s = 10;
  m.dist_gauss[0] = 0.3;
  m.dist_gauss[1] = 0.3;
  m.dist_gauss[2] = -0.2;  // larger than the Earth field
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  int flagged = 0;
  for (size_t k = 16 * 250; k < 25 * 250; k++) flagged += (res.status[k] & SD_QF_ST_MAG_DIST) != 0;
  EXPECT_GT(flagged, 8 * 250);                   // detected almost all the time
  EXPECT_LT(vmax(res.tilt_err, 5 * 250), 0.5);   // heading-only: tilt untouched
  EXPECT_LT(vmax(res.fixed_err, 5 * 250), 1.0);  // heading held by the gyro meanwhile
  EXPECT_FALSE(res.status.back() & SD_QF_ST_MAG_DIST);
  // without rejection the disturbance turns the heading far away (the test is meaningful)
  sd_fusion_settings_t s = settings();
  s.qf.options &= (uint8_t)~SD_QF_OPT_MAG_REJECT;
  Result raw = run_filters(run, s);
  EXPECT_GT(vmax(raw.fixed_err, 5 * 250), 10.0);
  EXPECT_LT(vmax(raw.tilt_err, 5 * 250), 0.5);  // still no tilt
}

TEST(Qf, SaturatedAccelerometerSamplesAreFlaggedAndUsed) {
  Motion m;
  m.seconds = 20;
  m.amp_dps[0] = 20;
  m.tap_every_s = 0.25;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  int sat = 0;
  for (uint8_t st : res.status) sat += (st & SD_QF_ST_ACC_SAT) != 0;
  EXPECT_GT(sat, 50);                        // flagged on accelerometer turns (every 2nd sample)
  EXPECT_LT(vmax(res.fixed_err, 250), 2.0);  // 2 saturated samples in 62, all axes at full scale
}

// The first sample from t_s on, and the fraction of samples in [from_s, to_s) with the flag.
size_t first_with(const Result &r, uint8_t flag, double t_s) {
  for (size_t k = (size_t)(t_s * 250); k < r.status.size(); k++)
    if (r.status[k] & flag) return k;
  return r.status.size();
}
double fraction_with(const Result &r, uint8_t flag, double from_s, double to_s) {
  size_t a = (size_t)(from_s * 250), b = (size_t)(to_s * 250), n = 0;
  for (size_t k = a; k < b; k++) n += (r.status[k] & flag) != 0;
  return (double)n / (double)(b - a);
}

TEST(Qf, LearnsGyroBiasAtRest) {
  // 0.3 deg/s bias on every axis (below the 0.5 deg/s rest threshold)
  Motion m;
  m.seconds = 30;
  m.gyro_bias_dps[0] = 0.3;
  m.gyro_bias_dps[1] = -0.3;
  m.gyro_bias_dps[2] = 0.3;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  for (int j = 0; j < 3; j++) EXPECT_NEAR(res.bias_q16[j] / 65536.0 / 131.0, m.gyro_bias_dps[j], 0.02);
  EXPECT_TRUE(res.status.back() & SD_QF_ST_REST);
  EXPECT_LT(first_with(res, SD_QF_ST_REST, 0), 3u * 250);  // rest within 3 s of the start
  EXPECT_LT(vmax(res.fixed_err, 5 * 250), 1.5);
}

// Strong linear acceleration (1.5 g and 1.2 g, 0.75-1 Hz, NED x/y, for 40 s, the +-2 g range
// saturates) while turning: all samples go into the low-pass, where the acceleration
// averages out; no sample is gated away, so the inclination holds.
TEST(Qf, LinearAccelerationDoesNotTiltTheEstimate) {
  Motion m;
  m.seconds = 60;
  m.q0 = euler_quat(10, -5, 30);
  m.amp_dps[0] = 20;
  m.amp_dps[1] = 15;
  m.amp_dps[2] = 30;
  m.rate_start_s = 8;
  m.rate_end_s = 48;
  m.lin_start_s = 8;
  m.lin_end_s = 48;
  m.lin_g[0] = 1.5;
  m.lin_g[1] = 1.2;
  m.seed = 5;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  int sat = 0;
  for (uint8_t st : res.status) sat += (st & SD_QF_ST_ACC_SAT) != 0;
  EXPECT_GT(sat, 50);                                    // the accelerometer does saturate
  EXPECT_LT(vmax(res.tilt_err, 8 * 250), 2.5);           // measured 1.3 deg
  EXPECT_LT(rms(res.tilt_err, 8 * 250, 48 * 250), 1.2);  // measured 0.65 deg
  EXPECT_LT(rms(res.fixed_vs_ref, 5 * 250), 0.1);
  EXPECT_LT(vmax(res.fixed_err, 52 * 250), 0.5);  // standing error after the motion
  std::printf("[ linear acceleration    ] tilt RMS %.2f deg (max %.2f) during, error after %.2f deg\n",
              rms(res.tilt_err, 8 * 250, 48 * 250), vmax(res.tilt_err, 8 * 250),
              vmax(res.fixed_err, 52 * 250));
}

// Rest, 60 s of motion with linear acceleration during which the gyro bias changes by
// ~0.4 deg/s (temperature), rest: rest is detected again within seconds of the motion's end
// and the new bias is learnt; the standing error after the motion is small.
TEST(Qf, RestDetectedAgainAndBiasReacquiredAfterMotion) {
  Motion m;
  m.seconds = 90;
  m.gyro_bias_dps[0] = 0.2;
  m.gyro_bias_dps[1] = -0.1;
  m.gyro_bias_dps[2] = 0.15;
  m.bias_step_s = 30;
  m.bias_step_dps[0] = 0.4;
  m.bias_step_dps[1] = -0.3;
  m.bias_step_dps[2] = 0.35;
  m.amp_dps[0] = 40;
  m.amp_dps[1] = 30;
  m.amp_dps[2] = 60;
  m.freq_hz[0] = 0.3;
  m.freq_hz[1] = 0.45;
  m.freq_hz[2] = 0.2;
  m.rate_start_s = 10;
  m.rate_end_s = 70;
  m.lin_start_s = 10;
  m.lin_end_s = 70;
  m.lin_g[0] = 1.0;
  m.lin_g[1] = 0.8;
  m.seed = 9;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  EXPECT_GT(fraction_with(res, SD_QF_ST_REST, 6, 10), 0.8);    // rest before the motion
  EXPECT_LT(fraction_with(res, SD_QF_ST_REST, 11, 69), 0.02);  // not during it
  size_t again = first_with(res, SD_QF_ST_REST, 70);
  EXPECT_LT(again, 75u * 250);  // again within 5 s
  EXPECT_GT(fraction_with(res, SD_QF_ST_REST, 76, 90), 0.95);
  for (int j = 0; j < 3; j++)
    EXPECT_NEAR(res.bias_q16[j] / 65536.0 / 131.0, m.gyro_bias_dps[j] + m.bias_step_dps[j], 0.03);
  EXPECT_LT(vmax(res.fixed_err, 80 * 250), 3.0);  // standing error at the end
  EXPECT_LT(rms(res.fixed_vs_ref, 5 * 250), 0.1);
  std::printf("[ after motion           ] rest again after %.2f s, error at the end %.2f deg, RMS %.2f deg\n",
              again / 250.0 - 70, vmax(res.fixed_err, 80 * 250), rms(res.fixed_err, 5 * 250));
}

// A bias estimate that disagrees with a still gyro by more than the rest threshold (here an
// uncalibrated 2 deg/s turn-on bias) does not hide the rest: after bias_forget_ms (4 s) of
// stillness the estimate is replaced by the gyro low-pass, then refined as usual.
TEST(Qf, WrongBiasIsForgottenAtRest) {
  Motion m;
  m.seconds = 20;
  m.gyro_bias_dps[0] = 2.0;
  m.gyro_bias_dps[1] = -1.5;
  m.gyro_bias_dps[2] = 1.2;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  size_t first = first_with(res, SD_QF_ST_REST, 0);
  EXPECT_GE(first, (size_t)(settings().qf.bias_forget_ms / 4) - 1);  // not before the forget time
  EXPECT_LT(first, 6u * 250);
  for (int j = 0; j < 3; j++) EXPECT_NEAR(res.bias_q16[j] / 65536.0 / 131.0, m.gyro_bias_dps[j], 0.02);
  EXPECT_LT(vmax(res.fixed_err, 18 * 250), 1.0);
  EXPECT_LT(rms(res.fixed_vs_ref, 5 * 250), 0.1);
}

// A slow steady turn about a horizontal axis (~1 deg/s) is not rest: the gyro agrees with its
// low-pass, but disagrees with the bias by more than rest_th, and before bias_forget_ms the
// accelerometer leaves the place it had when the stillness began.
TEST(Qf, SlowTurnIsNotTakenForRest) {
  Motion m;
  m.seconds = 40;
  m.amp_dps[1] = 1.15;
  m.freq_hz[1] = 0.004;  // body y: 1.15 sin(2 pi 0.004 t + 1) = 0.97..1.15 deg/s all the run
  m.q0 = euler_quat(0, 0, 20);
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  EXPECT_LT(fraction_with(res, SD_QF_ST_REST, 10, 40), 0.05);
  for (int j = 0; j < 3; j++) EXPECT_LT(std::fabs(res.bias_q16[j] / 65536.0 / 131.0), 0.3);
  EXPECT_LT(vmax(res.fixed_err, 5 * 250), 1.0);
}

// A magnet approaches over 8 s, stays 30 s (0.35 G on a 0.229 G field) and leaves while the
// board turns: the slow approach is caught against the learnt reference (the reference is
// only learnt from undisturbed readings), the heading is held by the gyro meanwhile, and
// the field is used again once undisturbed for 0.5 s.
TEST(Qf, MagnetApproachingAndStayingIsRejected) {
  Motion m;
  m.seconds = 70;
  m.amp_dps[0] = 8;
  m.amp_dps[2] = 20;
  m.dist_start_s = 12;
  m.dist_len_s = 46;
  m.dist_ramp_s = 8;
  m.dist_gauss[0] = -0.25;
  m.dist_gauss[1] = 0.2;
  m.dist_gauss[2] = 0.15;
  m.seed = 13;
  SimRun run = simulate(m);
  Result res = run_filters(run, settings());
  EXPECT_GT(fraction_with(res, SD_QF_ST_MAG_DIST, 22, 48), 0.95);
  EXPECT_LT(vmax(res.fixed_err, 5 * 250), 2.0);
  EXPECT_LT(fraction_with(res, SD_QF_ST_MAG_DIST, 62, 70), 0.05);
  EXPECT_LT(rms(res.fixed_vs_ref, 5 * 250), 0.1);
  sd_fusion_settings_t s = settings();
  s.qf.options &= (uint8_t)~SD_QF_OPT_MAG_REJECT;
  Result raw = run_filters(run, s);
  EXPECT_GT(vmax(raw.fixed_err, 5 * 250), 10.0);  // without rejection the heading follows it
  std::printf("[ magnet                 ] max error %.2f deg (without rejection %.1f deg)\n",
              vmax(res.fixed_err, 5 * 250), vmax(raw.fixed_err, 5 * 250));
}

TEST(Qf, DeclinationRotatesHeading) {
  Motion m;
  m.seconds = 5;
  SimRun run = simulate(m);  // the field has declination 0: with -20 deg set, truth is yawed by -20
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
  EXPECT_NEAR(n, 1.0, 5e-4);  // output is a unit quaternion in Q14
  EXPECT_GE(q14[0], 0);       // canonical sign w >= 0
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
