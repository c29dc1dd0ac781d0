// sd_fixed: the numeric kit of the portable core (integer only, AVR friendly).
// Q formats used across the core (docs/filters.md §"Numeric kit"):
//   Q15   int16, 32768 = 1.0 (sin/cos outputs, unit vectors)      -> _q15
//   Q14   int16, 16384 = 1.0 (quaternion log components, DCM)     -> _q14
//   Q30   int32, 2^30  = 1.0 (Kalman covariance/gain)             -> _q30
//   Q16   unsigned fractions, 65536 = 1.0 (alpha, reciprocals)    -> _q16
//   bam32 int32, 2^32  = 360 deg (state angles, wrap = two's complement wrap)
//   bam16 int16, 2^16  = 360 deg (logged angles, 0.0055 deg/LSB)
// One rounding rule everywhere: round half up, i.e. floor(x / 2^s + 1/2)
// (add 2^(s-1), then arithmetic shift right). Overflow never wraps silently: the
// arithmetic helpers saturate to the type's range (angles in bam wrap by design).
// Error bounds below are measured by tests/native/test_fixed over seeded random inputs
// across the full input range (see docs/filters.md for the figures).
#ifndef SD_FIXED_H
#define SD_FIXED_H
#include <stdint.h>

#define SD_BAM32_PER_DEG 11930464.7111  // 2^32 / 360 (reference/test use only)

#if defined(__GNUC__)
#define SD_INLINE static inline __attribute__((always_inline))
#else
#define SD_INLINE static inline
#endif

// ---- saturation (inline: the per-sample path calls them often) ---------------------
SD_INLINE int16_t sd_sat16(int32_t x) {
  if (x > INT16_MAX) return INT16_MAX;
  if (x < INT16_MIN) return INT16_MIN;
  return (int16_t)x;
}
#if defined(__GNUC__)
// the compiler's overflow builtins: the carry/overflow flag directly (smaller on the AVR)
SD_INLINE int32_t sd_add_sat32(int32_t a, int32_t b) {
  int32_t r;
  if (__builtin_add_overflow(a, b, &r)) return a < 0 ? INT32_MIN : INT32_MAX;
  return r;
}
SD_INLINE int32_t sd_sub_sat32(int32_t a, int32_t b) {
  int32_t r;
  if (__builtin_sub_overflow(a, b, &r)) return a < 0 ? INT32_MIN : INT32_MAX;
  return r;
}
#else
SD_INLINE int32_t sd_add_sat32(int32_t a, int32_t b) {
  int32_t r = (int32_t)((uint32_t)a + (uint32_t)b);
  if (((a ^ r) & (b ^ r)) < 0) return a < 0 ? INT32_MIN : INT32_MAX;  // sign overflow
  return r;
}
SD_INLINE int32_t sd_sub_sat32(int32_t a, int32_t b) {
  int32_t r = (int32_t)((uint32_t)a - (uint32_t)b);
  if (((a ^ b) & (a ^ r)) < 0) return a < 0 ? INT32_MIN : INT32_MAX;
  return r;
}
#endif
SD_INLINE int16_t sd_add_sat16(int16_t a, int16_t b) { return sd_sat16((int32_t)a + b); }
SD_INLINE int16_t sd_sub_sat16(int16_t a, int16_t b) { return sd_sat16((int32_t)a - b); }

// ---- rounding shift (the one rounding rule) ----------------------------------------
// floor(x / 2^s + 1/2) for 0 <= s <= 31, no overflow for any x. Inline so constant
// shifts compile to byte moves on the AVR (a variable shift is a bit loop there).
SD_INLINE int32_t sd_rshift_round32(int32_t x, uint8_t s) {
  if (s == 0) return x;
  return (x >> s) + ((x & ((int32_t)1 << (s - 1))) ? 1 : 0);  // bit test, not a shift
}

// floor(x / 256 + 1/2) for every int32 x (never overflows: |result| <= 2^23), by byte
// moves: avr-gcc -Os compiles a 32-bit shift by 8 as a bit loop. Equals sd_rshift_round32(x, 8).
union sd_b32_t {
  int32_t s;
  uint8_t b[4];  // little-endian (AVR and the x86/ARM hosts)
};
SD_INLINE int32_t sd_rshift8_round32(int32_t x) {
  sd_b32_t in, q;
  in.s = x;
  q.b[0] = in.b[1];
  q.b[1] = in.b[2];
  q.b[2] = in.b[3];
  q.b[3] = (in.b[3] & 0x80u) ? 0xFFu : 0x00u;  // sign extension
  return q.s + (in.b[0] >> 7);
}

// ---- multiplies ---------------------------------------------------------------------
// All exact products are formed from 16x16->32 hardware multiplies (the ATmega328P
// MUL/MULS/MULSU): no 64-bit arithmetic on the per-sample path.
// 16x16 -> 32 multiplies. avr-gcc 5.4 merges 16-bit products of C code back into slow
// 32x32 / 32x16 library calls and compiles 32-bit shifts by 15/17 as bit loops, so the
// hot path uses these primitives and takes high words through a union instead of
// shifting (little-endian layout on AVR and on the x86/ARM hosts).
union sd_w32_t {
  int32_t s;
  uint32_t u;
  struct {
    uint16_t lo;
    int16_t hi;
  } h;
  struct {
    uint16_t lo;
    uint16_t hi;
  } uh;
};
#if defined(__AVR__) && !defined(SD_NO_AVR_ASM)
// The ATmega328P hardware multiplier (MUL/MULS/MULSU, 2 cycles each) used directly,
// with the sequences of Atmel application note AVR201 ("Using the AVR Hardware
// Multiplier"). The portable C below gives the identical result on the host; the AVR
// bench checks AVR == host bit for bit (firmware/bench/bench_check.h).
SD_INLINE uint32_t sd_mul16_uu(uint16_t a, uint16_t b) {
  uint32_t r;
  __asm__(
      "mul  %A1, %A2 \n\t movw %A0, r0 \n\t"
      "mul  %B1, %B2 \n\t movw %C0, r0 \n\t"
      "mul  %B1, %A2 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t eor r1, r1 \n\t adc %D0, r1 \n\t"
      "mul  %A1, %B2 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t eor r1, r1 \n\t adc %D0, r1"
      : "=&r"(r)
      : "r"(a), "r"(b));
  return r;
}
SD_INLINE int32_t sd_mul16_su(int16_t a, uint16_t b) {
  int32_t r;
  uint8_t z;
  __asm__(
      "clr   %1 \n\t"
      "mulsu %B2, %B3 \n\t movw %C0, r0 \n\t"
      "mul   %A2, %A3 \n\t movw %A0, r0 \n\t"
      "mulsu %B2, %A3 \n\t sbc %D0, %1 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t adc %D0, %1 \n\t"
      "mul   %A2, %B3 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t adc %D0, %1 \n\t"
      "clr   r1"
      : "=&r"(r), "=&r"(z)
      : "a"(a), "a"(b));
  return r;
}
SD_INLINE int32_t sd_mul16_ss(int16_t a, int16_t b) {
  int32_t r;
  uint8_t z;
  __asm__(
      "clr   %1 \n\t"
      "muls  %B2, %B3 \n\t movw %C0, r0 \n\t"
      "mul   %A2, %A3 \n\t movw %A0, r0 \n\t"
      "mulsu %B2, %A3 \n\t sbc %D0, %1 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t adc %D0, %1 \n\t"
      "mulsu %B3, %A2 \n\t sbc %D0, %1 \n\t add %B0, r0 \n\t adc %C0, r1 \n\t adc %D0, %1 \n\t"
      "clr   r1"
      : "=&r"(r), "=&r"(z)
      : "a"(a), "a"(b));
  return r;
}
#else
SD_INLINE int32_t sd_mul16_ss(int16_t a, int16_t b) { return (int32_t)a * b; }
SD_INLINE uint32_t sd_mul16_uu(uint16_t a, uint16_t b) { return (uint32_t)a * b; }
SD_INLINE int32_t sd_mul16_su(int16_t a, uint16_t b) { return (int32_t)a * (int32_t)b; }
#endif
// round(a * b / 2^16) for unsigned / signed x unsigned 16-bit operands
SD_INLINE uint16_t sd_mulhi_uu16(uint16_t a, uint16_t b) {
  sd_w32_t w;
  w.u = sd_mul16_uu(a, b) + 0x8000u;
  return w.uh.hi;
}
SD_INLINE int16_t sd_mulhi_su16(int16_t a, uint16_t b) {
  sd_w32_t w;
  w.s = sd_mul16_su(a, b) + 0x8000;  // |a b| < 2^31 - 2^15: no overflow
  return w.h.hi;
}

// a*b in Q15 (round half up, saturated: -1.0 * -1.0 -> 32767).
int16_t sd_mul_q15(int16_t a, int16_t b);
// round(a * b / 2^16), a signed 32-bit, b unsigned 16-bit; never overflows.
SD_INLINE int32_t sd_mul_s32_u16_q16(int32_t a, uint16_t b) {
  sd_w32_t w;
  w.s = a;
  int32_t hi = sd_mul16_su(w.h.hi, b);
  uint32_t lo = sd_mul16_uu(w.h.lo, b);
  return hi + (int32_t)((lo + 0x8000u) >> 16);
}
// (a * b) >> s, 1 <= s <= 16, rounded, saturated to int32. Two 16x16->32 multiplies.
int32_t sd_mul_s32_s16(int32_t a, int16_t b, uint8_t s);
// (a * b) >> s, 1 <= s <= 16, a signed, b unsigned 16-bit, rounded, saturated.
int32_t sd_mul_s32_u16(int32_t a, uint16_t b, uint8_t s);
// round(a * b / 2^32): exact "high word" multiply (result always fits int32).
int32_t sd_mulhi_s32(int32_t a, int32_t b);
// floor(a * b / 2^24 + 1/2), saturated to int32 (KF bias gain K1 * dt * 256, sd_kf.cpp).
int32_t sd_mul_s32_q24(int32_t a, int32_t b);
// round(a * b / 2^32) with b unsigned (a gain in [0, 1) as Q32); |result| <= |a|.
int32_t sd_mulhi_su32(int32_t a, uint32_t b);
// round(x / 2^15) as int16 for |x| < 2^30 (the high word of 2 (x + 2^14)).
SD_INLINE int16_t sd_round_q15_to_16(int32_t x) {
  sd_w32_t w;
  w.s = (x + 0x4000) * 2;
  return w.h.hi;
}
// round(a * b / 2^30), saturated (Q30 x Q30 -> Q30). Exact.
int32_t sd_mul_q30(int32_t a, int32_t b);

// ---- reciprocal / division ----------------------------------------------------------
// Reciprocal of a normalised Q16 mantissa m in [0.5, 1): returns round(2^31 / m)
// clamped to 65535, i.e. 1/m in Q15 with 1 <= 1/m <= 2. Exactly rounded.
uint16_t sd_recip_norm_q15(uint16_t m_q16);
// round(n * 2^shift / d) for d <= 2^31 (0 < d), round half up; 0xFFFFFFFF when it does not
// fit 32 bits or d == 0. Exact (long division, 32-bit remainder); init / slow paths only.
uint32_t sd_udiv_round_shl(uint32_t n, uint32_t d, uint8_t shift);
// num / den in Q30 (2^30 = 1.0), exactly rounded (half away from zero), saturated;
// den == 0 gives +-INT32_MAX (or 0 for num == 0). Used by the KF covariance (first
// seconds of a run) and at init only: a 30-step long division, no 64-bit code.
int32_t sd_div_q30(int32_t num, int32_t den);

// ---- square root --------------------------------------------------------------------
// floor(sqrt(x)), exact for every uint32 x.
uint16_t sd_isqrt32(uint32_t x);

// ---- trigonometry on binary angles -------------------------------------------------
// sin and cos of a bam16 angle (65536 = 360 deg) in Q15, |error| <= 2 LSB (6.1e-5).
void sd_sincos_bam16(uint16_t angle_bam16, int16_t *sin_q15, int16_t *cos_q15);
int16_t sd_sin_bam16(uint16_t angle_bam16);
int16_t sd_cos_bam16(uint16_t angle_bam16);
// atan2(y, x) as bam32 (full circle, two's-complement wrap); atan2(0, 0) = 0.
// Max error <= 0.0025 deg for every int32 pair (A&S 4.4.49 polynomial, 16-bit ratio).
int32_t sd_atan2_bam32(int32_t y, int32_t x);
int16_t sd_atan2_bam16(int32_t y, int32_t x);

// ---- angle encodings ---------------------------------------------------------------
// The one bam32 -> bam16 conversion rule of docs/architecture.md: round half up.
static inline int16_t sd_bam32_to_bam16(int32_t a_bam32) {
  return (int16_t)(uint16_t)(((uint32_t)a_bam32 + 0x8000u) >> 16);
}
// Wrapped difference a - b of two bam32 angles, in (-180, 180] deg.
static inline int32_t sd_bam32_diff(int32_t a, int32_t b) { return (int32_t)((uint32_t)a - (uint32_t)b); }
static inline int32_t sd_bam32_add(int32_t a, int32_t b) { return (int32_t)((uint32_t)a + (uint32_t)b); }

// ---- float references (tests, host replay; never used by the fixed-point path) ----
double sd_wrap_deg_ref(double deg);  // to (-180, 180]
double sd_bam32_to_deg_ref(int32_t a_bam32);
int32_t sd_deg_to_bam32_ref(double deg);  // wraps
#endif
