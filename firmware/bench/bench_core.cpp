// AVR cycle benchmark of the portable core: each primitive, CF/KF (3 axes) and the whole
// fusion step, fixed point and the float reference compiled for AVR in the same run
// (avr-gcc: double == float). Regions are marked by writes to GPIOR0/GPIOR1 that the
// simavr harness (bench_harness.c) timestamps with avr->cycle.
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <math.h>
#include <string.h>
#include "bench_ids.h"
#include "bench_check.h"
#include "sd_attitude.h"
#include "sd_calib.h"
#include "sd_cf.h"
#include "sd_fixed.h"
#include "sd_fusion.h"
#include "sd_kf.h"
#include "sd_movmean.h"

#define START(id)                  \
  do {                             \
    GPIOR1 = (id);                 \
    asm volatile("" ::: "memory"); \
    GPIOR0 = BENCH_CMD_START;      \
    asm volatile("" ::: "memory"); \
  } while (0)
#define STOP()                     \
  do {                             \
    asm volatile("" ::: "memory"); \
    GPIOR0 = BENCH_CMD_STOP;       \
  } while (0)

static uint32_t lcg = 12345;
static int16_t rnd16(void) {
  lcg = lcg * 1664525ul + 1013904223ul;
  return (int16_t)(lcg >> 16);
}
static int16_t noise(uint8_t amp_bits) { return (int16_t)(rnd16() >> (15 - amp_bits)); }

volatile int32_t sink32;
volatile float sinkf;
volatile int16_t sink16;

static void make_sample(sd_raw_sample_t *s, uint8_t fresh) {
  s->accel_lsb[0] = (int16_t)(2500 + noise(6));  // ~9 deg pitch, ~-3 deg roll
  s->accel_lsb[1] = (int16_t)(800 + noise(6));
  s->accel_lsb[2] = (int16_t)(-16100 + noise(6));
  s->gyro_lsb[0] = noise(4);
  s->gyro_lsb[1] = noise(4);
  s->gyro_lsb[2] = (int16_t)(50 + noise(4));
  s->mag_lsb[0] = (int16_t)(240 + noise(3));
  s->mag_lsb[1] = (int16_t)(-120 + noise(3));
  s->mag_lsb[2] = (int16_t)(410 + noise(3));
  s->mag_fresh = fresh;
}

static struct {
  int32_t a, b, ad, bd, y, x;
  uint32_t sq;
  uint16_t m, ang;
  int16_t s, c;
  float fa, fb, fm, fsq, fang, fy, fx, fs, fc;
} pin;
static sd_fusion_t fx;
static sd_fusion_ref_t fr;

enum { REPS = 16 };

int main(void) {
  // bit-exactness check first: the harness compares this checksum with the host build
  {
    uint32_t h = bench_check(&fx);
    for (uint8_t i = 0; i < 4; ++i) {
      GPIOR2 = (uint8_t)(h >> (8 * i));
      GPIOR0 = BENCH_CMD_CHECK;
    }
  }
  for (uint8_t i = 0; i < 32; ++i) {
    START(BENCH_OVERHEAD_ID);
    STOP();
  }

  // ---- primitives: inputs prepared in memory before START so that nothing but the
  // call itself (argument loads included) lies between the markers ----
  for (uint8_t i = 0; i < REPS; ++i) {
    pin.a = ((int32_t)rnd16() << 14) + rnd16();
    pin.b = ((int32_t)rnd16() << 14) + rnd16();
    pin.m = (uint16_t)(0x8000u | (uint16_t)rnd16());
    pin.sq = ((uint32_t)(uint16_t)rnd16() << 16) | (uint16_t)rnd16();
    pin.ang = (uint16_t)rnd16();
    pin.y = (int32_t)rnd16() * 37;
    pin.x = (int32_t)rnd16() * 41;
    pin.fa = (float)pin.a;
    pin.fb = (float)pin.b;
    pin.fm = (float)pin.m;
    pin.fsq = (float)pin.sq;
    pin.fang = pin.ang * (6.2831853f / 65536.0f);
    pin.fy = (float)pin.y;
    pin.fx = (float)pin.x;
    pin.ad = pin.a >> 4;
    pin.bd = pin.b | 1;
    START(1);
    sink32 = sd_mul_q30(pin.a, pin.b);
    STOP();
    START(1 + BENCH_FLOAT_OFFSET);
    sinkf = pin.fa * pin.fb;
    STOP();
    START(2);
    sink32 = sd_div_q30(pin.ad, pin.bd);
    STOP();
    START(2 + BENCH_FLOAT_OFFSET);
    sinkf = pin.fa / pin.fb;
    STOP();
    START(3);
    sink16 = (int16_t)sd_recip_norm_q15(pin.m);
    STOP();
    START(3 + BENCH_FLOAT_OFFSET);
    sinkf = 1.0f / pin.fm;
    STOP();
    START(4);
    sink16 = (int16_t)sd_isqrt32(pin.sq);
    STOP();
    START(4 + BENCH_FLOAT_OFFSET);
    sinkf = sqrtf(pin.fsq);
    STOP();
    START(5);
    sd_sincos_bam16(pin.ang, &pin.s, &pin.c);
    STOP();
    START(5 + BENCH_FLOAT_OFFSET);
    pin.fs = sinf(pin.fang);
    pin.fc = cosf(pin.fang);
    STOP();
    START(6);
    sink32 = sd_atan2_bam32(pin.y, pin.x);
    STOP();
    START(6 + BENCH_FLOAT_OFFSET);
    sinkf = atan2f(pin.fy, pin.fx);
    STOP();
  }

  // ---- building blocks, on the fusion objects' own data ----
  sd_fusion_settings_t st;
  sd_fusion_settings_default(&st);
  static sd_raw_sample_t in;
  static sd_fused_t out;
  static sd_fused_ref_t rout;
  {
    // RAM is tight (2 KB): the blocks borrow the fusion objects' own members
    sd_movmean3_t &mm = fx.accel_mm;
    sd_movmean3_ref_t &mr = fr.accel_mm;
    sd_movmean3_init(&mm, 10);
    sd_movmean3_ref_init(&mr, 10);
    for (uint8_t i = 0; i < REPS; ++i) {
      make_sample(&in, 1);
      static double d[3], mean[3], md[3];
      for (uint8_t k = 0; k < 3; ++k) {
        d[k] = in.accel_lsb[k];
        md[k] = in.mag_lsb[k];
      }
      START(7);
      sd_movmean3_push(&mm, in.accel_lsb);
      STOP();
      START(7 + BENCH_FLOAT_OFFSET);
      sd_movmean3_ref_push(&mr, d, mean);
      STOP();
      static sd_tilt_t t;
      static double roll, pitch;
      START(8);
      sd_accel_tilt(mm.sum, &t);
      STOP();
      START(8 + BENCH_FLOAT_OFFSET);
      sd_accel_tilt_ref(mean, &roll, &pitch);
      STOP();
      START(9);
      sink32 = sd_tilt_heading_bam32(in.mag_lsb, &t, 0);
      STOP();
      START(9 + BENCH_FLOAT_OFFSET);
      sinkf = (float)sd_tilt_heading_ref(md, roll, pitch, 0.0);
      STOP();
    }
  }

  // KF covariance step alone (transient)
  {
    sd_kf_cov_t &cov = fx.kf_cov;
    sd_kf_cov_init(&cov, st.kf_r_udeg2, st.kf_q_angle_udeg2_per_s, st.kf_q_bias_udps2_per_s,
                   st.sample_rate_hz);
    for (uint8_t i = 0; i < REPS; ++i) {
      START(12);
      sd_kf_cov_step(&cov);
      STOP();
    }
  }
  sd_fusion_init(&fx, &st);
  sd_fusion_ref_init(&fr, &st);
  // ---- whole step: transient (KF covariance running) ----
  for (uint8_t i = 0; i < REPS; ++i) {
    make_sample(&in, 1);
    START(15);
    sd_fusion_step(&fx, &in, &out);
    STOP();
    START(15 + BENCH_FLOAT_OFFSET);
    sd_fusion_ref_step(&fr, &in, &rout);
    STOP();
  }
  // run until the KF gain is stationary (untimed)
  for (uint16_t i = 0; i < 2500 && !fx.kf_cov.converged; ++i) {
    make_sample(&in, (uint8_t)((i & 3) == 0));
    sd_fusion_step(&fx, &in, &out);  // (the float reference has no such state)
  }
  GPIOR2 = fx.kf_cov.converged;  // harness reports it
  GPIOR0 = BENCH_CMD_CONVERGED;

  // ---- CF / KF, 3 axes on steady-state data ----
  for (uint8_t i = 0; i < REPS; ++i) {
    static int32_t d[3], z[3];
    static double dd[3], zd[3];
    for (uint8_t k = 0; k < 3; ++k) {
      d[k] = (int32_t)noise(10) * 16;
      z[k] = (int32_t)rnd16() << (k == 2 ? 16 : 8);
      dd[k] = d[k] * 8.4e-8;
      zd[k] = z[k] * 8.4e-8;
    }
    START(10);
    for (uint8_t k = 0; k < 3; ++k)
      fx.cf_bam32[k] = sd_cf_step_bam32(fx.cf_bam32[k], d[k], z[k], fx.cf_gain_q16);
    STOP();
    START(10 + BENCH_FLOAT_OFFSET);
    for (uint8_t k = 0; k < 3; ++k) fr.cf_deg[k] = sd_cf_step_ref(fr.cf_deg[k], dd[k], zd[k], 0.95);
    STOP();
    START(11);
    for (uint8_t k = 0; k < 3; ++k) sd_kf_axis_step(&fx.kf[k], &fx.kf_cov, d[k], z[k]);
    STOP();
    START(11 + BENCH_FLOAT_OFFSET);
    for (uint8_t k = 0; k < 3; ++k) sd_kf_ref_step(&fr.kf[k], dd[k] * 250.0, zd[k]);
    STOP();
  }
  // ---- whole step, steady state ----
  for (uint8_t i = 0; i < REPS; ++i) {
    make_sample(&in, 1);
    START(13);
    sd_fusion_step(&fx, &in, &out);
    STOP();
    START(13 + BENCH_FLOAT_OFFSET);
    sd_fusion_ref_step(&fr, &in, &rout);
    STOP();
    make_sample(&in, 0);
    START(14);
    sd_fusion_step(&fx, &in, &out);
    STOP();
    START(14 + BENCH_FLOAT_OFFSET);
    sd_fusion_ref_step(&fr, &in, &rout);
    STOP();
  }
  sink16 = out.kf_bam16[0];
  GPIOR0 = BENCH_CMD_DONE;
  cli();
  sleep_cpu();
  for (;;) {}
}
