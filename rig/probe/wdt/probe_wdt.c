/* Watchdog probe: checks that an MCU reset (watchdog) leaves the GY-87 parts running
 * (they are powered on their own) and that the rig keeps simulating them.
 * Boot 0 configures the MPU for 250 Hz data-ready, counts INT pulses, then lets the
 * watchdog bite; boot 1 counts INT pulses again without configuring anything. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/delay.h>
#include <stdint.h>

static uint8_t boots __attribute__((section(".noinit")));

static void putc_(char c) {
  while (!(UCSR0A & (1 << UDRE0)))
    ;
  UDR0 = (uint8_t)c;
}
static void puts_(const char *s) {
  while (*s) putc_(*s++);
}
static void dec(uint16_t v) {
  char b[6];
  int n = 0;
  do {
    b[n++] = (char)('0' + v % 10);
    v /= 10;
  } while (v);
  while (n) putc_(b[--n]);
}

static int twi_wait(void) {
  uint32_t n = 0;
  while (!(TWCR & (1 << TWINT)))
    if (++n > 100000UL) return -1;
  return TWSR & 0xF8;
}
static void wreg(uint8_t reg, uint8_t v) {
  TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN);
  twi_wait();
  TWDR = 0x68 << 1;
  TWCR = (1 << TWINT) | (1 << TWEN);
  twi_wait();
  TWDR = reg;
  TWCR = (1 << TWINT) | (1 << TWEN);
  twi_wait();
  TWDR = v;
  TWCR = (1 << TWINT) | (1 << TWEN);
  twi_wait();
  TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN);
}

static uint16_t count_int_20ms(void) {
  uint16_t n = 0;
  uint8_t last = PIND & (1 << 2);
  for (uint16_t i = 0; i < 20000; i++) { /* ~20 ms of 1 us polls */
    uint8_t now = PIND & (1 << 2);
    if (now && !last) n++;
    last = now;
    _delay_us(1);
  }
  return n;
}

int main(void) {
  uint8_t cause = MCUSR;
  MCUSR = 0;
  wdt_disable();
  if (!(cause & (1 << WDRF))) boots = 0;
  UCSR0A = 1 << U2X0;
  UBRR0 = 1;
  UCSR0B = 1 << TXEN0;
  UCSR0C = 3 << UCSZ00;
  TWSR = 0;
  TWBR = 12;
  TWCR = 1 << TWEN;
  puts_("BOOT ");
  dec(boots);
  puts_(cause & (1 << WDRF) ? " wdt\n" : " power\n");
  if (boots == 0) {
    wreg(0x6B, 0x01);
    wreg(0x1A, 0x03);
    wreg(0x19, 0x03);
    wreg(0x38, 0x01);
  }
  puts_("INT ");
  dec(count_int_20ms());
  putc_('\n');
  if (boots++ == 0) {
    while (!(UCSR0A & (1 << TXC0)))
      ;
    wdt_enable(WDTO_15MS);
    for (;;)
      ;
  }
  puts_("DONE\n");
  while (!(UCSR0A & (1 << UDRE0)))
    ;
  _delay_us(20);
  cli();
  sleep_enable();
  sleep_cpu();
}
