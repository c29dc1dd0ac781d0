// storage: backend fan-out (see storage.h).
#include "storage.h"
#include "board.h"
#include "sd_log.h"
#include "uart.h"
#if SD_BACKEND_SDFAT
#include "storage_sdfat.h"
#endif

namespace storage {
static uint8_t g_backends;
#if SD_BACKEND_SDFAT
static const uint8_t *g_sd_pending;  // block waiting for the card to leave busy
static uint8_t *g_buf;               // the caller's block buffer (FAT work at start/stop)
#endif

void begin(uint8_t backends, uint8_t sd_cs_pin, uint8_t *block_buf) {
  g_backends = backends;
#if SD_BACKEND_SDFAT
  g_buf = block_buf;
  if (backends & SD_BACKEND_SD) sdcard::begin(sd_cs_pin, block_buf);
#else
  (void)sd_cs_pin;
  (void)block_buf;
#endif
}

uint32_t start_run(uint32_t fallback_run) {
#if SD_BACKEND_SDFAT
  if (g_backends & SD_BACKEND_SD) {
    uint32_t run = 0;
    if (sdcard::open_next(&run, g_buf)) return run;
  }
#endif
  return fallback_run;
}

bool ready() {
#if SD_BACKEND_SDFAT
  if (g_sd_pending) poll();
  if (g_sd_pending) return false;
#endif
  return !uart::block_busy();
}

// Serial gets the blocks when selected, and always when there is no SD file to write
// (card absent, full, failed, or the SdFat backend not built): nothing is dropped silently.
static bool serial_on() {
#if SD_BACKEND_SDFAT
  return (g_backends & SD_BACKEND_SERIAL) || !sdcard::logging();
#else
  return true;
#endif
}

void submit(const uint8_t *block) {
  if (serial_on()) uart::send_block(block, SD_LOG_BLOCK_SIZE);
#if SD_BACKEND_SDFAT
  if ((g_backends & SD_BACKEND_SD) && sdcard::logging()) {
    g_sd_pending = block;
    poll();
  }
#endif
  (void)block;
}

void poll() {
#if SD_BACKEND_SDFAT
  if (!g_sd_pending) return;
  if (!sdcard::logging()) {
    g_sd_pending = 0;
    return;
  }
  if (sdcard::busy()) return;  // card still programming: try next loop
  STOR_ON();
  sdcard::write(g_sd_pending);
  STOR_OFF();
  g_sd_pending = 0;
#endif
}

void stop_run() {
  uart::flush();  // the last block leaves the shared buffer
#if SD_BACKEND_SDFAT
  while (g_sd_pending) poll();
  sdcard::close(g_buf);  // FAT work in the (now idle) block buffer
#endif
}

uint8_t status() {
#if SD_BACKEND_SDFAT
  return sdcard::status();
#else
  return 0;
#endif
}

uint8_t card() {
#if SD_BACKEND_SDFAT
  if (g_backends & SD_BACKEND_SD) return sdcard::card();
#endif
  return 0;
}

void report_card() {
#if SD_BACKEND_SDFAT
  if (g_backends & SD_BACKEND_SD) sdcard::report();
#endif
}

uint8_t active_backends() {
  uint8_t b = serial_on() ? (uint8_t)SD_BACKEND_SERIAL : (uint8_t)0;
#if SD_BACKEND_SDFAT
  if ((g_backends & SD_BACKEND_SD) && sdcard::logging()) b |= SD_BACKEND_SD;
#endif
  return b;
}

uint32_t sd_blocks_written() {
#if SD_BACKEND_SDFAT
  return sdcard::blocks_written();
#else
  return 0;
#endif
}
}  // namespace storage
