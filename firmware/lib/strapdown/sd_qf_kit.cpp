// sd_qf_kit: see sd_qf_kit.h.
#include "sd_qf_kit.h"

#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
// ATmega hardware multiplier, the signed 16x16 schemes of Atmel AVR201 ("Using the AVR
// hardware multiplier"): exactly the same integer results as the portable forms (sd_qf_kit.h)
// (checked on the simulated ATmega328P by sd_qf_mul_selftest in make bench-qf).
// Both are plain assembler functions on the avr-gcc ABI (arguments r25..r20, result
// r25:r22, r18-r27/r30/r31/r0 free, r1 zero on return): no register saves or moves
// around the multiplies, ~10 cycles less per call than the compiled form.
extern "C" int32_t qf_mul16_avr(int16_t a, int16_t b);
extern "C" int32_t qf_mulhi_avr(int32_t a, int16_t b);
__asm__(
    ".section .text.qf_mul16_avr,\"ax\",@progbits\n"
    ".global qf_mul16_avr\n"  // global: -flto may call it from another partition
    ".type qf_mul16_avr, @function\n"
    "qf_mul16_avr:\n\t"  // a r25:r24, b r23:r22 -> r25..r22
    "movw r18, r24\n\t"  // a -> r19:r18, b -> r21:r20 (MULSU needs r16..r23)
    "movw r20, r22\n\t"
    "clr r26\n\t"
    "muls r19, r21\n\t"
    "movw r24, r0\n\t"
    "mul r18, r20\n\t"
    "movw r22, r0\n\t"
    "mulsu r19, r20\n\t"
    "sbc r25, r26\n\t"
    "add r23, r0\n\t"
    "adc r24, r1\n\t"
    "adc r25, r26\n\t"
    "mulsu r21, r18\n\t"
    "sbc r25, r26\n\t"
    "add r23, r0\n\t"
    "adc r24, r1\n\t"
    "adc r25, r26\n\t"
    "clr r1\n\t"
    "ret\n"
    ".section .text.qf_mulhi_avr,\"ax\",@progbits\n"
    ".global qf_mulhi_avr\n"
    ".type qf_mulhi_avr, @function\n"
    "qf_mulhi_avr:\n\t"  // a r25..r22, b r21:r20 -> r25..r22
    "movw r18, r24\n\t"  // a high half -> r19:r18
    "clr r31\n\t"
    "mulsu r21, r23\n\t"  // low half: (uint16) a * b, bytes 1..3 in r30 r26 r27
    "movw r26, r0\n\t"
    "mul r20, r22\n\t"
    "mov r30, r1\n\t"
    "mulsu r21, r22\n\t"
    "sbc r27, r31\n\t"
    "add r30, r0\n\t"
    "adc r26, r1\n\t"
    "adc r27, r31\n\t"
    "mul r23, r20\n\t"
    "add r30, r0\n\t"
    "adc r26, r1\n\t"
    "adc r27, r31\n\t"
    "muls r19, r21\n\t"  // high half: (int16)(a >> 16) * b
    "movw r24, r0\n\t"
    "mul r18, r20\n\t"
    "movw r22, r0\n\t"
    "mulsu r19, r20\n\t"
    "sbc r25, r31\n\t"
    "add r23, r0\n\t"
    "adc r24, r1\n\t"
    "adc r25, r31\n\t"
    "mulsu r21, r18\n\t"
    "sbc r25, r31\n\t"
    "add r23, r0\n\t"
    "adc r24, r1\n\t"
    "adc r25, r31\n\t"
    "mov r30, r27\n\t"  // + sign-extended bytes 2..3 of the low half
    "lsl r30\n\t"
    "sbc r30, r30\n\t"
    "add r22, r26\n\t"
    "adc r23, r27\n\t"
    "adc r24, r30\n\t"
    "adc r25, r30\n\t"
    "clr r1\n\t"
    "ret\n"
    ".text\n");
#else
QF_CALL int32_t qf_mul16(int16_t a, int16_t b) { return qf_mul16_c(a, b); }
QF_CALL int32_t qf_mulhi(int32_t a, int16_t b) { return qf_mulhi_c(a, b); }
#endif
QF_CALL uint32_t qf_mulu16(uint16_t a, uint16_t b) {
  QF_OPAQUE(a);
  QF_OPAQUE(b);
  return (uint32_t)a * b;
}
#if defined(__AVR__)
// The same three on the AVR in assembler (avr-gcc ABI as above): ~20 cycles per call less
// than the compiled shift loops; checked against the C forms by sd_qf_mul_selftest.
extern "C" int32_t qf_sar_avr(int32_t x, uint8_t s);
extern "C" int16_t qf_sat16_avr(int32_t x);
extern "C" int32_t qf_clamp_avr(int32_t x, int32_t lim);
__asm__(
    ".section .text.qf_sar_avr,\"ax\",@progbits\n"
    ".global qf_sar_avr\n"
    ".type qf_sar_avr, @function\n"
    "qf_sar_avr:\n\t"  // x r25..r22, s r20 -> r25..r22
    "sbrs r20, 4\n\t"
    "rjmp 1f\n\t"
    "movw r22, r24\n\t"  // >> 16
    "clr r24\n\t"
    "sbrc r23, 7\n\t"
    "com r24\n\t"
    "mov r25, r24\n"
    "1:\n\t"
    "sbrs r20, 3\n\t"
    "rjmp 2f\n\t"
    "mov r22, r23\n\t"  // >> 8
    "mov r23, r24\n\t"
    "mov r24, r25\n\t"
    "lsl r25\n\t"
    "sbc r25, r25\n"
    "2:\n\t"
    "andi r20, 7\n\t"
    "breq 4f\n\t"
    "cpi r20, 5\n\t"  // 5..7 bits: (x << (8 - s)) >> 8 over 40 bits
    "brlo 3f\n\t"
    "mov r21, r25\n\t"
    "lsl r21\n\t"
    "sbc r21, r21\n"  // sign byte above r25
    "5:\n\t"
    "lsl r22\n\t"
    "rol r23\n\t"
    "rol r24\n\t"
    "rol r25\n\t"
    "rol r21\n\t"
    "inc r20\n\t"
    "sbrs r20, 3\n\t"
    "rjmp 5b\n\t"
    "mov r22, r23\n\t"
    "mov r23, r24\n\t"
    "mov r24, r25\n\t"
    "mov r25, r21\n\t"
    "ret\n"
    "3:\n\t"
    "asr r25\n\t"  // >> 1, (s & 7) times
    "ror r24\n\t"
    "ror r23\n\t"
    "ror r22\n\t"
    "dec r20\n\t"
    "brne 3b\n"
    "4:\n\t"
    "ret\n"
    ".section .text.qf_sat16_avr,\"ax\",@progbits\n"
    ".global qf_sat16_avr\n"
    ".type qf_sat16_avr, @function\n"
    "qf_sat16_avr:\n\t"  // x r25..r22 -> r25:r24
    "mov r18, r23\n\t"   // in range: bytes 2, 3 = sign of byte 1
    "lsl r18\n\t"
    "sbc r18, r18\n\t"
    "cp r24, r18\n\t"
    "cpc r25, r18\n\t"
    "brne 1f\n\t"
    "movw r24, r22\n\t"
    "ret\n"
    "1:\n\t"
    "ldi r24, 0xFF\n\t"
    "tst r25\n\t"
    "ldi r25, 0x7F\n\t"
    "brpl 2f\n\t"
    "ldi r24, 0x00\n\t"
    "ldi r25, 0x80\n"
    "2:\n\t"
    "ret\n"
    ".section .text.qf_clamp_avr,\"ax\",@progbits\n"
    ".global qf_clamp_avr\n"
    ".type qf_clamp_avr, @function\n"
    "qf_clamp_avr:\n\t"  // x r25..r22, lim r21..r18 -> r25..r22
    "cp r18, r22\n\t"    // lim - x
    "cpc r19, r23\n\t"
    "cpc r20, r24\n\t"
    "cpc r21, r25\n\t"
    "brge 1f\n\t"  // x <= lim
    "movw r22, r18\n\t"
    "movw r24, r20\n\t"
    "ret\n"
    "1:\n\t"
    "com r21\n\t"  // lim = -lim
    "com r20\n\t"
    "com r19\n\t"
    "neg r18\n\t"
    "sbci r19, 0xFF\n\t"
    "sbci r20, 0xFF\n\t"
    "sbci r21, 0xFF\n\t"
    "cp r22, r18\n\t"  // x - (-lim)
    "cpc r23, r19\n\t"
    "cpc r24, r20\n\t"
    "cpc r25, r21\n\t"
    "brge 2f\n\t"  // x >= -lim
    "movw r22, r18\n\t"
    "movw r24, r20\n"
    "2:\n\t"
    "ret\n"
    ".text\n");
#else
QF_CALL int32_t qf_sar(int32_t x, uint8_t s) { return qf_sar_c(x, s); }
QF_CALL int16_t qf_sat16(int32_t x) { return qf_sat16_c(x); }
QF_CALL int32_t qf_clamp(int32_t x, int32_t lim) { return qf_clamp_c(x, lim); }
#endif
// x * 2^s for s >= 0 (no overflow by the callers' ranges), floor(x / 2^-s) for s < 0.
QF_CALL int32_t qf_shl(int32_t x, int8_t s) {
  if (s >= 0) return (int32_t)((uint32_t)x << s);
  return qf_sar(x, (uint8_t)(-s));
}
// out[i] = sat16(floor((x[i] + add) / 2^s)), i < n
QF_CALL void qf_narrow(int16_t *out, const int32_t *x, uint8_t n, uint8_t s, int32_t add) {
  for (uint8_t i = 0; i < n; i++) out[i] = qf_sat16(qf_sar(x[i] + add, s));
}
QF_CALL int32_t qf_mulhi_shl(int32_t a, int16_t b, int8_t s) { return qf_shl(qf_mulhi(a, b), s); }
// first-order low-pass step x + (target - x) 2^-sh
QF_CALL int32_t qf_lp(int32_t x, int32_t target, uint8_t sh) { return x + qf_sar(target - x, sh); }
// a . b over n int16, wrapping modulo 2^32 (the sum in unsigned arithmetic: defined
// behaviour, the same bits as the AVR's two's-complement adds)
QF_CALL int32_t qf_dot(const int16_t *a, const int16_t *b, uint8_t n) {
  uint32_t acc = 0;
  for (uint8_t i = 0; i < n; i++) acc += (uint32_t)qf_mul16(a[i], b[i]);
  return (int32_t)acc;
}
// out = R v (R row-major 3x3 Q14, v int16): world-frame vector, Q14 x units
QF_CALL void qf_rot(const int16_t R[9], const int16_t v[3], int32_t out[3]) {
  for (uint8_t i = 0; i < 3; i++, R += 3) out[i] = qf_dot(R, v, 3);
}

QF_CALL int16_t qf_q30_to_q14(int32_t x) { return (int16_t)((x + 0x8000) >> 16); }

int sd_qf_mul_selftest(uint16_t n) {
  static const int32_t ea[] = {
      0, 1, -1, 0x7FFFFFFF, (int32_t)0x80000000, 0xFFFF, (int32_t)0xFFFF0000, 0x8000, 0x7FFF8000};
  static const int16_t eb[] = {0, 1, -1, 32767, -32768, 256, -256};
  uint16_t bad = 0;
  for (uint8_t i = 0; i < sizeof(ea) / sizeof(ea[0]); i++)
    for (uint8_t j = 0; j < sizeof(eb) / sizeof(eb[0]); j++) {
      if (qf_mulhi(ea[i], eb[j]) != qf_mulhi_c(ea[i], eb[j])) bad++;
      if (qf_mul16((int16_t)ea[i], eb[j]) != qf_mul16_c((int16_t)ea[i], eb[j])) bad++;
    }
  for (uint8_t i = 0; i < sizeof(ea) / sizeof(ea[0]); i++) {
    if (qf_sat16(ea[i]) != qf_sat16_c(ea[i])) bad++;
    for (uint8_t sh = 0; sh < 32; sh++)
      if (qf_sar(ea[i], sh) != qf_sar_c(ea[i], sh)) bad++;
    for (uint8_t j = 0; j < sizeof(ea) / sizeof(ea[0]); j++)
      if (ea[j] >= 0 && qf_clamp(ea[i], ea[j]) != qf_clamp_c(ea[i], ea[j])) bad++;
  }
  uint32_t x = 12345;
  for (uint16_t k = 0; k < n; k++) {
    x = x * 1664525ul + 1013904223ul;
    uint32_t hi = x >> 16;
    x = x * 1664525ul + 1013904223ul;
    int32_t a = (int32_t)((hi << 16) | (x >> 16));
    x = x * 1664525ul + 1013904223ul;
    int16_t b = (int16_t)(x >> 16);
    if (k & 1) a >>= (uint8_t)((k >> 1) & 31);
    if (qf_mulhi(a, b) != qf_mulhi_c(a, b)) bad++;
    if (qf_mul16((int16_t)a, b) != qf_mul16_c((int16_t)a, b)) bad++;
    if (qf_sar(a, (uint8_t)(k & 31)) != qf_sar_c(a, (uint8_t)(k & 31))) bad++;
    if (qf_sat16(a) != qf_sat16_c(a)) bad++;
    int32_t lim = (int32_t)(x >> 1);  // 0 <= lim < 2^31
    if (k & 2) lim >>= (uint8_t)(k & 31);
    if (qf_clamp(a, lim) != qf_clamp_c(a, lim)) bad++;
  }
  return bad;
}
