// uart: UART0 driver of the firmware (replaces HardwareSerial, saving its 2 x 64-byte rings).
// Log blocks are sent zero-copy by the UDRE interrupt straight from the caller's 512-byte
// block buffer; text is written synchronously and only while no block is in flight, so
// text lines always fall between blocks (docs/architecture.md §4 "Serial stream").
#ifndef SD_UART_H
#define SD_UART_H
#include <stdint.h>

namespace uart {
void begin(uint32_t baud);
// Starts sending n bytes from p (must stay untouched until block_busy() is false).
void send_block(const uint8_t *p, uint16_t n);
bool block_busy();
void flush();  // waits until the block and the last text byte are out
// Text, synchronous (waits for a block in flight to finish first).
void put(char c);
void print(const char *s);
const char *print_P(const char *progmem_s);  // returns the address after its NUL
void print_hex8(uint8_t v);
void println();
// Received bytes (RX interrupt, 32-byte ring); -1 when empty. When the ring overflows,
// the rest of that line is dropped and its line end arrives as RX_LINE_DAMAGED: the line
// lost bytes (or merged with the next one) and must not be acted on. Received NULs are
// delivered as 0x01 (both are bad characters for sd_cmd).
enum { RX_LINE_DAMAGED = 0 };
int read();
bool rx_available();
}
#endif
