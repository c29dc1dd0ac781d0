// sd_fixed: numeric kit (see sd_fixed.h for formats, rounding rule and error bounds).
#include "sd_fixed.h"
#include <math.h>

// ---- multiplies ---------------------------------------------------------------------
#if defined(__GNUC__)
#define SD_NOINLINE __attribute__((noinline))
#else
#define SD_NOINLINE
#endif
int16_t sd_mul_q15(int16_t a, int16_t b) { return sd_sat16(((int32_t)a * b + 0x4000) >> 15); }

// General-shift forms: not on the per-sample path (init / unit conversion), so plain
// 64-bit arithmetic keeps them obviously exact.
static int32_t sat_round_shift64(int64_t p, uint8_t s) {
  p = (p + ((int64_t)1 << (s - 1))) >> s;  // arithmetic shift = floor
  if (p > INT32_MAX) return INT32_MAX;
  if (p < INT32_MIN) return INT32_MIN;
  return (int32_t)p;
}
int32_t sd_mul_s32_s16(int32_t a, int16_t b, uint8_t s) { return sat_round_shift64((int64_t)a * b, s); }
int32_t sd_mul_s32_u16(int32_t a, uint16_t b, uint8_t s) { return sat_round_shift64((int64_t)a * b, s); }

// a*b = hh 2^32 + (lh + hl) 2^16 + ll with 16-bit halves (signed high, unsigned low):
// *hi = hh + lh>>16 + hl>>16 and *mid = ll>>16 + (lh & 0xFFFF) + (hl & 0xFFFF) < 3 * 2^16,
// so that a*b = 2^32 hi + 2^16 mid + (ll & 0xFFFF). Out of line: only the KF covariance
// (first seconds of a run) and init code use it.
SD_NOINLINE static void mul32_parts(int32_t a, int32_t b, int32_t *hi, uint32_t *mid) {
  sd_w32_t A, B;
  A.s = a;
  B.s = b;
  uint32_t ll = sd_mul16_uu(A.h.lo, B.h.lo);
  int32_t lh = sd_mul16_su(B.h.hi, A.h.lo);
  int32_t hl = sd_mul16_su(A.h.hi, B.h.lo);
  int32_t hh = sd_mul16_ss(A.h.hi, B.h.hi);
  *hi = hh + (lh >> 16) + (hl >> 16);
  *mid = (ll >> 16) + (uint16_t)lh + (uint16_t)hl;
}

int32_t sd_mulhi_s32(int32_t a, int32_t b) {
  int32_t hi;
  uint32_t mid;
  mul32_parts(a, b, &hi, &mid);
  return hi + (int32_t)((mid + 0x8000u) >> 16);  // + 2^31 rounding, then / 2^32
}

int32_t sd_mul_s32_q24(int32_t a, int32_t b) {
  int32_t hi;
  uint32_t mid;
  mul32_parts(a, b, &hi, &mid);
  // (a*b + 2^23) >> 24 = 256 hi + floor((2^16 mid + low + 2^23) / 2^24) = 256 hi + ((mid + 128) >> 8)
  if (hi >= (1l << 23)) return INT32_MAX;
  if (hi < -(1l << 23)) return INT32_MIN;
  const int32_t base = (int32_t)((uint32_t)hi << 8);
  const int32_t t = (int32_t)((mid + 128u) >> 8);  // < 768
  if (base > INT32_MAX - t) return INT32_MAX;
  return base + t;
}

int32_t sd_mulhi_su32(int32_t a, uint32_t b) {
  // a*b = ah bh 2^32 + (ah bl + al bh) 2^16 + al bl, a = ah:al signed, b = bh:bl unsigned
  sd_w32_t A, B;
  A.s = a;
  B.u = b;
  uint32_t ll = sd_mul16_uu(A.h.lo, B.uh.lo);
  uint32_t lh = sd_mul16_uu(A.h.lo, B.uh.hi);
  int32_t hl = sd_mul16_su(A.h.hi, B.uh.lo);
  int32_t hh = sd_mul16_su(A.h.hi, B.uh.hi);
  sd_w32_t L, H, M;
  L.u = lh;
  H.s = hl;
  int32_t hi = hh + L.uh.hi + H.h.hi;
  uint32_t mid = (ll >> 16) + L.uh.lo + H.uh.lo + 0x8000u;
  M.u = mid;
  return hi + M.uh.hi;
}

int32_t sd_mul_q30(int32_t a, int32_t b) {
  int32_t hi;
  uint32_t mid;
  mul32_parts(a, b, &hi, &mid);
  // a*b / 2^30 = 4 hi + (2^16 mid + low) / 2^30; rounding adds 2^29 = 2^16 * 0x2000
  const int32_t lim = 0x1FFFFFFF;  // |4 hi| must fit with the fraction
  if (hi > lim) return INT32_MAX;
  if (hi < -lim - 1) return INT32_MIN;
  sd_w32_t f;
  f.u = (mid + 0x2000u) * 4;  // mid < 3 * 2^16: the high word is mid >> 14
  int32_t r = hi * 4 + f.uh.hi;
  if (hi >= 0 && r < 0) return INT32_MAX;  // 4 hi + frac overflowed
  return r;
}

// ---- reciprocal ---------------------------------------------------------------------
uint16_t sd_recip_norm_q15(uint16_t m) {
  if (m < 0x8000u) return 0xFFFFu;  // not normalised: clamp (documented)
  // Linear seed 1/x ~ 2.9142 - 2x on [0.5, 1) (rel. error <= 1/17), two Newton steps
  // r <- r (2 - x r) = 2 r - r (x r), 16x16 multiplies only, then exact rounding.
  uint16_t r = (uint16_t)(95494ul - m);  // Q15, < 65536 for m >= 32768
  for (uint8_t i = 0; i < 2; ++i) {
    uint16_t e = sd_mulhi_uu16(m, r);  // x r in Q15 (~32768)
    uint32_t rn = 2 * ((uint32_t)r - sd_mulhi_uu16(r, e));
    r = rn > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)rn;
  }
  // correct to round(2^31 / m): |2^31 - m r| <= m / 2 (at most two steps either way)
  const uint32_t T = 0x80000000ul + (m >> 1);
  for (uint8_t i = 0; i < 3; ++i) {
    uint32_t p = sd_mul16_uu(m, r);
    if (p > T)
      --r;
    else if (r < 0xFFFFu && p + m <= T)
      ++r;
    else
      break;
  }
  return r;
}

uint32_t sd_udiv_round_shl(uint32_t n, uint32_t d, uint8_t shift) {
  // binary long division of n * 2^shift: the bits of n, then `shift` zeros; the remainder
  // stays below d <= 2^31, so (r << 1) | bit never overflows. Round half up at the end.
  if (d == 0) return 0xFFFFFFFFul;
  uint32_t q = 0, r = 0;
  for (uint8_t i = (uint8_t)(32 + shift); i; --i) {
    if (q & 0x80000000ul) return 0xFFFFFFFFul;  // quotient >= 2^32
    r = (r << 1) | (n >> 31);
    n <<= 1;
    q <<= 1;
    if (r >= d) {
      r -= d;
      q |= 1u;
    }
  }
  if (r >= d - (d >> 1) && q != 0xFFFFFFFFul) ++q;  // 2 r >= d
  return q;
}

int32_t sd_div_q30(int32_t num, int32_t den) {
  if (num == 0) return 0;
  bool neg = (num < 0) != (den < 0);
  if (den == 0) return neg ? -INT32_MAX : INT32_MAX;
  uint32_t n = num < 0 ? (uint32_t)0 - (uint32_t)num : (uint32_t)num;
  uint32_t d = den < 0 ? (uint32_t)0 - (uint32_t)den : (uint32_t)den;
  uint32_t q = sd_udiv_round_shl(n, d, 30);  // exact round(|num/den| 2^30)
  if (q > (uint32_t)INT32_MAX) q = INT32_MAX;
  return neg ? -(int32_t)q : (int32_t)q;
}

// ---- square root --------------------------------------------------------------------
uint16_t sd_isqrt32(uint32_t x) {
  uint32_t res = 0, bit = 1ul << 30;
  while (bit > x) bit >>= 2;
  while (bit) {
    if (x >= res + bit) {
      x -= res + bit;
      res = (res >> 1) + bit;
    } else
      res >>= 1;
    bit >>= 2;
  }
  return (uint16_t)res;
}

// ---- sin / cos ----------------------------------------------------------------------
// sin and cos of x in [0, pi/4] (x_bam16 in [0, 0x2000]): Taylor series to t^7 / t^6 in
// Horner form (truncation <= 3.6e-6 = 0.12 LSB); t, t^2 in Q16, the factors (1 - ...)
// in Q15, every product a rounded high word (sd_mulhi_uu16).
// One out-of-line 16x16 high-word multiply for the sin/cos polynomial: 11 uses, ~400 B of
// flash saved for ~15 cycles each (flash, not cycles, is what the UNO image lacks).
SD_NOINLINE static uint16_t mulhi_uu16(uint16_t a, uint16_t b) { return sd_mulhi_uu16(a, b); }
static void sincos_octant(uint16_t x_bam16, uint16_t *s_q15, uint16_t *c_q15) {
  if (x_bam16 >= 0x2000u) {
    *s_q15 = *c_q15 = 23170;
    return;
  }                                                                // 45 deg
  uint16_t t = mulhi_uu16((uint16_t)(x_bam16 << 3), 51472u);       // x (pi/4)/8192, Q16
  uint16_t t2 = mulhi_uu16(t, t);                                  // Q16
  uint16_t u = (uint16_t)(32768u - (mulhi_uu16(t2, 1560u) >> 1));  // 1 - t2/42
  u = (uint16_t)(32768u - mulhi_uu16(mulhi_uu16(t2, u), 3277u));   // 1 - t2/20 (.)
  u = (uint16_t)(32768u - mulhi_uu16(mulhi_uu16(t2, u), 10923u));  // 1 - t2/6 (.)
  *s_q15 = mulhi_uu16(t, u);
  uint16_t c = (uint16_t)(32768u - (mulhi_uu16(t2, 2185u) >> 1));  // 1 - t2/30
  c = (uint16_t)(32768u - mulhi_uu16(mulhi_uu16(t2, c), 5461u));   // 1 - t2/12 (.)
  c = (uint16_t)(32768u - (mulhi_uu16(t2, c) >> 1));               // 1 - t2/2 (.)
  *c_q15 = c;
}

void sd_sincos_bam16(uint16_t a, int16_t *sin_q15, int16_t *cos_q15) {
  uint8_t quadrant = (uint8_t)(a >> 14);
  uint16_t r = a & 0x3FFFu;
  uint16_t s0, c0;
  if (r < 0x2000u)
    sincos_octant(r, &s0, &c0);
  else
    sincos_octant((uint16_t)(0x4000u - r), &c0, &s0);
  int16_t s = (int16_t)(s0 > 32767u ? 32767u : s0);
  int16_t c = (int16_t)(c0 > 32767u ? 32767u : c0);
  switch (quadrant) {
    case 0:
      *sin_q15 = s;
      *cos_q15 = c;
      break;
    case 1:
      *sin_q15 = c;
      *cos_q15 = (int16_t)-s;
      break;
    case 2:
      *sin_q15 = (int16_t)-s;
      *cos_q15 = (int16_t)-c;
      break;
    default:
      *sin_q15 = (int16_t)-c;
      *cos_q15 = s;
      break;
  }
}
int16_t sd_sin_bam16(uint16_t a) {
  int16_t s, c;
  sd_sincos_bam16(a, &s, &c);
  return s;
}
int16_t sd_cos_bam16(uint16_t a) {
  int16_t s, c;
  sd_sincos_bam16(a, &s, &c);
  return c;
}

// ---- atan2 --------------------------------------------------------------------------
// Odd minimax-type polynomial of degree 9 on [0, 1] (Abramowitz & Stegun 4.4.49,
// |eps| <= 1e-5 rad); coefficients scaled by 2^31/pi so the value is bam32
// (2^30 = 90 deg). The three high-order terms are evaluated in 16 bits (units of
// 2^12 bam32, error <= 0.0004 deg), the two leading ones in 32 bits.
static const int32_t k_atan_c1 = 683473678;   //  0.9998660 * 2^31/pi
static const int32_t k_atan_c3 = -225781269;  // -0.3302995 * 2^31/pi
static const int16_t k_atan_c5 = 30063;       //  0.1801410 * 2^31/pi / 2^12
static const int16_t k_atan_c7 = -14208;      // -0.0851330 * 2^31/pi / 2^12
static const int16_t k_atan_c9 = 3477;        //  0.0208351 * 2^31/pi / 2^12

// atan(n/m) for 0 <= n <= m, m in [2^15, 2^16): [0, 2^29] bam32 = [0, 45 deg].
// Separate from the octant logic so the AVR keeps everything in registers.
static uint32_t atan_octant_bam32(uint16_t n16, uint16_t m16) {
  if (n16 == m16) return 0x20000000ul;  // 45 deg
  uint16_t r = sd_recip_norm_q15(m16);  // 2^31 / mx
  sd_w32_t tw;
  tw.u = (sd_mul16_uu(n16, r) + 0x4000u) << 1;  // mn/mx in Q16 (high word)
  uint16_t t = tw.uh.hi;
  uint16_t t2 = sd_mulhi_uu16(t, t);
  int16_t p5 = (int16_t)(k_atan_c7 + sd_mulhi_su16(k_atan_c9, t2));
  p5 = (int16_t)(k_atan_c5 + sd_mulhi_su16(p5, t2));
  int32_t p = k_atan_c3 + sd_rshift_round32(sd_mul16_su(p5, t2), 4);  // back to bam32 units
  p = k_atan_c1 + sd_mul_s32_u16_q16(p, t2);
  return (uint32_t)sd_mul_s32_u16_q16(p, t);  // [0, 2^29] = [0, 45 deg]
}

int32_t sd_atan2_bam32(int32_t y, int32_t x) {
  uint8_t oct = 0;  // bit 0: |y| > |x|, bit 1: x < 0, bit 2: y < 0
  uint32_t mx = (uint32_t)x, mn = (uint32_t)y;
  if (x < 0) {
    mx = (uint32_t)0 - mx;
    oct |= 2;
  }
  if (y < 0) {
    mn = (uint32_t)0 - mn;
    oct |= 4;
  }
  if ((mx | mn) == 0) return 0;
  if (mn > mx) {
    uint32_t tmp = mx;
    mx = mn;
    mn = tmp;
    oct |= 1;
  }
  // normalise mx into [2^15, 2^16): byte steps, bit steps, last bit rounded for mn
  while (mx >= 0x01000000ul) {
    mx >>= 8;
    mn >>= 8;
  }
  while (mx >= 0x00020000ul) {
    mx >>= 1;
    mn >>= 1;
  }
  if (mx >= 0x00010000ul) {
    mx >>= 1;
    mn = (mn + 1) >> 1;
  } else
    while (mx < 0x8000u) {
      mx <<= 1;
      mn <<= 1;
    }
  uint16_t m16 = (uint16_t)mx;
  uint16_t n16 = mn > m16 ? m16 : (uint16_t)mn;
  uint32_t a = atan_octant_bam32(n16, m16);
  if (oct & 1) a = 0x40000000ul - a;
  if (oct & 2) a = 0x80000000ul - a;
  if (oct & 4) a = (uint32_t)0 - a;
  return (int32_t)a;
}
int16_t sd_atan2_bam16(int32_t y, int32_t x) { return sd_bam32_to_bam16(sd_atan2_bam32(y, x)); }

// ---- float references ---------------------------------------------------------------
double sd_wrap_deg_ref(double deg) {
  double w = fmod(deg + 180.0, 360.0);
  if (w < 0) w += 360.0;
  w -= 180.0;
  return w == -180.0 ? 180.0 : w;
}
double sd_bam32_to_deg_ref(int32_t a) { return (double)a * (360.0 / 4294967296.0); }
int32_t sd_deg_to_bam32_ref(double deg) {
  double w = sd_wrap_deg_ref(deg) * (4294967296.0 / 360.0);
  double r = floor(w + 0.5);
  if (r >= 2147483648.0) r -= 4294967296.0;
  return (int32_t)(int64_t)r;
}
