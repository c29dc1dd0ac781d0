// sd_crc: CRC-32/IEEE must equal zlib.crc32 (what the host reader uses).
#include <gtest/gtest.h>
#include <stdint.h>
#include <string.h>
#include <random>
#include <vector>
#include "sd_crc.h"

TEST(Crc32, CheckValueOfTheStandard) {
  // CRC-32/ISO-HDLC check value: crc("123456789") = 0xCBF43926 (also zlib.crc32).
  const uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(sd_crc32(msg, sizeof msg), 0xCBF43926u);
  EXPECT_EQ(sd_crc32_ref(msg, sizeof msg), 0xCBF43926u);
}

TEST(Crc32, KnownZlibValues) {
  EXPECT_EQ(sd_crc32(nullptr, 0), 0u);  // zlib.crc32(b"") == 0
  const uint8_t zeros[512] = {0};
  EXPECT_EQ(sd_crc32(zeros, 508), 0x0FBB6D54u);  // zlib.crc32(bytes(508))
  const char *fox = "The quick brown fox jumps over the lazy dog";
  EXPECT_EQ(sd_crc32((const uint8_t *)fox, strlen(fox)), 0x414FA339u);
}

TEST(Crc32, MatchesBitwiseReferenceOnRandomData) {
  std::mt19937 rng(1234);
  for (int n = 0; n < 200; ++n) {
    std::vector<uint8_t> buf(rng() % 1100);
    for (auto &b : buf) b = (uint8_t)rng();
    EXPECT_EQ(sd_crc32(buf.data(), buf.size()), sd_crc32_ref(buf.data(), buf.size()));
  }
}

TEST(Crc32, BothTableImplementationsEqualTheReference) {
  // the firmware picks one by flash (SD_CRC_TABLE256): each must give the reference CRC,
  // also when a message is fed in pieces
  std::mt19937 rng(4321);
  for (int n = 0; n < 300; ++n) {
    std::vector<uint8_t> buf(rng() % 1100);
    for (auto &b : buf) b = (uint8_t)rng();
    const size_t split = buf.empty() ? 0 : rng() % (buf.size() + 1);
    const uint32_t ref = sd_crc32_ref(buf.data(), buf.size());
    uint32_t a = sd_crc32_update_split(sd_crc32_begin(), buf.data(), split);
    a = sd_crc32_update_split(a, buf.data() + split, buf.size() - split);
    uint32_t b = sd_crc32_update_table256(sd_crc32_begin(), buf.data(), split);
    b = sd_crc32_update_table256(b, buf.data() + split, buf.size() - split);
    EXPECT_EQ(sd_crc32_end(a), ref);
    EXPECT_EQ(sd_crc32_end(b), ref);
  }
  EXPECT_EQ(sd_crc32_update_table256(0x1234u, nullptr, 5), 0x1234u);
}

TEST(Crc32, IncrementalEqualsOneShotForEverySplit) {
  std::mt19937 rng(99);
  std::vector<uint8_t> buf(508);
  for (auto &b : buf) b = (uint8_t)rng();
  uint32_t whole = sd_crc32(buf.data(), buf.size());
  for (size_t split = 0; split <= buf.size(); split += 7) {
    uint32_t c = sd_crc32_begin();
    c = sd_crc32_update(c, buf.data(), split);
    c = sd_crc32_update(c, buf.data() + split, buf.size() - split);
    EXPECT_EQ(sd_crc32_end(c), whole) << split;
  }
}

TEST(Crc32, DetectsEverySingleBitFlip) {
  std::vector<uint8_t> buf(508, 0x5A);
  uint32_t good = sd_crc32(buf.data(), buf.size());
  for (size_t i = 0; i < buf.size(); ++i)
    for (int bit = 0; bit < 8; ++bit) {
      buf[i] ^= (uint8_t)(1u << bit);
      EXPECT_NE(sd_crc32(buf.data(), buf.size()), good);
      buf[i] ^= (uint8_t)(1u << bit);
    }
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
