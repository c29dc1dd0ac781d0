// Test helper shared by the core's native tests: synthesises raw GY-87 samples (already
// axis-mapped to the body FRD frame) from a known orientation, body rates and field.
#ifndef SD_TEST_SIM_H
#define SD_TEST_SIM_H
#include <math.h>
#include <stdint.h>
#include <random>
#include "sd_attitude.h"
#include "sd_fusion.h"

namespace sdtest {
static const double kDeg = 3.14159265358979323846 / 180.0;

inline int16_t sat16(double v) {
  double r = floor(v + 0.5);
  if (r > 32767) return 32767;
  if (r < -32768) return -32768;
  return (int16_t)r;
}

// Earth field in NED (gauss): horizontal 0.2 G north, 0.3 G down (dip ~56 deg).
struct Field {
  double n = 0.2, e = 0.0, d = 0.3;
};

// Fill `s` with the sensor readings of a body at (roll, pitch, heading) deg with body
// rates (p, q, r) dps, at rest otherwise. lsb scales from the settings; noise sigma in LSB.
inline void make_sample(const sd_fusion_settings_t &st, double roll, double pitch, double heading,
                        const double rate_dps[3], sd_raw_sample_t *s, bool mag_fresh,
                        std::mt19937 *rng = nullptr, double noise_lsb = 0.0,
                        const double gyro_bias_dps[3] = nullptr, Field fld = Field()) {
  double r[9];
  sd_euler_to_dcm_ref(roll, pitch, heading, r);
  // specific force in body: f = R^T (0, 0, -1 g)
  double f[3], m[3];
  for (int i = 0; i < 3; ++i) {
    f[i] = -r[6 + i];
    m[i] = r[i] * fld.n + r[3 + i] * fld.e + r[6 + i] * fld.d;
  }
  const double alsb = 16384 >> st.accel_range;
  const double glsb = (st.gyro_range == 0   ? 131.0
                       : st.gyro_range == 1 ? 65.5
                       : st.gyro_range == 2 ? 32.8
                                            : 16.4);
  static const double hmc[8] = {1370, 1090, 820, 660, 440, 390, 330, 230};
  const double mlsb =
      st.mag_kind == SD_MAG_QMC5883L ? (st.mag_gain ? 3000.0 : 12000.0) : hmc[st.mag_gain & 7];
  std::normal_distribution<double> nd(0.0, 1.0);
  auto n = [&]() { return (rng && noise_lsb > 0) ? noise_lsb * nd(*rng) : 0.0; };
  for (int i = 0; i < 3; ++i) {
    s->accel_lsb[i] = sat16(f[i] * alsb + n() + st.accel_offset_lsb[i]);
    double b = gyro_bias_dps ? gyro_bias_dps[i] : 0.0;
    s->gyro_lsb[i] = sat16((rate_dps[i] + b) * glsb + n() + st.gyro_bias_lsb[i]);
    s->mag_lsb[i] = sat16(m[i] * mlsb + n() + st.mag_hard_iron_lsb[i]);
  }
  s->mag_fresh = mag_fresh ? 1 : 0;
}

inline double bam16_deg(int16_t b) { return b * (180.0 / 32768.0); }
inline double wrapdiff(double a, double b) {
  double d = fmod(a - b + 540.0, 360.0);
  if (d < 0) d += 360.0;
  return d - 180.0;
}
}  // namespace sdtest
#endif
