// sd_crc: CRC-32/IEEE (reflected 0xEDB88320), split-table version and bitwise reference.
#include "sd_crc.h"

// The tables live in flash on the AVR (saves 128 bytes of the UNO's 2 KB RAM), sd_flash.h.
#include "sd_flash.h"
#define SD_CRC_FLASH SD_FLASH
static inline uint32_t crc_table_read(const uint8_t *p) { return sd_flash_u32(p); }  // 4-aligned entry

// Byte-wise CRC with the 256-entry table split in two 16-entry halves (128 bytes, in
// flash on AVR): T[x] = T[x & 0x0F] ^ T[x & 0xF0] because the CRC is linear. A shift by
// 8 is a byte move on the AVR, so this is about twice as fast as two nibble steps.
static const uint32_t k_crc_lo[16] SD_CRC_FLASH = {
    0x00000000UL, 0x77073096UL, 0xEE0E612CUL, 0x990951BAUL, 0x076DC419UL, 0x706AF48FUL,
    0xE963A535UL, 0x9E6495A3UL, 0x0EDB8832UL, 0x79DCB8A4UL, 0xE0D5E91EUL, 0x97D2D988UL,
    0x09B64C2BUL, 0x7EB17CBDUL, 0xE7B82D07UL, 0x90BF1D91UL,
};
static const uint32_t k_crc_hi[16] SD_CRC_FLASH = {
    0x00000000UL, 0x1DB71064UL, 0x3B6E20C8UL, 0x26D930ACUL, 0x76DC4190UL, 0x6B6B51F4UL,
    0x4DB26158UL, 0x5005713CUL, 0xEDB88320UL, 0xF00F9344UL, 0xD6D6A3E8UL, 0xCB61B38CUL,
    0x9B64C2B0UL, 0x86D3D2D4UL, 0xA00AE278UL, 0xBDBDF21CUL,
};

uint32_t sd_crc32_update_split(uint32_t crc, const uint8_t *data, size_t len) {
  if (!data) return crc;
  const uint8_t *lo = (const uint8_t *)k_crc_lo, *hi = (const uint8_t *)k_crc_hi;
  while (len--) {
    uint8_t x = (uint8_t)((uint8_t)crc ^ *data++);
    uint8_t lo_off = (uint8_t)((x & 0x0Fu) << 2);  // byte offsets of the 4-byte entries
    uint8_t hi_off = (uint8_t)((x >> 2) & 0x3Cu);
    crc = (crc >> 8) ^ crc_table_read(lo + lo_off) ^ crc_table_read(hi + hi_off);
  }
  return crc;
}

// Byte-wise CRC with the full 256-entry table, stored byte-sliced: k_crc_t[k][x] is byte k of
// T[x], each slice 256-byte aligned, so on the AVR the slice is the high byte of the table
// address and x the low byte (no address arithmetic): ~28 cycles a byte instead of ~58,
// for 1 KB of flash. The entries are computed at compile time from the bitwise rule.
static constexpr uint32_t crc_bit(uint32_t c) { return (c >> 1) ^ (0xEDB88320UL & (0UL - (c & 1UL))); }
static constexpr uint32_t crc_entry(uint32_t c, int bits) {
  return bits ? crc_entry(crc_bit(c), bits - 1) : c;
}
#define CRC_E(k, x)   (uint8_t)(crc_entry((x), 8) >> (8 * (k)))
#define CRC_E4(k, x)  CRC_E(k, x), CRC_E(k, x + 1), CRC_E(k, x + 2), CRC_E(k, x + 3)
#define CRC_E16(k, x) CRC_E4(k, x), CRC_E4(k, x + 4), CRC_E4(k, x + 8), CRC_E4(k, x + 12)
#define CRC_E64(k, x) CRC_E16(k, x), CRC_E16(k, x + 16), CRC_E16(k, x + 32), CRC_E16(k, x + 48)
#define CRC_E256(k) \
  { CRC_E64(k, 0u), CRC_E64(k, 64u), CRC_E64(k, 128u), CRC_E64(k, 192u) }
static const uint8_t k_crc_t[4][256] SD_CRC_FLASH
    __attribute__((aligned(256))) = {CRC_E256(0), CRC_E256(1), CRC_E256(2), CRC_E256(3)};

uint32_t sd_crc32_update_table256(uint32_t crc, const uint8_t *data, size_t len) {
  if (!data || len == 0) return crc;
  uint8_t b0 = (uint8_t)crc, b1 = (uint8_t)(crc >> 8), b2 = (uint8_t)(crc >> 16), b3 = (uint8_t)(crc >> 24);
#if defined(__AVR__)
  // crc = (crc >> 8) ^ T[(uint8_t)crc ^ byte], one byte of T per slice (Z = slice:x)
  __asm__ __volatile__(
      "1:\n\t"
      "ld __tmp_reg__, %a[p]+\n\t"
      "eor __tmp_reg__, %[b0]\n\t"
      "mov r30, __tmp_reg__\n\t"
      "ldi r31, hi8(%[t])\n\t"
      "lpm %[b0], Z\n\t"
      "eor %[b0], %[b1]\n\t"
      "inc r31\n\t"
      "lpm %[b1], Z\n\t"
      "eor %[b1], %[b2]\n\t"
      "inc r31\n\t"
      "lpm %[b2], Z\n\t"
      "eor %[b2], %[b3]\n\t"
      "inc r31\n\t"
      "lpm %[b3], Z\n\t"
      "sbiw %[n], 1\n\t"
      "brne 1b\n\t"
      : [b0] "+r"(b0), [b1] "+r"(b1), [b2] "+r"(b2), [b3] "+r"(b3), [p] "+x"(data), [n] "+w"(len)
      : [t] "i"(k_crc_t)
      : "r30", "r31");
#else
  while (len--) {
    const uint8_t x = (uint8_t)(b0 ^ *data++);
    b0 = (uint8_t)(b1 ^ k_crc_t[0][x]);
    b1 = (uint8_t)(b2 ^ k_crc_t[1][x]);
    b2 = (uint8_t)(b3 ^ k_crc_t[2][x]);
    b3 = k_crc_t[3][x];
  }
#endif
  return (uint32_t)b0 | ((uint32_t)b1 << 8) | ((uint32_t)b2 << 16) | ((uint32_t)b3 << 24);
}

uint32_t sd_crc32_update(uint32_t crc, const uint8_t *data, size_t len) {
#if SD_CRC_TABLE256
  return sd_crc32_update_table256(crc, data, len);
#else
  return sd_crc32_update_split(crc, data, len);
#endif
}

uint32_t sd_crc32(const uint8_t *data, size_t len) {
  return sd_crc32_end(sd_crc32_update(sd_crc32_begin(), data, len));
}

uint32_t sd_crc32_ref(const uint8_t *data, size_t len) {
  uint32_t crc = 0xFFFFFFFFUL;
  for (size_t i = 0; data && i < len; ++i) {
    crc ^= data[i];
    for (int b = 0; b < 8; ++b) crc = (crc >> 1) ^ (0xEDB88320UL & (0UL - (crc & 1UL)));
  }
  return crc ^ 0xFFFFFFFFUL;
}
