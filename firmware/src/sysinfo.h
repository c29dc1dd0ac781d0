// sysinfo: what the firmware knows of itself: its version string, the reset cause captured
// before main(), stack painting (docs/firmware.md) and the CPU load of the loop.
// May call: nothing else in the glue.
#ifndef SD_SYSINFO_H
#define SD_SYSINFO_H
#include <avr/pgmspace.h>
#include <stdint.h>

#define SD_STACK_PAINT 0xA5
namespace sysinfo {
extern const char kFirmwareVersion[] PROGMEM;   // SD_FIRMWARE_VERSION (board.h), in flash
uint8_t reset_cause();          // MCUSR bits at boot (PORF 1, EXTRF 2, BORF 4, WDRF 8)
// Bytes between the end of static data and the deepest stack use that still hold the
// paint pattern: RAM never touched since boot.
uint16_t stack_untouched();
uint16_t stack_free_now();      // SP - end of static data
// CPU load over 1 s windows (for `status`; the rig measures D6 directly): the loop adds
// the time of every pass (t0 = its start).
void load_begin(uint32_t now_us);
void load_account(uint32_t t0_us, uint32_t t1_us);
uint16_t load_permille();
}
#endif
