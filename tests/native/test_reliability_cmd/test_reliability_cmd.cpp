// Reliability campaign, command interface and EEPROM at the core level:
// random bytes, over-long lines and invalid values fed to sd_cmd must give one clear
// reply per line, never corrupt the parameters and never leave an invalid EEPROM image;
// a corrupted EEPROM image must load as the defaults with a non-OK status (the firmware
// prints the warning; tests/rig checks that part).
#include <gtest/gtest.h>

#include <stdint.h>
#include <string.h>

#include <random>
#include <string>
#include <vector>

#include "sd_cmd.h"
#include "sd_crc.h"
#include "sd_params.h"

namespace {

struct Fake {
  std::string out;
  std::vector<uint8_t> eeprom = std::vector<uint8_t>(SD_PARAMS_IMAGE_SIZE, 0xFF);
  int saves = 0, save_failures = 0;
};

void put(void *ctx, char c) { static_cast<Fake *>(ctx)->out.push_back(c); }

// The parser and everything around it, with canaries on both sides to catch overruns.
struct Guarded {
  uint8_t before[64];
  sd_cmd_t cmd;
  uint8_t after[64];
};

class CmdAbuse : public ::testing::Test {
 protected:
  void SetUp() override {
    memset(g.before, 0x5A, sizeof(g.before));
    memset(g.after, 0xA5, sizeof(g.after));
    sd_params_default(&params);
    sd_cmd_init(&g.cmd, &params, put, &fake, "test-0.0");
  }
  bool canaries_ok() const {
    for (uint8_t b : g.before)
      if (b != 0x5A) return false;
    for (uint8_t b : g.after)
      if (b != 0xA5) return false;
    return true;
  }
  // What the firmware does with hardware actions (fake: reply, save to the fake EEPROM).
  void act(int a) {
    if (a == SD_CMD_NONE || a == SD_CMD_DONE) return;
    if (a == SD_CMD_SAVE) {
      uint8_t img[SD_PARAMS_IMAGE_SIZE];
      if (sd_params_save(&params, img) == SD_PARAMS_OK) {
        fake.eeprom.assign(img, img + SD_PARAMS_IMAGE_SIZE);
        ++fake.saves;
        sd_cmd_write(&g.cmd, "ok save\n");
      } else {
        ++fake.save_failures;
        sd_cmd_write(&g.cmd, "err save invalid\n");
      }
      return;
    }
    sd_cmd_write(&g.cmd, "ok action\n");
  }
  // Feeds bytes; returns the number of completed commands (action != NONE).
  int feed(const std::string &s) {
    int n = 0;
    for (unsigned char ch : s) {
      const int a = sd_cmd_feed(&g.cmd, ch);
      if (a != SD_CMD_NONE) {
        ++n;
        act(a);
      }
    }
    return n;
  }
  // Every output line starts "ok", "err" or "#"; returns the count of final (ok/err) lines.
  int check_replies(const std::string &out) {
    int finals = 0;
    size_t pos = 0;
    while (pos < out.size()) {
      size_t nl = out.find('\n', pos);
      EXPECT_NE(nl, std::string::npos) << "reply without line end: " << out.substr(pos);
      if (nl == std::string::npos) break;
      const std::string line = out.substr(pos, nl - pos);
      const bool ok = line.compare(0, 3, "ok ") == 0 || line == "ok";
      const bool err = line.compare(0, 4, "err ") == 0;
      const bool info = line.compare(0, 1, "#") == 0;
      EXPECT_TRUE(ok || err || info) << "unclear reply line: '" << line << "'";
      for (char ch : line) EXPECT_TRUE(ch >= 0x20 && ch <= 0x7E) << "non-printable byte in a reply";
      if (ok || err) ++finals;
      pos = nl + 1;
    }
    return finals;
  }
  Guarded g;
  sd_params_t params;
  Fake fake;
};

const char *const kWords[] = {"help",
                              "status",
                              "start",
                              "stop",
                              "get",
                              "set",
                              "save",
                              "defaults",
                              "preset",
                              "calibrate",
                              "version",
                              "paper",
                              "recommended",
                              "static",
                              "mag",
                              "rate_hz",
                              "gyro_range_dps",
                              "accel_range_g",
                              "mag_gain",
                              "alpha",
                              "kf_r",
                              "kf_q",
                              "kf_q_bias",
                              "declination_deg",
                              "taps",
                              "soft_iron",
                              "gyro_bias_x",
                              "accel_offset_z",
                              "mag_hard_iron_y",
                              "mag_si_xx",
                              "mag_si_zy",
                              "autostart_s",
                              "backend",
                              "stream",
                              "sd_cs_pin",
                              "dlpf",
                              "baud",
                              "sd",
                              "serial",
                              "both",
                              "on",
                              "off",
                              "SET",
                              "Rate_Hz"};
const char *const kValues[] = {"0",
                               "1",
                               "-1",
                               "250",
                               "1000",
                               "1001",
                               "4",
                               "3",
                               "7",
                               "8",
                               "16",
                               "17",
                               "2000",
                               "0.95",
                               "0.99999",
                               "1.0",
                               "1.00001",
                               "-0.5",
                               "0.03",
                               "0.000001",
                               "0.0000001",
                               "-180",
                               "180",
                               "180.001",
                               "-19.5",
                               "1.9999",
                               "2",
                               "-2",
                               "32767",
                               "32768",
                               "-32768",
                               "-32769",
                               "3600",
                               "3601",
                               "65535",
                               "65536",
                               "2147483647",
                               "2147483648",
                               "-2147483648",
                               "-2147483649",
                               "99999999999999999999",
                               "1e3",
                               "0x10",
                               "+",
                               "-",
                               ".",
                               "..",
                               "1.",
                               ".5",
                               "+5",
                               "--5",
                               "",
                               "115200",
                               "500000",
                               "1000000",
                               "9600",
                               "10",
                               "14",
                               "18",
                               "nan",
                               "inf"};

std::string random_line(std::mt19937 &rng) {
  std::string line;
  const int kind = (int)(rng() % 10);
  if (kind < 6) {  // command-like
    const int n = 1 + (int)(rng() % 4);
    for (int i = 0; i < n; ++i) {
      if (i) line += (rng() % 8 == 0) ? "\t " : " ";
      if (i >= 2 || (i == 1 && rng() % 3 == 0))
        line += kValues[rng() % (sizeof(kValues) / sizeof(kValues[0]))];
      else
        line += kWords[rng() % (sizeof(kWords) / sizeof(kWords[0]))];
    }
  } else if (kind < 8) {  // printable noise, sometimes longer than the line buffer
    const int n = (int)(rng() % 120);
    for (int i = 0; i < n; ++i) line.push_back((char)(0x20 + rng() % 95));
  } else {  // any byte except the line ends
    const int n = (int)(rng() % 80);
    for (int i = 0; i < n; ++i) {
      char ch = (char)(rng() & 0xFF);
      if (ch == '\n' || ch == '\r') ch = 'x';
      line.push_back(ch);
    }
  }
  const int end = (int)(rng() % 3);
  line += end == 0 ? "\n" : end == 1 ? "\r\n" : "\r";
  return line;
}

TEST_F(CmdAbuse, RandomLinesGiveOneClearReplyAndNeverInvalidParams) {
  std::mt19937 rng(6);
  int lines = 0, completed = 0;
  for (int k = 0; k < 60000; ++k) {
    const std::string line = random_line(rng);
    fake.out.clear();
    g.cmd.logging = (uint8_t)(rng() % 8 == 0);
    const int n = feed(line);
    ++lines;
    completed += n;
    ASSERT_TRUE(canaries_ok()) << "line buffer overrun after: " << line;
    ASSERT_EQ(sd_params_validate(&params), SD_PARAMS_OK) << "params invalid after: " << line;
    const int finals = check_replies(fake.out);
    // one final reply per completed command; an empty line gets none
    ASSERT_EQ(finals, n) << "line: '" << line << "' replies: '" << fake.out << "'";
  }
  EXPECT_GT(completed, lines / 2);
  EXPECT_EQ(fake.save_failures, 0);
  EXPECT_GT(fake.saves, 0);
  sd_params_t loaded;
  EXPECT_EQ(sd_params_load(&loaded, fake.eeprom.data()), SD_PARAMS_OK);  // EEPROM never left invalid
}

TEST_F(CmdAbuse, RawRandomByteStreamNeverCorrupts) {
  std::mt19937 rng(66);
  std::string s;
  for (int i = 0; i < 400000; ++i) s.push_back((char)(rng() & 0xFF));
  fake.out.clear();
  const int n = feed(s);
  EXPECT_TRUE(canaries_ok());
  EXPECT_EQ(sd_params_validate(&params), SD_PARAMS_OK);
  EXPECT_EQ(check_replies(fake.out), n);
  // the parser still works afterwards
  fake.out.clear();
  feed("\nversion\n");
  EXPECT_NE(fake.out.find("ok version test-0.0"), std::string::npos) << fake.out;
}

TEST_F(CmdAbuse, OverLongLinesAreRejectedAndTheNextLineWorks) {
  for (size_t len : {size_t(SD_CMD_LINE_MAX + 1), size_t(SD_CMD_LINE_MAX + 2), size_t(255), size_t(256),
                     size_t(257), size_t(4096), size_t(70000)}) {
    sd_params_t before = params;
    fake.out.clear();
    std::string line = "set rate_hz 100 " + std::string(len, '9');
    line.resize(len);
    EXPECT_EQ(feed(line + "\n"), 1);
    EXPECT_EQ(fake.out, "err line too long\n") << len;
    EXPECT_TRUE(canaries_ok());
    EXPECT_EQ(memcmp(&before, &params, sizeof(params)), 0) << "params changed by a rejected line";
    fake.out.clear();
    feed("get rate_hz\n");
    EXPECT_EQ(fake.out, "ok rate_hz 250\n");
  }
  // exactly at the limit: accepted
  fake.out.clear();
  std::string at = "get rate_hz" + std::string(SD_CMD_LINE_MAX - 11, ' ');
  ASSERT_EQ(at.size(), (size_t)SD_CMD_LINE_MAX);
  feed(at + "\n");
  EXPECT_EQ(fake.out, "ok rate_hz 250\n");
}

TEST_F(CmdAbuse, InvalidValuesGiveErrAndLeaveParamsUnchanged) {
  const char *const bad[] = {"set rate_hz 0",
                             "set rate_hz 3",
                             "set rate_hz 300",
                             "set rate_hz 1001",
                             "set rate_hz -250",
                             "set rate_hz 250.5",
                             "set rate_hz 99999999999",
                             "set rate_hz abc",
                             "set gyro_range_dps 300",
                             "set accel_range_g 3",
                             "set mag_gain 8",
                             "set mag_gain -1",
                             "set alpha 1",
                             "set alpha 1.5",
                             "set alpha -0.1",
                             "set alpha 0.123456",
                             "set kf_r 0",
                             "set kf_r -1",
                             "set kf_r 0.0000001",
                             "set kf_q -0.001",
                             "set declination_deg 181",
                             "set declination_deg -180.5",
                             "set declination_deg 1.0001",
                             "set taps 0",
                             "set taps 17",
                             "set soft_iron 2",
                             "set gyro_bias_x 32768",
                             "set accel_offset_x -32769",
                             "set mag_si_xx 2",
                             "set mag_si_yy -2.5",
                             "set autostart_s 3601",
                             "set autostart_s -1",
                             "set backend none",
                             "set backend 0",
                             "set stream 2",
                             "set sd_cs_pin 11",
                             "set sd_cs_pin 13",
                             "set dlpf 0",
                             "set dlpf 7",
                             "set baud 9600",
                             "set baud 1000001",
                             "set nosuch 1",
                             "set rate_hz",
                             "set",
                             "set a b c",
                             "preset",
                             "preset fast",
                             "calibrate",
                             "calibrate wobble",
                             "get nosuch",
                             "get a b",
                             "frobnicate",
                             "status now",
                             "save please",
                             "version 2",
                             "defaults x"};
  sd_params_t before = params;
  for (const char *line : bad) {
    fake.out.clear();
    EXPECT_EQ(feed(std::string(line) + "\n"), 1) << line;
    EXPECT_EQ(fake.out.compare(0, 4, "err "), 0) << line << " -> " << fake.out;
    EXPECT_EQ(check_replies(fake.out), 1) << line;
    EXPECT_EQ(memcmp(&before, &params, sizeof(params)), 0) << "params changed by: " << line;
  }
}

TEST_F(CmdAbuse, ChangesRefusedWhileLogging) {
  g.cmd.logging = 1;
  sd_params_t before = params;
  for (const char *line : {"set rate_hz 500", "defaults", "preset recommended", "save", "calibrate static"}) {
    fake.out.clear();
    feed(std::string(line) + "\n");
    EXPECT_EQ(fake.out, "err busy: stop logging first\n") << line;
  }
  EXPECT_EQ(memcmp(&before, &params, sizeof(params)), 0);
}

class EepromCorruption : public ::testing::Test {
 protected:
  void SetUp() override {
    sd_params_default(&custom);
    custom.fusion.sample_rate_hz = 500;
    custom.fusion.gyro_bias_lsb[0] = -123;
    custom.fw.autostart_s = 42;
    ASSERT_EQ(sd_params_save(&custom, good), SD_PARAMS_OK);
    sd_params_default(&defaults);
  }
  // A non-OK load must give exactly the defaults (valid), never a mix.
  void expect_defaults(const sd_params_t &p) {
    EXPECT_EQ(memcmp(&p, &defaults, sizeof(p)), 0);
    EXPECT_EQ(sd_params_validate(&p), SD_PARAMS_OK);
  }
  sd_params_t custom, defaults;
  uint8_t good[SD_PARAMS_IMAGE_SIZE];
};

TEST_F(EepromCorruption, EverySingleBitFlipIsDetected) {
  for (int bit = 0; bit < SD_PARAMS_IMAGE_SIZE * 8; ++bit) {
    uint8_t img[SD_PARAMS_IMAGE_SIZE];
    memcpy(img, good, sizeof(img));
    img[bit / 8] ^= (uint8_t)(1u << (bit % 8));
    sd_params_t p;
    EXPECT_NE(sd_params_load(&p, img), SD_PARAMS_OK) << "bit " << bit;
    expect_defaults(p);
  }
}

TEST_F(EepromCorruption, RandomDamageAndTornWritesLoadAsDefaults) {
  std::mt19937 rng(606);
  uint8_t other[SD_PARAMS_IMAGE_SIZE];
  sd_params_t o;
  sd_params_default(&o);
  ASSERT_EQ(sd_params_save(&o, other), SD_PARAMS_OK);
  int non_ok = 0;
  for (int k = 0; k < 50000; ++k) {
    uint8_t img[SD_PARAMS_IMAGE_SIZE];
    memcpy(img, good, sizeof(img));
    switch (k % 4) {
      case 0:  // random byte damage
        for (int n = 1 + (int)(rng() % 8); n; --n) img[rng() % SD_PARAMS_IMAGE_SIZE] = (uint8_t)rng();
        break;
      case 1: {  // torn write: power lost while EEPROM.update rewrote the image
        const int cut = (int)(rng() % SD_PARAMS_IMAGE_SIZE);
        memcpy(img, other, (size_t)cut);
        break;
      }
      case 2:  // cells erased
        for (int i = (int)(rng() % SD_PARAMS_IMAGE_SIZE); i < SD_PARAMS_IMAGE_SIZE; ++i) img[i] = 0xFF;
        break;
      default:  // pure noise
        for (auto &b : img) b = (uint8_t)rng();
        break;
    }
    sd_params_t p;
    const int st = sd_params_load(&p, img);
    if (memcmp(img, good, sizeof(img)) == 0) {
      EXPECT_EQ(st, SD_PARAMS_OK);
      EXPECT_EQ(memcmp(&p, &custom, sizeof(p)), 0);
    } else if (memcmp(img, other, sizeof(img)) == 0) {
      EXPECT_EQ(st, SD_PARAMS_OK);
    } else {
      EXPECT_NE(st, SD_PARAMS_OK) << k;
      expect_defaults(p);
      ++non_ok;
    }
  }
  EXPECT_GT(non_ok, 45000);
}

TEST_F(EepromCorruption, ValidCrcButInvalidValuesLoadAsDefaults) {
  // An image whose CRC is right but whose values are not (another firmware's bug, a
  // hand-edited dump): the values are checked too, and save refuses to write one.
  sd_params_t bad = custom;
  bad.fw.autostart_s = 4000;  // > 3600
  uint8_t img[SD_PARAMS_IMAGE_SIZE];
  EXPECT_EQ(sd_params_save(&bad, img), SD_PARAMS_INVALID);
  // Forge one: locate autostart_s by saving 42 and 43, then set it and re-CRC
  // (CRC-32 of the bytes before the last 4, stored little-endian: docs/commands.md).
  sd_params_t next = custom;
  next.fw.autostart_s = 43;
  uint8_t img43[SD_PARAMS_IMAGE_SIZE];
  ASSERT_EQ(sd_params_save(&next, img43), SD_PARAMS_OK);
  int at = -1;
  for (int i = 0; i < SD_PARAMS_IMAGE_SIZE - 4 && at < 0; ++i)
    if (good[i] != img43[i]) at = i;
  ASSERT_GE(at, 0);
  auto forge = [&](uint16_t v) {
    memcpy(img, good, sizeof(img));
    img[at] = (uint8_t)v;
    img[at + 1] = (uint8_t)(v >> 8);
    const uint32_t crc = sd_crc32(img, SD_PARAMS_IMAGE_SIZE - 4);
    for (int k = 0; k < 4; ++k) img[SD_PARAMS_IMAGE_SIZE - 4 + k] = (uint8_t)(crc >> (8 * k));
  };
  sd_params_t p;
  forge(43);
  ASSERT_EQ(sd_params_load(&p, img), SD_PARAMS_OK);  // the forging method itself is right
  EXPECT_EQ(p.fw.autostart_s, 43);
  forge(4000);
  EXPECT_EQ(sd_params_load(&p, img), SD_PARAMS_INVALID);
  expect_defaults(p);
  memset(img, 0xFF, sizeof(img));
  EXPECT_EQ(sd_params_load(&p, img), SD_PARAMS_BLANK);
  expect_defaults(p);
  memset(img, 0x00, sizeof(img));
  EXPECT_EQ(sd_params_load(&p, img), SD_PARAMS_BAD_MAGIC);
  expect_defaults(p);
  EXPECT_EQ(sd_params_load(&p, nullptr), SD_PARAMS_BLANK);
  expect_defaults(p);
}

}  // namespace

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
