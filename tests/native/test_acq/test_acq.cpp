// Native tests of sd_acq (acquisition bookkeeping) with a fake MPU-6050 FIFO.
#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>
#include <vector>
#include "sd_acq.h"

namespace {

// Fake sensor: produces samples on its own clock into a 1024-byte FIFO that, like the part
// (register map §4.33), drops the oldest BYTES when full; counts data-ready edges.
struct FakeMpu {
  uint32_t produced = 0;    // data-ready edges
  uint32_t fifo_bytes = 0;  // bytes in the FIFO (saturates at 1024)
  uint32_t oldest = 0;      // index of the oldest whole packet in the FIFO
  bool overflowed = false;
  void tick(uint32_t n = 1) {
    for (uint32_t i = 0; i < n; i++) {
      produced++;
      fifo_bytes += SD_ACQ_PACKET_BYTES;
      if (fifo_bytes > SD_ACQ_FIFO_BYTES) {
        fifo_bytes = SD_ACQ_FIFO_BYTES;
        overflowed = true;
      }
    }
  }
  void reset() {
    fifo_bytes = 0;
    oldest = produced;
    overflowed = false;
  }
  // reads one packet, returns its true index
  uint32_t pop() {
    fifo_bytes -= SD_ACQ_PACKET_BYTES;
    return oldest++;
  }
};

// Drains like the firmware does; returns the (index given, true index) pairs.
struct Harness {
  FakeMpu mpu;
  sd_acq_t acq;
  std::vector<uint32_t> given, truth;
  bool int_valid = true;
  Harness() { sd_acq_init(&acq); }
  void drain(uint32_t max_packets = 1000) {
    const uint16_t bytes = (uint16_t)mpu.fifo_bytes;
    sd_acq_action_t a = sd_acq_on_fifo_count(&acq, bytes, 0, int_valid ? mpu.produced : 0, int_valid);
    if (a == SD_ACQ_RESET_FIFO) {
      mpu.reset();
      sd_acq_fifo_was_reset(&acq);
      return;
    }
    if (a != SD_ACQ_READ) return;
    uint32_t n = acq.pending < max_packets ? acq.pending : max_packets;
    for (uint32_t i = 0; i < n; i++) {
      truth.push_back(mpu.pop());
      given.push_back(sd_acq_take(&acq));
    }
  }
};

TEST(Acq, SteadyDrainGivesConsecutiveIndicesAndNoLoss) {
  Harness h;
  for (int k = 0; k < 1000; k++) {
    h.mpu.tick();
    h.drain();
  }
  ASSERT_EQ(h.given.size(), 1000u);
  for (size_t i = 0; i < h.given.size(); i++) EXPECT_EQ(h.given[i], i);
  EXPECT_EQ(h.acq.lost_samples, 0u);
  EXPECT_EQ(h.acq.overflows, 0u);
  EXPECT_EQ(sd_acq_take_events(&h.acq), 0);
}

TEST(Acq, BacklogWithinFifoCapacityLosesNothing) {
  // a 250 ms storage stall at 250 Hz = 62.5 samples < 85 packets of FIFO
  Harness h;
  h.mpu.tick(3);
  h.drain();
  h.mpu.tick(63);
  h.drain(10);  // partial drains (one block at a time)
  h.mpu.tick(2);
  for (int i = 0; i < 10; i++) h.drain(10);
  EXPECT_EQ(h.acq.lost_samples, 0u);
  EXPECT_EQ(h.given, h.truth);
  EXPECT_EQ(h.given.size(), 68u);
}

TEST(Acq, FullFifoIsReadNotReset) {
  Harness h;
  h.mpu.tick(SD_ACQ_FIFO_PACKETS);  // exactly 1020 bytes: full, nothing lost yet
  h.drain();
  EXPECT_EQ(h.acq.overflows, 0u);
  EXPECT_EQ(h.given.size(), (size_t)SD_ACQ_FIFO_PACKETS);
}

TEST(Acq, OverflowResetsAndCountsExactLossWithInterruptCount) {
  Harness h;
  h.mpu.tick(5);
  h.drain();        // indices 0..4
  h.mpu.tick(100);  // overflow: FIFO holds 1024 bytes, misaligned
  h.drain();        // -> reset
  EXPECT_EQ(h.acq.overflows, 1u);
  EXPECT_TRUE(h.acq.events & SD_ACQ_EV_OVERFLOW);
  h.mpu.tick(4);
  h.drain();
  // samples 5..104 lost (100), the next ones are 105..108
  EXPECT_EQ(h.acq.lost_samples, 100u);
  EXPECT_EQ(h.given, h.truth);
  EXPECT_EQ(h.given.back(), 108u);
  const uint8_t ev = sd_acq_take_events(&h.acq);
  EXPECT_TRUE(ev & SD_ACQ_EV_LOST);
  EXPECT_TRUE(ev & SD_ACQ_EV_RESYNC);
  EXPECT_FALSE(ev & SD_ACQ_EV_LOST_BOUND);
}

TEST(Acq, OverflowWithoutInterruptLineGivesFlaggedLowerBound) {
  Harness h;
  h.int_valid = false;
  h.mpu.tick(5);
  h.drain();
  h.mpu.tick(100);
  h.drain();
  h.mpu.tick(4);
  h.drain();
  const uint8_t ev = sd_acq_take_events(&h.acq);
  EXPECT_TRUE(ev & SD_ACQ_EV_LOST_BOUND);
  EXPECT_GE(h.acq.lost_samples, 86u);   // 85 discarded + at least one overwritten
  EXPECT_LE(h.acq.lost_samples, 100u);  // never more than really lost
  // indices keep increasing across the gap
  for (size_t i = 1; i < h.given.size(); i++) EXPECT_GT(h.given[i], h.given[i - 1]);
}

TEST(Acq, SilentJumpDetectedFromInterruptCount) {
  // e.g. the sensor reset its FIFO by itself: the data-ready count reveals the gap
  Harness h;
  h.mpu.tick(10);
  h.drain();
  h.mpu.tick(7);
  h.mpu.reset();  // 7 samples vanish without an overflow
  h.mpu.tick(3);
  h.drain();
  EXPECT_EQ(h.acq.lost_samples, 7u);
  EXPECT_EQ(h.given, h.truth);
}

TEST(Acq, OneSampleRaceBetweenCountAndInterruptIsNotALoss) {
  sd_acq_t a;
  sd_acq_init(&a);
  // 2 packets in the FIFO, the ISR already counted a third edge (its packet not yet counted)
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 24, 0, 2, 1), SD_ACQ_READ);
  sd_acq_take(&a);
  sd_acq_take(&a);
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 24, 0, 5, 1), SD_ACQ_READ);  // est first = 3 = next + 1
  EXPECT_EQ(a.lost_samples, 0u);
  EXPECT_EQ(sd_acq_take(&a), 2u);
  // the other way round: packet in the FIFO before the ISR ran
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 24, 0, 4, 1), SD_ACQ_READ);
  EXPECT_EQ(a.lost_samples, 0u);
}

TEST(Acq, OverflowBitAloneTriggersReset) {
  sd_acq_t a;
  sd_acq_init(&a);
  EXPECT_EQ(sd_acq_on_fifo_count(&a, 120, 1, 10, 1), SD_ACQ_RESET_FIFO);
  EXPECT_EQ(a.overflows, 1u);
  EXPECT_EQ(a.pending, 0u);
}

TEST(Acq, EmptyFifoDoesNothing) {
  sd_acq_t a;
  sd_acq_init(&a);
  EXPECT_EQ(sd_acq_on_fifo_count(&a, 0, 0, 0, 1), SD_ACQ_NONE);
  EXPECT_EQ(sd_acq_on_fifo_count(&a, 11, 0, 1, 1), SD_ACQ_NONE);  // partial packet
}

TEST(Acq, IndexCounterWrapsWithoutFalseLoss) {
  Harness h;
  h.acq.started = 1;
  h.acq.synced = 1;
  h.acq.next_index = 0xFFFFFFF0u;
  h.mpu.produced = 0xFFFFFFF0u;
  h.mpu.oldest = 0xFFFFFFF0u;
  for (int k = 0; k < 40; k++) {
    h.mpu.tick();
    h.drain();
  }
  EXPECT_EQ(h.acq.lost_samples, 0u);
  EXPECT_EQ(h.given, h.truth);
}

// ---- the glue's FIFO poll: due, dead INT line, re-anchoring, sample times ----

TEST(Poll, DueOnABatchOfEdgesOrAfterABatchOfPeriods) {
  const uint16_t period = 4000;  // 250 Hz
  EXPECT_FALSE(sd_acq_poll_due(1, 2, 11999, period, 3));
  EXPECT_TRUE(sd_acq_poll_due(1, 3, 0, period, 3));      // the 3rd edge since the last poll
  EXPECT_TRUE(sd_acq_poll_due(1, 7, 0, period, 3));      // a backlog of edges
  EXPECT_TRUE(sd_acq_poll_due(1, 0, 12000, period, 3));  // edges missing: a stalled MPU is noticed
  // without the INT line: once per period, whatever the (frozen) edge count says
  EXPECT_FALSE(sd_acq_poll_due(0, 100, 3999, period, 3));
  EXPECT_TRUE(sd_acq_poll_due(0, 0, 4000, period, 3));
}

TEST(Poll, IntLineDeadOnlyWithoutAnyEdgeAndFourPackets) {
  EXPECT_FALSE(sd_acq_int_dead(0, 3 * SD_ACQ_PACKET_BYTES));
  EXPECT_TRUE(sd_acq_int_dead(0, 4 * SD_ACQ_PACKET_BYTES));
  EXPECT_FALSE(sd_acq_int_dead(1, 40 * SD_ACQ_PACKET_BYTES));  // edges were seen: the line works
}

TEST(Poll, NoAnchorFromACountThatAnEdgeStraddled) {
  // first poll of a run: an edge between the two counter snapshots -> the FIFO count may
  // describe either instant; nothing is anchored, the next poll does it
  sd_acq_t a;
  sd_acq_init(&a);
  EXPECT_EQ(sd_acq_on_fifo_poll(&a, 3 * SD_ACQ_PACKET_BYTES, 3, 4, 1), SD_ACQ_NONE);
  EXPECT_EQ(a.started, 0);
  EXPECT_EQ(a.pending, 0);
  // a quiet poll anchors: 4 edges, 4 packets -> indices 0..3
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 4 * SD_ACQ_PACKET_BYTES, 4, 4, 1), SD_ACQ_READ);
  EXPECT_EQ(a.next_index, 0u);
  EXPECT_EQ(a.pending, 4);
  for (uint32_t i = 0; i < 4; i++) EXPECT_EQ(sd_acq_take(&a), i);
  // once synced, a straddled count is read (the +-1 race is tolerated by on_fifo_count)
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 2 * SD_ACQ_PACKET_BYTES, 6, 7, 1), SD_ACQ_READ);
  EXPECT_EQ(a.lost_samples, 0u);
  EXPECT_EQ(sd_acq_take(&a), 4u);
  // after a FIFO reset the indices are re-anchored: again only from a quiet poll
  sd_acq_fifo_was_reset(&a);
  EXPECT_EQ(sd_acq_on_fifo_poll(&a, SD_ACQ_PACKET_BYTES, 20, 21, 1), SD_ACQ_NONE);
  EXPECT_EQ(a.lost_samples, 0u);
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 2 * SD_ACQ_PACKET_BYTES, 22, 22, 1), SD_ACQ_READ);
  EXPECT_EQ(a.next_index, 20u);    // oldest in the FIFO = 22 - 2
  EXPECT_EQ(a.lost_samples, 15u);  // 5..19 gone with the reset
}

TEST(Poll, WithoutTheIntLineTheSnapshotsDoNotMatter) {
  sd_acq_t a;
  sd_acq_init(&a);
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 2 * SD_ACQ_PACKET_BYTES, 0, 5, 0), SD_ACQ_READ);
  EXPECT_EQ(a.next_index, 0u);
}

TEST(Poll, PollsWithTheRaceNeverMisAnchor) {
  // the firmware's sequence against the fake MPU, an edge landing between the FIFO count
  // read and the second snapshot on every poll where k % 3 == 0: the indices given are
  // always the true ones
  FakeMpu mpu;
  sd_acq_t a;
  sd_acq_init(&a);
  uint32_t last_seen = 0, reads = 0;
  for (uint32_t k = 0; k < 3000; k++) {
    mpu.tick();
    const uint32_t before = mpu.produced;
    const uint16_t bytes = (uint16_t)mpu.fifo_bytes;
    if (k % 3 == 0) mpu.tick();  // an edge straddles the count read
    const uint32_t after = mpu.produced;
    if (!sd_acq_poll_due(1, before - last_seen, 0, 4000, 1)) continue;
    last_seen = after;
    const sd_acq_action_t act = sd_acq_on_fifo_poll(&a, bytes, before, after, 1);
    if (act != SD_ACQ_READ) continue;
    const uint16_t n = a.pending;
    for (uint16_t i = 0; i < n; i++) {
      ASSERT_EQ(sd_acq_take(&a), mpu.pop()) << k;
      reads++;
    }
  }
  EXPECT_EQ(a.lost_samples, 0u);
  EXPECT_GT(reads, 3900u);
}

TEST(Stamp, TimesFromTheLatestEdgeOnTheSensorClock) {
  sd_acq_t a;
  sd_acq_init(&a);
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 3 * SD_ACQ_PACKET_BYTES, 3, 3, 1), SD_ACQ_READ);
  sd_acq_stamp_t s;
  sd_acq_stamp(&a, &s, 1, 3, 1000000u, 1003000u);  // newest (index 2) at the latest edge
  EXPECT_EQ(s.newest_index, 2u);
  EXPECT_EQ(sd_acq_sample_us(&s, 2, 4000), 1000000u);
  EXPECT_EQ(sd_acq_sample_us(&s, 0, 4000), 992000u);  // two periods older
  // across the 32-bit wrap of the MCU clock
  sd_acq_stamp(&a, &s, 1, 3, 3000u, 0);
  EXPECT_EQ(sd_acq_sample_us(&s, 0, 4000), (uint32_t)(3000u - 8000u));
}

TEST(Stamp, WithoutTheIntLineTheNewestPendingPacketIsNow) {
  sd_acq_t a;
  sd_acq_init(&a);
  a.started = 1;
  a.synced = 1;
  a.next_index = 100;
  ASSERT_EQ(sd_acq_on_fifo_poll(&a, 5 * SD_ACQ_PACKET_BYTES, 0, 0, 0), SD_ACQ_READ);
  sd_acq_stamp_t s;
  sd_acq_stamp(&a, &s, 0, 0, 777u, 50000u);  // the edge time is ignored
  EXPECT_EQ(s.newest_index, 104u);
  EXPECT_EQ(s.newest_us, 50000u);
  EXPECT_EQ(sd_acq_sample_us(&s, 100, 4000), 34000u);
  // the stamp is taken before the drain: taking packets does not move it
  for (int i = 0; i < 5; i++) sd_acq_take(&a);
  EXPECT_EQ(sd_acq_sample_us(&s, 104, 4000), 50000u);
}

TEST(Divider, MagnetometerAt75HzOn250HzClock) {
  sd_acq_divider_t d;
  sd_acq_divider_init(&d, 75, 250);
  int due = 0, max_gap = 0, gap = 0;
  for (int i = 0; i < 2500; i++) {
    gap++;
    if (sd_acq_divider_tick(&d)) {
      due++;
      if (gap > max_gap) max_gap = gap;
      gap = 0;
    }
  }
  EXPECT_EQ(due, 750);  // exactly 75 per 250 samples
  EXPECT_LE(max_gap, 4);
}

TEST(Divider, FasterPartIsDueEverySample) {
  sd_acq_divider_t d;
  sd_acq_divider_init(&d, 100, 50);
  for (int i = 0; i < 10; i++) EXPECT_EQ(sd_acq_divider_tick(&d), 1);
}

TEST(Deadline, WrapSafe) {
  EXPECT_TRUE(sd_acq_due(10, 5));
  EXPECT_FALSE(sd_acq_due(5, 10));
  EXPECT_TRUE(sd_acq_due(3, 0xFFFFFFF0u));  // after the 32-bit wrap
  EXPECT_FALSE(sd_acq_due(0xFFFFFFF0u, 3));
}

TEST(Health, DroppedAfterThreeFailuresRetriedSoonThenBackingOffTo500ms) {
  sd_acq_health_t h;
  sd_acq_health_init(&h, 1, 0);
  EXPECT_EQ(sd_acq_health_result(&h, 0, 100), 0);
  EXPECT_EQ(sd_acq_health_result(&h, 1, 200), 0);  // a success clears the streak
  EXPECT_EQ(sd_acq_health_result(&h, 0, 300), 0);
  EXPECT_EQ(sd_acq_health_result(&h, 0, 400), 0);
  EXPECT_EQ(sd_acq_health_result(&h, 0, 500), 1);  // third in a row: absent
  EXPECT_EQ(h.present, 0);
  EXPECT_EQ(h.errors, 4u);
  // first retry 20 ms after the drop (a 50 ms bus fault fits the 340 ms FIFO), then the
  // interval doubles up to 500 ms
  EXPECT_EQ(sd_acq_health_retry_due(&h, 500 + 19999), 0);
  uint32_t t = 500 + 20000;
  EXPECT_EQ(sd_acq_health_retry_due(&h, t), 1);
  EXPECT_EQ(sd_acq_health_retry_due(&h, t + 1), 0);  // re-armed
  const uint32_t expect_ms[] = {40, 80, 160, 320, 500, 500, 500};
  for (uint32_t ms : expect_ms) {
    EXPECT_EQ(sd_acq_health_retry_due(&h, t + ms * 1000u - 1u), 0) << ms;
    t += ms * 1000u;
    EXPECT_EQ(sd_acq_health_retry_due(&h, t), 1) << ms;
  }
  sd_acq_health_found(&h);
  EXPECT_EQ(h.present, 1);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 5000000), 0);
  // a second outage starts the back-off again from 20 ms
  for (int k = 0; k < SD_ACQ_HEALTH_FAILS_TO_DROP; k++) sd_acq_health_result(&h, 0, 6000000);
  EXPECT_EQ(h.present, 0);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 6020000), 1);
}

TEST(Health, AbsentAtBootRetriedEvery500ms) {
  sd_acq_health_t h;
  sd_acq_health_init(&h, 0, 0);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 499999), 0);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 500000), 1);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 999999), 0);
  EXPECT_EQ(sd_acq_health_retry_due(&h, 1000000), 1);
}

// MPU outage: sample clock ticks between the last sample taken and the FIFO restart are
// counted as lost, the index advances by them and the next record is flagged.
TEST(Outage, SamplesOfTheOutageAreCountedFromTheMcuClock) {
  sd_acq_t a;
  sd_acq_init(&a);
  const uint16_t period_us = 4000;
  // 10 samples read (indices 0..9), the newest sampled at t = 40 ms
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 10 * SD_ACQ_PACKET_BYTES, 0, 10, 1), SD_ACQ_READ);
  for (int i = 0; i < 10; i++) sd_acq_take(&a);
  sd_acq_take_events(&a);
  // MPU lost; re-initialised and FIFO restarted at 40 ms + 612.3 ms (153.075 periods)
  const uint32_t next = sd_acq_outage(&a, 40000, 40000 + 612300, period_us);
  EXPECT_EQ(a.lost_samples, 153u);
  EXPECT_EQ(next, 10u + 153u);
  EXPECT_EQ(a.next_index, next);
  // the glue reloads its data-ready counter with `next`; 3 samples arrive
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 3 * SD_ACQ_PACKET_BYTES, 0, next + 3, 1), SD_ACQ_READ);
  const uint8_t ev = sd_acq_take_events(&a);
  EXPECT_TRUE(ev & SD_ACQ_EV_LOST);  // first record after the gap is flagged
  EXPECT_EQ(sd_acq_take(&a), next);
  EXPECT_EQ(a.lost_samples, 153u);  // nothing counted twice
}

TEST(Outage, RoundsToWholePeriodsAndIsWrapSafe) {
  for (uint32_t last_us : {0u, 0xFFFFF000u}) {
    sd_acq_t a;
    sd_acq_init(&a);
    a.started = 1;
    a.synced = 1;
    a.next_index = 0xFFFFFFF0u;                                                // index wraps too
    EXPECT_EQ(sd_acq_outage(&a, last_us, last_us + 1999, 4000), 0xFFFFFFF0u);  // < half: 0
    EXPECT_EQ(a.lost_samples, 0u);
    EXPECT_EQ(a.synced, 0);  // re-anchored on the next read anyway
    EXPECT_EQ(sd_acq_outage(&a, last_us, last_us + 2000 + 20 * 4000, 4000), 0xFFFFFFF0u + 21u);
    EXPECT_EQ(a.lost_samples, 21u);
  }
}

TEST(Outage, BeforeTheFirstSampleCountsFromTheFifoStart) {
  sd_acq_t a;
  sd_acq_init(&a);
  // FIFO started at t=1000 ("index -1"), MPU lost before any read, back at t=1000+100 ms
  EXPECT_EQ(sd_acq_outage(&a, 1000, 101000, 4000), 25u);
  EXPECT_EQ(a.lost_samples, 25u);
  ASSERT_EQ(sd_acq_on_fifo_count(&a, 2 * SD_ACQ_PACKET_BYTES, 0, 27, 1), SD_ACQ_READ);
  EXPECT_EQ(sd_acq_take(&a), 25u);
  EXPECT_EQ(a.lost_samples, 25u);
}

TEST(Baro, SequenceInterleavesWithoutWaiting) {
  sd_acq_baro_t b;
  sd_acq_baro_init(&b, 3, 1000);
  EXPECT_EQ(sd_acq_baro_poll(&b, 1000), SD_ACQ_BARO_START_T);
  sd_acq_baro_done(&b, 1, 1000);
  EXPECT_EQ(sd_acq_baro_poll(&b, 1000 + 4499), SD_ACQ_BARO_NONE);  // 4.5 ms conversion
  EXPECT_EQ(sd_acq_baro_poll(&b, 1000 + 5000), SD_ACQ_BARO_READ_T);
  sd_acq_baro_done(&b, 1, 6000);
  EXPECT_EQ(sd_acq_baro_poll(&b, 6000 + 25499), SD_ACQ_BARO_NONE);  // oss 3: 25.5 ms
  EXPECT_EQ(sd_acq_baro_poll(&b, 6000 + 26000), SD_ACQ_BARO_READ_P);
  sd_acq_baro_done(&b, 1, 32000);
  EXPECT_EQ(sd_acq_baro_poll(&b, 32000 + 5000), SD_ACQ_BARO_READ_T);
  sd_acq_baro_done(&b, 0, 37000);  // bus error: restart
  EXPECT_EQ(sd_acq_baro_poll(&b, 37000 + 5000), SD_ACQ_BARO_START_T);
}

}  // namespace

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
