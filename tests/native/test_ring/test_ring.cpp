// sd_ring: FIFO order, never overwrites, overflow counted, index wrap, bad init refused.
#include <gtest/gtest.h>
#include <stdint.h>
#include <string.h>
#include <deque>
#include <random>
#include "sd_ring.h"

struct Item {
  uint32_t index;
  int16_t v[5];
};

TEST(Ring, FifoOrderAndCounts) {
  Item storage[8];
  sd_ring_t r;
  ASSERT_EQ(sd_ring_init(&r, storage, sizeof(Item), 8), 0);
  EXPECT_TRUE(sd_ring_empty(&r));
  EXPECT_EQ(sd_ring_capacity(&r), 8);
  for (uint32_t i = 0; i < 5; ++i) {
    Item it = {i, {0}};
    EXPECT_TRUE(sd_ring_push(&r, &it));
  }
  EXPECT_EQ(sd_ring_count(&r), 5);
  EXPECT_EQ(sd_ring_free(&r), 3);
  for (uint32_t i = 0; i < 5; ++i) {
    Item it;
    ASSERT_TRUE(sd_ring_pop(&r, &it));
    EXPECT_EQ(it.index, i);
  }
  Item it;
  EXPECT_FALSE(sd_ring_pop(&r, &it));
  EXPECT_EQ(r.overflows, 0);
}

TEST(Ring, FullRingRefusesAndCountsNeverOverwrites) {
  Item storage[4];
  sd_ring_t r;
  ASSERT_EQ(sd_ring_init(&r, storage, sizeof(Item), 4), 0);
  for (uint32_t i = 0; i < 4; ++i) {
    Item it = {i, {0}};
    ASSERT_TRUE(sd_ring_push(&r, &it));
  }
  for (uint32_t i = 0; i < 3; ++i) {
    Item it = {100 + i, {0}};
    EXPECT_FALSE(sd_ring_push(&r, &it));
  }
  EXPECT_EQ(sd_ring_slot_write(&r), nullptr);
  EXPECT_EQ(r.overflows, 4);
  for (uint32_t i = 0; i < 4; ++i) {
    Item it;
    ASSERT_TRUE(sd_ring_pop(&r, &it));
    EXPECT_EQ(it.index, i);
  }
}

TEST(Ring, OverflowCounterSaturates) {
  uint8_t storage[1];
  sd_ring_t r;
  ASSERT_EQ(sd_ring_init(&r, storage, 1, 1), 0);
  uint8_t b = 7;
  ASSERT_TRUE(sd_ring_push(&r, &b));
  for (int i = 0; i < 70000; ++i) sd_ring_push(&r, &b);
  EXPECT_EQ(r.overflows, 0xFFFF);
}

TEST(Ring, ZeroCopySlotsAndPeek) {
  Item storage[2];
  sd_ring_t r;
  ASSERT_EQ(sd_ring_init(&r, storage, sizeof(Item), 2), 0);
  Item *slot = (Item *)sd_ring_slot_write(&r);
  ASSERT_NE(slot, nullptr);
  slot->index = 42;
  EXPECT_TRUE(sd_ring_empty(&r));  // not visible before commit
  sd_ring_commit(&r);
  const Item *head = (const Item *)sd_ring_peek(&r);
  ASSERT_NE(head, nullptr);
  EXPECT_EQ(head->index, 42u);
  sd_ring_drop(&r);
  EXPECT_EQ(sd_ring_peek(&r), nullptr);
  sd_ring_drop(&r);  // drop on empty is harmless
  EXPECT_EQ(sd_ring_count(&r), 0);
}

TEST(Ring, RandomisedAgainstModelAcrossIndexWrap) {
  uint16_t storage[128];
  sd_ring_t r;
  ASSERT_EQ(sd_ring_init(&r, storage, sizeof(uint16_t), 128), 0);
  std::deque<uint16_t> model;
  std::mt19937 rng(7);
  uint16_t next = 0, refused = 0;
  for (int step = 0; step < 100000; ++step) {
    if (rng() % 2) {
      bool ok = sd_ring_push(&r, &next);
      EXPECT_EQ(ok, model.size() < 128);
      if (ok)
        model.push_back(next);
      else
        ++refused;
      ++next;
    } else {
      uint16_t v;
      bool ok = sd_ring_pop(&r, &v);
      ASSERT_EQ(ok, !model.empty());
      if (ok) {
        EXPECT_EQ(v, model.front());
        model.pop_front();
      }
    }
    ASSERT_EQ(sd_ring_count(&r), model.size());
  }
  EXPECT_EQ(r.overflows, refused);
}

TEST(Ring, InvalidInitIsRefusedAndRingStaysInert) {
  uint8_t storage[256];
  sd_ring_t r;
  EXPECT_EQ(sd_ring_init(&r, storage, 1, 0), -1);
  EXPECT_EQ(sd_ring_init(&r, storage, 1, 3), -1);  // not a power of two
  EXPECT_EQ(sd_ring_init(&r, storage, 1, 255), -1);
  EXPECT_EQ(sd_ring_init(&r, storage, 0, 4), -1);
  EXPECT_EQ(sd_ring_init(&r, nullptr, 1, 4), -1);
  EXPECT_EQ(sd_ring_init(nullptr, storage, 1, 4), -1);
  uint8_t b = 1;
  EXPECT_FALSE(sd_ring_push(&r, &b));  // inert after a failed init
  EXPECT_FALSE(sd_ring_pop(&r, &b));
  EXPECT_EQ(sd_ring_init(&r, storage, 2, 128), 0);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
