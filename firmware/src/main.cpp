// Strapdown firmware: GY-87 on an Arduino UNO -> 512-byte log blocks on serial (and SD).
// docs/firmware.md describes the loop; docs/architecture.md the pins and formats.
//
// Pacing is the MPU-6050 sample clock only: the data-ready edges on D2 are counted, the
// samples are read from the MPU's FIFO. While a block is being written the FIFO keeps
// filling (85 samples = 340 ms at 250 Hz), so one block buffer is enough.
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <string.h>

#include "bmp180.h"
#include "board.h"
#include "clock.h"
#include "i2c_bus.h"
#include "mag.h"
#include "mpu6050.h"
#include "sd_acq.h"
#include "sd_calib.h"
#include "sd_cmd.h"
#include "sd_fusion.h"
#include "sd_log.h"
#include "sd_params.h"
#include "storage.h"
#include "sysinfo.h"
#include "uart.h"

// EEPROM: parameter image at SD_PARAMS_EEPROM_ADDR (sd_params), boot counter at the end.
#define SD_EEPROM_BOOT_COUNT_ADDR 1020
#define SD_BARO_OSS 3                       // BMP180 ultra high resolution (datasheet Table 3)
#define SD_TEMP_RATE_HZ 10                  // MPU TEMP_OUT read rate (not in the FIFO)
#define SD_STATIC_CAL_S 60                  // paper §3.1: 60 s at rest
#define SD_MAG_CAL_MAX_S 180
#define SD_STACK_LOW_BYTES 64

// ---------------------------------------------------------------- state
static uint8_t g_block[SD_LOG_BLOCK_SIZE];  // the one block buffer, built in place
static sd_params_t g_params;
static sd_fusion_t g_fusion;
static sd_cmd_t g_cmd;
static sd_acq_t g_acq;

static volatile uint32_t g_drdy_count;      // data-ready edges since the FIFO start
static volatile uint32_t g_drdy_us;         // clock::micros() of the latest edge

enum { CAL_NONE = 0, CAL_STATIC = 1, CAL_MAG = 2 };

struct sensors_t {
  uint8_t whoami;
  uint8_t mag_kind;
  uint8_t mag_id[3];
  uint8_t baro_present;
  uint8_t baro_chip_id;
  sd_bmp180_calib_t baro_calib;
  mpu::applied_t mpu_cfg;
  sd_acq_health_t mpu_h, mag_h, baro_h;
};
static sensors_t g_s;

struct run_t {
  uint8_t acquiring;         // MPU FIFO running (logging or calibrating)
  uint8_t logging;           // blocks go to storage
  uint8_t cal;               // CAL_*
  uint8_t int_ok;            // data-ready edges seen
  uint8_t mag_due;
  uint8_t temp_due;
  uint8_t slow_ticks;        // samples since the slow sensors were last read; 0xFF: none yet
  uint8_t slow_now;          // the next record gets the slow readings just taken
  uint16_t slow_flags;       // their record flags
  uint8_t blk_open;          // g_block holds a begun data block
  uint8_t blk_status;        // SD_BLK_* collected while the current block fills
  uint16_t period_us;
  uint32_t run_number;
  uint32_t seq;
  uint32_t last_fifo_poll_us;
  uint32_t last_sample_us;   // time of the newest sample taken (MPU outage accounting)
  uint32_t last_drdy_seen;
  uint32_t last_mag_us;
  uint32_t mag_spacing_us;   // minimum time between magnetometer reads
  uint32_t blocks_out;
  uint32_t samples;
  uint32_t cal_start_us;
  uint32_t cal_n;
  int32_t cal_sum[6];
  int16_t mag_min[3], mag_max[3];
  sd_acq_divider_t mag_div, temp_div;
  sd_acq_baro_t baro;
  sd_log_record_t rec;       // held values (mag, baro, temp) + the record being built
  int32_t baro_ut;
  uint16_t stack_min;
  uint32_t busy_us, busy_window_start_us;
  uint16_t load_permille;
};
static run_t g_r;
static uint32_t g_boot_count;
static const char kFirmwareVersion[] PROGMEM = SD_FIRMWARE_VERSION;   // flash (sd_cmd `version` too)
static uint8_t g_params_status;

// ---------------------------------------------------------------- small helpers
static void say_P(const char *s) { uart::print_P(s); }
#define SAY(s) say_P(PSTR(s))

static void cmd_put(void *, char c) { uart::put(c); }
static void say_u32(uint32_t v) { sd_cmd_write_u32(&g_cmd, v); }

// Samples are read and processed kAcqBatch at a time: one FIFO count read, one loop pass
// and one wake-up per batch instead of per sample (docs/firmware.md "Acquisition"). At 250 Hz
// that is 12 ms of latency, nothing compared with the FIFO's 340 ms; the records keep their
// own sample indices and times. 3, not more: the slow sensors are read once per batch,
// with its newest sample, and 83 batches a second still take every 75 Hz HMC5883L reading.
static const uint8_t kAcqBatch = 3;
static volatile uint8_t g_drdy_batch_left = kAcqBatch;

ISR(INT0_vect) {
  ISR_BUSY_ENTER();
  g_drdy_us = clock::micros_in_isr();            // inline: the handler saves few registers
  g_drdy_count++;
  if (--g_drdy_batch_left == 0) {                // every kAcqBatch-th edge wakes the loop
    g_drdy_batch_left = kAcqBatch;
    WAKE_SET();
  }
}

static uint32_t drdy_snapshot(uint32_t *t_us) {
  uint8_t sreg = SREG;
  cli();
  const uint32_t n = g_drdy_count;
  if (t_us) *t_us = g_drdy_us;
  SREG = sreg;
  return n;
}

// ---------------------------------------------------------------- sensors
static void mag_setup(uint32_t now_us) {
  g_s.mag_kind = mag::detect_and_configure(g_params.fusion.mag_gain, g_s.mag_id);
  sd_acq_health_init(&g_s.mag_h, g_s.mag_kind != SD_MAG_NONE, now_us);
}

static void baro_setup(uint32_t now_us) {
  g_s.baro_present = bmp180::detect(&g_s.baro_chip_id, &g_s.baro_calib) ? 1 : 0;
  sd_acq_health_init(&g_s.baro_h, g_s.baro_present, now_us);
  sd_acq_baro_init(&g_r.baro, SD_BARO_OSS, now_us);
}

// "# sensors mpu 0x68 mag 1 baro 1": WHO_AM_I (0 = missing; 0x70/0x72/0x98 = clone),
// sd_mag_kind_t (0 none, 1 HMC5883L, 2 QMC5883L), BMP180 present.
static void kv(const char *name_P, uint32_t v) {
  uart::put(' ');
  say_P(name_P);
  uart::put(' ');
  say_u32(v);
}
#define KV(name, v) kv(PSTR(name), (v))

static void report_sensors() {
  SAY("# sensors mpu 0x");
  uart::print_hex8(g_s.whoami);
  KV("mag", g_s.mag_h.present ? g_s.mag_kind : 0);
  KV("baro", g_s.baro_h.present);
  uart::println();
}

static const char k_mpu[] PROGMEM = "mpu";
static const char k_mpu_missing[] PROGMEM = " mpu missing\n";   // shared reply tail
static const char k_reset_cause[] PROGMEM = "reset_cause";
static const char k_mag[] PROGMEM = "mag";
static const char k_baro[] PROGMEM = "baro";

// "# mpu lost" / "# mpu back": a sensor disappeared or was picked up again.
static void sensor_event(const char *name_P, bool back) {
  SAY("# ");
  say_P(name_P);
  if (back) SAY(" back\n");
  else SAY(" lost\n");
}

static bool mpu_setup() {
  g_s.whoami = mpu::identify();
  if (!g_s.whoami) return false;
  mpu::config_t c;
  c.rate_hz = g_params.fusion.sample_rate_hz;
  c.gyro_range = g_params.fusion.gyro_range;
  c.accel_range = g_params.fusion.accel_range;
  c.dlpf_cfg = g_params.fw.dlpf_cfg;
  return mpu::configure(c, &g_s.mpu_cfg);
}

static void sensors_setup() {
  const uint32_t now = clock::micros();
  const bool mpu_ok = mpu_setup();
  sd_acq_health_init(&g_s.mpu_h, mpu_ok, now);
  if (!mpu_ok) g_s.whoami = 0;
  mag_setup(now);     // the bypass is on only after the MPU is configured
  baro_setup(now);
}

// ---------------------------------------------------------------- LED (D7)
// logging: 50 ms flash every 1 s; SD error: 5 Hz blink; sensor error: 2 flashes per second;
// idle: steady on.
static void led_update() {
  const uint8_t phase = (uint8_t)((clock::micros() >> 16) & 15u);   // 16 steps of 65.5 ms
  bool on = true;                                                   // idle: steady on
  if ((g_params.fw.backend & SD_BACKEND_SD) &&
      (storage::status() & (storage::ST_SD_ERROR | storage::ST_SD_FULL | storage::ST_SD_ABSENT)))
    on = (phase & 2u) != 0;                                         // SD error: ~4 Hz blink
  else if (!g_s.mpu_h.present || !g_s.mag_h.present || !g_s.baro_h.present)
    on = phase == 0 || phase == 3;                                  // sensor error: 2 flashes / s
  else if (g_r.logging)
    on = phase == 0;                                                // logging: 65 ms flash / s
  if (on) LED_ON();
  else LED_OFF();
}

// ---------------------------------------------------------------- blocks
static void storage_wait() {
  while (!storage::ready()) storage::poll();
}

static uint16_t block_status_now() {
  uint16_t st = g_r.blk_status;
  if (!g_s.mpu_h.present) st |= SD_BLK_MPU_MISSING;
  if (!g_s.mag_h.present) st |= SD_BLK_MAG_MISSING;
  if (!g_s.baro_h.present) st |= SD_BLK_BARO_MISSING;
  if (storage::status() & (storage::ST_SD_ERROR | storage::ST_SD_FULL)) st |= SD_BLK_STORAGE_ERROR;
  if (g_r.cal) st |= SD_BLK_CALIBRATING;
  if (g_r.stack_min < SD_STACK_LOW_BYTES) st |= SD_BLK_LOW_STACK;
  return st;
}

// Finishes the block being built and hands it to storage (caller checked storage::ready()).
static void block_flush(uint8_t type) {
  STOR_ON();                                   // storage stage: CRC + hand-over
  const uint16_t st = block_status_now();
  FUSE_ON();
  sd_log_block_finish(g_block, type, st, g_acq.lost_samples, g_acq.overflows);
  FUSE_OFF();
  storage::submit(g_block);
  STOR_OFF();
  g_r.seq++;
  g_r.blocks_out++;
  g_r.blk_status = 0;
  g_r.blk_open = 0;
  if ((g_r.blocks_out & 31u) == 0) {
    const uint16_t u = sysinfo::stack_untouched();
    if (u < g_r.stack_min) g_r.stack_min = u;
  }
}

static void header_send() {
  sd_log_header_info_t h;                      // every field is set below
  strncpy_P(h.firmware_version, kFirmwareVersion, SD_LOG_FW_VERSION_LEN);
  h.run_number = g_r.run_number;
  h.reset_cause = sysinfo::reset_cause();
  h.storage_backend = storage::active_backends();
  h.start_mcu_time_us = clock::micros();
  h.start_uptime_ms = h.start_mcu_time_us / 1000u;
  h.sample_rate_hz = g_s.mpu_cfg.rate_hz;
  h.smplrt_div = g_s.mpu_cfg.smplrt_div;
  h.dlpf_cfg = g_s.mpu_cfg.dlpf_cfg;
  // scale factors from sd_calib (the ones the fusion uses; datasheet values there)
  h.gyro_lsb_per_kdps = (uint32_t)sd_gyro_lsb_per_dps_x10(g_params.fusion.gyro_range) * 100u;
  h.accel_lsb_per_g = sd_accel_lsb_per_g(g_params.fusion.accel_range);
  h.mag_lsb_per_gauss = sd_mag_lsb_per_gauss(g_s.mag_kind, g_params.fusion.mag_gain);
  h.temp_lsb_per_c100 = 34000;   // register map §4.18: 340 LSB/degC, 36.53 degC offset
  h.temp_offset_c100 = 3653;
  h.mpu_whoami = g_s.whoami;
  memcpy(h.mag_id, g_s.mag_id, 3);
  h.baro_present = g_s.baro_h.present;
  h.baro_chip_id = g_s.baro_chip_id;
  h.baro_oss = SD_BARO_OSS;
  // AC1..MD: sd_bmp180_calib_t is the 11 words in register order (sd_acq.h)
  memcpy(h.bmp180_calib, &g_s.baro_calib, sizeof(h.bmp180_calib));
  h.settings = &g_fusion.settings;
  sd_log_build_header(g_block, &h);
  STOR_ON();
  storage::submit(g_block);
  STOR_OFF();
  g_r.blocks_out++;
}

// ---------------------------------------------------------------- acquisition
static void mpu_failed(uint32_t now_us);

// (Re)configures the MPU from the parameters, initialises the fusion and starts the FIFO;
// sample index 0 is the first sample after this FIFO reset.
static bool acq_start() {
  if (!g_s.mpu_h.present) return false;
  if (!mpu_setup()) {
    mpu_failed(clock::micros());
    return false;
  }
  // The settings of the run, staged in the (idle) block buffer: sd_fusion_init must not be
  // given its own f->settings (it clears the state first), and a copy on the stack would
  // cost 96 bytes of it.
  sd_fusion_settings_t *run = reinterpret_cast<sd_fusion_settings_t *>(g_block);
  *run = g_params.fusion;
  run->mag_kind = g_s.mag_kind;                // the detected part decides the mag scale
  run->sample_rate_hz = g_s.mpu_cfg.rate_hz;
  sd_fusion_init(&g_fusion, run);
  sd_acq_init(&g_acq);
  g_r.period_us = (uint16_t)(1000000UL / g_s.mpu_cfg.rate_hz);
  sd_acq_divider_init(&g_r.mag_div, mag::poll_hz(g_s.mag_kind), g_s.mpu_cfg.rate_hz);
  g_r.mag_spacing_us = mag::min_spacing_us(g_s.mag_kind);
  sd_acq_divider_init(&g_r.temp_div, SD_TEMP_RATE_HZ, g_s.mpu_cfg.rate_hz);
  g_r.mag_due = 1;
  g_r.temp_due = 1;
  g_r.slow_ticks = 0xFF;                       // the run's first record gets a reading too
  g_r.slow_now = 0;
  g_r.blk_status = 0;
  g_r.samples = 0;
  EIMSK &= (uint8_t)~(1u << INT0);
  const bool ok = mpu::fifo_start();
  cli();
  g_drdy_count = 0;
  sei();
  EIFR = (uint8_t)(1u << INTF0);
  EIMSK |= (uint8_t)(1u << INT0);            // INT0 rising edge (EICRA set in setup)
  g_r.last_fifo_poll_us = clock::micros();
  g_r.last_sample_us = g_r.last_fifo_poll_us;   // "index -1" = the FIFO start (sd_acq_outage)
  g_r.last_drdy_seen = 0;
  g_r.int_ok = 1;
  g_r.acquiring = ok ? 1 : 0;
  return ok;
}

static void acq_stop() {
  EIMSK &= (uint8_t)~(1u << INT0);
  mpu::fifo_stop();
  g_r.acquiring = 0;
}

static void cal_feed(const sd_log_record_t &r) {
  if (g_r.cal == CAL_STATIC) {
    const int16_t *v = r.raw.accel_lsb;          // accel[3] then gyro[3] (sd_raw_sample_t)
    for (uint8_t i = 0; i < 6; i++) g_r.cal_sum[i] += v[i];
    g_r.cal_n++;
  } else if (g_r.cal == CAL_MAG && r.raw.mag_fresh) {
    for (uint8_t i = 0; i < 3; i++) {
      const int16_t m = r.raw.mag_lsb[i];
      if (m < g_r.mag_min[i]) g_r.mag_min[i] = m;
      if (m > g_r.mag_max[i]) g_r.mag_max[i] = m;
    }
    g_r.cal_n++;
  }
}

// Reads the slow sensors that became due over the last `ticks` samples into the held
// fields of r (once per batch, with its newest sample: their readings are taken now, so
// they belong to the newest record); returns the flags of these readings.
static uint16_t slow_sensors(sd_log_record_t &r, uint32_t now_us, uint8_t ticks) {
  uint16_t f = 0;
  r.raw.mag_fresh = 0;
  for (; ticks; ticks--) {                     // dividers on the sample clock
    if (sd_acq_divider_tick(&g_r.mag_div)) g_r.mag_due = 1;
    if (sd_acq_divider_tick(&g_r.temp_div)) g_r.temp_due = 1;
  }
  // magnetometer: due on its rate on the sample clock; the HMC needs its conversion time
  // between trigger and read (a FIFO backlog is processed faster than real time)
  if (g_s.mag_h.present && g_r.mag_due && (uint32_t)(now_us - g_r.last_mag_us) >= g_r.mag_spacing_us) {
    uint8_t ovf = 0;
    const mag::result_t res = mag::read(g_s.mag_kind, r.raw.mag_lsb, &ovf);
    if (res == mag::READ_OK) {
      r.raw.mag_fresh = 1;
      if (ovf) f |= SD_REC_MAG_OVERFLOW;
      g_r.mag_due = 0;
      g_r.last_mag_us = now_us;
    }
    if (res != mag::READ_NOT_READY && sd_acq_health_result(&g_s.mag_h, res == mag::READ_OK, now_us))
      sensor_event(k_mag, false);
  }
  // MPU temperature at SD_TEMP_RATE_HZ (held between reads)
  if (g_r.temp_due) {
    mpu::read_temp(&r.temp_lsb);
    g_r.temp_due = 0;
  }
  // barometer: one non-blocking step of the conversion sequence
  const sd_acq_baro_action_t a = g_s.baro_h.present ? sd_acq_baro_poll(&g_r.baro, now_us) : SD_ACQ_BARO_NONE;
  if (a != SD_ACQ_BARO_NONE) {
    bool ok;
    if (a == SD_ACQ_BARO_START_T) {
      ok = bmp180::start_temperature();
    } else if (a == SD_ACQ_BARO_READ_T) {
      ok = bmp180::read_ut(&g_r.baro_ut) && bmp180::start_pressure(SD_BARO_OSS);
    } else {
      int32_t up;
      ok = bmp180::read_up(SD_BARO_OSS, &up) && bmp180::start_temperature();
      if (ok) {
        // raw UP / UT into the record (log format minor 1): the host compensates them with
        // the header's calibration words (datasheet §3.5, sd_bmp180_compensate)
        r.baro_pa = up;
        r.baro_temp_c10 = (int16_t)(uint16_t)g_r.baro_ut;
        f |= SD_REC_BARO_FRESH;
        g_s.baro_present = 2;  // 2: at least one valid reading
      }
    }
    sd_acq_baro_done(&g_r.baro, ok, now_us);
    if (sd_acq_health_result(&g_s.baro_h, ok, now_us)) sensor_event(k_baro, false);
  }
  return f;
}

// Sensor state flags of every record (as of its processing).
static uint16_t slow_state_flags() {
  uint16_t f = 0;
  if (!g_s.mag_h.present) f |= SD_REC_MAG_ERROR;
  if (g_s.baro_present == 2) f |= SD_REC_BARO_VALID;
  if (!g_s.baro_h.present) f |= SD_REC_BARO_ERROR;
  return f;
}

// The slow sensors' readings of a batch go to its newest record (acquire reads them just
// before that record: slow_now); every other record holds the previous values.
static void process_packet(const uint8_t *pkt, uint32_t index, uint32_t t_us, uint8_t after_gap) {
  sd_log_record_t &r = g_r.rec;
  mpu::unpack(pkt, r.raw.accel_lsb, r.raw.gyro_lsb);
  uint16_t f = 0;
  if (g_r.slow_now) f = g_r.slow_flags;
  else r.raw.mag_fresh = 0;
  g_r.slow_now = 0;
  f |= slow_state_flags() | sd_log_sample_flags(&r.raw, g_s.mag_kind);
  if (r.raw.mag_fresh) f |= SD_REC_MAG_FRESH;
  if (after_gap) f |= SD_REC_AFTER_GAP;
  if (g_r.cal) f |= SD_REC_CALIBRATING;
  r.flags = f;
  ACQ_OFF();                                   // D3 marks sensor reads only (caller re-raises)
  FUSE_ON();
  sd_fusion_step(&g_fusion, &r.raw, &r.fused);
  FUSE_OFF();
  if (g_r.cal) cal_feed(r);
  g_r.samples++;
  if (!g_r.logging) return;
  if (!g_r.blk_open) {
    sd_log_block_begin(g_block, g_r.seq, index, t_us, (uint16_t)g_r.run_number);
    g_r.blk_open = 1;
  }
  sd_log_block_append(g_block, &r);
}

static void mpu_failed(uint32_t now_us) {
  if (sd_acq_health_result(&g_s.mpu_h, 0, now_us)) {
    sensor_event(k_mpu, false);
    EIMSK &= (uint8_t)~(1u << INT0);
    g_r.blk_status |= SD_BLK_MPU_MISSING;      // the block spanning the outage names the MPU
    g_s.whoami = 0;
  }
}

// One pass: read what the FIFO holds (up to the end of the current block).
static void acquire() {
  if (!storage::ready()) return;              // block buffer in flight: samples wait in the FIFO
  const uint32_t now = clock::micros();
  uint32_t drdy_us;
  // a batch of data-ready edges, or, without them, polling the FIFO once per sample
  // period (the INT line dead) or per batch (edges missing: a stalled MPU is noticed)
  const uint32_t before = drdy_snapshot(&drdy_us);
  const uint32_t since_poll_us = now - g_r.last_fifo_poll_us;
  if (g_r.int_ok ? (uint32_t)(before - g_r.last_drdy_seen) < kAcqBatch &&
                       since_poll_us < (uint32_t)kAcqBatch * g_r.period_us
                 : since_poll_us < g_r.period_us)
    return;
  g_r.last_fifo_poll_us = now;
  ACQ_ON();
  uint16_t bytes = 0;
  bool ok = mpu::read_fifo_count(&bytes);
  const uint32_t produced = drdy_snapshot(&drdy_us);
  g_r.last_drdy_seen = produced;
  if (produced == 0 && bytes >= 4 * SD_ACQ_PACKET_BYTES) g_r.int_ok = 0;   // INT line dead
  // Sample indices are (re)anchored only from a FIFO count that no data-ready edge
  // straddled: then the count and the edge counter describe the same instant.
  const bool ambiguous = g_r.int_ok && !g_acq.synced && before != produced;
  const sd_acq_action_t act =
      ok && !ambiguous ? sd_acq_on_fifo_count(&g_acq, bytes, 0, produced, g_r.int_ok) : SD_ACQ_NONE;
  if (act == SD_ACQ_READ) {
    sd_acq_health_result(&g_s.mpu_h, 1, now);
    const uint8_t ev = sd_acq_take_events(&g_acq);
    const uint8_t in_block = g_r.blk_open ? sd_log_block_count(g_block) : 0;
    uint8_t after_gap = (ev & SD_ACQ_EV_LOST) ? 1 : 0;
    if (ev & SD_ACQ_EV_OVERFLOW) g_r.blk_status |= SD_BLK_FIFO_OVERFLOW;
    if (g_r.logging && in_block && after_gap) {
      // records of a block are consecutive samples: a gap closes the block early
      ACQ_OFF();
      block_flush(SD_LOG_BLOCK_DATA);
      g_acq.events |= SD_ACQ_EV_LOST;          // keep the gap mark for the next record
      return;
    }
    uint16_t n = g_acq.pending;
    // newest packet in the FIFO: the latest data-ready edge, or "now" without the INT line
    const uint32_t newest_index = g_r.int_ok ? produced - 1u : g_acq.next_index + n - 1u;
    const uint32_t newest_us = g_r.int_ok ? drdy_us : now;
    if (g_r.logging && n > (uint16_t)(SD_LOG_RECORDS_PER_BLOCK - in_block))
      n = (uint16_t)(SD_LOG_RECORDS_PER_BLOCK - in_block);
    uint8_t buf[2 * SD_ACQ_PACKET_BYTES];
    while (n && ok) {
      const uint8_t k = n >= 2 ? 2 : 1;
      ok = mpu::read_fifo(buf, k);
      for (uint8_t i = 0; ok && i < k; i++) {
        const uint32_t index = sd_acq_take(&g_acq);
        // sample time from the latest data-ready edge (sensor clock) and the nominal period
        const uint32_t t_us = newest_us - (uint32_t)(newest_index - index) * g_r.period_us;
        g_r.last_sample_us = t_us;
        // the batch's last (newest) packet, and the run's first: its held values are
        // then real readings, not those of an earlier run
        const bool first = g_r.slow_ticks == 0xFFu;
        g_r.slow_ticks = first ? (uint8_t)1u : (uint8_t)(g_r.slow_ticks + 1u);
        if (first || ((uint8_t)(i + 1u) == k && n == k)) {
          g_r.slow_flags = slow_sensors(g_r.rec, clock::micros(), g_r.slow_ticks);
          g_r.slow_ticks = 0;
          g_r.slow_now = 1;
        }
        process_packet(buf + i * SD_ACQ_PACKET_BYTES, index, t_us, after_gap);
        ACQ_ON();
        after_gap = 0;
      }
      n = (uint16_t)(n - k);
    }
  }
  if (!ok || act == SD_ACQ_RESET_FIFO) {
    // overflow (packets misaligned) or a failed read (maybe half a packet taken): realign
    if (ok) g_r.blk_status |= SD_BLK_FIFO_OVERFLOW;
    else mpu_failed(now);
    mpu::fifo_reset();
    sd_acq_fifo_was_reset(&g_acq);
  }
  ACQ_OFF();
  if (g_r.logging && g_r.blk_open && sd_log_block_full(g_block)) block_flush(SD_LOG_BLOCK_DATA);
}

// ---------------------------------------------------------------- retries of absent sensors
static void sensors_retry() {
  const uint32_t now = clock::micros();
  if (!g_s.mpu_h.present && sd_acq_health_retry_due(&g_s.mpu_h, now)) {
    if (mpu_setup()) {
      sd_acq_health_found(&g_s.mpu_h);
      sensor_event(k_mpu, true);
      if (g_r.acquiring) {
        mpu::fifo_start();
        // the samples of the outage are lost: count them from the MCU clock and re-anchor
        // the data-ready counter on the index of the first sample after the restart
        const uint32_t next = sd_acq_outage(&g_acq, g_r.last_sample_us, clock::micros(), g_r.period_us);
        g_drdy_count = next;                   // INT0 is off since the drop: no race
        EIFR = (uint8_t)(1u << INTF0);
        EIMSK |= (uint8_t)(1u << INT0);
      }
    } else {
      g_s.whoami = 0;
    }
  }
  if (g_s.mpu_h.present && !g_s.mag_h.present && sd_acq_health_retry_due(&g_s.mag_h, now)) {
    mag_setup(now);
    if (g_s.mag_h.present) sensor_event(k_mag, true);
  }
  if (!g_s.baro_h.present && sd_acq_health_retry_due(&g_s.baro_h, now)) {
    baro_setup(now);
    if (g_s.baro_h.present) sensor_event(k_baro, true);
  }
}

// ---------------------------------------------------------------- logging control
// A run: fresh MPU configuration, fusion state and sample indices (the host replays the
// fusion from sd_fusion_init over the logged raw data), then the header block.
static bool log_start() {
  if (g_r.logging) return true;
  if (g_r.acquiring) acq_stop();
  storage_wait();
  // the file first: its FAT work (the preallocation's chain, up to ~1 s on a card with
  // small clusters) must not run while the FIFO fills (85 samples = 340 ms at 250 Hz)
  // `backend` and `sd_cs_pin` take effect here like every other setting; the card is
  // initialised again, so one inserted (or replaced) after boot is used
  storage::begin(g_params.fw.backend, g_params.fw.sd_cs_pin, g_block);
  g_r.run_number = storage::start_run(g_boot_count);
  if (!acq_start()) {
    storage::stop_run();                       // an empty file; the preallocation freed
    return false;
  }
  g_r.seq = 0;
  g_r.stack_min = 0xFFFF;
  header_send();                               // samples wait in the FIFO meanwhile
  g_r.blk_open = 0;
  g_r.logging = 1;
  g_cmd.logging = 1;
  return true;
}

static void log_stop() {
  if (!g_r.logging) return;
  storage_wait();
  if (!g_r.blk_open)
    sd_log_block_begin(g_block, g_r.seq, g_acq.next_index, clock::micros(), (uint16_t)g_r.run_number);
  block_flush(SD_LOG_BLOCK_END);
  storage::stop_run();
  g_r.logging = 0;
  g_cmd.logging = 0;
  if (!g_r.cal) acq_stop();
}

// ---------------------------------------------------------------- parameters
// The EEPROM image is staged in the block buffer (free at boot and whenever `save` is
// accepted: sd_cmd refuses it while logging), so it costs no stack.
static void params_load() {
  eeprom_read_block(g_block, (const void *)SD_PARAMS_EEPROM_ADDR, SD_PARAMS_IMAGE_SIZE);
  g_params_status = (uint8_t)sd_params_load(&g_params, g_block);
}

static bool params_save() {
  storage_wait();
  if (sd_params_save(&g_params, g_block) != 0) return false;
  eeprom_update_block(g_block, (void *)SD_PARAMS_EEPROM_ADDR, SD_PARAMS_IMAGE_SIZE);
  return true;
}

// ---------------------------------------------------------------- commands
// `status` lines (docs/commands.md, docs/firmware.md).
static void status_report() {
  report_sensors();
  SAY("#");
  KV("logging", g_r.logging);
  KV("run", g_r.run_number);
  KV("rate_hz", g_s.mpu_cfg.rate_hz);
  KV("samples", g_r.samples);
  KV("blocks", g_r.blocks_out);
  KV("lost", g_acq.lost_samples);
  KV("overflows", g_acq.overflows);
  uart::println();
  SAY("#");
#if SD_BACKEND_SDFAT
  KV("sd_status", storage::status());        // storage::ST_* bits
  KV("sd_blocks", storage::sd_blocks_written());
#endif
  KV("i2c_errors", i2c::stats.errors);
  KV("i2c_recoveries", i2c::stats.recoveries);
  uart::println();
  SAY("#");
  KV("ram_free", sysinfo::stack_free_now());
  KV("ram_untouched", sysinfo::stack_untouched());
  KV("load_permille", g_r.load_permille);
  kv(k_reset_cause, sysinfo::reset_cause());
  uart::println();
}

static void cal_begin(uint8_t kind) {
  if (!g_r.acquiring && !acq_start()) {
    SAY("err calibrate:");
    say_P(k_mpu_missing);
    return;
  }
  g_r.cal = kind;
  g_r.cal_n = 0;
  g_r.cal_start_us = clock::micros();
  memset(g_r.cal_sum, 0, sizeof(g_r.cal_sum));
  for (uint8_t i = 0; i < 3; i++) {
    g_r.mag_min[i] = 32767;
    g_r.mag_max[i] = -32768;
  }
  if (kind == CAL_STATIC) SAY("# keep still 60 s\n");
  else SAY("# rotate 360 deg about each axis, then calibrate stop\n");
}

// Ends a calibration and applies it to the RAM parameters (`save` stores them).
static void cal_end(bool abort) {
  const uint8_t kind = g_r.cal;
  g_r.cal = CAL_NONE;
  if (!g_r.logging) acq_stop();
  if (abort || g_r.cal_n == 0) {
    SAY("err calibrate: aborted\n");
    return;
  }
  sd_fusion_settings_t &s = g_params.fusion;
  if (kind == CAL_STATIC)
    sd_acq_static_calibration(g_r.cal_sum, g_r.cal_n, sd_accel_lsb_per_g(s.accel_range),
                              s.gyro_bias_lsb, s.accel_offset_lsb);
  else
    sd_hard_iron_from_minmax(g_r.mag_min, g_r.mag_max, s.mag_hard_iron_lsb);   // eq. 10
  // applied from the next run start on (a run keeps the settings its header records)
  SAY("# calibrate samples ");
  say_u32(g_r.cal_n);
  if (kind == CAL_STATIC) SAY("\nok calibrate static\n");
  else SAY("\nok calibrate mag\n");
}

static void cal_poll() {
  if (!g_r.cal) return;
  const uint32_t el = clock::micros() - g_r.cal_start_us;
  if (g_r.cal == CAL_STATIC && el >= SD_STATIC_CAL_S * 1000000UL) cal_end(false);
  else if (g_r.cal == CAL_MAG && el >= SD_MAG_CAL_MAX_S * 1000000UL) cal_end(false);
}

static void commands_poll() {
  int c;
  uint8_t budget = 32;                           // bounded work per loop pass (one ring)
  while (budget-- && (c = uart::read()) >= 0) {
    int act = SD_CMD_NONE;
    if (c == uart::RX_LINE_DAMAGED) {            // RX overrun: never act on that line
      g_cmd.len = 0;
      g_cmd.state = 0;
      SAY("err input overrun\n");
    } else {
      act = sd_cmd_feed(&g_cmd, (uint8_t)c);
    }
    switch (act) {
      case SD_CMD_STATUS:
        status_report();
        SAY("ok status\n");
        break;
      case SD_CMD_START:
        if (log_start()) SAY("ok start\n");
        else {
          SAY("err start:");
          say_P(k_mpu_missing);
        }
        break;
      case SD_CMD_STOP:
        log_stop();
        SAY("ok stop\n");
        break;
      case SD_CMD_SAVE:
        if (params_save()) SAY("ok save\n");
        else SAY("err save: invalid\n");
        break;
      case SD_CMD_CAL_STATIC:
        cal_begin(CAL_STATIC);
        break;
      case SD_CMD_CAL_MAG:
        cal_begin(CAL_MAG);
        break;
      case SD_CMD_CAL_STOP:
        if (g_r.cal) cal_end(false);
        else SAY("err calibrate: idle\n");
        break;
      default:
        break;
    }
  }
}

// ---------------------------------------------------------------- setup / loop
static uint32_t g_autostart_us;
static uint8_t g_autostart_pending;

static void setup() {
  clock::begin();
  sei();
  DDRD |= (uint8_t)((1u << SD_PIN_MARK_ACQ) | (1u << SD_PIN_MARK_FUSE) | (1u << SD_PIN_MARK_STOR) |
                    (1u << SD_PIN_MARK_BUSY) | (1u << SD_PIN_LED));
  BUSY_ON();
  DDRD &= (uint8_t)~(1u << SD_PIN_MPU_INT);      // D2 input (MPU drives push-pull)
  EICRA = (uint8_t)((EICRA & ~0x03u) | 0x03u);   // INT0 on rising edge (datasheet §13.2.1)
  params_load();
  sd_cmd_init(&g_cmd, &g_params, cmd_put, 0, kFirmwareVersion);   // also the number printer
  uart::begin(g_params.fw.serial_baud);
  g_boot_count = eeprom_read_dword((const uint32_t *)SD_EEPROM_BOOT_COUNT_ADDR) + 1u;  // erased: 0
  eeprom_update_dword((uint32_t *)SD_EEPROM_BOOT_COUNT_ADDR, g_boot_count);
  SAY("# strapdown ");
  uart::print_P(kFirmwareVersion);
  kv(k_reset_cause, sysinfo::reset_cause());
  uart::println();
  if (g_params_status != SD_PARAMS_OK) {
    // sd_params_status_t: 1 blank, 2 bad magic, 3 other version, 4 bad CRC, 5 invalid
    SAY("# warning eeprom params");
    KV("status", g_params_status);
    SAY(" using defaults\n");
  }
  i2c::begin();
  sensors_setup();
  report_sensors();
  storage::begin(g_params.fw.backend, g_params.fw.sd_cs_pin, g_block);
#if SD_BACKEND_SDFAT
  if ((g_params.fw.backend & SD_BACKEND_SD) && (storage::status() & storage::ST_SD_ABSENT))
    SAY("# sd absent\n");
#endif
  wdt_enable(WDTO_1S);
  g_autostart_pending = g_params.fw.autostart_s != 0;
  g_autostart_us = clock::micros() + (uint32_t)g_params.fw.autostart_s * 1000000UL;
  g_r.busy_window_start_us = clock::micros();
  g_r.stack_min = 0xFFFF;
}

static void loop() {
  const uint32_t t0 = clock::micros();
  wdt_reset();
  commands_poll();
  if (g_r.acquiring) {
    if (g_s.mpu_h.present) acquire();
    else storage::poll();
  }
  cal_poll();
  sensors_retry();
  if (g_autostart_pending && sd_acq_due(clock::micros(), g_autostart_us)) {
    g_autostart_pending = 0;
    if (!g_r.logging) {
      if (log_start()) SAY("# autostart\n");
      else {
        SAY("# autostart:");
        say_P(k_mpu_missing);
      }
    }
  }
  led_update();
  // CPU load over 1 s windows (for `status`; the rig measures D6 directly)
  const uint32_t t1 = clock::micros();
  g_r.busy_us += t1 - t0;
  if ((uint32_t)(t1 - g_r.busy_window_start_us) >= 1000000UL) {
    g_r.load_permille = (uint16_t)(g_r.busy_us / ((t1 - g_r.busy_window_start_us) / 1000u));
    g_r.busy_us = 0;
    g_r.busy_window_start_us = t1;
  }
  // Idle sleep until an interrupt that brings work (board.h WAKE_SET: data ready, a
  // received byte, the 16.4 ms tick, a block sent); without data-ready edges the FIFO is
  // polled (no sleep). D6 is low only across the SLEEP instruction itself, so the wake-up
  // checks after the other interrupts (each UART byte) count as busy too.
  // This check runs after every UART byte (51 per sample): kept to a few instructions,
  // with the sleep-enable bit set once at boot (i2c::begin).
  if (!(g_r.acquiring && !g_r.int_ok)) {
    for (;;) {
      cli();
      if (WAKE_PENDING()) break;
      BUSY_OFF();
      sei();                                   // SEI + SLEEP: no wake-up is missed
      sleep_cpu();
      BUSY_ON();
    }
  }
  cli();
  WAKE_CLEAR();                                // before the pass: a later interrupt wakes the next
  sei();
}

int main() {
  setup();
  for (;;) loop();
}
