// sd_flash: constant tables in program memory on the AVR (the UNO's 2 KB of RAM would
// otherwise hold a copy of every `static const` table), plain memory on the host.
// Read them only through these accessors (LPM on the AVR, ATmega328P datasheet §31 "LPM").
#ifndef SD_FLASH_H
#define SD_FLASH_H
#include <stdint.h>

#if defined(__AVR__)
#define SD_FLASH __attribute__((__progmem__))
static inline uint8_t sd_flash_u8(const void *p) {
  uint8_t v;
  __asm__ __volatile__("lpm %0, Z" : "=r"(v) : "z"(p));
  return v;
}
static inline uint16_t sd_flash_u16(const void *p) {
  uint16_t v;
  __asm__ __volatile__("lpm %A0, Z+\n\tlpm %B0, Z" : "=r"(v), "+z"(p));
  return v;
}
static inline uint32_t sd_flash_u32(const void *p) {
  uint32_t v;
  __asm__ __volatile__("lpm %A0, Z+\n\tlpm %B0, Z+\n\tlpm %C0, Z+\n\tlpm %D0, Z" : "=r"(v), "+z"(p));
  return v;
}
#else
#define SD_FLASH
static inline uint8_t sd_flash_u8(const void *p) { return *(const uint8_t *)p; }
static inline uint16_t sd_flash_u16(const void *p) { return *(const uint16_t *)p; }
static inline uint32_t sd_flash_u32(const void *p) { return *(const uint32_t *)p; }
#endif
#endif
