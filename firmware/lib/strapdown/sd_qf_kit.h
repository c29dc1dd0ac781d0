// sd_qf_kit: the fixed-point arithmetic of the quaternion filter (sd_qf.cpp): exact
// floor-semantics multiplies, shifts, saturation, clamp, low-pass step, dot products,
// rotation by a Q14 matrix, reciprocal square root. The AVR forms of the multiplies,
// shift, saturation and clamp are assembler (sd_qf_kit.cpp), the portable C forms below
// are what they must equal (sd_qf_mul_selftest). Used only by the filter's fixed point;
// ranges that make each use safe: docs/quaternion-filter.md "Arithmetic".
// Includes nothing of the core.
#ifndef SD_QF_KIT_H
#define SD_QF_KIT_H
#include <stdint.h>

// floor(a * b / 2^16) exactly, with two 16x16->32 multiplies. On AVR the 16-bit halves are
// passed through an empty asm so that avr-gcc keeps the widening 16x16 patterns
// (__mulhisi3 / __usmulhisi3) instead of extending to 32 bits and calling __mulsi3.
// Size (UNO flash): the helpers below are called, not inlined (QF_CALL), loops run
// over the axes, the update is split into steps that share one scratch (qf_work_t), and
// the start-up alignments use sd_fixed's atan2/sincos: 6.1 KB linked instead of 7.8 KB
// (docs/quaternion-filter.md §"Flash"), cycles within 12,000 (bench-qf).
#define QF_CALL __attribute__((noinline))
#if defined(__AVR__)
#define QF_OPAQUE(x) __asm__("" : "+r"(x))
#else
#define QF_OPAQUE(x) ((void)0)
#endif
// Portable forms (host, and the reference for the AVR self-test).
static inline int32_t qf_mul16_c(int16_t a, int16_t b) {
  QF_OPAQUE(a);
  QF_OPAQUE(b);
  return (int32_t)a * b;
}
static inline int32_t qf_mulhi_c(int32_t a, int16_t b) {
  int16_t ah = (int16_t)(a >> 16);
  uint16_t al = (uint16_t)a;
  QF_OPAQUE(ah);
  QF_OPAQUE(al);
  QF_OPAQUE(b);
  return (int32_t)ah * b + (((int32_t)al * b) >> 16);
}
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
// ATmega hardware multiplier (sd_qf_kit.cpp).
extern "C" int32_t qf_mul16_avr(int16_t a, int16_t b);
extern "C" int32_t qf_mulhi_avr(int32_t a, int16_t b);
static inline int32_t qf_mul16(int16_t a, int16_t b) { return qf_mul16_avr(a, b); }
static inline int32_t qf_mulhi(int32_t a, int16_t b) { return qf_mulhi_avr(a, b); }
#else
QF_CALL int32_t qf_mul16(int16_t a, int16_t b);
QF_CALL int32_t qf_mulhi(int32_t a, int16_t b);
#endif
QF_CALL uint32_t qf_mulu16(uint16_t a, uint16_t b);
static inline int16_t qf_sat16_c(int32_t x) {
  return x > 32767 ? (int16_t)32767 : (x < -32768 ? (int16_t)-32768 : (int16_t)x);
}
// floor(x / 2^s), 0 <= s <= 31: byte steps, then single bits.
static inline int32_t qf_sar_c(int32_t x, uint8_t s) {
  if (s & 16) x >>= 16;
  if (s & 8) x >>= 8;
  for (s &= 7; s; s--) x >>= 1;
  return x;
}
// max(-lim, min(lim, x)), 0 <= lim < 2^31
static inline int32_t qf_clamp_c(int32_t x, int32_t lim) { return x > lim ? lim : (x < -lim ? -lim : x); }
#if defined(__AVR__)
extern "C" int32_t qf_sar_avr(int32_t x, uint8_t s);
extern "C" int16_t qf_sat16_avr(int32_t x);
extern "C" int32_t qf_clamp_avr(int32_t x, int32_t lim);
static inline int32_t qf_clamp(int32_t x, int32_t lim) { return qf_clamp_avr(x, lim); }
static inline int32_t qf_sar(int32_t x, uint8_t s) { return qf_sar_avr(x, s); }
static inline int16_t qf_sat16(int32_t x) { return qf_sat16_avr(x); }
#else
QF_CALL int32_t qf_sar(int32_t x, uint8_t s);
QF_CALL int16_t qf_sat16(int32_t x);
QF_CALL int32_t qf_clamp(int32_t x, int32_t lim);
#endif
// x * 2^s for s >= 0 (no overflow by the callers' ranges), floor(x / 2^-s) for s < 0.
QF_CALL int32_t qf_shl(int32_t x, int8_t s);
// out[i] = sat16(floor((x[i] + add) / 2^s)), i < n
QF_CALL void qf_narrow(int16_t *out, const int32_t *x, uint8_t n, uint8_t s, int32_t add);
// qf_shl(qf_mulhi(a, b), s): a gain mant * 2^(s - 16)
QF_CALL int32_t qf_mulhi_shl(int32_t a, int16_t b, int8_t s);
// first-order low-pass step x + (target - x) 2^-sh
QF_CALL int32_t qf_lp(int32_t x, int32_t target, uint8_t sh);
// a . b over n int16 (wraps like the written-out sum)
QF_CALL int32_t qf_dot(const int16_t *a, const int16_t *b, uint8_t n);
// sum of squares of n int16
static inline uint32_t qf_sumsq(const int16_t *v, uint8_t n) { return (uint32_t)qf_dot(v, v, n); }
// out = R v (R row-major 3x3 Q14, v int16): world-frame vector, Q14 x units
QF_CALL void qf_rot(const int16_t R[9], const int16_t v[3], int32_t out[3]);
// x (Q30) rounded to Q14
QF_CALL int16_t qf_q30_to_q14(int32_t x);

// AVR: number of mismatches between the assembler helpers (hardware-multiplier multiplies,
// variable shift, saturation, clamp) and their portable C forms over n pseudo-random
// operands (+ edge cases); 0 expected (0 on the host).
extern "C" int sd_qf_mul_selftest(uint16_t n);
#endif
