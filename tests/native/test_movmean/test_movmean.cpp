// Moving mean (paper §3.1): exact running sums against a brute-force window and the
// double reference, for every tap count, over full-range random input.
#include <gtest/gtest.h>
#include <deque>
#include <random>
#include "sd_movmean.h"

TEST(MovMean, RunningSumIsExactForEveryTapCount) {
  std::mt19937 rng(3);
  for (int taps = 1; taps <= SD_MOVMEAN_MAX_TAPS; ++taps) {
    sd_movmean3_t m;
    sd_movmean3_ref_t r;
    sd_movmean3_init(&m, (uint8_t)taps);
    sd_movmean3_ref_init(&r, (uint8_t)taps);
    std::deque<int16_t> win[3];
    for (int i = 0; i < 20000; ++i) {
      int16_t in[3];
      for (int k = 0; k < 3; ++k) in[k] = (int16_t)rng();  // full int16 range
      if (i % 1000 == 5) in[0] = in[1] = in[2] = -32768;
      if (i % 1000 == 6) in[0] = in[1] = in[2] = 32767;
      sd_movmean3_push(&m, in);
      double din[3] = {(double)in[0], (double)in[1], (double)in[2]}, mean[3];
      sd_movmean3_ref_push(&r, din, mean);
      for (int k = 0; k < 3; ++k) {
        if (i == 0)
          win[k].assign(taps, in[k]);  // window pre-filled with sample 1
        else {
          win[k].push_back(in[k]);
          win[k].pop_front();
        }
        int64_t sum = 0;
        for (int16_t v : win[k]) sum += v;
        ASSERT_EQ(m.sum[k], sum) << "taps " << taps << " i " << i;
        ASSERT_DOUBLE_EQ(mean[k], (double)sum / taps);
        int16_t im = sd_movmean_mean(m.sum[k], (uint8_t)taps);
        ASSERT_NEAR(im, (double)sum / taps, 0.5);
      }
    }
  }
}

TEST(MovMean, RoundingAndClamping) {
  EXPECT_EQ(sd_movmean_mean(15, 10), 2);    // 1.5 -> 2
  EXPECT_EQ(sd_movmean_mean(-15, 10), -1);  // -1.5 -> -1 (half up)
  EXPECT_EQ(sd_movmean_mean(-16 * 32768, 16), -32768);
  sd_movmean3_t m;
  sd_movmean3_init(&m, 0);
  EXPECT_EQ(m.taps, 1);
  sd_movmean3_init(&m, 200);
  EXPECT_EQ(m.taps, SD_MOVMEAN_MAX_TAPS);
}

TEST(MovMean, OneTapPassesThrough) {
  sd_movmean3_t m;
  sd_movmean3_init(&m, 1);
  for (int i = -5; i < 5; ++i) {
    int16_t in[3] = {(int16_t)i, (int16_t)(2 * i), (int16_t)(-i)};
    sd_movmean3_push(&m, in);
    EXPECT_EQ(m.sum[0], i);
    EXPECT_EQ(m.sum[1], 2 * i);
    EXPECT_EQ(m.sum[2], -i);
  }
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
