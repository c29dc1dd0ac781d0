// acquisition: see acquisition.h.
//
// Pacing is the MPU-6050 sample clock only: the data-ready edges on D2 are counted, the
// samples are read from the MPU's FIFO. While a block is being written the FIFO keeps
// filling (85 samples = 340 ms at 250 Hz), so one block buffer is enough.
#include "acquisition.h"
#include <avr/interrupt.h>
#include <avr/pgmspace.h>

#include "bmp180.h"
#include "board.h"
#include "clock.h"
#include "i2c_bus.h"
#include "mag.h"
#include "sd_calib.h"
#include "settings.h"
#include "storage.h"
#include "uart.h"

#define SD_TEMP_RATE_HZ 10  // MPU TEMP_OUT read rate (not in the FIFO)

namespace acq {
sensors_t sensors;
cal_sums_t cal;
state_t st;
sd_acq_t fifo;
sd_fusion_t fusion;
}  // namespace acq

using namespace acq;

static volatile uint32_t g_drdy_count;  // data-ready edges since the FIFO start
static volatile uint32_t g_drdy_us;     // clock::micros() of the latest edge
static volatile uint8_t g_drdy_batch_left = kBatch;

ISR(INT0_vect) {
  ISR_BUSY_ENTER();
  g_drdy_us = clock::micros_in_isr();  // inline: the handler saves few registers
  g_drdy_count++;
  if (--g_drdy_batch_left == 0) {  // every kBatch-th edge wakes the loop
    g_drdy_batch_left = kBatch;
    WAKE_SET();
  }
}

FW_INLINE static uint32_t drdy_snapshot(uint32_t *t_us) {
  uint8_t sreg = SREG;
  cli();
  const uint32_t n = g_drdy_count;
  if (t_us) *t_us = g_drdy_us;
  SREG = sreg;
  return n;
}

// ---------------------------------------------------------------- sensors
static const char k_mpu[] PROGMEM = "mpu";
static const char k_mag[] PROGMEM = "mag";
static const char k_baro[] PROGMEM = "baro";

// "# mpu lost" / "# mpu back": a sensor disappeared or was picked up again.
static void sensor_event(const char *name_P, bool back) {
  uart::print_P(PSTR("# "));
  uart::print_P(name_P);
  if (back)
    uart::print_P(PSTR(" back\n"));
  else
    uart::print_P(PSTR(" lost\n"));
}

static void mag_setup(uint32_t now_us) {
  sensors.mag_kind = mag::detect_and_configure(settings::params.fusion.mag_gain, sensors.mag_id);
  sd_acq_health_init(&sensors.mag_h, sensors.mag_kind != SD_MAG_NONE, now_us);
}

static void baro_setup(uint32_t now_us) {
  sensors.baro_present = bmp180::detect(&sensors.baro_chip_id, &sensors.baro_calib) ? 1 : 0;
  sd_acq_health_init(&sensors.baro_h, sensors.baro_present, now_us);
  sd_acq_baro_init(&st.baro, SD_BARO_OSS, now_us);
}

// The parameters cannot change while a run logs (sd_cmd refuses `set`): a part configured
// again during a run gets exactly what the run's header states.
static bool mpu_setup() {
  sensors.whoami = mpu::identify();
  if (!sensors.whoami) return false;
  const sd_params_t &p = settings::params;
  mpu::config_t c;
  c.rate_hz = p.fusion.sample_rate_hz;
  c.gyro_range = p.fusion.gyro_range;
  c.accel_range = p.fusion.accel_range;
  c.dlpf_cfg = p.fw.dlpf_cfg;
  return mpu::configure(c, &sensors.mpu_cfg);
}

void acq::sensors_setup() {
  const uint32_t now = clock::micros();
  const bool mpu_ok = mpu_setup();
  sd_acq_health_init(&sensors.mpu_h, mpu_ok, now);
  if (!mpu_ok) sensors.whoami = 0;
  mag_setup(now);  // the bypass is on only after the MPU is configured
  baro_setup(now);
}

// INT0 off, the FIFO (re)started empty, the data-ready counter set to the index the next
// sample gets, INT0 on (rising edge: EICRA set in setup). False when a write failed.
FW_INLINE static bool fifo_restart(uint32_t next_index) {
  EIMSK &= (uint8_t) ~(1u << INT0);
  const bool ok = mpu::fifo_start();
  g_drdy_count = next_index;  // INT0 off: no race
  EIFR = (uint8_t)(1u << INTF0);
  EIMSK |= (uint8_t)(1u << INT0);
  st.fifo_realign = 0;
  return ok;
}

// The MPU stopped answering. INT0 stays on: a part that only lost the bus (NACKs, a held
// line) keeps sampling into its FIFO and pulsing data-ready, so the edge count stays the
// exact sample clock through the outage (sensors_retry, docs/firmware.md "MPU outages").
static void mpu_failed(uint32_t now_us) {
  if (sd_acq_health_result(&sensors.mpu_h, 0, now_us)) {
    sensor_event(k_mpu, false);
    st.block_events |= SD_BLK_MPU_MISSING;  // the block spanning the outage names the MPU
  }
}

void acq::sensors_retry() {
  const uint32_t now = clock::micros();
  if (!sensors.mpu_h.present && sd_acq_health_retry_due(&sensors.mpu_h, now)) {
    // while acquiring, a part that only lost the bus still holds its configuration (and
    // its WHO_AM_I is the one found before: sensors.whoami is kept through an outage)
    const mpu::hold_t held = st.acquiring ? mpu::holds(sensors.mpu_cfg) : mpu::DIFFERS;
    if (held == mpu::HOLDS || (held == mpu::DIFFERS && mpu_setup())) {
      sd_acq_health_found(&sensors.mpu_h);
      sensor_event(k_mpu, true);
      // HOLDS: back with its configuration and its FIFO, nothing is re-initialised. poll()
      // drains the FIFO (an outage shorter than its 340 ms loses nothing) or, if it
      // overflowed, counts the overflow and resets it; either way the data-ready edges
      // counted meanwhile give every sample its index and time, so the loss is exact.
      // Configured again while acquiring: it lost power (or its settings), its sample
      // clock restarted and the FIFO is empty. The samples of the outage are lost: count
      // them from the MCU clock, re-anchor the data-ready counter on the index of the
      // first sample after the restart.
      if (held == mpu::DIFFERS && st.acquiring)
        fifo_restart(sd_acq_outage(&fifo, st.last_sample_us, clock::micros(), st.period_us));
    } else if (held == mpu::DIFFERS) {
      sensors.whoami = 0;  // mpu_setup found none (or a write failed)
    }
  }
  if (sensors.mpu_h.present && !sensors.mag_h.present && sd_acq_health_retry_due(&sensors.mag_h, now)) {
    mag_setup(now);
    if (sensors.mag_h.present) sensor_event(k_mag, true);
  }
  if (!sensors.baro_h.present && sd_acq_health_retry_due(&sensors.baro_h, now)) {
    baro_setup(now);
    if (sensors.baro_h.present) sensor_event(k_baro, true);
  }
}

// ---------------------------------------------------------------- start / stop
bool acq::start() {
  if (!sensors.mpu_h.present) return false;
  // configured and read back: the chip holds what the header will say, or there is no
  // run ("err start: mpu missing": a part that does not take its settings is not used)
  if (!mpu_setup()) {
    mpu_failed(clock::micros());
    return false;
  }
  // every setting that reaches a chip, at every start: the magnetometer's gain, rate and
  // mode (read back by mag::detect_and_configure). The BMP180 holds none: its OSS goes with
  // every pressure conversion command (bmp180::start_pressure, SD_BARO_OSS).
  mag_setup(clock::micros());
  // The settings of the run, set up in place (sd_fusion_init takes its own f->settings: it
  // clears only the state behind them; a copy on the stack would cost 92 bytes of it).
  sd_fusion_settings_t &run = fusion.settings;
  run = settings::params.fusion;
  run.mag_kind = sensors.mag_kind;  // the detected part decides the mag scale
  run.sample_rate_hz = sensors.mpu_cfg.rate_hz;
  sd_fusion_init(&fusion, &run);
  sd_acq_init(&fifo);
  st.period_us = (uint16_t)(1000000UL / sensors.mpu_cfg.rate_hz);
  sd_acq_divider_init(&st.mag_div, mag::poll_hz(sensors.mag_kind), sensors.mpu_cfg.rate_hz);
  st.mag_spacing_us = mag::min_spacing_us(sensors.mag_kind);
  sd_acq_divider_init(&st.temp_div, SD_TEMP_RATE_HZ, sensors.mpu_cfg.rate_hz);
  st.mag_due = 1;
  st.temp_due = 1;
  st.slow_ticks = 0xFF;  // the run's first record gets a reading too
  st.slow_now = 0;
  st.block_events = 0;
  st.samples = 0;
  const bool ok = fifo_restart(0);
  st.last_fifo_poll_us = clock::micros();
  st.last_sample_us = st.last_fifo_poll_us;  // "index -1" = the FIFO start (sd_acq_outage)
  st.last_drdy_seen = 0;
  st.int_ok = 1;
  st.acquiring = ok ? 1 : 0;
  return ok;
}

void acq::stop() {
  EIMSK &= (uint8_t) ~(1u << INT0);
  mpu::fifo_stop();
  st.acquiring = 0;
}

// ---------------------------------------------------------------- samples
static void cal_feed(const sd_log_record_t &r) {
  if (cal.kind == CAL_STATIC) {
    const int16_t *v = r.raw.accel_lsb;  // accel[3] then gyro[3] (sd_raw_sample_t)
    for (uint8_t i = 0; i < 6; i++) cal.sum[i] += v[i];
    cal.n++;
  } else if (cal.kind == CAL_MAG && r.raw.mag_fresh) {
    for (uint8_t i = 0; i < 3; i++) {
      const int16_t m = r.raw.mag_lsb[i];
      if (m < cal.mag_min[i]) cal.mag_min[i] = m;
      if (m > cal.mag_max[i]) cal.mag_max[i] = m;
    }
    cal.n++;
  }
}

// Reads the slow sensors that became due over the last `ticks` samples into the held
// fields of r (once per batch, with its newest sample: their readings are taken now, so
// they belong to the newest record); returns the flags of these readings.
static uint16_t slow_sensors(sd_log_record_t &r, uint32_t now_us, uint8_t ticks) {
  uint16_t f = 0;
  r.raw.mag_fresh = 0;
  for (; ticks; ticks--) {  // dividers on the sample clock
    if (sd_acq_divider_tick(&st.mag_div)) st.mag_due = 1;
    if (sd_acq_divider_tick(&st.temp_div)) st.temp_due = 1;
  }
  // magnetometer: due on its rate on the sample clock; the HMC needs its conversion time
  // between trigger and read (a FIFO backlog is processed faster than real time)
  if (sensors.mag_h.present && st.mag_due && (uint32_t)(now_us - st.last_mag_us) >= st.mag_spacing_us) {
    uint8_t ovf = 0;
    const mag::result_t res = mag::read(sensors.mag_kind, r.raw.mag_lsb, &ovf);
    if (res == mag::READ_OK) {
      r.raw.mag_fresh = 1;
      if (ovf) f |= SD_REC_MAG_OVERFLOW;
      st.mag_due = 0;
      st.last_mag_us = now_us;
    }
    if (res != mag::READ_NOT_READY && sd_acq_health_result(&sensors.mag_h, res == mag::READ_OK, now_us))
      sensor_event(k_mag, false);
  }
  // MPU temperature at SD_TEMP_RATE_HZ (held between reads)
  if (st.temp_due) {
    mpu::read_temp(&r.temp_lsb);
    st.temp_due = 0;
  }
  // barometer: one non-blocking step of the conversion sequence
  const sd_acq_baro_action_t a =
      sensors.baro_h.present ? sd_acq_baro_poll(&st.baro, now_us) : SD_ACQ_BARO_NONE;
  if (a != SD_ACQ_BARO_NONE) {
    bool ok;
    if (a == SD_ACQ_BARO_START_T) {
      ok = bmp180::start_temperature();
    } else if (a == SD_ACQ_BARO_READ_T) {
      ok = bmp180::read_ut(&st.baro_ut) && bmp180::start_pressure(SD_BARO_OSS);
    } else {
      int32_t up;
      ok = bmp180::read_up(SD_BARO_OSS, &up) && bmp180::start_temperature();
      if (ok) {
        // raw UP / UT into the record (log format minor 1): the host compensates them with
        // the header's calibration words (datasheet §3.5, sd_bmp180_compensate)
        r.baro_pa = up;
        r.baro_temp_c10 = (int16_t)(uint16_t)st.baro_ut;
        f |= SD_REC_BARO_FRESH;
        sensors.baro_present = 2;  // 2: at least one valid reading
      }
    }
    sd_acq_baro_done(&st.baro, ok, now_us);
    if (sd_acq_health_result(&sensors.baro_h, ok, now_us)) sensor_event(k_baro, false);
  }
  return f;
}

// Sensor state flags of every record (as of its processing).
FW_INLINE static uint16_t slow_state_flags() {
  uint16_t f = 0;
  if (!sensors.mag_h.present) f |= SD_REC_MAG_ERROR;
  if (sensors.baro_present == 2) f |= SD_REC_BARO_VALID;
  if (!sensors.baro_h.present) f |= SD_REC_BARO_ERROR;
  return f;
}

// The slow sensors' readings of a batch go to its newest record (poll reads them just
// before that record: slow_now); every other record holds the previous values.
static void process_packet(const uint8_t *pkt, uint32_t index, uint32_t t_us, uint8_t after_gap) {
  sd_log_record_t &r = st.rec;
  uint16_t f = mpu::unpack(pkt, r.raw.accel_lsb, r.raw.gyro_lsb);  // saturation (chip values)
  if (st.slow_now)
    f |= st.slow_flags;
  else
    r.raw.mag_fresh = 0;
  st.slow_now = 0;
  f |= slow_state_flags() | sd_log_sample_flags(&r.raw, sensors.mag_kind);
  if (r.raw.mag_fresh) f |= SD_REC_MAG_FRESH;
  if (after_gap) f |= SD_REC_AFTER_GAP;
  if (cal.kind) f |= SD_REC_CALIBRATING;
  r.flags = f;
  ACQ_OFF();  // D3 marks sensor reads only (caller re-raises)
  FUSE_ON();
  sd_fusion_step(&fusion, &r.raw, &r.fused);
  FUSE_OFF();
  if (cal.kind) cal_feed(r);
  st.samples++;
  sink::take(r, index, t_us);
}

void acq::poll() {
  if (!storage::ready()) return;  // block buffer in flight: samples wait in the FIFO
  const uint32_t now = clock::micros();
  uint32_t drdy_us;
  // a batch of data-ready edges, or, without them, polling the FIFO once per sample
  // period (the INT line dead) or per batch (edges missing: a stalled MPU is noticed)
  const uint32_t before = drdy_snapshot(&drdy_us);
  if (!sd_acq_poll_due(st.int_ok, before - st.last_drdy_seen, now - st.last_fifo_poll_us, st.period_us,
                       kBatch))
    return;
  st.last_fifo_poll_us = now;
  ACQ_ON();
  uint16_t bytes = 0;
  bool ok = mpu::read_fifo_count(&bytes);
  const uint32_t produced = drdy_snapshot(&drdy_us);
  st.last_drdy_seen = produced;
  if (sd_acq_int_dead(produced, bytes)) st.int_ok = 0;
  // indices (re)anchored only from a count no data-ready edge straddled (sd_acq); nothing
  // is read while the packet boundaries are lost (st.fifo_realign, below)
  const sd_acq_action_t act =
      ok && !st.fifo_realign ? sd_acq_on_fifo_poll(&fifo, bytes, before, produced, st.int_ok) : SD_ACQ_NONE;
  if (act == SD_ACQ_READ) {
    sd_acq_health_result(&sensors.mpu_h, 1, now);
    const uint8_t ev = sd_acq_take_events(&fifo);
    uint8_t after_gap = (ev & SD_ACQ_EV_LOST) ? 1 : 0;
    if (ev & SD_ACQ_EV_OVERFLOW) st.block_events |= SD_BLK_FIFO_OVERFLOW;
    if (after_gap && sink::open_records()) {
      // records of a block are consecutive samples: a gap closes the block early
      ACQ_OFF();
      sink::close_block();
      fifo.events |= SD_ACQ_EV_LOST;  // keep the gap mark for the next record
      return;
    }
    sd_acq_stamp_t stamp;  // the sample times of this drain
    sd_acq_stamp(&fifo, &stamp, st.int_ok, produced, drdy_us, now);
    uint16_t n = fifo.pending;
    const uint16_t room = sink::room();
    if (n > room) n = room;
    uint8_t buf[2 * SD_ACQ_PACKET_BYTES];
    while (n && ok) {
      const uint8_t k = n >= 2 ? 2 : 1;
      ok = mpu::read_fifo(buf, k);
      for (uint8_t i = 0; ok && i < k; i++) {
        const uint32_t index = sd_acq_take(&fifo);
        const uint32_t t_us = sd_acq_sample_us(&stamp, index, st.period_us);
        st.last_sample_us = t_us;
        // the batch's last (newest) packet, and the run's first: its held values are
        // then real readings, not those of an earlier run
        const bool first = st.slow_ticks == 0xFFu;
        st.slow_ticks = first ? (uint8_t)1u : (uint8_t)(st.slow_ticks + 1u);
        if (first || ((uint8_t)(i + 1u) == k && n == k)) {
          st.slow_flags = slow_sensors(st.rec, clock::micros(), st.slow_ticks);
          st.slow_ticks = 0;
          st.slow_now = 1;
        }
        process_packet(buf + i * SD_ACQ_PACKET_BYTES, index, t_us, after_gap);
        ACQ_ON();
        after_gap = 0;
      }
      n = (uint16_t)(n - k);
    }
  }
  if (!ok) {
    // a failed transfer: the FIFO is intact (an outage shorter than the FIFO loses
    // nothing), unless the read took part of a packet: then it is realigned by a reset
    // (read_partial is the failed FIFO read's: nothing reads the bus in between)
    mpu_failed(now);
    if (i2c::read_partial) st.fifo_realign = 1;
  } else {
    if (act == SD_ACQ_RESET_FIFO) {
      st.block_events |= SD_BLK_FIFO_OVERFLOW;  // counted by sd_acq; packets misaligned
      st.fifo_realign = 1;
    }
    if (st.fifo_realign && mpu::fifo_reset()) {  // failing: tried again on the next pass
      st.fifo_realign = 0;
      sd_acq_fifo_was_reset(&fifo);  // the next read re-anchors on the edge count
    }
  }
  ACQ_OFF();
  sink::pass_done();
}
