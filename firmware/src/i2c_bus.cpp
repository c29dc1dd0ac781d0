// i2c_bus: see i2c_bus.h. A TWI master (ATmega328P datasheet §22.6-22.7, status codes
// Tables 22-2/22-3). Deviation from "Wire + setWireTimeout" (docs/firmware.md "I2C"): the
// Wire library (TwoWire + twi.c, ~2 KB flash, 160 B RAM) does not fit next to the core on
// the UNO; this driver keeps what was asked of it: 400 kHz, a timeout on every wait of
// every transfer, and bus recovery when a slave holds SDA low. Like Wire, a transfer
// blocks its caller, but the CPU sleeps (idle mode) while each byte is on the bus: the TWI
// interrupt wakes it when TWINT sets, Timer1 compare B when the wait times out.
#include "i2c_bus.h"
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <util/delay.h>
#include <util/twi.h>
#include "board.h"

namespace i2c {
stats_t stats;
uint8_t read_partial;

// One byte at 400 kHz is 22.5 us (360 cycles): no TWINT within 100 Timer1 ticks (400 us,
// clock.h: 4 us per tick) means the bus is stuck, not slow.
static const uint16_t kTimeoutTicks = 100;
// The STOP bit clears within one SCL period; a poll pass is ~6 cycles.
static const uint16_t kStopPasses = 1000;

// A4 = PC4 = SDA, A5 = PC5 = SCL (datasheet §1.1.3).
#define SDA_BIT 4
#define SCL_BIT 5

static void setup_twi() {
  PORTC |= (uint8_t)((1u << SDA_BIT) | (1u << SCL_BIT));  // internal pull-ups (GY-87 has 4k7 too)
  TWSR = 0;                                               // prescaler 1
  TWBR = (uint8_t)((F_CPU / 400000UL - 16u) / 2u);        // SCL = F_CPU / (16 + 2 TWBR) = 400 kHz
  TWCR = (uint8_t)(1u << TWEN);
}

void begin() {
  setup_twi();
  // Idle is the only sleep mode the firmware uses, and SLEEP appears only in the two wait
  // loops (here and the main loop's): the sleep-enable bit is set once and left set.
  set_sleep_mode(SLEEP_MODE_IDLE);
  sleep_enable();
  TIMSK1 |= (uint8_t)(1u << OCIE1B);  // after clock::begin(): the timeout wake-up
}

// TWINT set: only wakes go(). TWIE off (TWINT stays set: it is cleared by writing a one;
// datasheet §22.9.2), or the level-triggered TWI interrupt would re-enter at once. It runs
// once per byte on the bus, so it is written by hand (no instruction here changes SREG):
// ~20 cycles (interrupt entry included) instead of ~45. D6 (busy) is raised like in every
// handler (board.h).
ISR(TWI_vect, ISR_NAKED) {
  asm volatile(
      "sbi %[portd], %[busy]\n\t"
      "push r24\n\t"
      "ldi r24, %[twen]\n\t"
      "sts %[twcr], r24\n\t"
      "pop r24\n\t"
      "reti\n\t" ::[portd] "I"(_SFR_IO_ADDR(PORTD)),
      [busy] "I"(SD_PIN_MARK_BUSY), [twen] "n"(1 << TWEN), [twcr] "n"(_SFR_MEM_ADDR(TWCR)));
}

// Wakes go() when a wait times out (OCIE1B stays on: between transfers it fires once per
// Timer1 period, 262 ms, and costs a RETI).
EMPTY_INTERRUPT(TIMER1_COMPB_vect);

// Starts one TWI step (control bits `ctl` | TWINT | TWEN | TWIE) and sleeps until TWINT;
// returns the status code, or 0 on timeout. The stage markers stay as they are; D6 (busy)
// is low while the CPU sleeps. Timer1's 16-bit registers are only touched with interrupts
// off (the INT0 handler reads TCNT1: shared TEMP register, datasheet §16.3).
static uint8_t go(uint8_t ctl) {
  cli();
  const uint16_t t0 = TCNT1;
  OCR1B = (uint16_t)(t0 + kTimeoutTicks);
  TWCR = (uint8_t)(ctl | (1u << TWINT) | (1u << TWEN) | (1u << TWIE));
  while (!(TWCR & (1u << TWINT))) {  // (a byte takes 360 cycles: never set yet here)
    BUSY_OFF();
    sei();  // SEI + SLEEP: no wake-up is missed
    sleep_cpu();
    BUSY_ON();
    cli();
    if (!(TWCR & (1u << TWINT)) && (uint16_t)(TCNT1 - t0) >= kTimeoutTicks) {
      TWCR = (uint8_t)(1u << TWEN);  // TWIE off
      sei();
      return 0;
    }
  }
  sei();
  return (uint8_t)(TWSR & 0xF8u);
}

static void stop() {
  TWCR = (uint8_t)((1u << TWINT) | (1u << TWEN) | (1u << TWSTO));
  for (uint16_t i = 0; i < kStopPasses && (TWCR & (1u << TWSTO)); i++) {}
}

static bool fail(uint8_t status) {
  if (stats.errors != 0xFFFF) stats.errors++;
  if (status == 0) {  // timeout: bus stuck
    recover();
  } else {
    stop();
  }
  return false;
}

static uint8_t start(uint8_t sla) {
  uint8_t st = go((uint8_t)(1u << TWSTA));
  if (st != TW_START && st != TW_REP_START) return st ? st : 0;
  TWDR = sla;
  return go(0);
}

static uint8_t send(uint8_t b) {
  TWDR = b;
  return go(0);
}

bool write_regs(uint8_t addr, uint8_t reg, const uint8_t *values, uint8_t n) {
  uint8_t st = start((uint8_t)(addr << 1));
  if (st != TW_MT_SLA_ACK) return fail(st);
  if ((st = send(reg)) != TW_MT_DATA_ACK) return fail(st);
  for (uint8_t i = 0; i < n; i++)
    if ((st = send(values[i])) != TW_MT_DATA_ACK) return fail(st);
  stop();
  return true;
}

bool write_reg(uint8_t addr, uint8_t reg, uint8_t value) { return write_regs(addr, reg, &value, 1); }

bool read_regs(uint8_t addr, uint8_t reg, uint8_t *out, uint8_t n) {
  read_partial = 0;
  uint8_t st = start((uint8_t)(addr << 1));
  if (st != TW_MT_SLA_ACK) return fail(st);
  if ((st = send(reg)) != TW_MT_DATA_ACK) return fail(st);
  st = start((uint8_t)((addr << 1) | 1u));  // repeated start, read
  if (st != TW_MR_SLA_ACK) return fail(st);
  for (uint8_t i = 0; i < n; i++) {
    const bool last = (uint8_t)(i + 1u) == n;
    st = go(last ? 0u : (uint8_t)(1u << TWEA));
    if (st != (last ? TW_MR_DATA_NACK : TW_MR_DATA_ACK)) {
      read_partial = 1;  // bytes may have left the slave
      return fail(st);
    }
    out[i] = TWDR;
  }
  stop();
  return true;
}

bool probe(uint8_t addr) {
  const uint8_t st = start((uint8_t)(addr << 1));
  if (st != TW_MT_SLA_ACK) return fail(st);
  stop();
  return true;
}

// Open drain emulated: input with pull-up = released, output low = driven.
static inline void line_release(uint8_t bit) {
  DDRC &= (uint8_t) ~(1u << bit);
  PORTC |= (uint8_t)(1u << bit);
}
static inline void line_low(uint8_t bit) {
  PORTC &= (uint8_t) ~(1u << bit);
  DDRC |= (uint8_t)(1u << bit);
}

void recover() {
  if (stats.recoveries != 0xFFFF) stats.recoveries++;
  TWCR = 0;  // TWI off: the pins are plain GPIO again
  // UM10204 §3.1.16 bus clear: up to 9 clocks until the slave releases SDA, then STOP.
  line_release(SDA_BIT);
  line_release(SCL_BIT);
  _delay_us(5);
  for (uint8_t i = 0; i < 9 && !(PINC & (1u << SDA_BIT)); i++) {
    line_low(SCL_BIT);
    _delay_us(5);
    line_release(SCL_BIT);
    _delay_us(5);
  }
  line_low(SDA_BIT);  // STOP: SDA low -> high while SCL high
  _delay_us(5);
  line_release(SDA_BIT);
  _delay_us(5);
  setup_twi();
}
}  // namespace i2c
