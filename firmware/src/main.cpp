// Strapdown firmware: GY-87 on an Arduino UNO -> 512-byte log blocks on serial (and SD).
// main: the board set-up, the loop (its order, the idle sleep, the CPU load account) and
// the status LED. docs/firmware.md describes the loop; docs/architecture.md the pins.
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
#include "settings.h"
#include "storage.h"
#include "sysinfo.h"
#include "uart.h"

// ---------------------------------------------------------------- LED (D7)
// logging: 50 ms flash every 1 s; SD error: 5 Hz blink; sensor error: 2 flashes per second;
// idle: steady on.
static void led_update() {
  const uint8_t phase = (uint8_t)((clock::micros() >> 16) & 15u);   // 16 steps of 65.5 ms
  const acq::sensors_t &s = acq::sensors;
  bool on = true;                                                   // idle: steady on
  if ((settings::params.fw.backend & SD_BACKEND_SD) &&
      (storage::status() & (storage::ST_SD_ERROR | storage::ST_SD_FULL | storage::ST_SD_ABSENT)))
    on = (phase & 2u) != 0;                                         // SD error: ~4 Hz blink
  else if (!s.mpu_h.present || !s.mag_h.present || !s.baro_h.present)
    on = phase == 0 || phase == 3;                                  // sensor error: 2 flashes / s
  else if (logger::st.logging)
    on = phase == 0;                                                // logging: 65 ms flash / s
  if (on) LED_ON();
  else LED_OFF();
}

// ---------------------------------------------------------------- setup / loop
static void setup() {
  clock::begin();
  sei();
  DDRD |= (uint8_t)((1u << SD_PIN_MARK_ACQ) | (1u << SD_PIN_MARK_FUSE) | (1u << SD_PIN_MARK_STOR) |
                    (1u << SD_PIN_MARK_BUSY) | (1u << SD_PIN_LED));
  BUSY_ON();
  DDRD &= (uint8_t)~(1u << SD_PIN_MPU_INT);      // D2 input (MPU drives push-pull)
  EICRA = (uint8_t)((EICRA & ~0x03u) | 0x03u);   // INT0 on rising edge (datasheet §13.2.1)
  settings::load(logger::block);                 // the block buffer is free at boot
  console::begin();
  settings::count_boot();
  console::banner();
  i2c::begin();
  acq::sensors_setup();
  console::report_sensors();
  storage::begin(settings::params.fw.backend, settings::params.fw.sd_cs_pin, logger::block);
#if SD_BACKEND_SDFAT
  if ((settings::params.fw.backend & SD_BACKEND_SD) && (storage::status() & storage::ST_SD_ABSENT))
    uart::print_P(PSTR("# sd absent\n"));
#endif
  wdt_enable(WDTO_1S);
  console::autostart_arm();
  sysinfo::load_begin(clock::micros());
  logger::st.stack_min = 0xFFFF;
}

static void loop() {
  const uint32_t t0 = clock::micros();
  wdt_reset();
  console::poll_commands();
  if (acq::st.acquiring) {
    if (acq::sensors.mpu_h.present) acq::poll();
    else storage::poll();
  }
  acq::sensors_retry();
  console::poll_timers();
  led_update();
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
