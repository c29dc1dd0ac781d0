// AVR cycle benchmark of the quaternion filter (sd_qf): one sd_qf_update per
// sample on a synthetic steady motion (noisy near-level board turning slowly, mag fresh
// every 3rd-4th sample as at 75 Hz / 250 Hz), fixed point and the double reference
// compiled for AVR (avr-gcc: double == float). Regions are marked by writes to GPIOR0/1
// that firmware/bench/qf/qf_harness.c timestamps with avr->cycle.
#include <avr/io.h>
#include <string.h>
#include "sd_qf.h"
#include "sd_qf_kit.h"
#include "sd_qf_ref.h"

#define START(id)                  \
  do {                             \
    GPIOR1 = (id);                 \
    asm volatile("" ::: "memory"); \
    GPIOR0 = 1;                    \
    asm volatile("" ::: "memory"); \
  } while (0)
#define STOP()                     \
  do {                             \
    asm volatile("" ::: "memory"); \
    GPIOR0 = 2;                    \
  } while (0)

static uint32_t lcg = 12345;
static int16_t rnd16(void) {
  lcg = lcg * 1664525ul + 1013904223ul;
  return (int16_t)(lcg >> 16);
}
static int16_t noise(uint8_t amp_bits) { return (int16_t)(rnd16() >> (15 - amp_bits)); }

static void make_sample(sd_raw_sample_t *s, uint16_t k) {
  s->accel_lsb[0] = (int16_t)(2500 + noise(6));  // ~9 deg pitch, ~-3 deg roll
  s->accel_lsb[1] = (int16_t)(800 + noise(6));
  s->accel_lsb[2] = (int16_t)(-16100 + noise(6));
  s->gyro_lsb[0] = noise(3);
  s->gyro_lsb[1] = noise(3);
  s->gyro_lsb[2] = (int16_t)(20 + noise(3));
  s->mag_lsb[0] = (int16_t)(240 + noise(3));
  s->mag_lsb[1] = (int16_t)(-120 + noise(3));
  s->mag_lsb[2] = (int16_t)(410 + noise(3));
  s->mag_fresh = (uint8_t)((k * 3u) % 10u < 3u);  // 75 of 250 samples
}

static sd_qf_settings_t qs;
static sd_qf_sensor_t sn;
static sd_qf_t qfx;
static sd_qf_ref_t qfr;
volatile int16_t sink16;
volatile float sinkf;
volatile uint8_t sink8;

enum { N = 640, WARM = 400 };  // ids: 1 fixed init-phase, 2 fixed steady, 3 ref steady, 4 fixed fresh

int main(void) {
  for (uint8_t i = 0; i < 32; ++i) {
    START(63);
    STOP();
  }
  // 250 Hz, +-250 deg/s (131 LSB/(deg/s)), +-2 g (2^14 LSB/g), HMC5883L gain 1 (1090 LSB/G)
  sn.sample_rate_hz = 250;
  sn.gyro_lsb_per_dps_x10 = 1310;
  sn.accel_lsb_per_g_log2 = 14;
  sn.mag_lsb_per_gauss = 1090;
  sn.declination_bam16 = -3546;
  sd_qf_settings_default(&qs);
  sd_qf_init(&qfx, &qs, &sn);
  sd_qf_ref_init(&qfr, &qs, &sn);
  sd_raw_sample_t s;
  int16_t q14[4];
  double qd[4];
  for (uint16_t k = 0; k < N; ++k) {
    make_sample(&s, k);
    uint8_t id = k < 8 ? 1 : (k >= WARM ? (s.mag_fresh ? 4 : 2) : 0);
    if (id) {
      START(id);
      sd_qf_update(&qfx, &qs, &sn, &s, q14);
      STOP();
    } else
      sd_qf_update(&qfx, &qs, &sn, &s, q14);
    sink16 = q14[0];
    if (k >= WARM) {
      START(3);
      sd_qf_ref_update(&qfr, &qs, &sn, &s, qd);
      STOP();
    } else
      sd_qf_ref_update(&qfr, &qs, &sn, &s, qd);
    sinkf = (float)qd[0];
  }
  GPIOR2 = qfx.status;
  uint16_t bad = (uint16_t)sd_qf_mul_selftest(4000);  // asm multiplies == portable C
  OCR1AL = (uint8_t)(bad > 255 ? 255 : bad);          // read back by the harness
  OCR1AH = 0xA5;
  GPIOR0 = 0xFF;
  for (;;) {}
}
