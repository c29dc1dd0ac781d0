// sd_cmd: the serial command interface with a fake output; values parsed without float;
// random input and invalid values never corrupt the settings (seeded fuzz).
#include <gtest/gtest.h>
#include <stdint.h>
#include <string.h>
#include <algorithm>
#include <random>
#include <string>
#include <utility>
#include "sd_cmd.h"
#include "sd_log.h"

namespace {
void put(void *ctx, char c) { static_cast<std::string *>(ctx)->push_back(c); }

class Cmd : public ::testing::Test {
 protected:
  void SetUp() override {
    sd_params_default(&params);
    sd_cmd_init(&cmd, &params, put, &out, "fw-test");
  }
  // Runs one line, returns the action; the reply is in `out`.
  int run(const std::string &line) {
    out.clear();
    return sd_cmd_execute(&cmd, line.c_str());
  }
  std::string reply(const std::string &line) {
    run(line);
    return out;
  }
  sd_params_t params;
  sd_cmd_t cmd;
  std::string out;
};

bool params_equal(const sd_params_t &a, const sd_params_t &b) {
  uint8_t ia[SD_PARAMS_IMAGE_SIZE], ib[SD_PARAMS_IMAGE_SIZE];
  if (sd_params_save(&a, ia) || sd_params_save(&b, ib)) return false;
  return memcmp(ia, ib, sizeof ia) == 0;
}
}  // namespace

TEST(CmdDecimal, ParsesFixedPointWithoutFloat) {
  int32_t v;
  EXPECT_EQ(sd_cmd_parse_decimal("0.95", 5, &v), 0);
  EXPECT_EQ(v, 95000);
  EXPECT_EQ(sd_cmd_parse_decimal("-19.48", 3, &v), 0);
  EXPECT_EQ(v, -19480);
  EXPECT_EQ(sd_cmd_parse_decimal("+3", 2, &v), 0);
  EXPECT_EQ(v, 300);
  EXPECT_EQ(sd_cmd_parse_decimal(".5", 1, &v), 0);
  EXPECT_EQ(v, 5);
  EXPECT_EQ(sd_cmd_parse_decimal("7.", 0, &v), 0);
  EXPECT_EQ(v, 7);
  EXPECT_EQ(sd_cmd_parse_decimal("2147483647", 0, &v), 0);
  EXPECT_EQ(v, 2147483647);
  EXPECT_EQ(sd_cmd_parse_decimal("-2147483648", 0, &v), 0);
  EXPECT_EQ(v, INT32_MIN);
  const char *bad[] = {"",    "-",  ".",          "1.2.3", "1e3", "0x10",
                       "12a", " 1", "2147483648", "0.123", "--1", "1,5"};
  for (const char *s : bad) EXPECT_EQ(sd_cmd_parse_decimal(s, 2, &v), -1) << s;
  EXPECT_EQ(sd_cmd_parse_decimal("21474836.48", 2, &v), -1);  // overflow after scaling
}

TEST_F(Cmd, GetShowsPaperDefaultsInUnits) {
  EXPECT_EQ(reply("get alpha"), "ok alpha 0.95000\n");
  EXPECT_EQ(reply("get kf_r"), "ok kf_r 0.030000\n");
  EXPECT_EQ(reply("get rate_hz"), "ok rate_hz 250\n");
  EXPECT_EQ(reply("get gyro_range_dps"), "ok gyro_range_dps 250\n");
  EXPECT_EQ(reply("get accel_range_g"), "ok accel_range_g 2\n");
  EXPECT_EQ(reply("get taps"), "ok taps 10\n");
  EXPECT_EQ(reply("get backend"), "ok backend sd\n");
  EXPECT_EQ(reply("GET Declination_Deg"), "ok declination_deg 0.000\n");  // case-insensitive
}

TEST_F(Cmd, SetConvertsIntoSettingsUnits) {
  EXPECT_EQ(reply("set alpha 0.98"), "ok alpha 0.98000\n");
  EXPECT_EQ(params.fusion.cf_alpha_q16, 64225);                                    // round(0.98 * 65536)
  EXPECT_EQ(reply("set declination_deg -19.48"), "ok declination_deg -19.479\n");  // shows the stored value
  EXPECT_EQ(params.fusion.declination_bam16, -3546);  // round(-19.48 * 32768 / 180)
  EXPECT_EQ(reply("set declination_deg 180"), "ok declination_deg -180.000\n");  // same angle
  EXPECT_EQ(reply("set kf_q 0.002"), "ok kf_q 0.002000\n");
  EXPECT_EQ(params.fusion.kf_q_angle_udeg2_per_s, 2000u);
  EXPECT_EQ(reply("set gyro_range_dps 2000"), "ok gyro_range_dps 2000\n");
  EXPECT_EQ(params.fusion.gyro_range, SD_GYRO_2000DPS);
  EXPECT_EQ(reply("set accel_range_g 8"), "ok accel_range_g 8\n");
  EXPECT_EQ(params.fusion.accel_range, SD_ACCEL_8G);
  EXPECT_EQ(reply("set rate_hz 500"), "ok rate_hz 500\n");
  EXPECT_EQ(reply("set gyro_bias_y -37"), "ok gyro_bias_y -37\n");
  EXPECT_EQ(params.fusion.gyro_bias_lsb[1], -37);
  EXPECT_EQ(reply("set mag_si_xy -0.0125"), "ok mag_si_xy -0.0125\n");
  EXPECT_EQ(params.fusion.mag_soft_iron_q14[1], -205);  // round(-0.0125 * 16384)
  EXPECT_EQ(reply("set soft_iron on"), "ok soft_iron 1\n");
  EXPECT_EQ(params.fusion.flags & SD_FUSION_FLAG_SOFT_IRON, SD_FUSION_FLAG_SOFT_IRON);
  EXPECT_EQ(reply("set backend both"), "ok backend both\n");
  EXPECT_EQ(params.fw.backend, SD_BACKEND_BOTH);
  EXPECT_EQ(reply("set autostart_s 0"), "ok autostart_s 0\n");
  EXPECT_EQ(reply("set baud 1000000"), "ok baud 1000000\n");
  EXPECT_EQ(reply("set\tsd_cs_pin   9"), "ok sd_cs_pin 9\n");
  EXPECT_EQ(reply("get max_duration_s"), "ok max_duration_s 0\n");  // default: no limit
  EXPECT_EQ(reply("set max_duration_s 3600"), "ok max_duration_s 3600\n");
  EXPECT_EQ(params.fw.max_duration_s, 3600);
  EXPECT_EQ(reply("set max_duration_s 65536"), "err max_duration_s out of range\n");  // 16-bit field
  EXPECT_EQ(params.fw.max_duration_s, 3600);
}

TEST_F(Cmd, InvalidValuesAreRejectedAndChangeNothing) {
  sd_params_t before = params;
  const char *bad[] = {"set alpha 1",
                       "set alpha -0.1",
                       "set alpha 0.123456",
                       "set alpha x",
                       "set rate_hz 300",
                       "set rate_hz 0",
                       "set rate_hz 70000",
                       "set gyro_range_dps 300",
                       "set accel_range_g 3",
                       "set taps 0",
                       "set taps 17",
                       "set kf_r 0",
                       "set kf_r -1",
                       "set kf_q 5000",
                       "set declination_deg 181",
                       "set declination_deg 1.2345",
                       "set backend tape",
                       "set stream 2",
                       "set sd_cs_pin 13",
                       "set baud 9600",
                       "set dlpf 7",
                       "set autostart_s 99999",
                       "set gyro_bias_x 40000",
                       "set mag_si_xx 2",
                       "set mag_gain 9",
                       "set nothing 1",
                       "set alpha",
                       "set alpha 0.9 0.8",
                       "set",
                       "get nothing",
                       "preset fast",
                       "calibrate",
                       "calibrate sun",
                       "frobnicate",
                       "save now",
                       "start 1"};
  for (const char *line : bad) {
    std::string r = reply(line);
    EXPECT_EQ(r.compare(0, 4, "err "), 0) << line << " -> " << r;
    EXPECT_EQ(std::count(r.begin(), r.end(), '\n'), 1) << line;
    EXPECT_TRUE(params_equal(params, before)) << line;
  }
  EXPECT_EQ(reply("set rate_hz 300"), "err rate_hz out of range\n");
  EXPECT_EQ(reply("set alpha abc"), "err alpha bad value\n");
}

TEST_F(Cmd, HardwareActionsAreReturnedToTheCaller) {
  EXPECT_EQ(run("status"), SD_CMD_STATUS);
  EXPECT_EQ(run("start"), SD_CMD_START);
  EXPECT_EQ(run("stop"), SD_CMD_STOP);
  EXPECT_EQ(run("save"), SD_CMD_SAVE);
  EXPECT_EQ(run("calibrate static"), SD_CMD_CAL_STATIC);
  EXPECT_EQ(run("calibrate mag"), SD_CMD_CAL_MAG);
  EXPECT_EQ(run("calibrate stop"), SD_CMD_CAL_STOP);
  EXPECT_TRUE(out.empty()) << "the caller writes the reply of an action";
  EXPECT_EQ(run("  "), SD_CMD_NONE);  // blank line: no reply
  EXPECT_TRUE(out.empty());
}

TEST_F(Cmd, TheCallersFinalLinesOfItsActions) {
  // docs/commands.md §2: "ok <command>" / "err <command>: <why>" (written by sd_cmd_reply)
  const std::pair<int, const char *> ok[] = {{SD_CMD_STATUS, "ok status\n"},
                                             {SD_CMD_START, "ok start\n"},
                                             {SD_CMD_STOP, "ok stop\n"},
                                             {SD_CMD_SAVE, "ok save\n"},
                                             {SD_CMD_CAL_STATIC, "ok calibrate static\n"},
                                             {SD_CMD_CAL_MAG, "ok calibrate mag\n"}};
  for (const auto &a : ok) {
    out.clear();
    sd_cmd_reply(&cmd, a.first, 0);
    EXPECT_EQ(out, a.second);
  }
  const std::pair<int, const char *> err[] = {{SD_CMD_START, "err start: mpu missing\n"},
                                              {SD_CMD_SAVE, "err save: mpu missing\n"},
                                              {SD_CMD_CAL_STATIC, "err calibrate: mpu missing\n"},
                                              {SD_CMD_CAL_STOP, "err calibrate: mpu missing\n"}};
  for (const auto &a : err) {
    out.clear();
    sd_cmd_reply(&cmd, a.first, "mpu missing");
    EXPECT_EQ(out, a.second);
  }
}

TEST_F(Cmd, WhileLoggingSettingsAreLocked) {
  cmd.logging = 1;
  sd_params_t before = params;
  EXPECT_EQ(reply("set alpha 0.9"), "err busy: stop logging first\n");
  EXPECT_EQ(reply("defaults").compare(0, 4, "err "), 0);
  EXPECT_EQ(reply("preset paper").compare(0, 4, "err "), 0);
  EXPECT_EQ(reply("save").compare(0, 4, "err "), 0);
  EXPECT_EQ(reply("calibrate static").compare(0, 4, "err "), 0);
  EXPECT_TRUE(params_equal(params, before));
  EXPECT_EQ(run("stop"), SD_CMD_STOP);
  EXPECT_EQ(run("status"), SD_CMD_STATUS);
  EXPECT_EQ(reply("get alpha"), "ok alpha 0.95000\n");
}

TEST_F(Cmd, PresetsAndDefaults) {
  reply("set alpha 0.5");
  reply("set gyro_bias_x 12");
  EXPECT_EQ(reply("preset paper"), "ok preset paper\n");
  EXPECT_EQ(params.fusion.cf_alpha_q16, 62259);
  EXPECT_EQ(params.fusion.gyro_bias_lsb[0], 12);  // calibration kept
  EXPECT_EQ(reply("preset recommended"), "ok preset recommended\n");
  EXPECT_EQ(sd_params_validate(&params), SD_PARAMS_OK);
  EXPECT_EQ(reply("get alpha"), "ok alpha 0.99800\n");  // the riser case (docs/tuning.md)
  EXPECT_EQ(reply("get kf_r"), "ok kf_r 1.000000\n");
  EXPECT_EQ(reply("get kf_q"), "ok kf_q 0.000300\n");
  EXPECT_EQ(params.fusion.gyro_bias_lsb[0], 12);
  EXPECT_EQ(reply("defaults"), "ok defaults (not saved)\n");
  EXPECT_EQ(params.fusion.gyro_bias_lsb[0], 0);
}

TEST_F(Cmd, GetAllListsEveryParameterThenOk) {
  std::string r = reply("get");
  EXPECT_NE(r.find("# rate_hz 250\n"), std::string::npos);
  EXPECT_NE(r.find("# baud 500000\n"), std::string::npos);
  EXPECT_EQ(r.substr(r.size() - 7), "ok get\n");
  // Every listed line can be fed back as a `set` and is accepted unchanged.
  size_t pos = 0;
  int n = 0;
  while ((pos = r.find("# ", pos)) != std::string::npos) {
    size_t end = r.find('\n', pos);
    std::string nv = r.substr(pos + 2, end - pos - 2);
    sd_params_t before = params;
    std::string sr = reply("set " + nv);
    EXPECT_EQ(sr, "ok " + nv + "\n");
    EXPECT_TRUE(params_equal(params, before)) << nv;
    pos = end;
    ++n;
  }
  EXPECT_GE(n, 30);
}

TEST_F(Cmd, HelpAndVersion) {
  std::string h = reply("help");
  EXPECT_NE(h.find("calibrate static|mag|stop"), std::string::npos);
  EXPECT_EQ(h.substr(h.size() - 8), "ok help\n");
  // every command and every parameter name (in `get` order) is listed on '#' lines
  for (const char *w : {"help", "status", "start", "stop", "version", "get [NAME]", "set NAME VALUE", "save",
                        "defaults", "preset paper|recommended"})
    EXPECT_NE(h.find(w), std::string::npos) << w;
  std::string names, all = reply("get");
  for (size_t pos = 0; (pos = all.find("# ", pos)) != std::string::npos; pos += 2)
    names += (names.empty() ? "" : " ") + all.substr(pos + 2, all.find(' ', pos + 2) - pos - 2);
  EXPECT_NE(h.find("# names: " + names + "\n"), std::string::npos) << h;
  for (size_t pos = 0; pos < h.size() - 8; pos = h.find('\n', pos) + 1) EXPECT_EQ(h.substr(pos, 2), "# ");
  EXPECT_EQ(reply("version"), "ok version fw-test log 1.2 params 2\n");
}

TEST_F(Cmd, EveryReplyTextOfTheDocs) {
  // docs/commands.md §2: the exact final lines
  EXPECT_EQ(reply("set alpha"), "err usage: set NAME VALUE\n");
  EXPECT_EQ(reply("get a b"), "err usage: get [NAME]\n");
  EXPECT_EQ(reply("preset fast"), "err usage: preset paper|recommended\n");
  EXPECT_EQ(reply("preset"), "err usage: preset paper|recommended\n");
  EXPECT_EQ(reply("calibrate"), "err usage: calibrate static|mag|stop\n");
  EXPECT_EQ(reply("calibrate static now"), "err usage: calibrate static|mag|stop\n");
  EXPECT_EQ(reply("save now"), "err no argument expected\n");
  EXPECT_EQ(reply("get a b c d e"), "err no argument expected\n");  // more than 4 words
  EXPECT_EQ(reply("frobnicate"), "err unknown command (try help)\n");
  EXPECT_EQ(reply("set nothing 1"), "err unknown parameter\n");
  EXPECT_EQ(reply("get nothing"), "err unknown parameter\n");
  EXPECT_EQ(reply("set backend tape"), "err backend bad value\n");
  EXPECT_EQ(reply("set kf_r 0"), "err kf_r out of range\n");  // R > 0 (sd_params_validate)
  EXPECT_EQ(reply("defaults"), "ok defaults (not saved)\n");
  cmd.logging = 1;
  EXPECT_EQ(reply("save"), "err busy: stop logging first\n");
  EXPECT_EQ(reply("calibrate stop"), "");  // allowed: ends a calibration
  EXPECT_EQ(run("calibrate stop"), SD_CMD_CAL_STOP);
  EXPECT_EQ(reply("help").substr(0, 2), "# ");  // read-only commands work
  EXPECT_EQ(reply("version"), "ok version fw-test log 1.2 params 2\n");
}

TEST_F(Cmd, ValuesThatWouldWrapTheFieldAreOutOfRange) {
  // 266 = 0x10A would store as 10 in a byte field, 65786 = 0x100FA as 250 in a 16-bit one
  sd_params_t before = params;
  for (const char *nv : {"sd_cs_pin 266", "taps 266", "dlpf 258", "mag_gain 256", "rate_hz 65786",
                         "autostart_s 65541", "stream 257", "baud -500000", "soft_iron 257"}) {
    std::string r = reply(std::string("set ") + nv);
    std::string name(nv, strchr(nv, ' '));
    EXPECT_EQ(r, "err " + name + " out of range\n") << nv;
    EXPECT_TRUE(params_equal(params, before)) << nv;
  }
}

TEST_F(Cmd, GetPrintsEveryKindInItsUnits) {
  reply("set mag_si_zz -1.9999");
  reply("set soft_iron 1");
  reply("set stream on");
  reply("set backend serial");
  reply("set accel_range_g 16");
  reply("set declination_deg 179.99");
  reply("set accel_offset_z -32768");
  reply("set kf_q_bias 1");
  EXPECT_EQ(reply("get mag_si_zz"), "ok mag_si_zz -1.9999\n");
  EXPECT_EQ(params.fusion.mag_soft_iron_q14[8], -32766);       // round(-1.9999 * 16384)
  EXPECT_EQ(reply("get mag_si_xx"), "ok mag_si_xx 1.0000\n");  // identity
  EXPECT_EQ(reply("get soft_iron"), "ok soft_iron 1\n");
  EXPECT_EQ(reply("set soft_iron off"), "ok soft_iron 0\n");
  EXPECT_EQ(params.fusion.flags & SD_FUSION_FLAG_SOFT_IRON, 0);
  EXPECT_EQ(reply("get stream"), "ok stream 1\n");
  EXPECT_EQ(reply("get backend"), "ok backend serial\n");
  EXPECT_EQ(reply("get accel_range_g"), "ok accel_range_g 16\n");
  EXPECT_EQ(params.fusion.accel_range, SD_ACCEL_16G);
  EXPECT_EQ(reply("get declination_deg"), "ok declination_deg 179.989\n");  // 0.0055 deg steps
  EXPECT_EQ(reply("get accel_offset_z"), "ok accel_offset_z -32768\n");
  EXPECT_EQ(reply("get kf_q_bias"), "ok kf_q_bias 1.000000\n");
  EXPECT_EQ(reply("get sd_cs_pin"), "ok sd_cs_pin 10\n");
  EXPECT_EQ(reply("get dlpf"), "ok dlpf 2\n");
  EXPECT_EQ(reply("get autostart_s"), "ok autostart_s 5\n");
  EXPECT_EQ(reply("set rate_hz +0500"), "ok rate_hz 500\n");
  EXPECT_EQ(reply("set gyro_range_dps 1000."), "ok gyro_range_dps 1000\n");
}

TEST(CmdWrite, NumberFormats) {
  std::string out;
  sd_cmd_t c;
  sd_cmd_init(&c, nullptr, put, &out, nullptr);
  sd_cmd_write_u32(&c, 4294967295u);
  out += '|';
  sd_cmd_write_u32(&c, 0);
  out += '|';
  sd_cmd_write_i32(&c, INT32_MIN);
  out += '|';
  sd_cmd_write_i32(&c, -7);
  out += '|';
  sd_cmd_write_fixed(&c, -5, 3);
  out += '|';
  sd_cmd_write_fixed(&c, 123456, 2);
  out += '|';
  sd_cmd_write_fixed(&c, 0, 4);
  out += '|';
  sd_cmd_write_fixed(&c, 95000, 5);
  out += '|';
  sd_cmd_write_fixed(&c, INT32_MAX, 9);
  out += '|';
  sd_cmd_write(&c, "ram");
  EXPECT_EQ(out, "4294967295|0|-2147483648|-7|-0.005|1234.56|0.0000|0.95000|2.147483647|ram");
}

TEST_F(Cmd, LineBufferIsBoundedAndResyncsOnNewline) {
  out.clear();
  for (int i = 0; i < 500; ++i) EXPECT_EQ(sd_cmd_feed(&cmd, 'x'), SD_CMD_NONE);
  EXPECT_EQ(sd_cmd_feed(&cmd, '\n'), SD_CMD_DONE);
  EXPECT_EQ(out, "err line too long\n");
  EXPECT_EQ(reply("get taps"), "ok taps 10\n");  // next line is fine
  std::string exact(SD_CMD_LINE_MAX, ' ');
  exact.replace(0, 8, "get taps");
  EXPECT_EQ(reply(exact), "ok taps 10\n");  // exactly the limit is accepted
  out.clear();
  const char bin[] = {'g', 'e', 't', (char)0x01, 'x', '\r'};
  for (char c : bin) sd_cmd_feed(&cmd, (uint8_t)c);
  EXPECT_EQ(out, "err bad character\n");
  out.clear();
  for (char c : std::string("get taps\r\n")) sd_cmd_feed(&cmd, (uint8_t)c);  // CRLF: one reply
  EXPECT_EQ(out, "ok taps 10\n");
}

TEST_F(Cmd, FuzzRandomBytesNeverCorruptSettings) {
  std::mt19937 rng(20240607);
  const char *words[] = {
      "set ", "get ",  "alpha ", "rate_hz ",         "0.5",          "-3", "250",      "\n",   "\r",
      " ",    "taps ", "1",      "declination_deg ", "999999999999", ".",  "backend ", "both", "save"};
  int actions = 0;
  for (int n = 0; n < 200000; ++n) {
    uint8_t b;
    if (rng() % 4 == 0) {
      const char *w = words[rng() % (sizeof words / sizeof *words)];
      for (; *w; ++w) actions += sd_cmd_feed(&cmd, (uint8_t)*w) > SD_CMD_DONE;
      continue;
    }
    b = (uint8_t)rng();
    actions += sd_cmd_feed(&cmd, b) > SD_CMD_DONE;
    ASSERT_LE(cmd.len, SD_CMD_LINE_MAX);
    ASSERT_EQ(sd_params_validate(&params), SD_PARAMS_OK) << "after byte " << n;
    if (out.size() > 100000) out.clear();
  }
  EXPECT_GT(actions, 0);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
