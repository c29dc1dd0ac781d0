// clock: see clock.h. ATmega328P datasheet §16 (Timer/Counter1): normal mode, prescaler 64
// (CS11|CS10) -> 250 kHz = 4 us per tick, overflow every 65536 ticks = 262.144 ms.
#include "clock.h"
#include <avr/interrupt.h>
#include <avr/io.h>
#include "board.h"

// Test builds only: start the clock near its 2^32 us wrap (reliability campaign
// `counter-wrap`, e.g. -DSD_CLOCK_START_US=0xFFB3B4C0UL = 5 s before the wrap). The value
// is split into Timer1 overflows (2^18 us each) and the TCNT1 count (4 us per tick);
// micros() then reads SD_CLOCK_START_US right after begin(). micros() uses only the low
// 14 bits of g_overflows (clock.h), so a preset also sets the top two: the uint16 counter
// itself then wraps (0xFFFF -> 0) at the same instant as micros(). Default 0: normal firmware.
#ifndef SD_CLOCK_START_US
#define SD_CLOCK_START_US 0UL
#endif
#define SD_CLOCK_START_TICKS ((uint32_t)(SD_CLOCK_START_US) >> 2)
#if (SD_CLOCK_START_US) != 0
#define SD_CLOCK_START_OVERFLOWS ((uint16_t)((SD_CLOCK_START_TICKS >> 16) | 0xC000u))
#else
#define SD_CLOCK_START_OVERFLOWS 0u
#endif

namespace clock {
volatile uint16_t g_overflows = SD_CLOCK_START_OVERFLOWS;
}

ISR(TIMER1_OVF_vect) {
  ISR_BUSY_ENTER();
  clock::g_overflows++;
}

// Housekeeping tick every 4096 ticks (16.4 ms): only wakes the loop from idle sleep so
// LED codes, retries, timeouts and SD polling advance while no sample arrives.
ISR(TIMER1_COMPA_vect) {
  ISR_BUSY_ENTER();
  OCR1A += 4096u;
  WAKE_SET();
}

namespace clock {
void begin() {
  TCCR1A = 0;
  OCR1A = (uint16_t)(SD_CLOCK_START_TICKS + 4096u);
  TCCR1B = (uint8_t)((1u << CS11) | (1u << CS10));
#if (SD_CLOCK_START_US) != 0
  // test build only: the clock preset (the default build has no TCNT1 write). After the clock
  // select: on the virtual rig a TCNT1 value written before it was lost (simavr restarts
  // the count on the TCCR1B write; measured), a real ATmega328P keeps it either way.
  TCNT1 = (uint16_t)SD_CLOCK_START_TICKS;
#endif
  TIFR1 = (uint8_t)((1u << TOV1) | (1u << OCF1A));
  TIMSK1 = (uint8_t)((1u << TOIE1) | (1u << OCIE1A));
}

uint32_t micros() {
  const uint8_t sreg = SREG;
  cli();
  const uint32_t t = micros_in_isr();  // an overflow pending but not yet counted included
  SREG = sreg;
  return t;
}
}  // namespace clock
