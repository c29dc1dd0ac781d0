// console: see console.h. Replies and parameters: docs/commands.md.
#include "console.h"
#include <avr/pgmspace.h>
#include <string.h>

#include "acquisition.h"
#include "board.h"
#include "clock.h"
#include "i2c_bus.h"
#include "logger.h"
#include "sd_calib.h"
#include "sd_cmd.h"
#include "settings.h"
#include "storage.h"
#include "sysinfo.h"
#include "uart.h"

#define SD_STATIC_CAL_S  60  // paper §3.1: 60 s at rest
#define SD_MAG_CAL_MAX_S 180

static sd_cmd_t g_cmd;
static uint32_t g_autostart_us;
static uint8_t g_autostart_pending;
static uint32_t g_cal_start_us;

// ---------------------------------------------------------------- small helpers
static void say_P(const char *s) { uart::print_P(s); }
#define SAY(s) say_P(PSTR(s))

static void cmd_put(void *, char c) { uart::put(c); }
static void say_u32(uint32_t v) { sd_cmd_write_u32(&g_cmd, v); }

// " name value"; kv_next takes the next name of a NUL-separated list (status_report)
static const char *g_kv_name;
static void kv_next(uint32_t v) {
  uart::put(' ');
  g_kv_name = uart::print_P(g_kv_name);
  uart::put(' ');
  say_u32(v);
}
static void kv(const char *name_P, uint32_t v) {
  g_kv_name = name_P;
  kv_next(v);
}
#define KV(name, v) kv(PSTR(name), (v))

static const char k_mpu_missing[] PROGMEM = "mpu missing";  // shared reply tail
static const char k_autostart[] PROGMEM = "# autostart";
static const char k_reset_cause[] PROGMEM = "reset_cause";

void console::begin() {
  sd_cmd_init(&g_cmd, &settings::params, cmd_put, 0, sysinfo::kFirmwareVersion);  // also the number printer
  uart::begin(settings::params.fw.serial_baud);
}

void console::banner() {
  SAY("# strapdown ");
  uart::print_P(sysinfo::kFirmwareVersion);
  kv(k_reset_cause, sysinfo::reset_cause());
  uart::println();
  if (settings::load_status != SD_PARAMS_OK) {
    // sd_params_status_t: 1 blank, 2 bad magic, 3 other version, 4 bad CRC, 5 invalid
    SAY("# warning eeprom");
    KV("status", settings::load_status);
    SAY(", defaults\n");
  }
}

// "# sensors mpu 0x68 mag 1 baro 1": WHO_AM_I (0 = missing; 0x70/0x72/0x98 = clone),
// sd_mag_kind_t (0 none, 1 HMC5883L, 2 QMC5883L), BMP180 present.
void console::report_sensors() {
  const acq::sensors_t &s = acq::sensors;
  SAY("# sensors mpu 0x");
  uart::print_hex8(s.whoami);
  KV("mag", s.mag_h.present ? s.mag_kind : 0);
  KV("baro", s.baro_h.present);
  uart::println();
}

// `status` lines (docs/commands.md, docs/firmware.md): the names in the order printed
static const char k_status_names[] PROGMEM =
    "logging\0run\0rate_hz\0samples\0blocks\0lost\0overflows\0"
#if SD_BACKEND_SDFAT
    "sd_status\0sd_blocks\0"
#endif
    "i2c_errors\0i2c_recoveries\0ram_free\0ram_untouched\0load_permille";
static void status_report() {
  console::report_sensors();
  g_kv_name = k_status_names;
  SAY("#");
  kv_next(logger::st.logging);
  kv_next(logger::st.run_number);
  kv_next(acq::sensors.mpu_cfg.rate_hz);
  kv_next(acq::st.samples);
  kv_next(logger::st.blocks_out);
  kv_next(acq::fifo.lost_samples);
  kv_next(acq::fifo.overflows);
  uart::println();
  SAY("#");
#if SD_BACKEND_SDFAT
  kv_next(storage::status());  // storage::ST_* bits
  kv_next(storage::sd_blocks_written());
#endif
  kv_next(i2c::stats.errors);
  kv_next(i2c::stats.recoveries);
  uart::println();
  SAY("#");
  kv_next(sysinfo::stack_free_now());
  kv_next(sysinfo::stack_untouched());
  kv_next(sysinfo::load.permille);
  kv(k_reset_cause, sysinfo::reset_cause());
  uart::println();
}

// ---------------------------------------------------------------- calibration
static void cal_begin(uint8_t kind) {
  if (!acq::st.acquiring && !acq::start()) {
    sd_cmd_reply(&g_cmd, SD_CMD_CAL_STATIC, k_mpu_missing);  // "err calibrate: ..."
    return;
  }
  acq::cal_sums_t &c = acq::cal;
  c.kind = kind;
  c.n = 0;
  g_cal_start_us = clock::micros();
  memset(c.sum, 0, sizeof(c.sum));
  for (uint8_t i = 0; i < 3; i++) {
    c.mag_min[i] = 32767;
    c.mag_max[i] = -32768;
  }
  if (kind == acq::CAL_STATIC)
    SAY("# keep still 60 s\n");
  else
    SAY("# rotate 360 deg about each axis, then calibrate stop\n");
}

// Ends a calibration and applies it to the RAM parameters (`save` stores them).
// opaque(&x): the address hidden from the optimiser. Link-time constant propagation
// otherwise specialises the core's 3-axis loops inlined here on the sums and settings and
// unrolls them into 4-byte absolute loads and stores (measured: -62 B in the qf image,
// -66 B in the SD image; the serial image, with 5 KB to spare, grows 160 B).
template <typename T>
static T *opaque(T *p) {
  __asm__("" : "+r"(p));
  return p;
}
static void cal_end(bool abort) {
  acq::cal_sums_t &c = *opaque(&acq::cal);
  const uint8_t kind = c.kind;
  c.kind = acq::CAL_NONE;
  if (!logger::st.logging) acq::stop();
  if (abort || c.n == 0) {
    sd_cmd_reply(&g_cmd, SD_CMD_CAL_STATIC, PSTR("aborted"));
    return;
  }
  sd_fusion_settings_t &s = *opaque(&settings::params.fusion);
  if (kind == acq::CAL_STATIC)
    sd_calib_static(c.sum, c.n, sd_accel_lsb_per_g(s.accel_range), s.gyro_bias_lsb, s.accel_offset_lsb);
  else
    sd_hard_iron_from_minmax(c.mag_min, c.mag_max, s.mag_hard_iron_lsb);  // eq. 10
  // applied from the next run start on (a run keeps the settings its header records)
  SAY("# samples ");
  say_u32(c.n);
  uart::println();
  static_assert(SD_CMD_CAL_MAG - SD_CMD_CAL_STATIC == acq::CAL_MAG - acq::CAL_STATIC, "kinds in step");
  sd_cmd_reply(&g_cmd, SD_CMD_CAL_STATIC + (kind - acq::CAL_STATIC), 0);  // "ok calibrate static|mag"
}

// ---------------------------------------------------------------- commands
static bool start_run() {
  const bool ok = logger::start();
  g_cmd.logging = logger::st.logging;
  return ok;
}

static void stop_run() {
  logger::stop();
  g_cmd.logging = 0;
}

void console::poll_commands() {
  int c;
  uint8_t budget = 32;  // bounded work per loop pass (one ring)
  while (budget-- && (c = uart::read()) >= 0) {
    int act = SD_CMD_NONE;
    // a byte received while autostart counts down: the host wants the board (docs/commands.md)
    if (g_autostart_pending) {
      g_autostart_pending = 0;
      say_P(k_autostart);
      SAY(" cancelled\n");
    }
    if (c == uart::RX_LINE_DAMAGED) {  // RX overrun: never act on that line
      g_cmd.len = 0;
      g_cmd.state = 0;
      SAY("err input overrun\n");
    } else {
      act = sd_cmd_feed(&g_cmd, (uint8_t)c);
    }
    const char *why = 0;  // a failed action's reason ("err start: mpu missing")
    switch (act) {
      case SD_CMD_STATUS: status_report(); break;
      case SD_CMD_START:
        if (!start_run()) why = k_mpu_missing;
        break;
      case SD_CMD_STOP: stop_run(); break;
      case SD_CMD_SAVE:
        logger::wait_idle();  // the EEPROM image is staged in the block buffer
        if (!settings::save(logger::block)) why = PSTR("invalid");
        break;
      case SD_CMD_CAL_STATIC: cal_begin(acq::CAL_STATIC); continue;  // cal_end replies
      case SD_CMD_CAL_MAG: cal_begin(acq::CAL_MAG); continue;
      case SD_CMD_CAL_STOP:
        if (acq::cal.kind) {
          cal_end(false);
          continue;
        }
        why = PSTR("idle");
        break;
      default: continue;  // no action (a reply of sd_cmd's own, or none)
    }
    sd_cmd_reply(&g_cmd, act, why);
  }
}

// ---------------------------------------------------------------- timers
void console::autostart_arm() {
  g_autostart_pending = settings::params.fw.autostart_s != 0;
  g_autostart_us = clock::micros() + (uint32_t)settings::params.fw.autostart_s * 1000000UL;
}

// The stop button (board.h, D9 to GND): held down for SD_BUTTON_DEBOUNCE_TICKS without a
// single released reading (the loop samples it at least every 16.4 ms) ends the run.
#define SD_BUTTON_DEBOUNCE_TICKS 13  // x 4.1 ms (clock::micros() >> 12) = 53 ms
static uint8_t g_button_up;          // clock tick of the last released reading

void console::poll_timers(uint32_t now) {
  const uint8_t tick = (uint8_t)((uint16_t)(now >> 8) >> 4);
  if (BUTTON_UP()) g_button_up = tick;
  if (logger::st.logging) {
    const char *why = 0;
    if ((uint8_t)(tick - g_button_up) >= SD_BUTTON_DEBOUNCE_TICKS)
      why = PSTR("button");
    else if (logger::st.end_index && acq::fifo.next_index >= logger::st.end_index)
      why = PSTR("max_duration_s");
    if (why) {
      stop_run();  // END block, file closed (truncated)
      SAY("# stop ");
      say_P(why);
      uart::println();
    }
  }
  const uint8_t kind = acq::cal.kind;
  if (kind) {
    const uint32_t el = clock::micros() - g_cal_start_us;  // now may predate a start in this pass
    if (kind == acq::CAL_STATIC && el >= SD_STATIC_CAL_S * 1000000UL)
      cal_end(false);
    else if (kind == acq::CAL_MAG && el >= SD_MAG_CAL_MAX_S * 1000000UL)
      cal_end(false);
  }
  if (g_autostart_pending && sd_acq_due(now, g_autostart_us)) {
    g_autostart_pending = 0;
    if (!logger::st.logging) {
      const bool ok = start_run();
      say_P(k_autostart);
      if (!ok) {
        SAY(": ");
        say_P(k_mpu_missing);
      }
      uart::println();
    }
  }
}
