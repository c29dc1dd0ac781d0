// storage: where finished 512-byte blocks go. Serial backend (always built): the UART sends
// the block zero-copy from the caller's buffer. SD backend (SD_BACKEND_SDFAT=1, built by
// `pio run -e uno` / `make firmware-sd`): SdFat's SdSpiCard driver + the core's sd_fat32, one
// preallocated contiguous file per run, written as a streaming multi-block write so the FAT
// is never touched while logging.
// The caller owns ONE block buffer: after submit() it must not touch it until ready().
// While it waits, samples accumulate in the MPU-6050 FIFO (docs/firmware.md "buffering").
#ifndef SD_STORAGE_H
#define SD_STORAGE_H
#include <stdint.h>

// The serial backend is always built. (Do not define SD_BACKEND_SERIAL on the command line:
// it is the name of sd_log.h's backend bit.)
#ifndef SD_BACKEND_SDFAT
#define SD_BACKEND_SDFAT 0
#endif

namespace storage {
enum {               // status bits
  ST_SD_ABSENT = 1,  // no card / init failed (LED code; serial still works)
  ST_SD_ERROR = 2,   // no usable volume, or a write failed
  ST_SD_FULL = 4,    // no room for a file, or the preallocated file full: SD logging stopped, serial goes on
  ST_SD_LOGGING = 8  // a file is open
};
// What the card holds (card(); the `# card: ...` line and the LED code, docs/firmware.md
// "Card"). The order is the LED's flash count.
enum {
  CARD_OK = 0,
  CARD_NONE,            // no card answers (or wiring, sd_cs_pin)
  CARD_FULL,            // no contiguous 1 MiB, root directory full, LOG99999.BIN, file full
  CARD_FAT16,           // FAT12/16 volume (SD formatter, cards <= 2 GB); from here on: reformat
  CARD_EXFAT,           // exFAT volume (SD formatter, cards >= 64 GB)
  CARD_SMALL_CLUSTERS,  // FAT32 with clusters < 8 KiB (SD_FAT32_MIN_CLUSTER_LOG2)
  CARD_ERROR            // unreadable, not FAT at all, broken, or a write failed
};
// backends: SD_BACKEND_* bits from sd_log.h (SD requested, serial requested).
// block_buf: the caller's 512-byte block buffer, lent to the SD backend for its FAT work
// inside start_run() and stop_run() (it is idle then).
void begin(uint8_t backends, uint8_t sd_cs_pin, uint8_t *block_buf);
// Opens the run: SD -> next free LOGnnnnn.BIN; returns the run number (file number, or
// `fallback_run` when there is no SD file).
uint32_t start_run(uint32_t fallback_run);
bool ready();                       // the block buffer may be reused
void submit(const uint8_t *block);  // hand a finished block to every active backend
void poll();                        // advance a write waiting for the card
void stop_run();                    // after the last block: close the file (writeStop, truncate)
uint8_t status();                   // ST_* bits
uint8_t card();                     // CARD_* (SD requested and built; else CARD_OK)
void report_card();                 // "# card: <what>; <what to do>" (SD requested and built)
uint8_t active_backends();          // SD_BACKEND_* actually in use
uint32_t sd_blocks_written();
}
#endif
