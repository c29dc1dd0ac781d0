// board: UNO pin map (docs/architecture.md §3), the marker pins and the glue's one
// inlining attribute (FW_INLINE).
// Markers are single `sbi`/`cbi` instructions on PORTD (2 cycles each, ATmega328P
// datasheet §14.2.2), so the rig measures stage times almost for free.
#ifndef SD_BOARD_H
#define SD_BOARD_H
#include <avr/io.h>
#include <stdint.h>

#define SD_PIN_MPU_INT   2  // D2 = PD2 = INT0, MPU-6050 INT (data ready)
#define SD_PIN_MARK_ACQ  3  // D3 = PD3: high while the sensors are read
#define SD_PIN_MARK_FUSE 4  // D4 = PD4: high during sd_fusion_step
#define SD_PIN_MARK_STOR 5  // D5 = PD5: high while a block goes to storage
#define SD_PIN_MARK_BUSY 6  // D6 = PD6: high whenever the loop works (CPU load)
#define SD_PIN_LED       7  // D7 = PD7: status LED
// D9 = PB1: optional stop button to GND (internal pull-up; no button = never pressed).
// Not usable with sd_cs_pin 9 (the pin is the card's then).
#define SD_PIN_BUTTON 9
#define BUTTON_BIT    1                                       // PB1
#define BUTTON_INIT() (PORTB |= (uint8_t)(1u << BUTTON_BIT))  // pull-up (pins are inputs at reset)
#define BUTTON_UP()   ((PINB & (1u << BUTTON_BIT)) != 0)

#define MARK_ON(bit)  (PORTD |= (uint8_t)(1u << (bit)))
#define MARK_OFF(bit) (PORTD &= (uint8_t) ~(1u << (bit)))

#define ACQ_ON()   MARK_ON(SD_PIN_MARK_ACQ)
#define ACQ_OFF()  MARK_OFF(SD_PIN_MARK_ACQ)
#define FUSE_ON()  MARK_ON(SD_PIN_MARK_FUSE)
#define FUSE_OFF() MARK_OFF(SD_PIN_MARK_FUSE)
#define STOR_ON()  MARK_ON(SD_PIN_MARK_STOR)
#define STOR_OFF() MARK_OFF(SD_PIN_MARK_STOR)
#define BUSY_ON()  MARK_ON(SD_PIN_MARK_BUSY)
#define BUSY_OFF() MARK_OFF(SD_PIN_MARK_BUSY)
#define LED_ON()   MARK_ON(SD_PIN_LED)
#define LED_OFF()  MARK_OFF(SD_PIN_LED)

// Wake-up flag of the main loop's idle sleep: bit 0 of GPIOR0 (bit-addressable I/O, so
// setting it is one SBI that changes no register or flag). Set by every interrupt after
// which the loop has work: data ready (INT0), a received byte, the housekeeping tick, the
// end of a block on the UART. Other interrupts (each UART byte, the TWI) send the CPU
// straight back to sleep after a 2-instruction check.
#define SD_WAKE_BIT    0
#define WAKE_SET()     (GPIOR0 |= (uint8_t)(1u << SD_WAKE_BIT))
#define WAKE_CLEAR()   (GPIOR0 &= (uint8_t) ~(1u << SD_WAKE_BIT))
#define WAKE_PENDING() ((GPIOR0 & (1u << SD_WAKE_BIT)) != 0)

// Interrupt handlers count as busy time: they raise D6 on entry and leave it high. A handler
// either interrupts running code (D6 high already) or wakes the CPU from one of the two
// idle waits (main loop, i2c go()), which lower D6 only right before SLEEP and raise it
// again right after it: the CPU runs from the handler's entry to the next SLEEP, so D6 stays
// high for exactly that time and no handler has to restore it (there is no exit macro).
#define ISR_BUSY_ENTER() BUSY_ON()

#define SD_FIRMWARE_VERSION "strapdown-0.1.0"

// The glue is built without inlining (avr.mk AVR_GLUE_OPT -fno-inline: smaller). FW_INLINE
// marks the few static functions that make the image smaller inlined all the same (each
// measured under avr-gcc 5.4 and 7.3, docs/budgets.md "Under both compilers").
#define FW_INLINE __attribute__((always_inline)) inline

// Chip axes -> body axes (x forward, y right, z down): on the GY-87 lying component side
// up, the MPU-6050 and the HMC5883L (and the QMC5883L clone) have Z up out of the package,
// so body = diag(1, -1, -1) chip (docs/scenarios.md "Chip axes"): sd_log_chip_to_body in
// the core, which also judges saturation on the chip value before the flip.
#endif
