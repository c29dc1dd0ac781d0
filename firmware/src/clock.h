// clock: the MCU time base (Timer1, 4 us ticks), replacing the Arduino core's timer0
// millis()/micros() (saves its 1 kHz interrupt and ~300 B of flash; docs/firmware.md).
// Sample timing never comes from here: samples are paced by the MPU-6050's clock. This
// clock only timestamps blocks and schedules slow work (baro conversions, retries, LED).
#ifndef SD_CLOCK_H
#define SD_CLOCK_H
#include <stdint.h>

#include <avr/io.h>

namespace clock {
extern volatile uint16_t g_overflows;  // Timer1 overflows (clock.cpp)
void begin();                          // Timer1 normal mode, clk/64; overflow + housekeeping tick (16.4 ms,
                                       // wakes the loop: board.h WAKE_SET) interrupts
uint32_t micros();
// micros() for interrupt handlers (interrupts already off): inline, so the handler does
// not have to save every call-clobbered register.
__attribute__((always_inline)) static inline uint32_t micros_in_isr() {
  uint16_t hi = g_overflows;
  const uint16_t lo = TCNT1;
  if ((TIFR1 & (1u << TOV1)) && lo < 0x8000u) hi++;
  return (((uint32_t)hi << 16) | lo) << 2;
}  // microseconds since begin(), 4 us resolution, wraps after 71.6 min
}
#endif
