// sd_movmean: see sd_movmean.h (paper §3.1).
#include "sd_movmean.h"

static uint8_t clamp_taps(uint8_t t) {
  if (t < 1) return 1;
  if (t > SD_MOVMEAN_MAX_TAPS) return SD_MOVMEAN_MAX_TAPS;
  return t;
}

void sd_movmean3_init(sd_movmean3_t *m, uint8_t taps) {
  m->taps = clamp_taps(taps);
  m->pos = 0;
  m->primed = 0;
  for (uint8_t i = 0; i < 3; ++i) m->sum[i] = 0;
}

void sd_movmean3_push(sd_movmean3_t *m, const int16_t in[3]) {
  if (!m->primed) {
    for (uint8_t k = 0; k < m->taps; ++k)
      for (uint8_t i = 0; i < 3; ++i) m->hist[k][i] = in[i];
    for (uint8_t i = 0; i < 3; ++i) m->sum[i] = (int32_t)in[i] * m->taps;
    m->primed = 1;
    m->pos = 0;
    return;
  }
  int16_t *slot = m->hist[m->pos];
  for (uint8_t i = 0; i < 3; ++i) {
    m->sum[i] += (int32_t)in[i] - slot[i];  // |sum| <= 16 * 32768: never overflows
    slot[i] = in[i];
  }
  if (++m->pos >= m->taps) m->pos = 0;
}

int16_t sd_movmean_mean(int32_t sum, uint8_t taps) {
  taps = clamp_taps(taps);
  int32_t n = sum + taps / 2;  // floor((sum + taps/2) / taps)
  int32_t q = n / taps;
  if ((n % taps) != 0 && n < 0) --q;
  return (int16_t)q;
}

void sd_movmean3_ref_init(sd_movmean3_ref_t *m, uint8_t taps) {
  m->taps = clamp_taps(taps);
  m->pos = 0;
  m->primed = 0;
}

void sd_movmean3_ref_push(sd_movmean3_ref_t *m, const double in[3], double mean[3]) {
  if (!m->primed) {
    for (uint8_t k = 0; k < m->taps; ++k)
      for (int i = 0; i < 3; ++i) m->hist[k][i] = in[i];
    m->primed = 1;
    m->pos = 0;
  } else {
    for (int i = 0; i < 3; ++i) m->hist[m->pos][i] = in[i];
    if (++m->pos >= m->taps) m->pos = 0;
  }
  for (int i = 0; i < 3; ++i) {
    double s = 0;
    for (uint8_t k = 0; k < m->taps; ++k) s += m->hist[k][i];
    mean[i] = s / m->taps;
  }
}
