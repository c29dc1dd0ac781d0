// uart: see uart.h. ATmega328P datasheet §20 (USART0): U2X0 double speed, 8N1.
#include "uart.h"
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include "board.h"

namespace {
// Transmit: the next byte's address lives in GPIOR1 (low) / GPIOR2 (high), which the
// handler reads with IN/OUT (1 cycle each); tx_end is one past the last byte. A transfer
// is in flight while UDRIE0 is set (the handler clears it after the last byte).
const uint8_t *volatile tx_end;
volatile uint8_t tx_text;    // the one text byte of put()
const uint8_t kRxSize = 32;  // power of two
volatile uint8_t rx_buf[kRxSize];
volatile uint8_t rx_head, rx_tail;
volatile uint8_t rx_skip;  // the ring overflowed: dropping up to the line's end
}

static void tx_begin(const uint8_t *p, const uint8_t *end) {
  cli();
  GPIOR1 = (uint8_t)(uint16_t)p;
  GPIOR2 = (uint8_t)((uint16_t)p >> 8);
  tx_end = end;
  UCSR0B |= (uint8_t)(1u << UDRIE0);
  sei();
}

static inline bool tx_busy() { return (UCSR0B & (1u << UDRIE0)) != 0; }

// Everything leaves through the data-register-empty interrupt (simavr, like the part,
// raises it as soon as UDRIE is set while UDR is free). It runs once per byte (~51 bytes
// per sample at 250 Hz), so it is written by hand: ~48 cycles, interrupt entry included,
// instead of the compiler's ~90 (9 registers saved). D6 (busy) is raised like in every
// handler (board.h).
ISR(USART_UDRE_vect, ISR_NAKED) {
  asm volatile(
      "sbi %[portd], %[busy]\n\t"
      "push r24\n\t"
      "in r24, __SREG__\n\t"
      "push r24\n\t"
      "push r30\n\t"
      "push r31\n\t"
      "in r30, %[plo]\n\t"
      "in r31, %[phi]\n\t"
      "ld r24, Z+\n\t"
      "sts %[udr], r24\n\t"
      "out %[plo], r30\n\t"
      "out %[phi], r31\n\t"
      "lds r24, %[end]\n\t"
      "cp r30, r24\n\t"
      "lds r24, %[end]+1\n\t"
      "cpc r31, r24\n\t"
      "brne 1f\n\t"
      "lds r24, %[ucsrb]\n\t"  // the last byte: UDRIE0 off
      "andi r24, %[no_udrie]\n\t"
      "sts %[ucsrb], r24\n\t"
      "sbi %[gpior0], %[wake]\n\t"  // storage is ready again: wake the loop
      "1:\n\t"
      "pop r31\n\t"
      "pop r30\n\t"
      "pop r24\n\t"
      "out __SREG__, r24\n\t"
      "pop r24\n\t"
      "reti\n\t" ::[portd] "I"(_SFR_IO_ADDR(PORTD)),
      [busy] "I"(SD_PIN_MARK_BUSY), [plo] "I"(_SFR_IO_ADDR(GPIOR1)), [phi] "I"(_SFR_IO_ADDR(GPIOR2)),
      [udr] "n"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)),
      [no_udrie] "n"(0xFF & ~(1 << UDRIE0)), [end] "i"(&tx_end), [gpior0] "I"(_SFR_IO_ADDR(GPIOR0)),
      [wake] "I"(SD_WAKE_BIT));
}

// A full ring drops input. The damaged line (the one that lost bytes; lines whose ends were
// dropped merge into it) is dropped up to its end, and that end is stored as
// RX_LINE_DAMAGED, so the reader never acts on it. rx_skip: 0 normal, 1 dropping up to the
// line end, 2 the line end was dropped too: read() delivers the marker once the ring is
// drained (a byte of a new line arriving before that merges that line into the damaged one).
ISR(USART_RX_vect) {
  ISR_BUSY_ENTER();
  WAKE_SET();
  uint8_t c = UDR0;
  if (c == uart::RX_LINE_DAMAGED) c = 1;  // a received NUL stays a bad character (sd_cmd)
  const bool eol = c == '\n' || c == '\r';
  if (rx_skip) {
    if (!eol) rx_skip = 1;
    if (rx_skip == 2 || !eol) return;  // (2: an empty line dropped)
    c = uart::RX_LINE_DAMAGED;         // the damaged line ends: store its marker
  }
  {
    const uint8_t next = (uint8_t)((rx_head + 1) & (kRxSize - 1));
    if (next != rx_tail) {
      rx_buf[rx_head] = c;
      rx_head = next;
      rx_skip = 0;
    } else {
      rx_skip = eol ? 2 : 1;  // (a marker is an eol too)
    }
  }
}

namespace uart {
void begin(uint32_t baud) {
  // UBRR = F_CPU / (8 * baud) - 1 with U2X0 (datasheet Table 20-1), rounded
  const uint16_t ubrr = (uint16_t)((F_CPU / 4 / baud - 1) / 2);
  UCSR0B = 0;
  UBRR0H = (uint8_t)(ubrr >> 8);
  UBRR0L = (uint8_t)ubrr;
  UCSR0A = (uint8_t)(1u << U2X0);
  UCSR0C = (uint8_t)((1u << UCSZ01) | (1u << UCSZ00));
  UCSR0B = (uint8_t)((1u << RXEN0) | (1u << TXEN0) | (1u << RXCIE0));
}

void send_block(const uint8_t *p, uint16_t n) {
  flush();
  if (n == 0) return;
  tx_begin(p, p + n);
}

bool block_busy() { return tx_busy(); }

void flush() {
  while (tx_busy()) {}
}

void put(char c) {
  flush();  // text only between blocks
  tx_text = (uint8_t)c;
  tx_begin((const uint8_t *)&tx_text, (const uint8_t *)&tx_text + 1);
}

void print(const char *s) {
  while (*s) put(*s++);
}

const char *print_P(const char *s) {
  char c;
  while ((c = (char)pgm_read_byte(s++)) != 0) put(c);
  return s;
}

static void put_nibble(uint8_t n) { put((char)(n < 10 ? '0' + n : 'a' - 10 + n)); }

void print_hex8(uint8_t v) {
  put_nibble((uint8_t)(v >> 4));
  put_nibble((uint8_t)(v & 15u));
}

void println() { put('\n'); }

int read() {
  if (rx_head == rx_tail) {
    // a damaged line whose end was dropped: its marker is owed and everything before it
    // has been read, so deliver it now (a paced host waits for this reply)
    int r = -1;
    cli();
    if (rx_skip == 2) {
      rx_skip = 0;
      r = RX_LINE_DAMAGED;
    }
    sei();
    return r;
  }
  const uint8_t c = rx_buf[rx_tail];
  rx_tail = (uint8_t)((rx_tail + 1) & (kRxSize - 1));
  return c;
}

bool rx_available() { return rx_head != rx_tail; }
}  // namespace uart
