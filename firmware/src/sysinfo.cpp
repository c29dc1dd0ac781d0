// sysinfo: see sysinfo.h. Runs in .init3, after crt sets SP and r1 (avr-libc "Memory
// Sections": .init2 sets up the stack, .init3 is free for the application).
#include "sysinfo.h"
#include <avr/io.h>
#include <avr/wdt.h>
#include "board.h"
#include "sd_crc.h"

extern uint8_t __heap_start;  // linker: end of .bss/.noinit (no heap in use)

static uint8_t g_reset_cause __attribute__((section(".noinit")));
uint32_t sysinfo::boot_entropy __attribute__((section(".noinit")));

extern "C" void sd_early_init(void) __attribute__((naked, used, section(".init3")));
extern "C" void sd_early_init(void) {
  uint8_t cause = MCUSR;
  if (cause == 0) {
    // Optiboot clears MCUSR and hands its copy over in r2
    __asm__ __volatile__("mov %0, r2" : "=r"(cause));
  }
  g_reset_cause = cause;
  MCUSR = 0;
  wdt_disable();  // after a watchdog reset the WDT stays on at 16 ms
  // SRAM as found (the .data copy and .bss clear run after .init3): its first 508 bytes,
  // the static data of the previous run (clocks, counters, states) after a reset, the
  // cells' random start state after power-up (508: the length every block CRC has)
  sysinfo::boot_entropy = sd_crc32((const uint8_t *)RAMSTART, 508);
  // Paint from the end of static data to just below the current stack pointer.
  uint8_t *p = &__heap_start;
  uint8_t *const end = (uint8_t *)SP - 4;
  while (p < end) *p++ = SD_STACK_PAINT;
}

namespace sysinfo {
const char kFirmwareVersion[] PROGMEM = SD_FIRMWARE_VERSION;  // flash (sd_cmd `version` too)

uint8_t reset_cause() { return g_reset_cause & 0x0F; }

uint16_t stack_untouched() {
  const uint8_t *p = &__heap_start;
  const uint8_t *const top = (const uint8_t *)RAMEND;
  uint16_t n = 0;
  while (p + n < top && p[n] == SD_STACK_PAINT) n++;
  return n;
}

uint16_t stack_free_now() { return (uint16_t)(SP - (uint16_t)&__heap_start); }

load_t load;
}  // namespace sysinfo
