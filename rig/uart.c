/* UART0: TX bytes captured byte-exact to DIR/serial.bin; optional RX script.
 * simavr flags cleared: no stdio echo, no usleep() in RX polling (speed).
 * RX script (--uart-in FILE):
 *   FILE ending in ".bin": raw bytes, sent from t = 0.
 *   otherwise text, one line per message: "@<seconds> <text>" sends <text>\n not
 *   before <seconds> of simulated time; a line without "@" follows the previous one.
 *   Escapes in <text>: \n \r \t \\ \xHH. An empty line sends "\n".
 * Bytes are held until the firmware enables the receiver (UCSR0B.RXEN0), then paced
 * at the programmed line rate (one frame per byte, as simavr computes from UBRR0).
 * Live bytes from the host's port (port.c, --pty) come in through uart_inject and TX
 * bytes also go out through port_tx. */
#include "rig.h"
#include <stdlib.h>
#include <string.h>
#include <simavr/avr_uart.h>

#define UCSR0B_ADDR 0xC1
#define UDR0_ADDR   0xC6

static struct {
  avr_t *avr;
  avr_uart_t *uart;
  FILE *out;
  avr_irq_t *irq_in;
  uint8_t *rx;
  uint64_t *rx_at;
  size_t rx_n, rx_pos;
  uint64_t tx_bytes, rx_bytes;
  avr_io_write_t orig_ucsr0b_write;
  avr_io_write_t orig_write[6];
} U;

static void retime(avr_t *avr);

/* simavr 1.6 clears UDRE0 when TXEN0 goes 1 -> 0 and never sets it again when TXEN0
 * comes back (a driver that re-initialises the USART then waits forever); in the
 * hardware UDRE0 is 1 whenever the transmit buffer is empty (datasheet 20.11.2). */
static void ucsr0b_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  avr_uart_t *p = U.uart;
  uint8_t old_txen = avr_regbit_get(avr, p->txen);
  U.orig_ucsr0b_write(avr, addr, v, param);
  retime(avr);
  uint8_t txen = avr_regbit_get(avr, p->txen);
  if (p->tx_cnt == 0 && !avr_regbit_get(avr, p->udrc.raised)) {
    if (txen && !old_txen)
      avr_raise_interrupt(avr, &p->udrc);
    else if (!txen)
      avr_regbit_set(avr, p->udrc.raised);
  }
}

/* simavr 1.6 computes the frame time only when UBRR0 is written (so a later U2X0
 * change is ignored) and always counts a parity bit. The rig recomputes it after any
 * USART register write: bit = (UBRR0 + 1) * (U2X0 ? 8 : 16) cycles, frame = start +
 * data + parity (if UPM01) + stop bits (datasheet 20.3.1, 20.4). */
static void retime(avr_t *avr) {
  uint8_t a = avr->data[0xC0], b = avr->data[UCSR0B_ADDR], c = avr->data[0xC2];
  uint32_t ubrr = (uint32_t)(avr->data[0xC4] | (avr->data[0xC5] & 0x0F) << 8);
  uint32_t bit = (ubrr + 1) * ((a & 2) ? 8u : 16u);
  uint32_t ucsz = ((c >> 1) & 3) | ((b & 4) ? 4 : 0);
  uint32_t data_bits = ucsz == 7 ? 9 : (ucsz < 4 ? 5 + ucsz : 8);
  uint32_t frame = 1 + data_bits + ((c & 0x20) ? 1 : 0) + ((c & 0x08) ? 2 : 1);
  U.uart->cycles_per_byte = bit * frame;
}

static void usart_reg_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  U.orig_write[addr - 0xC0](avr, addr, v, param);
  retime(avr);
}

static void tx_byte(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  fputc((int)(value & 0xFF), U.out);
  U.tx_bytes++;
  port_tx((uint8_t)value);
}

static avr_cycle_count_t rx_feed(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)p;
  if (U.rx_pos >= U.rx_n) return 0;
  if (!(avr->data[UCSR0B_ADDR] & (1 << 4))) /* RXEN0 off: hold */
    return when + 1600;
  if (U.rx_at[U.rx_pos] > avr->cycle) return U.rx_at[U.rx_pos];
  avr_raise_irq(U.irq_in, U.rx[U.rx_pos++]);
  U.rx_bytes++;
  avr_cycle_count_t per = U.uart->cycles_per_byte ? U.uart->cycles_per_byte : 160;
  return when + per;
}

static void rx_push(uint8_t b, uint64_t at, size_t *cap) {
  if (U.rx_n == *cap) {
    *cap = *cap ? *cap * 2 : 256;
    U.rx = realloc(U.rx, *cap);
    U.rx_at = realloc(U.rx_at, *cap * sizeof *U.rx_at);
  }
  U.rx[U.rx_n] = b;
  U.rx_at[U.rx_n] = at;
  U.rx_n++;
}

static int load_script(const char *path, char *err, size_t err_len) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    snprintf(err, err_len, "--uart-in: cannot open %s", path);
    return -1;
  }
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *buf = malloc((size_t)n + 1);
  if (fread(buf, 1, (size_t)n, f) != (size_t)n) {
    fclose(f);
    free(buf);
    snprintf(err, err_len, "--uart-in: read error");
    return -1;
  }
  fclose(f);
  buf[n] = 0;
  size_t cap = 0, plen = strlen(path);
  if (plen > 4 && strcmp(path + plen - 4, ".bin") == 0) {
    for (long i = 0; i < n; i++) rx_push((uint8_t)buf[i], 0, &cap);
    free(buf);
    return 0;
  }
  uint64_t at = 0;
  int lineno = 0;
  for (char *line = buf; line && *line;) {
    char *nl = strchr(line, '\n');
    if (nl) *nl = 0;
    lineno++;
    size_t L = strlen(line);
    if (L && line[L - 1] == '\r') line[--L] = 0;
    char *text = line;
    if (line[0] == '@') {
      char *end;
      double t = strtod(line + 1, &end);
      if (end == line + 1 || t < 0 || (*end && *end != ' ')) {
        snprintf(err, err_len, "--uart-in %s line %d: expected '@<seconds> <text>'", path, lineno);
        free(buf);
        return -1;
      }
      uint64_t c = (uint64_t)(t * RIG_F_CPU_HZ + 0.5);
      if (c > at) at = c;
      text = *end ? end + 1 : end;
    }
    for (char *s = text; *s; s++) {
      uint8_t b = (uint8_t)*s;
      if (*s == '\\' && s[1]) {
        s++;
        switch (*s) {
          case 'n': b = '\n'; break;
          case 'r': b = '\r'; break;
          case 't': b = '\t'; break;
          case '\\': b = '\\'; break;
          case 'x': {
            char hx[3] = {s[1], s[1] ? s[2] : 0, 0};
            char *e;
            long v = strtol(hx, &e, 16);
            if (e != hx + 2) {
              snprintf(err, err_len, "--uart-in %s line %d: bad \\xHH", path, lineno);
              free(buf);
              return -1;
            }
            b = (uint8_t)v;
            s += 2;
            break;
          }
          default: b = (uint8_t)*s;
        }
      }
      rx_push(b, at, &cap);
    }
    rx_push('\n', at, &cap);
    line = nl ? nl + 1 : NULL;
  }
  free(buf);
  return 0;
}

int uart_rx_enabled(void) { return (U.avr->data[UCSR0B_ADDR] & (1 << 4)) != 0; }

/* One byte from the host now, after the bytes already queued (paced at the line rate). */
void uart_inject(uint8_t b) {
  static size_t cap;
  if (!cap) cap = U.rx_n; /* the script's arrays are exactly full */
  int idle = U.rx_pos >= U.rx_n;
  rx_push(b, U.avr->cycle, &cap);
  if (idle) rig_timer_register(1, rx_feed, NULL);
}

int uart_init(rig_t *rig, const char *out_path, const char *in_path, char *err, size_t err_len) {
  memset(&U, 0, sizeof U);
  U.avr = rig_avr(rig);
  U.uart = (avr_uart_t *)U.avr->io[AVR_DATA_TO_IO(UDR0_ADDR)].w.param;
  int io = AVR_DATA_TO_IO(UCSR0B_ADDR);
  U.orig_ucsr0b_write = U.avr->io[io].w.c;
  U.avr->io[io].w.c = ucsr0b_write;
  static const uint8_t regs[] = {0xC0, 0xC2, 0xC4, 0xC5}; /* UCSR0A, UCSR0C, UBRR0L/H */
  for (size_t i = 0; i < sizeof regs; i++) {
    int k = AVR_DATA_TO_IO(regs[i]);
    U.orig_write[regs[i] - 0xC0] = U.avr->io[k].w.c;
    if (U.avr->io[k].w.c) U.avr->io[k].w.c = usart_reg_write;
  }
  uint32_t flags = 0;
  avr_ioctl(U.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  U.out = fopen(out_path, "wb");
  if (!U.out) {
    snprintf(err, err_len, "cannot write %s", out_path);
    return -1;
  }
  static char buf[1 << 16];
  setvbuf(U.out, buf, _IOFBF, sizeof buf);
  avr_irq_register_notify(avr_io_getirq(U.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), tx_byte, NULL);
  U.irq_in = avr_io_getirq(U.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  if (in_path) {
    if (load_script(in_path, err, err_len)) return -1;
    if (U.rx_n) rig_timer_register(1, rx_feed, NULL);
  }
  return 0;
}

void uart_finish(void) {
  if (U.out) {
    fclose(U.out);
    U.out = NULL;
  }
}

void uart_report(FILE *f) {
  fprintf(f,
          "{\"tx_bytes\": %llu, \"rx_bytes_sent\": %llu, \"rx_bytes_pending\": %llu, "
          "\"ucsr0a_end\": %u, \"ucsr0b_end\": %u, \"ubrr0_end\": %u, \"cycles_per_byte\": %llu}",
          (unsigned long long)U.tx_bytes, (unsigned long long)U.rx_bytes,
          (unsigned long long)(U.rx_n - U.rx_pos), U.avr->data[0xC0], U.avr->data[UCSR0B_ADDR],
          (unsigned)(U.avr->data[0xC4] | U.avr->data[0xC5] << 8),
          (unsigned long long)U.uart->cycles_per_byte);
}
