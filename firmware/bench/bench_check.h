// Bit-exactness check shared by the AVR bench program and the host harness: the same
// deterministic inputs go through the fixed-point core on both, and both fold every
// output into one FNV-1a checksum. The harness compares them (AVR == host build).
#ifndef BENCH_CHECK_H
#define BENCH_CHECK_H
#include <stdint.h>
#include "sd_fixed.h"
#include "sd_fusion.h"

#define BENCH_CHECK_STEPS 2200  // covers the KF transient and the stationary gain

static inline uint16_t bench_rnd16(uint32_t *lcg) {
  *lcg = *lcg * 1664525ul + 1013904223ul;
  return (uint16_t)(*lcg >> 16);
}
static inline int16_t bench_noise(uint32_t *lcg, uint8_t amp_bits) {
  return (int16_t)((int16_t)bench_rnd16(lcg) >> (15 - amp_bits));
}
static inline void bench_fnv(uint32_t *h, uint16_t v) {
  *h = (*h ^ (uint8_t)v) * 16777619ul;
  *h = (*h ^ (uint8_t)(v >> 8)) * 16777619ul;
}
static inline void bench_make_sample(uint32_t *lcg, sd_raw_sample_t *s, uint8_t fresh, uint16_t k) {
  // slowly tumbling body: accel rotates in the y-z plane, heading drifts
  int16_t c = (int16_t)(sd_cos_bam16((uint16_t)(k * 37u)) >> 1),
          sn = (int16_t)(sd_sin_bam16((uint16_t)(k * 37u)) >> 1);
  s->accel_lsb[0] = (int16_t)(2500 + bench_noise(lcg, 6));
  s->accel_lsb[1] = (int16_t)(sn + bench_noise(lcg, 6));
  s->accel_lsb[2] = (int16_t)(-c + bench_noise(lcg, 6));
  s->gyro_lsb[0] = (int16_t)(bench_noise(lcg, 8) + 180);
  s->gyro_lsb[1] = bench_noise(lcg, 4);
  s->gyro_lsb[2] = (int16_t)(50 + bench_noise(lcg, 4));
  s->mag_lsb[0] = (int16_t)(240 + bench_noise(lcg, 3));
  s->mag_lsb[1] = (int16_t)(-120 + (sn >> 7) + bench_noise(lcg, 3));
  s->mag_lsb[2] = (int16_t)(410 + (c >> 7) + bench_noise(lcg, 3));
  s->mag_fresh = fresh;
}

// Runs the check; `f` is caller storage (static on the AVR). Returns the checksum.
static inline uint32_t bench_check(sd_fusion_t *f) {
  uint32_t h = 2166136261ul, lcg = 777;
  for (uint16_t i = 0; i < 512; ++i) {  // primitives over random inputs
    int32_t a = (int32_t)(((uint32_t)bench_rnd16(&lcg) << 16) | bench_rnd16(&lcg));
    int32_t b = (int32_t)(((uint32_t)bench_rnd16(&lcg) << 16) | bench_rnd16(&lcg));
    int32_t sa = a >> (i & 31), sb = b >> ((i >> 5) & 15);
    bench_fnv(&h, (uint16_t)sd_mul_q30(a, sb));
    bench_fnv(&h, (uint16_t)(sd_mul_q30(sa, sb) >> 16));
    bench_fnv(&h, (uint16_t)sd_mulhi_s32(a, b));
    bench_fnv(&h, (uint16_t)sd_mul_s32_u16_q16(a, (uint16_t)b));
    bench_fnv(&h, (uint16_t)sd_div_q30(sa, sb | 1));
    bench_fnv(&h, sd_recip_norm_q15((uint16_t)(0x8000u | (uint16_t)a)));
    bench_fnv(&h, sd_isqrt32((uint32_t)a));
    int16_t s, c;
    sd_sincos_bam16((uint16_t)a, &s, &c);
    bench_fnv(&h, (uint16_t)s);
    bench_fnv(&h, (uint16_t)c);
    int32_t at = sd_atan2_bam32(sa, sb);
    bench_fnv(&h, (uint16_t)at);
    bench_fnv(&h, (uint16_t)(at >> 16));
  }
  sd_fusion_settings_t st;
  sd_fusion_settings_default(&st);
  sd_fusion_init(f, &st);
  for (uint16_t k = 0; k < BENCH_CHECK_STEPS; ++k) {
    sd_raw_sample_t in;
    sd_fused_t out;
    bench_make_sample(&lcg, &in, (uint8_t)((k % 3) == 0), k);
    sd_fusion_step(f, &in, &out);
    for (uint8_t i = 0; i < 3; ++i) {
      bench_fnv(&h, (uint16_t)out.cf_bam16[i]);
      bench_fnv(&h, (uint16_t)out.kf_bam16[i]);
    }
  }
  bench_fnv(&h, f->kf_cov.converged);
  bench_fnv(&h, (uint16_t)f->kf_cov.k0_q30);
  return h;
}
#endif
