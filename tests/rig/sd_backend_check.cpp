// Rig check firmware of the SD backend (firmware/src/storage_sdfat.cpp: SdFat's SdSpiCard
// under the core's sd_fat32), built and run by tests/rig/test_rig_sd.py from the objects of
// `make firmware-sd`, so the adapter is tested apart from the firmware's loop
// (tests/rig/test_firmware_sd.py runs the whole SD image).
// Two runs like the firmware's: open_next, N blocks streamed with the busy poll, close.
// Prints "KEY values" lines (hex) for the test, then stops with cli; sleep.
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <string.h>
#include "clock.h"
#include "storage.h"
#include "storage_sdfat.h"
#include "uart.h"

#ifndef CHECK_BLOCKS
#define CHECK_BLOCKS 300
#endif

static uint8_t g_block[512];

static void hex32(uint32_t v) {
  for (int8_t s = 24; s >= 0; s -= 8) uart::print_hex8((uint8_t)(v >> s));
}
static void kv(const char *key_P, uint32_t a, uint32_t b, uint32_t c) {
  uart::print_P(key_P);
  uart::put(' ');
  hex32(a);
  uart::put(' ');
  hex32(b);
  uart::put(' ');
  hex32(c);
  uart::println();
}

// block k of run r: its number in bytes 0..3, then a pattern (tests/rig/test_rig_sd.py)
static void fill(uint32_t r, uint32_t k) {
  for (uint16_t j = 0; j < 512; j++) g_block[j] = (uint8_t)(j * 7u + k * 13u + r);
  memcpy(g_block, &k, 4);
}

static void run(uint32_t blocks) {
  uint32_t n = 0;
  const uint32_t t0 = clock::micros();
  bool ok = sdcard::open_next(&n, g_block);
  const uint32_t t1 = clock::micros();
  kv(PSTR("SDB_OPEN"), ok, n, ((uint32_t)(uint8_t)sdcard::fs_error() << 8) | sdcard::status());
  if (!ok) return;
  for (uint32_t k = 0; k < blocks && sdcard::logging(); k++) {
    fill(n, k);
    while (sdcard::busy()) {}
    sdcard::write(g_block);
  }
  const uint32_t t2 = clock::micros();
  kv(PSTR("SDB_WRITTEN"), sdcard::blocks_written(), sdcard::status(), 0);
  sdcard::close(g_block);
  const uint32_t t3 = clock::micros();
  kv(PSTR("SDB_CLOSE"), sdcard::status(), (uint8_t)sdcard::fs_error(), 0);
  kv(PSTR("SDB_TIME_US"), t0, t1, t2);  // open start, streaming start, streaming end
  kv(PSTR("SDB_CLOSE_US"), t3, 0, 0);
}

int main() {
  clock::begin();
  uart::begin(500000);
  sei();
  sdcard::begin(10, g_block);
  wdt_disable();  // begin leaves the firmware's 1 s watchdog on; this check sleeps at the end
  kv(PSTR("SDB_BEGIN"), sdcard::status(), sdcard::card(), 0);
  run(CHECK_BLOCKS);
  run(5);
  uart::print_P(PSTR("SDB_DONE\n"));
  uart::flush();
  cli();
  sleep_enable();
  sleep_cpu();
  for (;;) {}
}
