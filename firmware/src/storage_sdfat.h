// storage_sdfat: the SD backend (built only with SD_BACKEND_SDFAT=1). SdFat's SPI card
// driver SdSpiCard (init, sector read/write, streaming CMD25 writes, busy poll) under the
// core's own FAT32 allocator sd_fat32 (SdFat's FAT layer does not fit the UNO's flash).
// One file per run, LOG00001.BIN, LOG00002.BIN ... (highest + 1), preallocated as ONE
// contiguous cluster run (256 MiB, halved down to 1 MiB when the card has no such run);
// the directory entry holds the full size from the start, so after a power cut every
// block that reached the card is inside the file. Then ONE streaming multi-block write
// (writeStart / writeData / writeStop): the FAT is not touched while logging. The card's
// busy state is polled (isBusy) so a 250 ms write stall never blocks the loop; samples
// wait in the MPU FIFO meanwhile. At stop: writeStop, size = blocks written, the rest of
// the preallocation freed (docs/firmware.md "SD backend").
#ifndef SD_STORAGE_SDFAT_H
#define SD_STORAGE_SDFAT_H
#include <stdint.h>

namespace sdcard {
// Initialises the card and mounts its volume: card() tells what it holds. buf: the
// caller's 512-byte block buffer (idle; used for the FAT work only during the call).
void begin(uint8_t cs_pin, uint8_t *buf);
// Creates the next LOGnnnnn.BIN on the mounted volume and starts the streaming write; on
// failure the `# card: ...` line is printed.
bool open_next(uint32_t *run_number, uint8_t *buf);
bool logging();
bool busy();
void write(const uint8_t *block);  // caller checked !busy()
void close(uint8_t *buf);          // writeStop, size = blocks written, free the rest
uint8_t status();                  // storage::ST_* bits
uint8_t card();                    // storage::CARD_*
void report();                     // "# card: ..." line (docs/firmware.md "Card")
int8_t fs_error();                 // last sd_fat32_status_t (0 = none)
uint32_t blocks_written();
}
#endif
