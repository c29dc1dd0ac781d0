// sd_crc: CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, init and final XOR
// 0xFFFFFFFF; identical to zlib.crc32 / Python's zlib.crc32) used by every log block
// (docs/log-format.md) and the EEPROM parameter image (sd_params).
// Incremental use:  c = sd_crc32_begin(); c = sd_crc32_update(c, p, n); ...; sd_crc32_end(c).
// Two table implementations, both always built and tested against sd_crc32_ref (the
// bitwise reference): split (two 16-entry tables, 128 bytes of flash on the AVR, ~58
// cycles a byte) and table256 (the full table, 1 KB, ~28 cycles a byte). sd_crc32_update
// is table256 where the build defines SD_CRC_TABLE256=1 (the serial image, which has the
// flash), split otherwise (the SD image has not).
#ifndef SD_CRC_H
#define SD_CRC_H
#include <stddef.h>
#include <stdint.h>

static inline uint32_t sd_crc32_begin(void) { return 0xFFFFFFFFUL; }
static inline uint32_t sd_crc32_end(uint32_t state) { return state ^ 0xFFFFFFFFUL; }
uint32_t sd_crc32_update(uint32_t state, const uint8_t *data, size_t len);
uint32_t sd_crc32_update_split(uint32_t state, const uint8_t *data, size_t len);
uint32_t sd_crc32_update_table256(uint32_t state, const uint8_t *data, size_t len);
#ifndef SD_CRC_TABLE256
#define SD_CRC_TABLE256 0
#endif
// One-shot: sd_crc32_end(sd_crc32_update(sd_crc32_begin(), data, len)).
uint32_t sd_crc32(const uint8_t *data, size_t len);
// Bitwise reference (slow, obviously correct), same result as sd_crc32.
uint32_t sd_crc32_ref(const uint8_t *data, size_t len);
#endif
