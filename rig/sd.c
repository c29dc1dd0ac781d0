/* SD card in SPI mode (SD Physical Layer Simplified Specification v9, "PLS", ch. 7)
 * on D10 CS (PB2), D11 MOSI, D12 MISO, D13 SCK, backed by an image file.
 * Commands: CMD0, CMD8 (R7), CMD9 (CSD v2, PLS 5.3.3), CMD10 (CID), CMD12 (R1b),
 * CMD13 (R2), CMD16, CMD17, CMD18, CMD24, CMD25 (tokens 0xFC / 0xFD), CMD55 + ACMD41,
 * ACMD23, CMD58 (OCR, CCS = 1: SDHC block addressing), CMD59 (CRC on/off).
 * CRC7 of commands is checked for CMD0 / CMD8 always and for every command with CRC
 * mode on (PLS 7.2.2); CRC16 of written data with CRC mode on (data response 0x0B).
 * Data response tokens (PLS 7.3.3.1): 0x05 accepted, 0x0B CRC error, 0x0D write error.
 * A written block reaches the image only when its data packet (incl. CRC) completes;
 * then the card is busy (MISO 0x00) for --sd-busy-us, or longer with an sd-stall fault.
 * Not modelled: NCR / NAC variation (R1 follows after 1 byte, read data after 1 byte),
 * erase (CMD32/33/38), write protect, CMD6 high speed, SDSC byte addressing,
 * ACMD13/ACMD51, lock/unlock; CMD0 does not reset the busy state.
 */
#include "rig.h"
#include <fcntl.h>
#include <string.h>
#include <unistd.h>
#include <sys/stat.h>
#include <simavr/avr_spi.h>

#define SPDR_ADDR 0x4E
#define SPCR_ADDR 0x4C
#define SPSR_ADDR 0x4D

typedef enum { S_CMD, S_WAIT_TOKEN, S_DATA, S_READ_MULTI } sd_state_t;

static struct {
  rig_t *rig;
  avr_t *avr;
  avr_spi_t *spi;
  avr_irq_t *irq_in;
  avr_io_write_t orig_spdr_write;
  avr_cycle_timer_t spi_timer;
  int present, fd;
  int64_t capacity_blocks;
  uint32_t busy_cycles;
  /* protocol */
  int initialized, acmd41_tries, app_cmd, crc_on;
  sd_state_t st;
  uint8_t cmd[6];
  int cmd_n;
  uint8_t out[1100];
  int out_n, out_pos;
  int multi_write; /* CMD25 active */
  uint32_t wr_block;
  uint8_t data[514];
  int data_n;
  uint32_t rd_block;
  uint64_t busy_until;
  /* faults */
  double stall_at_s, stall_ms;
  int stall_pending;
  double remove_at_s;
  int removed;
  double werr_at_s;
  int werr_left;
  /* statistics */
  uint64_t cmd_count[64], acmd_count[64], blocks_written, blocks_read, crc_errors, write_errors,
      address_errors, stalls_applied, busy_bytes, bytes;
} C;

/* ---- CRC (PLS 4.5) ---- */
static uint8_t crc7(const uint8_t *d, int n) {
  uint8_t c = 0;
  for (int i = 0; i < n; i++) {
    uint8_t b = d[i];
    for (int k = 0; k < 8; k++) {
      c <<= 1;
      if ((b ^ c) & 0x80) c ^= 0x09;
      b <<= 1;
    }
  }
  return c & 0x7F;
}

static uint16_t crc16(const uint8_t *d, int n) {
  uint16_t c = 0;
  for (int i = 0; i < n; i++) {
    c ^= (uint16_t)d[i] << 8;
    for (int k = 0; k < 8; k++) c = (c & 0x8000) ? (uint16_t)((c << 1) ^ 0x1021) : (uint16_t)(c << 1);
  }
  return c;
}

void sd_fault_stall(double at_s, double ms) {
  C.stall_at_s = at_s;
  C.stall_ms = ms;
  C.stall_pending = 1;
}
void sd_fault_remove(double at_s) { C.remove_at_s = at_s; } /* after sd_init */
void sd_fault_write_error(double at_s, int count) {
  C.werr_at_s = at_s;
  C.werr_left = count;
}

static void q(uint8_t b) {
  if (C.out_n < (int)sizeof C.out) C.out[C.out_n++] = b;
}
static void q_reset(void) { C.out_n = C.out_pos = 0; }

static uint8_t r1(void) { return C.initialized ? 0x00 : 0x01; }

static void q_block(uint32_t block) {
  uint8_t buf[512];
  memset(buf, 0, sizeof buf);
  if (pread(C.fd, buf, 512, (off_t)block * 512) < 0) memset(buf, 0xFF, sizeof buf);
  q(0xFF); /* NAC: one byte before the start token */
  q(0xFE);
  for (int i = 0; i < 512; i++) q(buf[i]);
  uint16_t c = crc16(buf, 512);
  q((uint8_t)(c >> 8));
  q((uint8_t)c);
  C.blocks_read++;
}

static void q_reg(const uint8_t *r16) {
  q(0xFF);
  q(0xFE);
  for (int i = 0; i < 16; i++) q(r16[i]);
  uint16_t c = crc16(r16, 16);
  q((uint8_t)(c >> 8));
  q((uint8_t)c);
}

static void do_command(void) {
  uint8_t idx = C.cmd[0] & 0x3F;
  uint32_t arg = (uint32_t)C.cmd[1] << 24 | (uint32_t)C.cmd[2] << 16 | (uint32_t)C.cmd[3] << 8 | C.cmd[4];
  int app = C.app_cmd;
  C.app_cmd = 0;
  q_reset();
  if (app)
    C.acmd_count[idx]++;
  else
    C.cmd_count[idx]++;
  int check = C.crc_on || (!app && (idx == 0 || idx == 8));
  if (check && ((C.cmd[5] >> 1) != crc7(C.cmd, 5) || !(C.cmd[5] & 1))) {
    C.crc_errors++;
    q(0xFF);
    q(r1() | 0x08); /* R1 com CRC error */
    return;
  }
  if (idx == 12) q(0xFF); /* stuff byte after CMD12 */
  q(0xFF);                /* NCR = 1 byte */
  if (app) {
    switch (idx) {
      case 41:
        if (++C.acmd41_tries >= 2) C.initialized = 1; /* ready on the 2nd ACMD41 */
        q(r1());
        return;
      case 23: q(r1()); return;
      default: q(r1() | 0x04); return; /* illegal */
    }
  }
  switch (idx) {
    case 0:
      C.initialized = 0;
      C.acmd41_tries = 0;
      C.crc_on = 0;
      C.st = S_CMD;
      C.multi_write = 0;
      q(0x01);
      return;
    case 8:
      q(r1());
      q(0x00);
      q(0x00);
      q((uint8_t)(arg >> 8) & 0x0F);
      q((uint8_t)arg);
      return;
    case 55:
      q(r1());
      C.app_cmd = 1;
      return;
    case 58: {
      uint32_t ocr = 0x00FF8000u | (C.initialized ? 0xC0000000u : 0);
      q(r1());
      q((uint8_t)(ocr >> 24));
      q((uint8_t)(ocr >> 16));
      q((uint8_t)(ocr >> 8));
      q((uint8_t)ocr);
      return;
    }
    case 59:
      C.crc_on = arg & 1;
      q(r1());
      return;
    case 16: q(arg == 512 ? r1() : (r1() | 0x40)); return;
    case 13:
      q(r1());
      q(0x00);
      return;
    case 9: { /* CSD version 2.0 (PLS 5.3.3) */
      uint32_t c_size = (uint32_t)(C.capacity_blocks / 1024) - 1;
      uint8_t csd[16] = {0x40,
                         0x0E,
                         0x00,
                         0x32,
                         0x5B,
                         0x59,
                         0x00,
                         (uint8_t)((c_size >> 16) & 0x3F),
                         (uint8_t)(c_size >> 8),
                         (uint8_t)c_size,
                         0x7F,
                         0x80,
                         0x0A,
                         0x40,
                         0x00,
                         0x01};
      csd[15] = (uint8_t)(crc7(csd, 15) << 1 | 1);
      q(r1());
      q_reg(csd);
      return;
    }
    case 10: {
      uint8_t cid[16] = {0x53, 'S',  'D',  'R',  'I',  'G',  '0',  '1',
                         0x10, 0x00, 0x00, 0x00, 0x01, 0x01, 0x9A, 0};
      cid[15] = (uint8_t)(crc7(cid, 15) << 1 | 1);
      q(r1());
      q_reg(cid);
      return;
    }
    case 12:
      C.st = S_CMD;
      q(r1());
      return;
    case 17:
    case 18:
    case 24:
    case 25:
      if (!C.initialized) {
        q(0x05);
        return;
      } /* idle + illegal */
      if ((int64_t)arg >= C.capacity_blocks) {
        C.address_errors++;
        q(0x20);
        return;
      }
      q(0x00);
      if (idx == 17)
        q_block(arg);
      else if (idx == 18) {
        C.rd_block = arg;
        q_block(C.rd_block++);
        C.st = S_READ_MULTI;
      } else {
        C.wr_block = arg;
        C.multi_write = idx == 25;
        C.st = S_WAIT_TOKEN;
      }
      return;
    default: q(r1() | 0x04);
  }
}

static void start_busy(void) {
  uint64_t busy = C.busy_cycles;
  double now = rig_time_s(C.rig);
  if (C.stall_pending && now >= C.stall_at_s) {
    busy = (uint64_t)(C.stall_ms * 1e-3 * RIG_F_CPU_HZ);
    C.stall_pending = 0;
    C.stalls_applied++;
    faults_note_applied("sd-stall", NULL);
  }
  C.busy_until = C.avr->cycle + busy;
}

static void data_packet_done(void) {
  uint8_t resp = 0x05;
  uint16_t c = (uint16_t)(C.data[512] << 8 | C.data[513]);
  if (C.crc_on && c != crc16(C.data, 512)) {
    resp = 0x0B;
    C.crc_errors++;
  } else if ((int64_t)C.wr_block >= C.capacity_blocks) {
    resp = 0x0D;
    C.address_errors++;
    faults_note_applied("sd-full", NULL);
  } else if (C.werr_left > 0 && rig_time_s(C.rig) >= C.werr_at_s) {
    resp = 0x0D;
    C.werr_left--;
    C.write_errors++;
    faults_note_applied("sd-write-error", NULL);
  } else if (pwrite(C.fd, C.data, 512, (off_t)C.wr_block * 512) != 512) {
    resp = 0x0D;
    C.write_errors++;
  } else {
    C.blocks_written++;
  }
  q_reset();
  q(resp);
  C.wr_block++;
  C.st = (C.multi_write && resp == 0x05) ? S_WAIT_TOKEN : S_CMD;
  if (resp != 0x05) C.multi_write = 0;
  start_busy();
}

static uint8_t exchange(uint8_t mosi) {
  C.bytes++;
  if (C.present && !C.removed && C.remove_at_s >= 0 && rig_time_s(C.rig) >= C.remove_at_s) {
    C.removed = 1;
    faults_note_applied("sd-remove", NULL);
  }
  if (!C.present || C.removed || pins_cs_level()) {
    C.cmd_n = 0;
    return 0xFF; /* not selected / no card: MISO pulled up */
  }
  /* MISO for this exchange was decided before the MOSI byte arrives */
  uint8_t miso;
  if (C.out_pos < C.out_n)
    miso = C.out[C.out_pos++];
  else if (C.avr->cycle < C.busy_until) {
    miso = 0x00;
    C.busy_bytes++;
  } else if (C.st == S_READ_MULTI) {
    q_reset();
    if ((int64_t)C.rd_block < C.capacity_blocks) q_block(C.rd_block++);
    miso = C.out_n ? C.out[C.out_pos++] : 0xFF;
  } else
    miso = 0xFF;

  switch (C.st) {
    case S_DATA:
      C.data[C.data_n++] = mosi;
      if (C.data_n == 514) data_packet_done();
      break;
    case S_WAIT_TOKEN:
      if (C.avr->cycle < C.busy_until) break;
      if ((!C.multi_write && mosi == 0xFE) || (C.multi_write && mosi == 0xFC)) {
        C.st = S_DATA;
        C.data_n = 0;
      } else if (C.multi_write && mosi == 0xFD) { /* stop transmission token */
        C.multi_write = 0;
        C.st = S_CMD;
        q_reset();
        q(0xFF);
        C.busy_until = C.avr->cycle + C.busy_cycles / 4 + 16; /* finishing */
      } else if ((mosi & 0xC0) == 0x40) {
        C.st = S_CMD;
        C.multi_write = 0;
        C.cmd[0] = mosi;
        C.cmd_n = 1;
      }
      break;
    case S_READ_MULTI:
    case S_CMD:
      if (C.cmd_n == 0) {
        if ((mosi & 0xC0) != 0x40) break;
        if (C.st == S_READ_MULTI && (mosi & 0x3F) != 12) break;
      }
      C.cmd[C.cmd_n++] = mosi;
      if (C.cmd_n == 6) {
        C.cmd_n = 0;
        if (C.st == S_READ_MULTI) C.st = S_CMD;
        do_command();
      }
      break;
  }
  return miso;
}

static void spi_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  avr_raise_irq(C.irq_in, exchange((uint8_t)value));
}

/* simavr 1.6 completes every SPI byte after a fixed 100 us; reschedule the
 * completion to 8 SCK periods (ATmega328P datasheet 23.5: f_osc / 2..128). */
static void spdr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  C.orig_spdr_write(avr, addr, v, param);
  if (!C.spi_timer)
    for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
      if (t->param == C.spi) {
        C.spi_timer = t->timer;
        break;
      }
  if (!C.spi_timer) return;
  static const uint32_t div[4] = {4, 16, 64, 128};
  uint32_t d = div[avr->data[SPCR_ADDR] & 3];
  if (avr->data[SPSR_ADDR] & 1) d /= 2;
  avr_cycle_timer_register(avr, 8 * d, C.spi_timer, C.spi);
}

int sd_init(rig_t *rig, const sd_config_t *cfg, char *err, size_t err_len) {
  memset(&C, 0, sizeof C);
  C.rig = rig;
  C.avr = rig_avr(rig);
  C.fd = -1;
  C.stall_at_s = 0;
  C.remove_at_s = -1;
  C.busy_cycles = (uint32_t)((uint64_t)cfg->busy_us * RIG_F_CPU_HZ / 1000000u);
  int io = AVR_DATA_TO_IO(SPDR_ADDR);
  C.spi = (avr_spi_t *)C.avr->io[io].w.param;
  C.orig_spdr_write = C.avr->io[io].w.c;
  C.avr->io[io].w.c = spdr_write;
  C.irq_in = avr_io_getirq(C.avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(C.avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT), spi_out, NULL);
  if (!cfg->image_path || faults_sd_absent()) return 0;
  C.fd = open(cfg->image_path, O_RDWR);
  if (C.fd < 0) {
    snprintf(err, err_len, "--sd-image: cannot open %s read-write", cfg->image_path);
    return -1;
  }
  struct stat sb;
  fstat(C.fd, &sb);
  int64_t img_blocks = (int64_t)(sb.st_size / 512);
  if (img_blocks < 1024) {
    snprintf(err, err_len, "--sd-image %s: %lld bytes; need at least 512 KiB (1024 blocks)", cfg->image_path,
             (long long)sb.st_size);
    return -1;
  }
  /* CSD v2 counts capacity in 512 KiB units: an image is used up to a whole unit;
     * sd-full:BLOCKS is taken exactly (the CSD then reports the unit below it) */
  C.capacity_blocks = cfg->capacity_blocks >= 0 ? cfg->capacity_blocks : img_blocks - img_blocks % 1024;
  if (C.capacity_blocks > img_blocks) C.capacity_blocks = img_blocks;
  C.present = 1;
  return 0;
}

void sd_close(void) {
  if (C.fd >= 0) {
    fsync(C.fd);
    close(C.fd);
    C.fd = -1;
  }
}

void sd_report(FILE *f) {
  fprintf(f,
          "{\"present\": %s, \"capacity_blocks\": %lld, \"initialized\": %s, \"crc_mode\": %s, "
          "\"blocks_written\": %llu, \"blocks_read\": %llu, \"crc_errors\": %llu, "
          "\"write_errors\": %llu, \"address_errors\": %llu, \"stalls_applied\": %llu, "
          "\"busy_poll_bytes\": %llu, \"spi_bytes\": %llu, \"removed\": %s, \"commands\": {",
          C.present ? "true" : "false", (long long)C.capacity_blocks, C.initialized ? "true" : "false",
          C.crc_on ? "true" : "false", (unsigned long long)C.blocks_written,
          (unsigned long long)C.blocks_read, (unsigned long long)C.crc_errors,
          (unsigned long long)C.write_errors, (unsigned long long)C.address_errors,
          (unsigned long long)C.stalls_applied, (unsigned long long)C.busy_bytes, (unsigned long long)C.bytes,
          C.removed ? "true" : "false");
  int first = 1;
  for (int i = 0; i < 64; i++) {
    if (C.cmd_count[i]) {
      fprintf(f, "%s\"CMD%d\": %llu", first ? "" : ", ", i, (unsigned long long)C.cmd_count[i]);
      first = 0;
    }
    if (C.acmd_count[i]) {
      fprintf(f, "%s\"ACMD%d\": %llu", first ? "" : ", ", i, (unsigned long long)C.acmd_count[i]);
      first = 0;
    }
  }
  fprintf(f, "}}");
}
