// sd_qf: quaternion orientation filter, fixed point (UNO) + double reference.
// Algorithm and Q formats: docs/quaternion-filter.md. Per sample:
//  0. attitude matrix R(q), renormalise q (on accelerometer turns)
//  1. (even samples) world-frame accel a_w = R(q) a, two cascaded first-order low-passes
//     (acc1, acc2); the correction d rotates acc2 onto the vertical, acc1 turns with it,
//     i.e. the low-pass runs in an almost-inertial frame (idea from VQF, Laidig & Seel 2023)
//  2. (odd samples) heading-only magnetometer correction about the world vertical, gain
//     age/tau_mag, paused while |m| or its dip deviate from a learned reference
//  3. gyro bias: integral of the corrections R^T d during motion (Mahony et al. 2008) and
//     a low-pass of the gyro at rest (rest = |gyro - bias| small for rest_time)
//  4. strapdown integration q <- q (x) (1, h), h = (gyro - bias) dt/2 + R^T d  (eqs. 13-18)
// Exact alignments at start (first tilt, first heading) use the shared sd_fixed atan2 /
// sincos; the gains come from sd_div_q30 at init (both already in the UNO image for CF/KF).
// Constants from datasheets: MPU-6050 PS-MPU-6000A-00 rev 3.4 §6.1 (gyro 131/65.5/32.8/16.4
// LSB/(deg/s)), §6.2 (accel 16384..2048 LSB/g); HMC5883L datasheet Table 9 (gain
// 1370..230 LSB/G); QMC5883L datasheet §9.2.3 (12000 LSB/G at 2 G, 3000 at 8 G).
#include "sd_qf.h"
#include "sd_fusion.h"
#include "sd_fixed.h"
#include "sd_calib.h"
#include "sd_flash.h"
#include <math.h>
#include <stddef.h>
#include <string.h>

// ---------------------------------------------------------------------------------
// shared tables and settings
// Sensor scales (LSB per 10 deg/s, LSB per gauss): the one table in sd_calib.

void sd_qf_settings_default(sd_qf_settings_t *qs) {
  memset(qs, 0, sizeof(*qs));
  qs->enabled = 1;
  qs->options = SD_QF_OPT_REST_BIAS | SD_QF_OPT_MOTION_BIAS | SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT;
  qs->acc_tau_ms = 500;
  qs->mag_tau_ms = 9000;       // VQF default tau_mag
  qs->bias_tau_s = 30;         // 2^13 samples at 250 Hz = 33 s (15 s: faster on an uncalibrated gyro, ~3 % worse calibrated)
  qs->rest_th_mdps = 500;      // tighter than VQF's 2 deg/s: slow rotations are not rest
  qs->rest_time_ms = 1500;     // VQF default restMinT 1.5 s
  qs->rest_tau_ms = 2000;
  qs->bias_max_mdps = 10000;
  qs->mag_norm_th_pct = 10;    // VQF default magNormTh 0.1
  qs->mag_dip_th_deg = 10;     // VQF default magDipTh 10 deg
  qs->mag_reject_max_s = 60;   // VQF default magMaxRejectionTime 60 s
  qs->mag_ref_tau_s = 20;      // VQF default magRefTau 20 s
}

// The packed layout is the struct's own on little-endian targets without padding (AVR,
// x86/ARM hosts): a copy of the 22 used bytes, unused bytes zero (smaller on the UNO).
#define QF_SET_USED 22
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
static_assert(sizeof(sd_qf_settings_t) == SD_QF_SETTINGS_SIZE, "packed layout");
static_assert(offsetof(sd_qf_settings_t, mag_ref_tau_s) == 20, "packed layout");
static void qf_set_copy(void *dst, const void *src) {
  memcpy(dst, src, QF_SET_USED);
  memset((uint8_t *)dst + QF_SET_USED, 0, SD_QF_SETTINGS_SIZE - QF_SET_USED);
}
void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]) { qf_set_copy(out, qs); }
void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]) { qf_set_copy(qs, in); }
#else
static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }

void sd_qf_settings_pack(const sd_qf_settings_t *qs, uint8_t out[SD_QF_SETTINGS_SIZE]) {
  memset(out, 0, SD_QF_SETTINGS_SIZE);
  out[0] = qs->enabled;
  out[1] = qs->options;
  put16(out + 2, qs->acc_tau_ms);
  put16(out + 4, qs->mag_tau_ms);
  put16(out + 6, qs->bias_tau_s);
  put16(out + 8, qs->rest_th_mdps);
  put16(out + 10, qs->rest_time_ms);
  put16(out + 12, qs->rest_tau_ms);
  put16(out + 14, qs->bias_max_mdps);
  out[16] = qs->mag_norm_th_pct;
  out[17] = qs->mag_dip_th_deg;
  put16(out + 18, qs->mag_reject_max_s);
  put16(out + 20, qs->mag_ref_tau_s);
}

void sd_qf_settings_unpack(sd_qf_settings_t *qs, const uint8_t in[SD_QF_SETTINGS_SIZE]) {
  memset(qs, 0, sizeof(*qs));
  qs->enabled = in[0];
  qs->options = in[1];
  qs->acc_tau_ms = get16(in + 2);
  qs->mag_tau_ms = get16(in + 4);
  qs->bias_tau_s = get16(in + 6);
  qs->rest_th_mdps = get16(in + 8);
  qs->rest_time_ms = get16(in + 10);
  qs->rest_tau_ms = get16(in + 12);
  qs->bias_max_mdps = get16(in + 14);
  qs->mag_norm_th_pct = in[16];
  qs->mag_dip_th_deg = in[17];
  qs->mag_reject_max_s = get16(in + 18);
  qs->mag_ref_tau_s = get16(in + 20);
}
#endif

// Low-pass gain 2^-sh with 2^sh ~ tau * fs (nearest power of two in the log domain).
// x >= 2^n sqrt(2) <=> x^2 >= 2^(2n + 1): n = (floor(log2 x^2) + 1) / 2.
static uint8_t qf_tau_shift(uint32_t tau_ms, uint16_t fs_hz) {
  uint32_t x = tau_ms * fs_hz / 1000u;
  if (x > 65535u) x = 65535u;
  uint8_t l = 0;
  for (x *= x; x > 1; x >>= 1) l++;
  return (uint8_t)((l + 1) >> 1);
}

// Magnetometer scaling 2^mag_shift so that 1 G is 12000..24000 units (0.2..1.3 G fit int16).
static int qf_mag_lsb_per_gauss(const sd_fusion_settings_t *s) {
  return sd_mag_lsb_per_gauss(s->mag_kind, s->mag_gain);   // 0: no magnetometer
}
static uint8_t qf_mag_shift(uint16_t lsb_per_gauss) {
  uint8_t sh = 0;
  for (; sh < 8 && lsb_per_gauss <= 12000u; sh++) lsb_per_gauss = (uint16_t)(lsb_per_gauss * 2);
  return sh;
}

// Disturbance thresholds: norm fraction in Q8 (VQF magNormTh), dip^2 in rad^2 * 2^16
// ((pi/180)^2 * 65536 = 19.96 ~ 20 per deg^2).
static uint16_t qf_norm_th_q8(uint8_t pct) { return pct > 50 ? 128 : (uint16_t)(pct * 256u / 100u); }
static uint16_t qf_dip2_q16(uint8_t deg) { if (deg > 45) deg = 45; return (uint16_t)(deg * deg * 20u); }

// Bias clamp in gyro LSB * 2^16: mdps * S10 / 10000 * 65536 ~ (mdps * S10 / 16) * 105 / 2^0
// (65536 / 10000 = 6.5536 ~ 105 / 16, 0.15 % low).
static uint32_t qf_bias_max_q16(uint16_t mdps, uint16_t s10) {
  return (((uint32_t)mdps * s10) >> 4) * 105u;
}

// Start-up: during the first 255 samples after tilt initialisation the low-pass gains
// are raised to 2^-floor(log2(n + 1)) (a running mean, as VQF initialises its filters),
// the heading gain to at least 2^-max(that, 4); motion bias learning waits.
static uint8_t qf_boost_shift(uint8_t n) {
  uint8_t l = 0;
  for (uint16_t x = (uint16_t)(n + 1u); x > 1; x >>= 1) l++;   // floor(log2(n + 1)) <= 8
  return l;
}

static int qf_config_ok(const sd_fusion_settings_t *s) {
  return s->sample_rate_hz >= 25 && s->sample_rate_hz <= 1000 && s->gyro_range <= 3 &&
         s->accel_range <= 3;
}

// ---------------------------------------------------------------------------------
// fixed-point kit (local, hot path: floor semantics, no saturation needed by construction;
// docs/quaternion-filter.md §"Arithmetic" gives the ranges that make this safe)

// floor(a * b / 2^16) exactly, with two 16x16->32 multiplies. On AVR the 16-bit halves are
// passed through an empty asm so that avr-gcc keeps the widening 16x16 patterns
// (__mulhisi3 / __usmulhisi3) instead of extending to 32 bits and calling __mulsi3.
// Size (UNO flash, issue 7): the helpers below are called, not inlined (QF_CALL), loops run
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
  QF_OPAQUE(a); QF_OPAQUE(b);
  return (int32_t)a * b;
}
static inline int32_t qf_mulhi_c(int32_t a, int16_t b) {
  int16_t ah = (int16_t)(a >> 16);
  uint16_t al = (uint16_t)a;
  QF_OPAQUE(ah); QF_OPAQUE(al); QF_OPAQUE(b);
  return (int32_t)ah * b + (((int32_t)al * b) >> 16);
}
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
// ATmega hardware multiplier, the signed 16x16 schemes of Atmel AVR201 ("Using the AVR
// hardware multiplier"): exactly the same integer results as the portable forms above
// (checked on the simulated ATmega328P by sd_qf_mul_selftest in make bench-qf).
// Both are plain assembler functions on the avr-gcc ABI (arguments r25..r20, result
// r25:r22, r18-r27/r30/r31/r0 free, r1 zero on return): no register saves or moves
// around the multiplies, ~10 cycles less per call than the compiled form.
extern "C" int32_t qf_mul16_avr(int16_t a, int16_t b);
extern "C" int32_t qf_mulhi_avr(int32_t a, int16_t b);
__asm__(
  ".section .text.qf_mul16_avr,\"ax\",@progbits\n"
  ".global qf_mul16_avr\n"                // global: -flto may call it from another partition
  ".type qf_mul16_avr, @function\n"
  "qf_mul16_avr:\n\t"               // a r25:r24, b r23:r22 -> r25..r22
  "movw r18, r24\n\t"               // a -> r19:r18, b -> r21:r20 (MULSU needs r16..r23)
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
  "qf_mulhi_avr:\n\t"               // a r25..r22, b r21:r20 -> r25..r22
  "movw r18, r24\n\t"               // a high half -> r19:r18
  "clr r31\n\t"
  "mulsu r21, r23\n\t"              // low half: (uint16) a * b, bytes 1..3 in r30 r26 r27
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
  "muls r19, r21\n\t"               // high half: (int16)(a >> 16) * b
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
  "mov r30, r27\n\t"                // + sign-extended bytes 2..3 of the low half
  "lsl r30\n\t"
  "sbc r30, r30\n\t"
  "add r22, r26\n\t"
  "adc r23, r27\n\t"
  "adc r24, r30\n\t"
  "adc r25, r30\n\t"
  "clr r1\n\t"
  "ret\n"
  ".text\n");
static inline int32_t qf_mul16(int16_t a, int16_t b) { return qf_mul16_avr(a, b); }
static inline int32_t qf_mulhi(int32_t a, int16_t b) { return qf_mulhi_avr(a, b); }
#else
static QF_CALL int32_t qf_mul16(int16_t a, int16_t b) { return qf_mul16_c(a, b); }
static QF_CALL int32_t qf_mulhi(int32_t a, int16_t b) { return qf_mulhi_c(a, b); }
#endif
// floor(a * b / 2^16) for b unsigned: a * (b - 2^16) / 2^16 + a for b >= 2^15 (exact, wraps back
// into range), so the signed product serves.
static QF_CALL int32_t qf_mulhi_u(int32_t a, uint16_t b) {
  int32_t r = qf_mulhi(a, (int16_t)b);
  return (b & 0x8000u) ? r + a : r;
}
static QF_CALL uint32_t qf_mulu16(uint16_t a, uint16_t b) {
  QF_OPAQUE(a); QF_OPAQUE(b);
  return (uint32_t)a * b;
}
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
static inline int32_t qf_clamp_c(int32_t x, int32_t lim) {
  return x > lim ? lim : (x < -lim ? -lim : x);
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
  "qf_sar_avr:\n\t"                // x r25..r22, s r20 -> r25..r22
  "sbrs r20, 4\n\t"
  "rjmp 1f\n\t"
  "movw r22, r24\n\t"             // >> 16
  "clr r24\n\t"
  "sbrc r23, 7\n\t"
  "com r24\n\t"
  "mov r25, r24\n"
  "1:\n\t"
  "sbrs r20, 3\n\t"
  "rjmp 2f\n\t"
  "mov r22, r23\n\t"              // >> 8
  "mov r23, r24\n\t"
  "mov r24, r25\n\t"
  "lsl r25\n\t"
  "sbc r25, r25\n"
  "2:\n\t"
  "andi r20, 7\n\t"
  "breq 4f\n\t"
  "cpi r20, 5\n\t"                // 5..7 bits: (x << (8 - s)) >> 8 over 40 bits
  "brlo 3f\n\t"
  "mov r21, r25\n\t"
  "lsl r21\n\t"
  "sbc r21, r21\n"                 // sign byte above r25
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
  "asr r25\n\t"                   // >> 1, (s & 7) times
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
  "qf_sat16_avr:\n\t"              // x r25..r22 -> r25:r24
  "mov r18, r23\n\t"              // in range: bytes 2, 3 = sign of byte 1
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
  "qf_clamp_avr:\n\t"              // x r25..r22, lim r21..r18 -> r25..r22
  "cp r18, r22\n\t"               // lim - x
  "cpc r19, r23\n\t"
  "cpc r20, r24\n\t"
  "cpc r21, r25\n\t"
  "brge 1f\n\t"                   // x <= lim
  "movw r22, r18\n\t"
  "movw r24, r20\n\t"
  "ret\n"
  "1:\n\t"
  "com r21\n\t"                   // lim = -lim
  "com r20\n\t"
  "com r19\n\t"
  "neg r18\n\t"
  "sbci r19, 0xFF\n\t"
  "sbci r20, 0xFF\n\t"
  "sbci r21, 0xFF\n\t"
  "cp r22, r18\n\t"               // x - (-lim)
  "cpc r23, r19\n\t"
  "cpc r24, r20\n\t"
  "cpc r25, r21\n\t"
  "brge 2f\n\t"                   // x >= -lim
  "movw r22, r18\n\t"
  "movw r24, r20\n"
  "2:\n\t"
  "ret\n"
  ".text\n");
static inline int32_t qf_clamp(int32_t x, int32_t lim) { return qf_clamp_avr(x, lim); }
static inline int32_t qf_sar(int32_t x, uint8_t s) { return qf_sar_avr(x, s); }
static inline int16_t qf_sat16(int32_t x) { return qf_sat16_avr(x); }
#else
static QF_CALL int32_t qf_sar(int32_t x, uint8_t s) { return qf_sar_c(x, s); }
static QF_CALL int16_t qf_sat16(int32_t x) { return qf_sat16_c(x); }
static QF_CALL int32_t qf_clamp(int32_t x, int32_t lim) { return qf_clamp_c(x, lim); }
#endif
// x * 2^s for s >= 0 (no overflow by the callers' ranges), floor(x / 2^-s) for s < 0.
static QF_CALL int32_t qf_shl(int32_t x, int8_t s) {
  if (s >= 0) return (int32_t)((uint32_t)x << s);
  return qf_sar(x, (uint8_t)(-s));
}
// out[i] = sat16(floor((x[i] + add) / 2^s)), i < n
static QF_CALL void qf_narrow(int16_t *out, const int32_t *x, uint8_t n, uint8_t s, int32_t add) {
  for (uint8_t i = 0; i < n; i++) out[i] = qf_sat16(qf_sar(x[i] + add, s));
}
static QF_CALL int32_t qf_mulhi_shl(int32_t a, int16_t b, int8_t s) { return qf_shl(qf_mulhi(a, b), s); }
// first-order low-pass step x + (target - x) 2^-sh
static QF_CALL int32_t qf_lp(int32_t x, int32_t target, uint8_t sh) { return x + qf_sar(target - x, sh); }
// a . b over n int16 (wraps like the written-out sum)
static QF_CALL int32_t qf_dot(const int16_t *a, const int16_t *b, uint8_t n) {
  int32_t acc = 0;
  for (uint8_t i = 0; i < n; i++) acc += qf_mul16(a[i], b[i]);
  return acc;
}
// sum of squares of n int16
static uint32_t qf_sumsq(const int16_t *v, uint8_t n) { return (uint32_t)qf_dot(v, v, n); }
// out = R v (R row-major 3x3 Q14, v int16): world-frame vector, Q14 x units
static QF_CALL void qf_rot(const int16_t R[9], const int16_t v[3], int32_t out[3]) {
  for (uint8_t i = 0; i < 3; i++, R += 3) out[i] = qf_dot(R, v, 3);
}
// next axis in the cycle x -> y -> z -> x
static inline uint8_t qf_next3(uint8_t i) { return i == 2 ? 0 : (uint8_t)(i + 1); }

// mant * 2^exp = r * 2^e with mant in [2^14, 2^15) (r >= 2^14)
static void qf_mant_exp(int32_t r, int8_t e, int16_t *mant, int8_t *exp) {
  for (; r >= 32768; r >>= 1) e++;
  *mant = (int16_t)r;
  *exp = e;
}

// 1/sqrt(x) = y * 2^-sh, y in [2^15, 2^16): table start + 3 Newton steps, rel. error < 1e-4.
static const uint16_t k_rsqrt_seed[12] SD_FLASH = {61788, 55889, 51411, 47861, 44957, 42525,
                                          40450, 38651, 37073, 35673, 34421, 33292};
static QF_CALL uint16_t qf_rsqrt(uint32_t x, uint8_t *sh) {
  uint8_t e = 0;
  while (x < 0x40000000u) { x <<= 2; e += 2; }
  uint16_t f = (uint16_t)(x >> 16);                      // Q16 in [0.25, 1)
  uint32_t y = sd_flash_u16(&k_rsqrt_seed[(f >> 12) - 4]);              // Q15 in (1, 2]; Newton in Q14/Q15
  for (uint8_t i = 0; i < 3; i++) {
    uint16_t y2 = (uint16_t)(qf_mulu16((uint16_t)y, (uint16_t)y) >> 16);    // Q14
    uint16_t fy2 = (uint16_t)(qf_mulu16(f, y2) >> 16);                      // Q14, ~ 1.0
    uint16_t t = (uint16_t)(3u * 16384u - fy2);                             // Q14, 3 - f y^2
    y = (qf_mulu16((uint16_t)y, t) >> 16) * 2;                              // y (3 - f y^2) / 2
    if (y > 65535u) y = 65535u;
  }
  *sh = (uint8_t)(31 - e / 2);
  return (uint16_t)y;
}

// q16 = q rounded to Q14
static QF_CALL int16_t qf_q30_to_q14(int32_t x) { return (int16_t)((x + 0x8000) >> 16); }
static QF_CALL void qf_to_q14(const int32_t q[4], int16_t q16[4]) {
  for (uint8_t i = 0; i < 4; i++) q16[i] = qf_q30_to_q14(q[i]);
}

// q += (0, v) (x) q16 (left = 1, a small world-frame rotation) or q16 (x) (0, v) (left = 0,
// body-frame rate); v Q30, q16 Q14, products Q28. The Hamilton product r = a (x) b is
// r_i = sum_j s_ij a_j b_(i xor j) with s_ij = -1 where bit 4 i + j of 0x428E is set.
static QF_CALL void qf_add_vq(int32_t q[4], const int16_t q16[4], const int32_t v[3], uint8_t left) {
  uint16_t sign = 0x428Eu;
  for (uint8_t i = 0; i < 4; i++) {
    int32_t acc = 0;
    for (uint8_t j = 0; j < 4; j++, sign >>= 1) {
      uint8_t k = (uint8_t)(i ^ j);
      uint8_t n = left ? j : k;                            // component of (0, v); 0 is the zero
      if (!n) continue;
      int32_t t = qf_mulhi(v[n - 1], q16[left ? k : j]);
      if (sign & 1) acc -= t;
      else acc += t;
    }
    q[i] += acc * 4;                                       // Q28 -> Q30
  }
}

// sin and cos (Q15) of a bam32 angle (sd_fixed: bam16 resolution, <= 2 LSB).
static QF_CALL void qf_sincos32(int32_t a_bam32, int16_t sc[2]) {
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(a_bam32), &sc[0], &sc[1]);
}
// Exact alignment (initialisation): q <- (cos a, sin a * u) (x) q for the half-angle
// a_bam32 and the world-frame unit axis u (Q15), any angle up to 180 deg (a = 90 deg).
static QF_CALL void qf_turn(int32_t q[4], int32_t a_bam32, const int16_t u[3]) {
  int16_t sc[2], q16[4];
  int32_t d[3];
  qf_sincos32(a_bam32, sc);
  for (uint8_t i = 0; i < 3; i++) d[i] = qf_mul16(sc[0], u[i]);   // Q30
  qf_to_q14(q, q16);
  for (uint8_t i = 0; i < 4; i++) q[i] = qf_mulhi(q[i], sc[1]) * 2;
  qf_add_vq(q, q16, d, 1);
}

// Scratch shared by the steps of one update (on the stack of sd_qf_update).
struct qf_work_t {
  int16_t q16[4];              // q in Q14 (products)
  int16_t R[9];                // R(q16), body -> world, Q14
  int32_t d[3];                // small world-frame correction, Q30 half-angle
  uint8_t large;               // an exact alignment was applied (q changed a lot)
};

// 0. q16 = q in Q14, optionally renormalise q (one Newton step on |q|^2:
// q (1 + (1 - |q|^2) / 2)), and the rotation matrix body->world R(q16) in Q14. With the
// squares S_i = q_i^2, C_k = q_i1 q_i2 and W_k = q_w q_k (Q28, (k, i1, i2) cyclic):
// R_kk = 1 - 2 (S_i1 + S_i2), R_i1i2 = 2 (C_k - W_k), R_i2i1 = 2 (C_k + W_k);
// entries P * 8 / 2^16 rounded (diagonal (2^27 - S_i1 - S_i2) * 8), saturated to int16.
static QF_CALL int16_t qf_r14(int32_t p) { return qf_sat16((p * 8 + 0x8000) >> 16); }
static QF_CALL void qf_attitude(sd_qf_t *qf, qf_work_t *w, uint8_t renorm) {
  int32_t *q = qf->q_q30;
  int16_t *p = w->q16, *R = w->R;
  qf_to_q14(q, p);
  int16_t v[5] = {p[1], p[2], p[3], p[1], p[2]};         // x y z x y: v + k = (q_k, q_i1, q_i2)
  int32_t T = (int32_t)qf_sumsq(v, 3);                     // x^2 + y^2 + z^2, Q28
  if (renorm) {
    int32_t en = qf_clamp(((int32_t)1 << 28) - (T + qf_mul16(p[0], p[0])), (int32_t)1 << 27);  // Q28
    int16_t e = (int16_t)((en * 8) >> 16);                              // Q15
    for (uint8_t i = 0; i < 4; i++) q[i] += qf_mul16(p[i], e);         // q e / 2 in Q30
  }
  for (uint8_t k = 0; k < 3; k++) {
    const int16_t *u = v + k;
    int32_t c = qf_mul16(u[1], u[2]), wk = qf_mul16(p[0], u[0]);
    uint8_t i1 = qf_next3(k), i2 = qf_next3(i1);
    R[4 * k] = qf_r14(((int32_t)1 << 27) - T + qf_mul16(u[0], u[0]));
    R[3 * i1 + i2] = qf_r14(c - wk);
    R[3 * i2 + i1] = qf_r14(c + wk);
  }
}

// During the first 255 samples after tilt initialisation the low-pass shift sh is lowered
// to max(floor, qf_boost_shift(n)) (running mean start, see qf_boost_shift).
static QF_CALL uint8_t qf_gain_shift(const sd_qf_t *qf, uint8_t sh, uint8_t floor_sh) {
  if (qf->init_count < 255) {
    uint8_t b = qf_boost_shift(qf->init_count);
    if (b < floor_sh) b = floor_sh;
    if (b < sh) sh = b;
  }
  return sh;
}

// ---------------------------------------------------------------------------------
// fixed point

void sd_qf_init(sd_qf_t *qf, const sd_fusion_settings_t *s) {
  memset(qf, 0, sizeof(*qf));
  qf->q_q30[0] = (int32_t)1 << 30;
  const sd_qf_settings_t *qs = &s->qf;
  if (!qf_config_ok(s)) { qf->status = SD_QF_ST_BAD_CONFIG; return; }
  uint16_t fs = s->sample_rate_hz;
  uint16_t s10 = sd_gyro_lsb_per_dps_x10(s->gyro_range);
  // Gains as mant * 2^(exp - 16) (qf_mulhi_shl), from sd_div_q30 (Q30 quotient, init only).
  // half-angle per Q12 gyro LSB in Q30: K = pi 2^18 / (36 fs S10) = 355 2^16 / (1017 fs S10)
  // (pi ~ 355/113, 36 * 113 = 4 * 1017); the quotient is K / 8 in Q30 = K 2^27.
  uint32_t fs_s10 = qf_mulu16(fs, s10);
  qf_mant_exp(sd_div_q30((int32_t)355 << 13, (int32_t)(fs_s10 * 1017u)), -27 + 16, &qf->gyro_k_mant,
              &qf->gyro_k_exp);
  // correction (Q28 half-angle) -> bias Q16 LSB: 36 fs S10 / (pi 2^12) * 2^-sh_bias
  // = 1017 fs S10 / (355 2^10) 2^-sh_bias; the quotient by 2^12 more is that * 2^18.
  uint8_t sh_bias = qf_tau_shift((uint32_t)qs->bias_tau_s * 1000u, fs);
  qf_mant_exp(sd_div_q30((int32_t)(fs_s10 * 1017u), (int32_t)355 << 22), (int8_t)(-18 + 16 - sh_bias),
              &qf->bias_k_mant, &qf->bias_k_exp);
  qf->sh_acc = qf_tau_shift(qs->acc_tau_ms, fs / 2);   // updated every 2nd sample
  qf->sh_mag = qf_tau_shift(qs->mag_tau_ms, fs);
  qf->sh_rest = qf_tau_shift(qs->rest_tau_ms, fs);
  qf->sh_mag_ref = qf_tau_shift((uint32_t)qs->mag_ref_tau_s * 1000u, fs);
  sd_sincos_bam16((uint16_t)s->declination_bam16, &qf->decl_sin_q15, &qf->decl_cos_q15);
  int lpg = qf_mag_lsb_per_gauss(s);
  qf->mag_shift = lpg ? qf_mag_shift((uint16_t)lpg) : 0;
  if (!lpg) qf->status |= SD_QF_ST_NO_MAG;
}

// 1. inclination (accelerometer turn): world-frame specific force a_w = R a, two cascaded
// low-passes acc1, acc2; d rotates acc2 onto the vertical (small angle) or the exact
// shortest arc is applied (start, > 7.1 deg off). Returns the new status.
static QF_CALL uint8_t qf_acc_step(sd_qf_t *qf, const int16_t a[3], uint8_t range, uint8_t st,
                                   qf_work_t *w) {
  // |a| outside [0.5, 1.5) g: |a|^2 in g^2 / 256 (1 g = 2^(14 - range) LSB) outside [64, 576)
  int32_t a2 = qf_sar((int32_t)(qf_sumsq(a, 3) >> 1), (uint8_t)(19 - 2 * range));
  uint8_t sat = a2 < 64 || a2 >= 576;
  for (uint8_t i = 0; i < 3; i++) if ((uint16_t)(a[i] + 31999) >= 63999u) sat = 1;   // |a_i| >= 32000
  if (sat) return (uint8_t)(st | SD_QF_ST_ACC_SAT);
  int32_t *s1 = qf->acc1_q14, *s2 = qf->acc2_q14;
  int32_t aw[3];
  qf_rot(w->R, a, aw);
  // gain 1 (shift 0) before the tilt is initialised: acc1 = acc2 = a_w
  uint8_t sh = (st & SD_QF_ST_TILT_INIT) ? qf_gain_shift(qf, qf->sh_acc, 0) : 0;
  for (uint8_t i = 0; i < 3; i++) {
    s1[i] = qf_lp(s1[i], aw[i], sh);
    s2[i] = qf_lp(s2[i], s1[i], sh);
  }
  int16_t v16[3];
  qf_narrow(v16, s2, 3, (uint8_t)(14 - range), 0);        // 1 g -> 2^14
  uint32_t h2 = qf_sumsq(v16, 2);
  uint32_t z2 = (uint32_t)qf_mul16(v16[2], v16[2]);
  if ((st & SD_QF_ST_TILT_INIT) && s2[2] < 0 && h2 <= (z2 >> 6)) {
    // within 7.1 deg of vertical: small-angle alignment with |acc2| taken as 1 g,
    // d = (-vy, vx, 0) / 2 with v = acc2 / g  ->  Q30: acc2 * 2^(1 + range)
    int32_t *d = w->d;
    for (uint8_t i = 0; i < 2; i++) d[i] = qf_shl(s2[1 - i], (int8_t)(1 + range));
    d[0] = -d[0];
    s2[0] = s2[1] = 0;
    int16_t u[3];
    qf_narrow(u, s1, 3, 14, 0);
    // s1 <- s1 + 2 d x s1 (the filter state turns with the frame; d_z = 0)
    s1[0] += 2 * qf_mulhi(d[1], u[2]);
    s1[1] -= 2 * qf_mulhi(d[0], u[2]);
    s1[2] += 2 * (qf_mulhi(d[0], u[1]) - qf_mulhi(d[1], u[0]));
    return st;
  }
  // exact shortest arc (start, > 7.1 deg off) from acc2 to the vertical (0, 0, -1):
  // about the horizontal axis u = (-a_y, a_x, 0) / |a_h| = (cos phi, sin phi, 0) by
  // theta = atan2(|a_h|, -a_z), |a_h| = u . (-a_y, a_x)  (sd_fixed atan2 / sincos).
  // More than 90 deg off (a_z > 0): first 180 deg about world x, a -> (a_x, -a_y, -a_z)
  // (the reference's convention: it fixes the heading left before the first mag reading).
  int32_t ay = s2[1], az = s2[2];                          // (|acc2| >= 0.5 g: not zero)
  int16_t u[3] = {32767, 0, 0};
  if (az > 0) {
    qf_turn(qf->q_q30, (int32_t)1 << 30, u);
    ay = -ay;
    az = -az;
  }
  sd_sincos_bam16((uint16_t)sd_bam32_to_bam16(sd_atan2_bam32(s2[0], -ay)), &u[1], &u[0]);   // u = (cos, sin, 0)
  int32_t ah = (qf_mulhi(s2[0], u[1]) - qf_mulhi(ay, u[0])) * 2;
  qf_turn(qf->q_q30, (int32_t)((uint32_t)sd_atan2_bam32(ah, -az) >> 1), u);
  memset(s1, 0, 6 * sizeof(int32_t));                     // acc1, acc2 = (0, 0, -1 g)
  s1[2] = s2[2] = qf_shl(-1, (int8_t)(28 - range));
  w->large = 1;
  return (uint8_t)(st | SD_QF_ST_TILT_INIT);
}

// 2. heading (magnetometer turn, `age` samples since the last reading): disturbance test
// against the learned reference, then the exact first heading or the heading-only
// correction d_z. Returns the new status.
static QF_CALL uint8_t qf_mag_step(sd_qf_t *qf, const sd_fusion_settings_t *s, const int16_t mag[3],
                                   uint8_t age, uint8_t st, qf_work_t *w) {
  if (w->large) qf_attitude(qf, w, 0);                     // tilt just initialised: new R
  const sd_qf_settings_t *qs = &s->qf;
  int16_t m[3], mw[3];
  int32_t t[3];
  for (uint8_t i = 0; i < 3; i++) m[i] = qf_sat16(qf_shl(mag[i], (int8_t)qf->mag_shift));
  uint32_t n2u = qf_sumsq(m, 3);
  int32_t n2 = (int32_t)(n2u >> 2);
  if (n2 < 65536) return st;
  qf_rot(w->R, m, t);
  qf_narrow(mw, t, 3, 14, 8192);
  uint8_t fresh_ref = !(st & SD_QF_ST_HEAD_INIT);
  if (!fresh_ref && (qs->options & SD_QF_OPT_MAG_REJECT)) {
    // disturbed: |m|^2 / ref outside [(1 - p)^2, (1 + p)^2] (Q8; n2 < 2^30, so n2 / 2^14
    // fits 16 bits) or the vertical component moved by more than dip_th |m|
    uint16_t r14 = (uint16_t)(qf->mag_ref_n2 >> 14);
    uint32_t n_q8 = (uint32_t)(uint16_t)(n2 >> 14) << 8;
    uint16_t p = qf_norm_th_q8(qs->mag_norm_th_pct);
    int16_t dz = qf_sat16((int32_t)mw[2] - qf->mag_ref_z);
    uint8_t dist = n_q8 < qf_mulu16(r14, (uint16_t)(qf_mulu16(256 - p, 256 - p) >> 8)) ||
                   n_q8 > qf_mulu16(r14, (uint16_t)(qf_mulu16(256 + p, 256 + p) >> 8)) ||
                   (uint32_t)qf_mul16(dz, dz) > qf_mulu16(r14, qf_dip2_q16(qs->mag_dip_th_deg));
    st &= (uint8_t)~SD_QF_ST_MAG_DIST;
    if (!dist) {
      qf->mag_dist_count = 0;
      qf->mag_ref_n2 = qf_lp(qf->mag_ref_n2, n2, qf->sh_mag_ref);
      qf->mag_ref_z = (int16_t)qf_lp(qf->mag_ref_z, mw[2], qf->sh_mag_ref);
    } else {
      uint16_t cnt = (uint16_t)(qf->mag_dist_count + age);
      qf->mag_dist_count = cnt < age ? (uint16_t)65535u : cnt;   // saturating
      if (qf->mag_dist_count < qf_mulu16(qs->mag_reject_max_s, s->sample_rate_hz))
        return (uint8_t)(st | SD_QF_ST_MAG_DIST);
      fresh_ref = 1;                                       // disturbed too long: a new field
      qf->mag_dist_count = 0;
    }
  }
  if (fresh_ref) {
    qf->mag_ref_n2 = n2;
    qf->mag_ref_z = mw[2];
  }
  // horizontal field rotated by -declination: (hx, hy) should be (+, 0)
  int16_t dsin = qf->decl_sin_q15, dcos = qf->decl_cos_q15;
  int16_t hxy[2];
  t[0] = qf_mul16(mw[0], dcos) + qf_mul16(mw[1], dsin);
  t[1] = qf_mul16(mw[1], dcos) - qf_mul16(mw[0], dsin);
  qf_narrow(hxy, t, 2, 15, 0);
  uint32_t h2 = qf_sumsq(hxy, 2);
  if (h2 < n2u / 64u) return st;                           // (n2u >= 2^18: h2 = 0 included)
  if (!(st & SD_QF_ST_HEAD_INIT)) {                        // exact: rotate by -e about z
    int16_t u[3] = {0, 0, 32767};
    qf_turn(qf->q_q30, -(sd_atan2_bam32(hxy[1], hxy[0]) >> 1), u);
    w->large = 1;
    return (uint8_t)(st | SD_QF_ST_HEAD_INIT);
  }
  uint8_t sh;
  uint16_t y = qf_rsqrt(h2, &sh);                          // 1/|h| = y 2^-sh
  int16_t se[2];                                           // sin e, cos e  Q15
  for (uint8_t i = 0; i < 2; i++)
    se[i] = qf_sat16(qf_shl(qf_mulhi_u((int32_t)hxy[1 - i] * 65536, y), (int8_t)(15 - sh)));
  int16_t e = se[1] > 0 ? se[0] : (se[0] < 0 ? (int16_t)-32767 : (int16_t)32767);
  uint8_t shm = qf_gain_shift(qf, qf->sh_mag, 4);
  w->d[2] = qf_shl(qf_mul16(e, (int16_t)-age), (int8_t)(14 - shm));   // theta/2, theta = -k age e
  return st;
}

// 3. corrections in body axes (eb = R^T d, Q28), gyro bias (motion integral, rest
// low-pass), 4. strapdown integration q += q (x) (0, h), h = (gyro - bias) dt/2 + eb
// (eqs. 13-18). Returns the new status.
static QF_CALL uint8_t qf_gyro_step(sd_qf_t *qf, const sd_fusion_settings_t *s, const int16_t g[3],
                                    uint8_t st, uint8_t opt, qf_work_t *w) {
  const sd_qf_settings_t *qs = &s->qf;
  int32_t eb[3] = {0, 0, 0};
  int32_t *bias = qf->bias_q16;
  if (!w->large)
    for (uint8_t i = 0; i < 3; i++) {
      int32_t di = w->d[i];
      const int16_t *r = w->R + 3 * i;
      if (di) for (uint8_t j = 0; j < 3; j++) eb[j] += qf_mulhi(di, r[j]);
    }
  uint8_t motion = (opt & SD_QF_OPT_MOTION_BIAS) && qf->init_count == 255;
  // rest: |gyro - bias| * 10000 < rest_th_mdps * S10 on every axis (no division)
  uint16_t s10 = sd_gyro_lsb_per_dps_x10(s->gyro_range);
  uint32_t th = qf_mulu16(qs->rest_th_mdps, s10);
  uint8_t still = 1;
  for (uint8_t i = 0; i < 3; i++) {
    if (motion) bias[i] -= qf_mulhi_shl(eb[i], qf->bias_k_mant, qf->bias_k_exp);
    int16_t dev = qf_sat16((int32_t)g[i] - qf_q30_to_q14(bias[i]));   // gyro - round(bias), LSB
    if (qf_mulu16((uint16_t)(dev < 0 ? -dev : dev), 10000) >= th) still = 0;
  }
  if (!still) qf->rest_count = 0;
  else if (qf->rest_count < 65535u) qf->rest_count++;
  uint8_t rest = qf_mulu16(qf->rest_count, 1000) >= qf_mulu16(qs->rest_time_ms, s->sample_rate_hz) &&
                 (opt & SD_QF_OPT_REST_BIAS);
  if (rest) st |= SD_QF_ST_REST;
  int32_t bmax = (int32_t)qf_bias_max_q16(qs->bias_max_mdps, s10);
  for (uint8_t i = 0; i < 3; i++) {
    int32_t g16 = (int32_t)g[i] * 65536;
    if (rest) bias[i] = qf_lp(bias[i], g16, qf->sh_rest);
    bias[i] = qf_clamp(bias[i], bmax);
    int32_t r_q12 = qf_sar(g16, 4) - qf_sar(bias[i], 4);
    eb[i] = qf_mulhi_shl(r_q12, qf->gyro_k_mant, qf->gyro_k_exp) + eb[i] * 4;  // h, Q30 half-angle
  }
  if (w->large) qf_to_q14(qf->q_q30, w->q16);
  qf_add_vq(qf->q_q30, w->q16, eb, 0);                     // q += q (x) (0, h)
  return st;
}

void sd_qf_update(sd_qf_t *qf, const sd_fusion_settings_t *s, const sd_raw_sample_t *c,
                  int16_t quat_q14[4]) {
  if (!s->qf.enabled || (qf->status & SD_QF_ST_BAD_CONFIG)) {
    memset(quat_q14, 0, 4 * sizeof(int16_t));
    return;
  }
  qf_work_t w;
  memset(&w, 0, sizeof(w));
  uint8_t st = qf->status & (uint8_t)~(SD_QF_ST_ACC_SAT | SD_QF_ST_REST);
  uint8_t opt = s->qf.options;
  if (st & SD_QF_ST_NO_MAG) opt &= (uint8_t)~(SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT);
  // The accelerometer is used on even samples, the magnetometer on odd ones (a reading
  // that arrives on an even sample waits one sample): halves the worst-case cycles.
  // q is renormalised on the accelerometer turns (the norm error of one first-order
  // step is ~|h|^2 / 2 < 1e-4 at 400 deg/s).
  uint8_t acc_turn = !(st & SD_QF_ST_TILT_INIT) || !(st & SD_QF_ST_PHASE);
  qf_attitude(qf, &w, acc_turn);
  if (acc_turn) st = qf_acc_step(qf, c->accel_lsb, s->accel_range, st, &w);
  if (opt & SD_QF_OPT_MAG) {       // held between 75 Hz readings: gain x age
    uint8_t a = qf->mag_age;                               // bit 7: a reading is pending
    if ((a & 0x7F) != 127) a++;
    if (c->mag_fresh) a |= 0x80;
    qf->mag_age = a;
    if ((a & 0x80) && (st & SD_QF_ST_TILT_INIT) && (!(st & SD_QF_ST_HEAD_INIT) || !acc_turn)) {
      qf->mag_age = 0;
      st = qf_mag_step(qf, s, c->mag_lsb, (uint8_t)(a & 0x7F), st, &w);
    }
  }
  st = qf_gyro_step(qf, s, c->gyro_lsb, st, opt, &w);
  if (st & SD_QF_ST_TILT_INIT) {
    if (qf->init_count < 255) qf->init_count++;
    st ^= SD_QF_ST_PHASE;
  }
  qf->status = st;
  qf_to_q14(qf->q_q30, quat_q14);
  if (qf->q_q30[0] < 0)
    for (uint8_t i = 0; i < 4; i++) quat_q14[i] = (int16_t)-quat_q14[i];
}

// ---------------------------------------------------------------------------------
// double reference: the same algorithm, no quantisation

void sd_qf_ref_init(sd_qf_ref_t *f, const sd_fusion_settings_t *s) {
  memset(f, 0, sizeof(*f));
  f->q[0] = 1.0;
  const sd_qf_settings_t *qs = &s->qf;
  if (!qf_config_ok(s)) { f->status = SD_QF_ST_BAD_CONFIG; return; }
  uint16_t fs = s->sample_rate_hz;
  double sens = sd_gyro_lsb_per_dps_x10(s->gyro_range) / 10.0;
  f->gyro_k = M_PI / (360.0 * fs * sens);
  f->bias_k = ldexp(1.0, -qf_tau_shift((uint32_t)qs->bias_tau_s * 1000u, fs));
  f->k_acc = ldexp(1.0, -qf_tau_shift(qs->acc_tau_ms, fs / 2));
  f->k_mag = ldexp(1.0, -qf_tau_shift(qs->mag_tau_ms, fs));
  f->k_rest = ldexp(1.0, -qf_tau_shift(qs->rest_tau_ms, fs));
  f->k_mag_ref = ldexp(1.0, -qf_tau_shift((uint32_t)qs->mag_ref_tau_s * 1000u, fs));
  f->rest_th_lsb = qs->rest_th_mdps * (sd_gyro_lsb_per_dps_x10(s->gyro_range) / 10000.0);
  f->bias_max_lsb = qf_bias_max_q16(qs->bias_max_mdps, sd_gyro_lsb_per_dps_x10(s->gyro_range)) / 65536.0;
  f->mag_reject_max = (uint32_t)qs->mag_reject_max_s * fs;
  double p = qf_norm_th_q8(qs->mag_norm_th_pct) / 256.0;
  f->mag_norm_th = p;
  f->mag_dip_th = qf_dip2_q16(qs->mag_dip_th_deg) / 65536.0;   // (dip in rad)^2, as the fixed point
  int lpg = qf_mag_lsb_per_gauss(s);
  f->mag_scale = lpg ? (double)(1 << qf_mag_shift((uint16_t)lpg)) : 0.0;
  f->lsb_per_g = (double)(16384 >> s->accel_range);
  f->options = qs->options;
  if (!lpg) f->options &= (uint8_t)~(SD_QF_OPT_MAG | SD_QF_OPT_MAG_REJECT);
  double decl = s->declination_bam16 * (M_PI / 32768.0);
  f->decl_cos = cos(decl);
  f->decl_sin = sin(decl);
}

static void ref_left_small(double q[4], const double p[4], const double d[3]) {
  double w = -(d[0] * p[1] + d[1] * p[2] + d[2] * p[3]);
  double x = d[0] * p[0] + d[1] * p[3] - d[2] * p[2];
  double y = d[1] * p[0] + d[2] * p[1] - d[0] * p[3];
  double z = d[2] * p[0] + d[0] * p[2] - d[1] * p[1];
  q[0] += w; q[1] += x; q[2] += y; q[3] += z;
}
static void ref_left_large(double q[4], double dw, const double d[3]) {
  double p[4] = {q[0], q[1], q[2], q[3]};
  for (int i = 0; i < 4; i++) q[i] = dw * p[i];
  ref_left_small(q, p, d);
}
static void ref_dcm(const double q[4], double R[9]) {
  double xx = q[1] * q[1], yy = q[2] * q[2], zz = q[3] * q[3], xy = q[1] * q[2], xz = q[1] * q[3];
  double yz = q[2] * q[3], wx = q[0] * q[1], wy = q[0] * q[2], wz = q[0] * q[3];
  R[0] = 1 - 2 * (yy + zz); R[1] = 2 * (xy - wz); R[2] = 2 * (xz + wy);
  R[3] = 2 * (xy + wz); R[4] = 1 - 2 * (xx + zz); R[5] = 2 * (yz - wx);
  R[6] = 2 * (xz - wy); R[7] = 2 * (yz + wx); R[8] = 1 - 2 * (xx + yy);
}
static double ref_clamp(double x, double lim) { return x > lim ? lim : (x < -lim ? -lim : x); }

void sd_qf_ref_update(sd_qf_ref_t *f, const sd_fusion_settings_t *s, const sd_raw_sample_t *c,
                      double quat[4]) {
  if (!s->qf.enabled || (f->status & SD_QF_ST_BAD_CONFIG)) {
    quat[0] = quat[1] = quat[2] = quat[3] = 0.0;
    return;
  }
  double *q = f->q;
  uint8_t st = f->status & (uint8_t)~(SD_QF_ST_ACC_SAT | SD_QF_ST_REST);
  double R[9];
  ref_dcm(q, R);
  double d[3] = {0, 0, 0};
  int large = 0;
  int acc_turn = !(st & SD_QF_ST_TILT_INIT) || !(st & SD_QF_ST_PHASE);
  if (acc_turn) {
    const int16_t *a = c->accel_lsb;
    double a2 = (double)a[0] * a[0] + (double)a[1] * a[1] + (double)a[2] * a[2];
    double g2 = f->lsb_per_g * f->lsb_per_g;
    int sat = a2 > g2 * 2.25 || a2 < g2 * 0.25;
    for (int i = 0; i < 3; i++) if (a[i] >= 32000 || a[i] <= -32000) sat = 1;
    if (sat) {
      st |= SD_QF_ST_ACC_SAT;
    } else {
      double aw[3], *s1 = f->acc1, *s2 = f->acc2;
      for (int i = 0; i < 3; i++)
        aw[i] = (R[3 * i] * a[0] + R[3 * i + 1] * a[1] + R[3 * i + 2] * a[2]) / f->lsb_per_g;
      if (!(st & SD_QF_ST_TILT_INIT)) {
        for (int i = 0; i < 3; i++) s1[i] = s2[i] = aw[i];
      } else {
        double k = f->k_acc;
        if (f->init_count < 255) k = fmax(k, ldexp(1.0, -qf_boost_shift((uint8_t)f->init_count)));
        for (int i = 0; i < 3; i++) {
          s1[i] += k * (aw[i] - s1[i]);
          s2[i] += k * (s1[i] - s2[i]);
        }
      }
      double h2 = s2[0] * s2[0] + s2[1] * s2[1], z2 = s2[2] * s2[2];
      if ((st & SD_QF_ST_TILT_INIT) && s2[2] < 0 && h2 * 64 <= z2) {
          d[0] = -s2[1] / 2;            // |acc2| taken as 1 g, as the fixed point
          d[1] = s2[0] / 2;
          s2[0] = s2[1] = 0;
          double x = s1[0], y = s1[1], z = s1[2];
          s1[0] += 2 * d[1] * z;
          s1[1] -= 2 * d[0] * z;
          s1[2] += 2 * (d[0] * y - d[1] * x);
      } else if (h2 + z2 > 0) {
          double n = sqrt(h2 + z2), vx = s2[0] / n, vy = s2[1] / n, vz = s2[2] / n;
          if (vz > 0) {
            double t0 = q[0];
            q[0] = -q[1]; q[1] = t0; t0 = q[2]; q[2] = -q[3]; q[3] = t0;
            vy = -vy; vz = -vz;
          }
          double W = (1 - vz) / 2, dw, dl[3] = {0, 0, 0};
          if (W < 1024.0 / 1073741824.0) { dw = 0; dl[0] = 1; }
          else { double r = sqrt(W); dw = r; dl[0] = -vy / (2 * r); dl[1] = vx / (2 * r); }
          ref_left_large(q, dw, dl);
          s1[0] = s1[1] = s2[0] = s2[1] = 0;
          s1[2] = s2[2] = -1;
          st |= SD_QF_ST_TILT_INIT;
          large = 1;
      }
    }
  }
  if (f->options & SD_QF_OPT_MAG) {
    if (c->mag_fresh) f->mag_pending = 1;
    if (f->mag_age < 127) f->mag_age++;
    if (f->mag_pending && (st & SD_QF_ST_TILT_INIT) && (!(st & SD_QF_ST_HEAD_INIT) || !acc_turn)) {
      f->mag_pending = 0;
      if (large) ref_dcm(q, R);
      double m[3], n2u = 0;
      for (int i = 0; i < 3; i++) {
        m[i] = ref_clamp(c->mag_lsb[i] * f->mag_scale, 32767);
        n2u += m[i] * m[i];
      }
      double n2 = n2u / 4;
      uint32_t age = f->mag_age;
      f->mag_age = 0;
      if (n2 >= 65536) {
        double mw[3];
        for (int i = 0; i < 3; i++)
          mw[i] = ref_clamp(R[3 * i] * m[0] + R[3 * i + 1] * m[1] + R[3 * i + 2] * m[2], 32767);
        int use = 1;
        if (!(st & SD_QF_ST_HEAD_INIT)) {
          f->mag_ref_n2 = n2;
          f->mag_ref_z = mw[2];
        } else if (f->options & SD_QF_OPT_MAG_REJECT) {
          double ratio = n2 / f->mag_ref_n2, p1 = 1 - f->mag_norm_th, p2 = 1 + f->mag_norm_th;
          double dz = ref_clamp(mw[2] - f->mag_ref_z, 32767);
          int dist = ratio < p1 * p1 || ratio > p2 * p2 || dz * dz > 4 * f->mag_ref_n2 * f->mag_dip_th;
          if (dist) {
            f->mag_dist_count = f->mag_dist_count + age > 65535ul ? 65535ul : f->mag_dist_count + age;
            if (f->mag_dist_count >= f->mag_reject_max) {
              f->mag_ref_n2 = n2;
              f->mag_ref_z = mw[2];
              f->mag_dist_count = 0;
              st &= (uint8_t)~SD_QF_ST_MAG_DIST;
            } else {
              st |= SD_QF_ST_MAG_DIST;
              use = 0;
            }
          } else {
            f->mag_dist_count = 0;
            st &= (uint8_t)~SD_QF_ST_MAG_DIST;
            f->mag_ref_n2 += f->k_mag_ref * (n2 - f->mag_ref_n2);
            f->mag_ref_z += f->k_mag_ref * (mw[2] - f->mag_ref_z);
          }
        }
        double hx = ref_clamp(mw[0] * f->decl_cos + mw[1] * f->decl_sin, 32767);
        double hy = ref_clamp(mw[1] * f->decl_cos - mw[0] * f->decl_sin, 32767);
        double h2 = hx * hx + hy * hy;
        if (use && h2 >= n2u / 64 && h2 > 0) {
          double hn = sqrt(h2), sin_e = hy / hn, cos_e = hx / hn;
          if (!(st & SD_QF_ST_HEAD_INIT)) {
            if (cos_e < 0) {
              double t0 = q[0];
              q[0] = -q[3]; q[3] = t0; t0 = q[1]; q[1] = -q[2]; q[2] = t0;
              cos_e = -cos_e; sin_e = -sin_e;
            }
            double W = (1 + cos_e) / 2, dw, dl[3] = {0, 0, 0};
            if (W < 1024.0 / 1073741824.0) { dw = 0; dl[2] = 1; }
            else { double r = sqrt(W); dw = r; dl[2] = -sin_e / (2 * r); }
            ref_left_large(q, dw, dl);
            st |= SD_QF_ST_HEAD_INIT;
            large = 1;
          } else {
            double e = cos_e > 0 ? sin_e : (sin_e >= 0 ? 1.0 : -1.0);
            double k = f->k_mag;
            if (f->init_count < 255) {
              uint8_t b = qf_boost_shift((uint8_t)f->init_count);
              k = fmax(k, ldexp(1.0, -(b < 4 ? 4 : b)));
            }
            d[2] = -e * age * k / 2;
          }
        }
      }
    }
  }
  double eb[3] = {0, 0, 0};
  if (!large && (d[0] != 0 || d[1] != 0 || d[2] != 0)) {
    for (int j = 0; j < 3; j++) eb[j] = d[0] * R[j] + d[1] * R[3 + j] + d[2] * R[6 + j];
    if ((f->options & SD_QF_OPT_MOTION_BIAS) && f->init_count == 255)
      for (int j = 0; j < 3; j++) f->bias_lsb[j] -= f->bias_k * eb[j] / f->gyro_k;
  }
  {
    int still = 1;
    for (int i = 0; i < 3; i++) {
      double dev = c->gyro_lsb[i] - f->bias_lsb[i];
      if (dev >= f->rest_th_lsb || dev <= -f->rest_th_lsb) still = 0;
    }
    if (still) { if (f->rest_count < 65535u) f->rest_count++; }
    else f->rest_count = 0;
    if ((uint32_t)f->rest_count * 1000u >= (uint32_t)s->qf.rest_time_ms * s->sample_rate_hz &&
        (f->options & SD_QF_OPT_REST_BIAS)) {
      st |= SD_QF_ST_REST;
      for (int i = 0; i < 3; i++) f->bias_lsb[i] += f->k_rest * (c->gyro_lsb[i] - f->bias_lsb[i]);
    }
    for (int i = 0; i < 3; i++) f->bias_lsb[i] = ref_clamp(f->bias_lsb[i], f->bias_max_lsb);
  }
  {
    double h[3], p[4] = {q[0], q[1], q[2], q[3]};
    for (int i = 0; i < 3; i++) h[i] = (c->gyro_lsb[i] - f->bias_lsb[i]) * f->gyro_k + eb[i];
    q[0] += -(h[0] * p[1] + h[1] * p[2] + h[2] * p[3]);
    q[1] += h[0] * p[0] + h[2] * p[2] - h[1] * p[3];
    q[2] += h[1] * p[0] + h[0] * p[3] - h[2] * p[1];
    q[3] += h[2] * p[0] + h[1] * p[1] - h[0] * p[2];
  }
  double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (int i = 0; i < 4; i++) q[i] /= n;
  if ((st & SD_QF_ST_TILT_INIT) && f->init_count < 255) f->init_count++;
  if (st & SD_QF_ST_TILT_INIT) st ^= SD_QF_ST_PHASE;
  f->status = st;
  double sign = q[0] < 0 ? -1.0 : 1.0;
  for (int i = 0; i < 4; i++) quat[i] = sign * q[i];
}

// ---------------------------------------------------------------------------------
// batch entry for the host and tests

int sd_qf_default_blob(uint8_t *out, size_t len) {
  if (!out || len < SD_QF_SETTINGS_SIZE) return -1;
  sd_qf_settings_t qs;
  sd_qf_settings_default(&qs);
  sd_qf_settings_pack(&qs, out);
  return SD_QF_SETTINGS_SIZE;
}

int sd_qf_state_size(void) { return (int)sizeof(sd_qf_t); }

int sd_qf_mul_selftest(uint16_t n) {
  static const int32_t ea[] = {0, 1, -1, 0x7FFFFFFF, (int32_t)0x80000000, 0xFFFF, (int32_t)0xFFFF0000,
                               0x8000, 0x7FFF8000};
  static const int16_t eb[] = {0, 1, -1, 32767, -32768, 256, -256};
  uint16_t bad = 0;
  for (uint8_t i = 0; i < sizeof(ea) / sizeof(ea[0]); i++)
    for (uint8_t j = 0; j < sizeof(eb) / sizeof(eb[0]); j++) {
      if (qf_mulhi(ea[i], eb[j]) != qf_mulhi_c(ea[i], eb[j])) bad++;
      if (qf_mul16((int16_t)ea[i], eb[j]) != qf_mul16_c((int16_t)ea[i], eb[j])) bad++;
    }
  for (uint8_t i = 0; i < sizeof(ea) / sizeof(ea[0]); i++) {
    if (qf_sat16(ea[i]) != qf_sat16_c(ea[i])) bad++;
    for (uint8_t sh = 0; sh < 32; sh++) if (qf_sar(ea[i], sh) != qf_sar_c(ea[i], sh)) bad++;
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
    int32_t lim = (int32_t)(x >> 1);                        // 0 <= lim < 2^31
    if (k & 2) lim >>= (uint8_t)(k & 31);
    if (qf_clamp(a, lim) != qf_clamp_c(a, lim)) bad++;
  }
  return bad;
}

int sd_qf_batch(int fixed, const uint8_t *qf_blob, size_t blob_len, uint16_t sample_rate_hz,
                uint8_t gyro_range, uint8_t accel_range, uint8_t mag_kind, uint8_t mag_gain,
                int16_t declination_bam16, size_t n, const int16_t *accel_lsb,
                const int16_t *gyro_lsb, const int16_t *mag_lsb, const uint8_t *mag_fresh,
                int16_t *quat_q14, double *quat, uint8_t *status) {
  if (!qf_blob || blob_len != SD_QF_SETTINGS_SIZE || (n && (!accel_lsb || !gyro_lsb || !mag_lsb || !mag_fresh)))
    return -1;
  if (fixed ? !quat_q14 : !quat) return -1;
  sd_fusion_settings_t s;
  memset(&s, 0, sizeof(s));
  s.sample_rate_hz = sample_rate_hz;
  s.gyro_range = gyro_range;
  s.accel_range = accel_range;
  s.mag_kind = mag_kind;
  s.mag_gain = mag_gain;
  s.declination_bam16 = declination_bam16;
  sd_qf_settings_unpack(&s.qf, qf_blob);
  sd_qf_t fx;
  sd_qf_ref_t fr;
  if (fixed) sd_qf_init(&fx, &s);
  else sd_qf_ref_init(&fr, &s);
  for (size_t k = 0; k < n; k++) {
    sd_raw_sample_t c;
    for (int i = 0; i < 3; i++) {
      c.accel_lsb[i] = accel_lsb[3 * k + i];
      c.gyro_lsb[i] = gyro_lsb[3 * k + i];
      c.mag_lsb[i] = mag_lsb[3 * k + i];
    }
    c.mag_fresh = mag_fresh[k];
    if (fixed) {
      sd_qf_update(&fx, &s, &c, quat_q14 + 4 * k);
      if (status) status[k] = fx.status;
    } else {
      sd_qf_ref_update(&fr, &s, &c, quat + 4 * k);
      if (status) status[k] = fr.status;
    }
  }
  return 0;
}
