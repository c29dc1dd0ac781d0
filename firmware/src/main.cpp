// Strapdown firmware: GY-87 on an Arduino UNO -> 512-byte log blocks on serial (and SD).
// main: the board set-up, the loop (its order, the idle sleep, the CPU load account), the
// status LED and the constants that tools read from the image. docs/firmware.md describes
// the loop; docs/architecture.md the pins.
// Modules, each calling only the ones below it (acquisition hands its records up through
// acq::sink, which the logger implements):
//   main -> console (commands, calibration, status) -> logger (run, blocks, storage)
//        -> acquisition (sensors, FIFO, records, fusion) -> drivers, settings, sysinfo
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "acquisition.h"
#include "board.h"
#include "clock.h"
#include "console.h"
#include "i2c_bus.h"
#include "logger.h"
#include "sd_acq.h"
#include "sd_log.h"
#include "settings.h"
#include "storage.h"
#include "sysinfo.h"
#include "uart.h"

// ---------------------------------------------------------------- constants for tools
// The firmware's constants that the benches and the host need, as absolute ELF symbols
// (`avr-nm`: type A, value = the constant). No flash, no RAM: the function is never
// called and is naked (no code at all; its asm only defines symbols from immediates).
// Read by firmware/bench/bench_firmware.py (tests/rig/test_firmware_serial.py checks them).
__attribute__((used, naked)) static void publish_constants() {
  __asm__ volatile(
      ".global sd_fw_f_cpu_hz\n\t.set sd_fw_f_cpu_hz, %0\n\t"
      ".global sd_fw_acq_batch\n\t.set sd_fw_acq_batch, %1\n\t"
      ".global sd_fw_fifo_packets\n\t.set sd_fw_fifo_packets, %2\n\t"
      ".global sd_fw_records_per_block\n\t.set sd_fw_records_per_block, %3\n\t"
      ".global sd_fw_eeprom_boot_count_addr\n\t.set sd_fw_eeprom_boot_count_addr, %4" ::"i"(F_CPU),
      "i"(acq::kBatch), "i"(SD_ACQ_FIFO_PACKETS), "i"(SD_LOG_RECORDS_PER_BLOCK),
      "i"(SD_EEPROM_BOOT_COUNT_ADDR));
}

// ---------------------------------------------------------------- LED (D7)
// docs/firmware.md "LED". Every code is n flashes (131 ms on, 131 ms off) at the start of
// a cycle; in this order of precedence: card fault n (storage::CARD_*: 1 none, 2 full,
// 3 FAT16, 4 exFAT, 5 clusters < 8 KiB, 6 error; when SD is selected) in a 4.2 s cycle;
// a run just stopped (its file closed): 2 s of 3.8 Hz flicker; a sensor missing: 2 flashes
// per 1.05 s; logging: 1 flash per 1.05 s; ready: steady on.
#define SD_LED_STOPPED_STEPS 31  // LED steps (>= 65.5 ms each) of flicker after a stop: 2 s
static uint8_t g_was_logging, g_flicker, g_led_step;

FW_INLINE static void led_update(uint32_t now_us) {
  const uint8_t t = (uint8_t)(now_us >> 16);  // 65.5 ms steps
  if (t == g_led_step) return;                // the LED changes only at a new step (CPU load)
  g_led_step = t;
  const uint8_t logging = logger::st.logging;
  if (g_was_logging && !logging) g_flicker = SD_LED_STOPPED_STEPS;
  g_was_logging = logging;
  const acq::sensors_t &s = acq::sensors;
  uint8_t n = storage::card(), cycle = 63;  // flashes, steps - 1
  if (!n) {
    cycle = 15;
    if (g_flicker) {
      g_flicker--;
      n = 4;  // 4 per 16 steps: no pause
    } else if (!s.mpu_h.present || !s.mag_h.present || !s.baro_h.present)
      n = 2;
    else if (logging)
      n = 1;
  }
  if (!n || ((t & cycle) < 4u * n && !(t & 2u)))
    LED_ON();
  else
    LED_OFF();
}

// ---------------------------------------------------------------- setup / loop
FW_INLINE static void setup() {
  clock::begin();
  sei();
  DDRD |= (uint8_t)((1u << SD_PIN_MARK_ACQ) | (1u << SD_PIN_MARK_FUSE) | (1u << SD_PIN_MARK_STOR) |
                    (1u << SD_PIN_MARK_BUSY) | (1u << SD_PIN_LED));
  BUSY_ON();
  DDRD &= (uint8_t) ~(1u << SD_PIN_MPU_INT);    // D2 input (MPU drives push-pull)
  EICRA = (uint8_t)((EICRA & ~0x03u) | 0x03u);  // INT0 on rising edge (datasheet §13.2.1)
  settings::load(logger::block);                // the block buffer is free at boot
  console::begin();
  settings::count_boot();
  console::banner();
  i2c::begin();
  acq::sensors_setup();
  console::report_sensors();
  BUTTON_INIT();
  storage::begin(settings::params.fw.backend, settings::params.fw.sd_cs_pin, logger::block);
  storage::report_card();  // "# card: ..." (SD selected)
  wdt_enable(WDTO_1S);
  console::autostart_arm();
  sysinfo::load.window_start_us = clock::micros();
  logger::st.stack_min = 0xFFFF;
}

FW_INLINE static void loop() {
  const uint32_t t0 = clock::micros();
  wdt_reset();
  console::poll_commands();
  if (acq::st.acquiring) {
    if (acq::sensors.mpu_h.present)
      acq::poll();
    else
      storage::poll();
  }
  acq::sensors_retry();
  console::poll_timers(t0);  // the pass's start time serves the timers
  led_update(t0);
  sysinfo::load_account(t0, clock::micros());
  // Idle sleep until an interrupt that brings work (board.h WAKE_SET: data ready, a
  // received byte, the 16.4 ms tick, a block sent); without data-ready edges the FIFO is
  // polled (no sleep). D6 is low only across the SLEEP instruction itself, so the wake-up
  // checks after the other interrupts (each UART byte) count as busy too.
  // This check runs after every UART byte (51 per sample): kept to a few instructions,
  // with the sleep-enable bit set once at boot (i2c::begin).
  if (!(acq::st.acquiring && !acq::st.int_ok)) {
    for (;;) {
      cli();
      if (WAKE_PENDING()) break;
      BUSY_OFF();
      sei();  // SEI + SLEEP: no wake-up is missed
      sleep_cpu();
      BUSY_ON();
    }
  }
  cli();
  WAKE_CLEAR();  // before the pass: a later interrupt wakes the next
  sei();
}

int main() {
  setup();
  for (;;) loop();
}
