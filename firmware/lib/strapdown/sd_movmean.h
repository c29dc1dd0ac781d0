// sd_movmean: N-tap moving mean of a 3-axis int16 signal (paper §3.1: 10 taps at 250 Hz).
// Integer exact: a running int32 sum over the last N samples (add newest, subtract the
// one that leaves the window), so no rounding ever accumulates. The window is pre-filled
// with the first sample, so the sum always covers exactly N samples (no start transient).
// N = 1 passes the input through. RAM: 6*N_max + 12 + 3 bytes per 3-axis channel.
#ifndef SD_MOVMEAN_H
#define SD_MOVMEAN_H
#include <stdint.h>

#define SD_MOVMEAN_MAX_TAPS 16  // taps of the moving mean, 1..16 (the settings' movmean_taps)

struct sd_movmean3_t {
  int16_t hist[SD_MOVMEAN_MAX_TAPS][3];
  int32_t sum[3];  // sum of the last `taps` samples, LSB
  uint8_t taps;    // 1..SD_MOVMEAN_MAX_TAPS
  uint8_t pos;     // next slot to overwrite
  uint8_t primed;  // 0 until the first push pre-filled the window
};

// taps outside 1..SD_MOVMEAN_MAX_TAPS are clamped into that range.
void sd_movmean3_init(sd_movmean3_t *m, uint8_t taps);
void sd_movmean3_push(sd_movmean3_t *m, const int16_t in[3]);
// mean = sum / taps rounded half up (a division: for logging/tests, not the hot path).
int16_t sd_movmean_mean(int32_t sum, uint8_t taps);

// float reference: same window, mean in double
struct sd_movmean3_ref_t {
  double hist[SD_MOVMEAN_MAX_TAPS][3];
  uint8_t taps, pos, primed;
};
void sd_movmean3_ref_init(sd_movmean3_ref_t *m, uint8_t taps);
void sd_movmean3_ref_push(sd_movmean3_ref_t *m, const double in[3], double mean_out[3]);
#endif
