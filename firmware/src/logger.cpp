// logger: see logger.h.
#include "logger.h"
#include <avr/pgmspace.h>
#include <string.h>

#include "acquisition.h"
#include "board.h"
#include "clock.h"
#include "sd_sensor.h"
#include "settings.h"
#include "storage.h"
#include "sysinfo.h"

#define SD_STACK_LOW_BYTES 64

namespace logger {
uint8_t block[SD_LOG_BLOCK_SIZE];
state_t st;
}  // namespace logger

using namespace logger;

void logger::wait_idle() {
  while (!storage::ready()) storage::poll();
}

FW_INLINE static uint16_t block_status_now() {
  const acq::sensors_t &s = acq::sensors;
  uint16_t b = acq::st.block_events;
  if (!s.mpu_h.present) b |= SD_BLK_MPU_MISSING;
  if (!s.mag_h.present) b |= SD_BLK_MAG_MISSING;
  if (!s.baro_h.present) b |= SD_BLK_BARO_MISSING;
  if (storage::status() & (storage::ST_SD_ERROR | storage::ST_SD_FULL)) b |= SD_BLK_STORAGE_ERROR;
  if (acq::cal.kind) b |= SD_BLK_CALIBRATING;
  if (st.stack_min < SD_STACK_LOW_BYTES) b |= SD_BLK_LOW_STACK;
  return b;
}

// Finishes the block being built and hands it to storage (caller checked storage::ready()).
static void block_flush(uint8_t type) {
  STOR_ON();  // storage stage: CRC + hand-over
  const uint16_t status = block_status_now();
  FUSE_ON();
  sd_log_block_finish(block, type, status, acq::fifo.lost_samples, acq::fifo.overflows);
  FUSE_OFF();
  storage::submit(block);
  STOR_OFF();
  st.seq++;
  st.blocks_out++;
  acq::st.block_events = 0;
  st.blk_open = 0;
  if (((uint8_t)st.blocks_out & 31u) == 0) {  // every 32nd block (the low byte suffices)
    const uint16_t u = sysinfo::stack_untouched();
    if (u < st.stack_min) st.stack_min = u;
  }
}

// ---------------------------------------------------------------- the records (acq::sink)
uint8_t acq::sink::open_records() { return logger::st.blk_open ? sd_log_block_count(logger::block) : 0; }

uint16_t acq::sink::room() {
  if (!logger::st.logging) return 0xFFFFu;
  return (uint16_t)(SD_LOG_RECORDS_PER_BLOCK - open_records());
}

void acq::sink::close_block() { block_flush(SD_LOG_BLOCK_DATA); }

// A data block begun in the buffer: its first record's sample index and time, this run's
// sequence number and identity.
__attribute__((noinline)) static void block_open(uint32_t index, uint32_t t_us) {
  sd_log_block_begin(block, st.seq, index, t_us, st.run_id);
  st.blk_open = 1;
}

void acq::sink::take(const sd_log_record_t &r, uint32_t index, uint32_t t_us) {
  if (!logger::st.logging) return;
  if (!logger::st.blk_open) block_open(index, t_us);
  sd_log_block_append(logger::block, &r);
}

void acq::sink::pass_done() {
  if (logger::st.logging && logger::st.blk_open && sd_log_block_full(logger::block))
    block_flush(SD_LOG_BLOCK_DATA);
}

// ---------------------------------------------------------------- header, start, stop
static void header_send() {
  const acq::sensors_t &s = acq::sensors;
  const sd_fusion_settings_t &p = acq::fusion.settings;  // the run's: what the chips hold
  sd_log_header_info_t h;                                // every field is set below
  strncpy_P(h.firmware_version, sysinfo::kFirmwareVersion, SD_LOG_FW_VERSION_LEN);
  h.run_number = st.run_number;
  h.reset_cause = sysinfo::reset_cause();
  h.storage_backend = storage::active_backends();
  h.start_mcu_time_us = clock::micros();
  h.start_uptime_ms = h.start_mcu_time_us / 1000u;
  h.sample_rate_hz = s.mpu_cfg.rate_hz;
  h.smplrt_div = s.mpu_cfg.smplrt_div;
  h.dlpf_cfg = s.mpu_cfg.dlpf_cfg;
  // scale factors from sd_calib (the ones the fusion uses; datasheet values there)
  h.gyro_lsb_per_kdps = (uint32_t)sd_gyro_lsb_per_dps_x10(p.gyro_range) * 100u;
  h.accel_lsb_per_g = sd_accel_lsb_per_g(p.accel_range);
  h.mag_lsb_per_gauss = sd_mag_lsb_per_gauss(s.mag_kind, p.mag_gain);
  h.temp_lsb_per_c100 = 34000;  // register map §4.18: 340 LSB/degC, 36.53 degC offset
  h.temp_offset_c100 = 3653;
  h.mpu_whoami = s.whoami;
  memcpy(h.mag_id, s.mag_id, 3);
  h.baro_present = s.baro_h.present;
  h.baro_chip_id = s.baro_chip_id;
  h.baro_oss = SD_BARO_OSS;  // sent with every pressure conversion
  // AC1..MD: sd_bmp180_calib_t is the 11 words in register order (sd_bmp180.h)
  memcpy(h.bmp180_calib, &s.baro_calib, sizeof(h.bmp180_calib));
  h.settings = &acq::fusion.settings;
  sd_log_build_header(block, &h);
  // the identity: unique per boot (EEPROM counter), per run of a boot (start time) and,
  // should the EEPROM be erased, by the SRAM found at reset
  st.run_id = sd_log_header_seal(block, settings::boot_count, sysinfo::boot_entropy);
  STOR_ON();
  storage::submit(block);
  STOR_OFF();
  st.blocks_out++;
}

bool logger::start() {
  if (st.logging) return true;
  if (acq::st.acquiring) acq::stop();
  wait_idle();
  // the file first: its FAT work (the preallocation's chain, up to ~1 s on a card with
  // small clusters) must not run while the FIFO fills (85 samples = 340 ms at 250 Hz)
  // `backend` and `sd_cs_pin` take effect here like every other setting; the card is
  // initialised again, so one inserted (or replaced) after boot is used
  storage::begin(settings::params.fw.backend, settings::params.fw.sd_cs_pin, block);
  st.run_number = storage::start_run(settings::boot_count);
  if (!acq::start()) {
    storage::stop_run();  // an empty file; the preallocation freed
    return false;
  }
  st.seq = 0;
  st.stack_min = 0xFFFF;
  st.end_index = (uint32_t)settings::params.fw.max_duration_s * acq::sensors.mpu_cfg.rate_hz;
  header_send();  // samples wait in the FIFO meanwhile
  st.blk_open = 0;
  st.logging = 1;
  return true;
}

void logger::stop() {
  if (!st.logging) return;
  wait_idle();
  if (!st.blk_open) block_open(acq::fifo.next_index, clock::micros());
  block_flush(SD_LOG_BLOCK_END);
  storage::stop_run();
  st.logging = 0;
  if (!acq::cal.kind) acq::stop();
}
