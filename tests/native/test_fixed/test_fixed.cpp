// Numeric kit (sd_fixed): every primitive against an exact or double reference over
// seeded random inputs across the full input range; the measured bounds are printed
// (docs/filters.md quotes them) and asserted.
#include <gtest/gtest.h>
#include <math.h>
#include <stdio.h>
#include <random>
#include "sd_fixed.h"

static std::mt19937 rng(20211122);
static int32_t r32() { return (int32_t)rng(); }

static int64_t floor_div_pow2(int64_t x, int s) {  // floor(x / 2^s)
  return x >= 0 ? (x >> s) : -((-x + ((1ll << s) - 1)) >> s);
}
static int64_t round_half_up(int64_t x, int s) { return s ? floor_div_pow2(x + (1ll << (s - 1)), s) : x; }
static int64_t sat32(int64_t v) { return v > INT32_MAX ? INT32_MAX : v < INT32_MIN ? INT32_MIN : v; }

TEST(Fixed, SaturatingAddSub) {
  EXPECT_EQ(sd_add_sat32(INT32_MAX, 1), INT32_MAX);
  EXPECT_EQ(sd_add_sat32(INT32_MIN, -1), INT32_MIN);
  EXPECT_EQ(sd_sub_sat32(INT32_MIN, 1), INT32_MIN);
  EXPECT_EQ(sd_sub_sat32(INT32_MAX, -1), INT32_MAX);
  EXPECT_EQ(sd_sub_sat32(0, INT32_MIN), INT32_MAX);
  EXPECT_EQ(sd_add_sat16(32767, 1), 32767);
  EXPECT_EQ(sd_sub_sat16(-32768, 1), -32768);
  EXPECT_EQ(sd_sat16(70000), 32767);
  EXPECT_EQ(sd_sat16(-70000), -32768);
  for (int i = 0; i < 200000; ++i) {
    int32_t a = r32(), b = r32();
    EXPECT_EQ(sd_add_sat32(a, b), sat32((int64_t)a + b));
    EXPECT_EQ(sd_sub_sat32(a, b), sat32((int64_t)a - b));
  }
}

TEST(Fixed, RoundingRuleIsRoundHalfUp) {
  EXPECT_EQ(sd_rshift_round32(3, 1), 2);    // 1.5 -> 2
  EXPECT_EQ(sd_rshift_round32(-3, 1), -1);  // -1.5 -> -1 (half up)
  EXPECT_EQ(sd_rshift_round32(INT32_MAX, 1), 1 << 30);
  EXPECT_EQ(sd_rshift_round32(INT32_MIN, 31), -1);
  for (int i = 0; i < 200000; ++i) {
    int32_t x = r32();
    int s = (int)(rng() % 32);
    ASSERT_EQ(sd_rshift_round32(x, (uint8_t)s), round_half_up(x, s)) << x << " >> " << s;
  }
}

TEST(Fixed, Bam16ConversionRule) {
  EXPECT_EQ(sd_bam32_to_bam16(0x00008000), 1);  // half LSB rounds up
  EXPECT_EQ(sd_bam32_to_bam16(0x00007FFF), 0);
  EXPECT_EQ(sd_bam32_to_bam16((int32_t)0x7FFF8000), -32768);  // +180 wraps to -180
  EXPECT_EQ(sd_bam32_to_bam16(INT32_MIN), -32768);
  EXPECT_EQ(sd_bam32_to_bam16(-0x8000), 0);
  EXPECT_NEAR(sd_bam32_diff(sd_deg_to_bam32_ref(-179.0), sd_deg_to_bam32_ref(179.0)),
              sd_deg_to_bam32_ref(2.0), 1);
  EXPECT_NEAR(sd_bam32_diff(sd_deg_to_bam32_ref(179.0), sd_deg_to_bam32_ref(-179.0)),
              sd_deg_to_bam32_ref(-2.0), 1);
}

TEST(Fixed, MultipliesAreExact) {
  // Q15
  EXPECT_EQ(sd_mul_q15(-32768, -32768), 32767);
  for (int a = -32768; a < 32768; a += 7)
    for (int b = -32768; b < 32768; b += 1031)
      ASSERT_EQ(sd_mul_q15((int16_t)a, (int16_t)b),
                (int16_t)sat32(std::min<int64_t>(32767, round_half_up((int64_t)a * b, 15))));
  const int32_t edge[] = {INT32_MIN, INT32_MIN + 1, -65536, -65535,        -1,       0,
                          1,         65535,         65536,  INT32_MAX - 1, INT32_MAX};
  const int32_t e16[] = {-32768, -32767, -1, 0, 1, 32767};
  for (int32_t a : edge)
    for (int32_t b : e16) {
      for (int s = 1; s <= 16; ++s) {
        ASSERT_EQ(sd_mul_s32_s16(a, (int16_t)b, (uint8_t)s), sat32(round_half_up((int64_t)a * b, s)));
        ASSERT_EQ(sd_mul_s32_u16(a, (uint16_t)(b & 0xFFFF), (uint8_t)s),
                  sat32(round_half_up((int64_t)a * (b & 0xFFFF), s)));
      }
      ASSERT_EQ(sd_mul_s32_u16_q16(a, (uint16_t)(b & 0xFFFF)), round_half_up((int64_t)a * (b & 0xFFFF), 16));
    }
  for (int32_t a : edge)
    for (int32_t b : edge) {
      ASSERT_EQ(sd_mulhi_s32(a, b), round_half_up((int64_t)a * b, 32)) << a << " " << b;
      ASSERT_EQ(sd_mul_q30(a, b), sat32(round_half_up((int64_t)a * b, 30))) << a << " " << b;
    }
  for (int i = 0; i < 300000; ++i) {
    int32_t a = r32(), b = r32();
    int s = 1 + (int)(rng() % 16);
    ASSERT_EQ(sd_mul_s32_s16(a, (int16_t)b, (uint8_t)s), sat32(round_half_up((int64_t)a * (int16_t)b, s)));
    ASSERT_EQ(sd_mul_s32_u16(a, (uint16_t)b, (uint8_t)s), sat32(round_half_up((int64_t)a * (uint16_t)b, s)));
    ASSERT_EQ(sd_mul_s32_u16_q16(a, (uint16_t)b), round_half_up((int64_t)a * (uint16_t)b, 16));
    ASSERT_EQ(sd_mulhi_s32(a, b), round_half_up((int64_t)a * b, 32));
    ASSERT_EQ(sd_mul_q30(a, b), sat32(round_half_up((int64_t)a * b, 30)));
    int32_t sa = a >> (rng() % 31), sb = b >> (rng() % 31);  // small magnitudes too
    ASSERT_EQ(sd_mul_q30(sa, sb), sat32(round_half_up((int64_t)sa * sb, 30)));
  }
}

TEST(Fixed, ReciprocalExhaustive) {
  int worst = 0;
  for (uint32_t m = 0x8000; m <= 0xFFFF; ++m) {
    double exact = 2147483648.0 / m;
    int64_t want = (int64_t)floor(exact + 0.5);
    if (want > 65535) want = 65535;
    int err = abs((int)sd_recip_norm_q15((uint16_t)m) - (int)want);
    worst = std::max(worst, err);
  }
  printf("[bound] sd_recip_norm_q15: max |error| = %d LSB vs round(2^31/m), all 32768 inputs\n", worst);
  EXPECT_EQ(worst, 0);
  EXPECT_EQ(sd_recip_norm_q15(100), 0xFFFF);  // not normalised: clamps
}

TEST(Fixed, DivisionQ30) {
  double worst = 0;
  for (int i = 0; i < 300000; ++i) {
    int32_t n = r32() >> (rng() % 31), d = r32() >> (rng() % 31);
    if (d == 0) continue;
    double q = (double)n / d * 1073741824.0;
    int32_t got = sd_div_q30(n, d);
    if (fabs(q) >= 2147483647.0) {
      ASSERT_GE(fabs((double)got), 2147483647.0 * (1 - 1e-8));
      ASSERT_EQ(got > 0, q > 0);
      continue;
    }
    if (fabs(q) > 1e6) worst = std::max(worst, fabs(got - q) / fabs(q));
    ASSERT_LE(fabs(got - q), fabs(q) * 1e-8 + 1.0) << n << "/" << d;
  }
  printf("[bound] sd_div_q30: max relative error = %.3g for |q| > 1e6 LSB (<= 1 LSB + 1e-8 rel asserted)\n",
         worst);
  EXPECT_EQ(sd_div_q30(5, 0), INT32_MAX);
  EXPECT_EQ(sd_div_q30(-5, 0), -INT32_MAX);
  EXPECT_EQ(sd_div_q30(0, 0), 0);
  EXPECT_EQ(sd_div_q30(1 << 30, 1 << 30), 1 << 30);
  EXPECT_EQ(sd_div_q30(INT32_MIN, 1), -INT32_MAX);  // saturates, no overflow
}

TEST(Fixed, IntegerSqrtExact) {
  const uint32_t edge[] = {0, 1, 2, 3, 4, 65535u * 65535u, 65535u * 65535u - 1, 0xFFFFFFFFu, 0x80000000u};
  for (uint32_t x : edge) {
    uint64_t r = sd_isqrt32(x);
    ASSERT_LE(r * r, x);
    ASSERT_GT((r + 1) * (r + 1), x);
  }
  for (int i = 0; i < 500000; ++i) {
    uint32_t x = (uint32_t)rng() >> (rng() % 32);
    uint64_t r = sd_isqrt32(x);
    ASSERT_LE(r * r, x);
    ASSERT_GT((r + 1) * (r + 1), (uint64_t)x);
  }
}

TEST(Fixed, SinCosAllInputs) {
  int worst = 0;
  for (uint32_t a = 0; a < 65536; ++a) {
    int16_t s, c;
    sd_sincos_bam16((uint16_t)a, &s, &c);
    double ang = a * (2 * M_PI / 65536.0);
    double es = std::min(32767.0, std::max(-32768.0, sin(ang) * 32768.0));
    double ec = std::min(32767.0, std::max(-32768.0, cos(ang) * 32768.0));
    worst = std::max(worst, (int)ceil(std::max(fabs(s - es), fabs(c - ec)) - 0.5));
    ASSERT_EQ(s, sd_sin_bam16((uint16_t)a));
    ASSERT_EQ(c, sd_cos_bam16((uint16_t)a));
  }
  printf("[bound] sd_sincos_bam16: max |error| = %d LSB (Q15) over all 65536 angles\n", worst);
  EXPECT_LE(worst, 2);
  int16_t s, c;
  sd_sincos_bam16(0, &s, &c);
  EXPECT_EQ(s, 0);
  EXPECT_EQ(c, 32767);
  sd_sincos_bam16(0x4000, &s, &c);
  EXPECT_EQ(s, 32767);
  EXPECT_EQ(c, 0);
}

static double atan2_err_deg(int32_t y, int32_t x) {
  double want = atan2((double)y, (double)x) * 180.0 / M_PI;
  double got = sd_bam32_to_deg_ref(sd_atan2_bam32(y, x));
  double d = fmod(got - want + 540.0, 360.0) - 180.0;
  return fabs(d);
}

TEST(Fixed, Atan2FullRange) {
  double worst = 0;
  for (int i = 0; i < 1000000; ++i) {
    int32_t y = r32() >> (rng() % 32), x = r32() >> (rng() % 32);
    if (!x && !y) continue;
    worst = std::max(worst, atan2_err_deg(y, x));
  }
  const int32_t edge[] = {INT32_MIN, INT32_MIN + 1, -1, 0, 1, 32767, 65536, INT32_MAX};
  for (int32_t y : edge)
    for (int32_t x : edge)
      if (x || y) worst = std::max(worst, atan2_err_deg(y, x));
  printf("[bound] sd_atan2_bam32: max |error| = %.5f deg over 1e6 random int32 pairs + edges\n", worst);
  EXPECT_LE(worst, 0.0025);
  EXPECT_EQ(sd_atan2_bam32(0, 0), 0);
  EXPECT_EQ(sd_atan2_bam32(0, 5), 0);
  EXPECT_EQ(sd_atan2_bam32(5, 0), 1 << 30);
  EXPECT_EQ(sd_atan2_bam32(-5, 0), -(1 << 30));
  EXPECT_EQ(sd_atan2_bam32(0, -5), INT32_MIN);  // 180 deg
  EXPECT_EQ(sd_atan2_bam32(7, 7), 1 << 29);     // 45 deg exactly
  EXPECT_EQ(sd_atan2_bam16(1, 1), 8192);
}

TEST(Fixed, DegreeReferenceHelpers) {
  EXPECT_DOUBLE_EQ(sd_wrap_deg_ref(190.0), -170.0);
  EXPECT_DOUBLE_EQ(sd_wrap_deg_ref(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(sd_wrap_deg_ref(540.0), 180.0);
  EXPECT_EQ(sd_deg_to_bam32_ref(90.0), 1 << 30);
  EXPECT_EQ(sd_deg_to_bam32_ref(180.0), INT32_MIN);
  EXPECT_NEAR(sd_bam32_to_deg_ref(sd_deg_to_bam32_ref(-33.3)), -33.3, 1e-7);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// The byte-move form of the shift by 8 (KF bias, sd_kf_axis_predict) is the one rounding
// rule: identical to sd_rshift_round32(x, 8) at the extremes, the half-way points and
// over random inputs.
TEST(Fixed, RoundingShiftBy8ByteForm) {
  const int32_t edge[] = {0,
                          1,
                          -1,
                          127,
                          128,
                          -128,
                          -129,
                          255,
                          256,
                          -256,
                          383,
                          384,
                          -384,
                          INT32_MAX,
                          INT32_MIN,
                          INT32_MAX - 127,
                          INT32_MIN + 128};
  for (int32_t x : edge) EXPECT_EQ(sd_rshift8_round32(x), round_half_up(x, 8)) << x;
  std::mt19937 g(8);
  for (int i = 0; i < 200000; ++i) {
    int32_t x = (int32_t)g();
    ASSERT_EQ(sd_rshift8_round32(x), round_half_up(x, 8)) << x;
  }
}
