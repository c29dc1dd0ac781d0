// Reliability campaign, counter wrap at the core level: every counter the
// acquisition and log code keeps is started near its wrap (or saturation) point and
// driven across it. The 32-bit microsecond clock wraps after 2^32 us = 71.6 min, the
// uint32 sample index after 198 days at 250 Hz, uint16 counters after 65536 events.
#include <gtest/gtest.h>

#include <stdint.h>
#include <string.h>

#include "sd_acq.h"
#include "sd_log.h"

namespace {

const uint32_t kWrapUs = 0xFFFFFFFFu;  // last micros() value before the wrap

TEST(ReliabilityWrap, DeadlineAcrossMicrosWrap) {
  // a deadline 500 ms ahead, set 100 ms before the 71.6 min wrap
  for (uint32_t before = 1; before < 2000000u; before = before * 3 + 7) {
    const uint32_t set_at = kWrapUs - before;
    const uint32_t deadline = set_at + 500000u;
    EXPECT_FALSE(sd_acq_due(set_at, deadline));
    EXPECT_FALSE(sd_acq_due(set_at + 499999u, deadline)) << before;
    EXPECT_TRUE(sd_acq_due(set_at + 500000u, deadline)) << before;
    EXPECT_TRUE(sd_acq_due(set_at + 500001u + before, deadline)) << before;
  }
}

TEST(ReliabilityWrap, AbsentSensorIsRetriedEvery500msAcrossMicrosWrap) {
  sd_acq_health_t h;
  const uint32_t t0 = kWrapUs - 1234567u;  // 1.23 s before the wrap
  sd_acq_health_init(&h, 0, t0);
  int retries = 0;
  uint32_t last = 0;
  // 10 s of a 4 ms loop crossing the wrap: a retry every 500 ms, never a stall
  for (uint32_t k = 0; k <= 2500; ++k) {
    const uint32_t now = t0 + k * 4000u;
    if (sd_acq_health_retry_due(&h, now)) {
      if (retries) { EXPECT_EQ(now - last, SD_ACQ_RETRY_US) << k; }
      last = now;
      ++retries;
    }
  }
  EXPECT_EQ(retries, 20);
}

TEST(ReliabilityWrap, SensorDroppedAndFoundAcrossMicrosWrap) {
  sd_acq_health_t h;
  const uint32_t t0 = kWrapUs - 4000u;
  sd_acq_health_init(&h, 1, t0);
  uint8_t dropped = 0;
  for (int k = 0; k < SD_ACQ_HEALTH_FAILS_TO_DROP; ++k)
    dropped |= sd_acq_health_result(&h, 0, t0 + k * 4000u);
  EXPECT_TRUE(dropped);
  EXPECT_FALSE(h.present);
  const uint32_t t_drop = t0 + (SD_ACQ_HEALTH_FAILS_TO_DROP - 1) * 4000u;
  EXPECT_FALSE(sd_acq_health_retry_due(&h, t_drop + 4000u));
  // the sensor returns: it must be retried (and picked up) within 1 s of the drop
  bool tried = false;
  for (uint32_t dt = 4000; dt <= 1000000u && !tried; dt += 4000)
    tried = sd_acq_health_retry_due(&h, t_drop + dt);
  EXPECT_TRUE(tried);
  sd_acq_health_found(&h);
  EXPECT_TRUE(h.present);
}

TEST(ReliabilityWrap, HealthErrorCounterSaturates) {
  sd_acq_health_t h;
  sd_acq_health_init(&h, 1, 0);
  h.errors = 0xFFFDu;  // started near its wrap
  for (int k = 0; k < 10; ++k) sd_acq_health_result(&h, 0, 4000u * k);
  EXPECT_EQ(h.errors, 0xFFFFu);
}

TEST(ReliabilityWrap, BaroSequencerKeepsConvertingAcrossMicrosWrap) {
  for (uint8_t oss = 0; oss < 4; ++oss) {
    sd_acq_baro_t b;
    const uint32_t t0 = kWrapUs - 60000u;
    sd_acq_baro_init(&b, oss, t0);
    int pressures = 0, temps = 0;
    uint32_t last_p = 0, max_gap = 0;
    for (uint32_t k = 0; k < 250; ++k) {  // 1 s of a 250 Hz loop
      const uint32_t now = t0 + k * 4000u;
      const sd_acq_baro_action_t a = sd_acq_baro_poll(&b, now);
      if (a == SD_ACQ_BARO_READ_P) {
        if (pressures && now - last_p > max_gap) max_gap = now - last_p;
        last_p = now;
        ++pressures;
      }
      if (a == SD_ACQ_BARO_READ_T) ++temps;
      if (a != SD_ACQ_BARO_NONE) sd_acq_baro_done(&b, 1, now);
    }
    // one T + one P conversion per cycle: at least 1 s / (5 ms + conv + 2 loop periods)
    const uint32_t cycle_us = 5000u + sd_acq_baro_conv_us(oss) + 8000u;
    EXPECT_GE(pressures, (int)(1000000u / cycle_us)) << (int)oss;
    EXPECT_GE(temps, pressures - 1);
    EXPECT_LE(max_gap, cycle_us) << (int)oss;
  }
}

// One FIFO drain of `n` packets with the data-ready count `produced`; returns taken count.
uint32_t drain(sd_acq_t *a, uint16_t n, uint32_t produced, uint32_t *first_index) {
  const sd_acq_action_t act = sd_acq_on_fifo_count(a, (uint16_t)(n * SD_ACQ_PACKET_BYTES), 0, produced, 1);
  if (act != SD_ACQ_READ) return 0;
  uint32_t taken = 0;
  while (a->pending) {
    const uint32_t idx = sd_acq_take(a);
    if (!taken) *first_index = idx;
    ++taken;
  }
  return taken;
}

TEST(ReliabilityWrap, SampleIndexContinuesAcrossUint32Wrap) {
  sd_acq_t a;
  sd_acq_init(&a);
  uint32_t produced = 3, first = 0;
  ASSERT_EQ(drain(&a, 3, produced, &first), 3u);
  // Started near the wrap: the state a 198-day run at 250 Hz (or 49.7 days at 1 kHz)
  // reaches; the firmware's data-ready edge counter wraps at the same point.
  a.next_index = 0xFFFFFF00u;
  produced = 0xFFFFFF00u;
  uint32_t expect = 0xFFFFFF00u;
  for (int k = 0; k < 200; ++k) {  // 600 samples across 2^32
    produced += 3;
    ASSERT_EQ(drain(&a, 3, produced, &first), 3u);
    EXPECT_EQ(first, expect) << k;
    expect += 3;
  }
  EXPECT_EQ(a.lost_samples, 0u);
  EXPECT_EQ(sd_acq_take_events(&a) & SD_ACQ_EV_LOST, 0);
}

TEST(ReliabilityWrap, LostSamplesCountedExactlyAcrossUint32Wrap) {
  sd_acq_t a;
  sd_acq_init(&a);
  uint32_t produced = 3, first = 0;
  ASSERT_EQ(drain(&a, 3, produced, &first), 3u);
  a.next_index = 0xFFFFFFF0u;
  produced = 0xFFFFFFF0u;
  produced += 4;
  drain(&a, 4, produced, &first);
  // an SD stall longer than the FIFO: overflow, reset, 200 samples produced meanwhile
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 1024, 1, produced + 100, 1), SD_ACQ_RESET_FIFO);
  sd_acq_fifo_was_reset(&a);
  produced += 200;  // crosses 2^32
  const uint32_t taken = drain(&a, 2, produced, &first);
  ASSERT_EQ(taken, 2u);
  EXPECT_EQ(first, produced - 2);   // the index tracks the sensor clock after the wrap
  EXPECT_EQ(a.lost_samples, 198u);  // exactly the samples never read
  EXPECT_NE(sd_acq_take_events(&a) & SD_ACQ_EV_LOST, 0);
}

TEST(ReliabilityWrap, SampleIndexAcrossInt32SignBoundary) {
  // the lost-sample logic uses signed differences: cross 2^31 as well
  sd_acq_t a;
  sd_acq_init(&a);
  uint32_t produced = 0x7FFFFF00u, first = 0;
  ASSERT_EQ(drain(&a, 5, produced, &first), 5u);
  EXPECT_EQ(first, produced - 5);
  uint32_t expect = produced;
  for (int k = 0; k < 200; ++k) {
    produced += 4;
    ASSERT_EQ(drain(&a, 4, produced, &first), 4u);
    EXPECT_EQ(first, expect);
    expect += 4;
  }
  EXPECT_EQ(a.lost_samples, 0u);
}

TEST(ReliabilityWrap, FifoOverflowCounterSaturates) {
  sd_acq_t a;
  sd_acq_init(&a);
  a.overflows = 0xFFFEu;  // started near its wrap
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(sd_acq_on_fifo_count(&a, 1024, 1, 1000u * k, 1), SD_ACQ_RESET_FIFO);
    sd_acq_fifo_was_reset(&a);
  }
  EXPECT_EQ(a.overflows, 0xFFFFu);
}

TEST(ReliabilityWrap, RateDividerExactOverLongRuns) {
  const uint16_t combos[][2] = {{75, 250}, {75, 1000}, {15, 250},  {30, 500},
                                {75, 200}, {1, 1000},  {999, 1000}};
  for (const auto &c : combos) {
    sd_acq_divider_t d;
    sd_acq_divider_init(&d, c[0], c[1]);
    uint32_t due = 0;
    const uint32_t n = (uint32_t)c[1] * 20000u;  // 20000 s of samples: >> 65536 ticks
    for (uint32_t k = 0; k < n; ++k) due += sd_acq_divider_tick(&d);
    EXPECT_EQ(due, (uint32_t)c[0] * 20000u) << c[0] << "/" << c[1];
  }
}

TEST(ReliabilityWrap, BlockHeaderCountersAtTheirLimitsRoundTrip) {
  uint8_t blk[SD_LOG_BLOCK_SIZE];
  const uint32_t seqs[] = {0u, 0x7FFFFFFFu, 0x80000000u, 0xFFFFFFFEu, 0xFFFFFFFFu};
  for (uint32_t seq : seqs) {
    sd_log_block_begin(blk, seq, 0xFFFFFFFBu, kWrapUs - 3u, 0xFFFFFFFFu);
    sd_log_record_t rec;
    memset(&rec, 0, sizeof(rec));
    while (!sd_log_block_full(blk)) ASSERT_NE(sd_log_block_append(blk, &rec), 0);
    EXPECT_EQ(sd_log_block_append(blk, &rec), 0);  // full: refused, not overwritten
    sd_log_block_finish(blk, SD_LOG_BLOCK_DATA, 0xFFFFu & 0x7Fu, 0xFFFFFFFFu, 0xFFFFu);
    ASSERT_EQ(sd_log_block_check(blk), SD_LOG_OK);
    sd_log_block_header_t h;
    ASSERT_EQ(sd_log_block_parse(blk, &h), SD_LOG_OK);
    EXPECT_EQ(h.seq, seq);
    EXPECT_EQ(h.first_sample_index, 0xFFFFFFFBu);
    EXPECT_EQ(h.mcu_time_us, kWrapUs - 3u);
    EXPECT_EQ(h.record_count, SD_LOG_RECORDS_PER_BLOCK);
    EXPECT_EQ(h.lost_samples, 0xFFFFFFFFu);
    EXPECT_EQ(h.fifo_overflows, 0xFFu);  // the count modulo 256 (status bits 8..15)
    EXPECT_EQ(h.status, 0xFF7Fu);
    EXPECT_EQ(h.run_id, 0xFFFFFFFFu);
  }
}

}  // namespace

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
