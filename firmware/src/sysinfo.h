// sysinfo: what the firmware knows of itself: its version string, the reset cause and the
// boot entropy captured before main(), stack painting (docs/firmware.md) and the CPU load
// of the loop.
// May call: nothing else in the glue.
#ifndef SD_SYSINFO_H
#define SD_SYSINFO_H
#include <avr/pgmspace.h>
#include <stdint.h>

#define SD_STACK_PAINT 0xA5
namespace sysinfo {
extern const char kFirmwareVersion[] PROGMEM;  // SD_FIRMWARE_VERSION (board.h), in flash
uint8_t reset_cause();                         // MCUSR bits at boot (PORF 1, EXTRF 2, BORF 4, WDRF 8)
// CRC-32 of the first 508 bytes of SRAM as found at reset, before the C start-up
// initialises them: after power-up the cells' random start state, after a watchdog or
// external reset the previous run's static data (clocks, counters). One input of the run
// identity (sd_log_header_seal).
extern uint32_t boot_entropy;
// Bytes between the end of static data and the deepest stack use that still hold the
// paint pattern: RAM never touched since boot.
uint16_t stack_untouched();
uint16_t stack_free_now();  // SP - end of static data
// CPU load over 1 s windows (for `status`; the rig measures the sleep directly): the loop
// adds the time of every pass (t0 = its start). Inline: it runs after every wake-up.
struct load_t {
  uint32_t busy_us;
  uint32_t window_start_us;
  uint16_t permille;  // of the last complete window
};
extern load_t load;
__attribute__((always_inline)) inline void load_account(uint32_t t0_us, uint32_t t1_us) {
  load.busy_us += t1_us - t0_us;
  if ((uint32_t)(t1_us - load.window_start_us) >= 1000000UL) {
    load.permille = (uint16_t)(load.busy_us / ((t1_us - load.window_start_us) / 1000u));
    load.busy_us = 0;
    load.window_start_us = t1_us;
  }
}
}
#endif
