/* The board's USB serial port as the host sees it (--pty LINK): a pseudo-terminal whose
 * slave side is linked at LINK, the simulation paced to wall-clock time, and the UNO R3's
 * DTR auto-reset with its bootloader delay.
 *
 * Auto-reset: on the UNO R3 the USB-serial chip's DTR line reaches RESET through a 100 nF
 * capacitor; the host asserts DTR when it opens the port, so every open is an external
 * reset. Optiboot (bootloaders/optiboot/optiboot.c of the Arduino AVR core 1.8.7, the
 * UNO's bootloader) starts the sketch at once after a power-on or watchdog reset, but after
 * an external reset it flashes the LED 3 times (6 toggles of 1/16 s: 375 ms) and then waits
 * for an STK500 upload until its 1 s watchdog fires: 1.375 s from the reset to the sketch on
 * a silent line (--boot-ms, default 1375). Bytes the host sends meanwhile never reach the
 * sketch (the bootloader reads them at 115200 baud as upload commands); the rig drops them,
 * and also the bytes that arrive while the sketch has its receiver off.
 *
 * Model: opening the slave side of the pty is the DTR edge: each open is seen by inotify
 * (IN_OPEN on the slave device, so an open and close between two polls counts too; where
 * inotify is unavailable, by the master's POLLHUP ending). The rig then
 * resets the MCU and runs a stand-in bootloader in the bootloader section (0x7E00, where
 * Optiboot sits; the images end below it): it clears MCUSR, hands EXTRF over in r2 as
 * Optiboot does, counts down the bootloader time and jumps to 0. --pty-no-reset models a
 * board whose auto-reset is disabled (cut RESET-EN trace, or a capacitor on RESET).
 *
 * Pacing: every simulated millisecond the rig moves bytes between the pty and UART0 and
 * sleeps until wall-clock time has caught up with simulated time (the rig runs ~10x faster
 * than real time), so the host's timeouts mean what they mean on the bench. */
#include "rig.h"
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#define TICK_CYCLES (RIG_F_CPU_HZ / 1000u) /* 1 ms of simulated time */
#define BOOT_ADDR   0x7E00u                /* Optiboot's section on the UNO */
#define TX_BUF_MAX  (1u << 20)

static struct {
  avr_t *avr;
  int master;
  int inotify; /* -1: fall back to POLLHUP transitions */
  int slave_open;
  int reset_on_open;
  uint32_t boot_cycles;
  int reset_pending;
  uint64_t app_start_cycle; /* bootloader ends here (0 = not in it) */
  uint8_t *tx;
  size_t tx_n;
  uint64_t opens, resets, rx_bytes, rx_dropped_boot, rx_dropped_rx_off, tx_bytes, tx_dropped_closed;
  struct timespec wall0;
  uint64_t cycle0;
  char link[1024], slave[256];
} P = {.master = -1, .inotify = -1};

static volatile sig_atomic_t stop_flag;
static void on_signal(int sig) {
  (void)sig;
  stop_flag = 1;
}
int port_stop_requested(void) { return stop_flag; }

int port_active(void) { return P.master >= 0; }

/* Stand-in bootloader (AVR instruction words; encodings: AVR Instruction Set Manual):
 * ldi r16,2; mov r2,r16; ldi r17,0; out MCUSR(0x34),r17; ldi r24..r26 = N;
 * loop: subi r24,1; sbci r25,0; sbci r26,0; brne loop (5 cycles a pass); jmp 0. */
static int write_bootloader(uint32_t cycles, char *err, size_t err_len) {
  avr_t *avr = P.avr;
  if (avr->flashend < BOOT_ADDR + 64) {
    snprintf(err, err_len, "--pty: no bootloader section");
    return -1;
  }
  for (uint32_t a = BOOT_ADDR; a <= avr->flashend; a++)
    if (avr->flash[a] != 0xFF) {
      snprintf(err, err_len,
               "--pty: the firmware reaches into the bootloader section (0x%X); "
               "the UNO has 32,256 B for the sketch",
               a);
      return -1;
    }
  uint32_t n = cycles / 5u;
  if (n < 1) n = 1;
  if (n > 0xFFFFFFu) n = 0xFFFFFFu;
  const uint16_t ldi = 0xE000;
#define LDI(d, k) (uint16_t)(ldi | (((k)&0xF0u) << 4) | (((d)-16u) << 4) | ((k)&0x0Fu))
  const uint16_t w[] = {LDI(16, 0x02),
                        0x2E20,
                        LDI(17, 0x00),
                        0xBF14,
                        LDI(24, n & 0xFF),
                        LDI(25, (n >> 8) & 0xFF),
                        LDI(26, (n >> 16) & 0xFF),
                        0x5081,
                        0x4090,
                        0x40A0,
                        0xF7E1,
                        0x940C,
                        0x0000};
#undef LDI
  for (size_t i = 0; i < sizeof w / sizeof w[0]; i++) {
    avr->flash[BOOT_ADDR + 2 * i] = (uint8_t)(w[i] & 0xFF);
    avr->flash[BOOT_ADDR + 2 * i + 1] = (uint8_t)(w[i] >> 8);
  }
  return 0;
}

static void wall_now(struct timespec *t) { clock_gettime(CLOCK_MONOTONIC, t); }

static void flush_tx(void) {
  while (P.tx_n && P.slave_open) {
    ssize_t k = write(P.master, P.tx, P.tx_n);
    if (k <= 0) break; /* EAGAIN: the host is not reading; later */
    memmove(P.tx, P.tx + k, P.tx_n - (size_t)k);
    P.tx_n -= (size_t)k;
  }
}

void port_tx(uint8_t b) {
  if (P.master < 0) return;
  if (!P.slave_open || P.tx_n >= TX_BUF_MAX) {
    P.tx_dropped_closed++;
    return;
  }
  P.tx[P.tx_n++] = b;
  P.tx_bytes++;
}

static int in_bootloader(void) { return P.app_start_cycle && P.avr->cycle < P.app_start_cycle; }

static avr_cycle_count_t tick(avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)param;
  struct pollfd pf = {.fd = P.master, .events = POLLIN};
  int open_now = 1;
  if (poll(&pf, 1, 0) >= 0 && (pf.revents & POLLHUP)) open_now = 0;
  uint64_t opened = 0;
  if (P.inotify >= 0) {
    _Alignas(struct inotify_event) char ev[4096];
    ssize_t n;
    while ((n = read(P.inotify, ev, sizeof ev)) > 0)
      for (char *e = ev; e < ev + n; e += sizeof(struct inotify_event) + ((struct inotify_event *)e)->len)
        if (((struct inotify_event *)e)->mask & IN_OPEN) opened++;
  } else if (open_now && !P.slave_open) {
    opened = 1;
  }
  if (opened) {
    P.opens += opened;
    if (P.reset_on_open) P.reset_pending = 1;
    P.tx_n = 0; /* nothing queued for an earlier reader */
  }
  P.slave_open = open_now;
  if (open_now && (pf.revents & POLLIN)) {
    uint8_t buf[512];
    ssize_t k = read(P.master, buf, sizeof buf);
    for (ssize_t i = 0; i < k; i++) {
      P.rx_bytes++;
      if (P.reset_pending || in_bootloader())
        P.rx_dropped_boot++;
      else if (!uart_rx_enabled())
        P.rx_dropped_rx_off++;
      else
        uart_inject(buf[i]);
    }
  }
  flush_tx();
  /* pace: simulated time never runs ahead of wall-clock time */
  struct timespec now;
  wall_now(&now);
  double wall = (double)(now.tv_sec - P.wall0.tv_sec) + 1e-9 * (double)(now.tv_nsec - P.wall0.tv_nsec);
  double sim = (double)(avr->cycle - P.cycle0) / RIG_F_CPU_HZ;
  if (sim > wall + 0.0005) {
    double d = sim - wall;
    struct timespec ts = {(time_t)d, (long)((d - (double)(time_t)d) * 1e9)};
    nanosleep(&ts, NULL);
  }
  return when + TICK_CYCLES;
}

/* Called by the main loop between instructions (never from inside simavr's timers). */
void port_poll_reset(void) {
  if (!P.reset_pending) return;
  P.reset_pending = 0;
  P.resets++;
  avr_reset(P.avr); /* the rig's reset hook re-arms its timers */
  P.avr->pc = BOOT_ADDR;
  P.app_start_cycle = P.avr->cycle + P.boot_cycles;
}

int port_init(rig_t *rig, const char *link, int reset_on_open, double boot_ms, char *err, size_t err_len) {
  P.avr = rig_avr(rig);
  P.reset_on_open = reset_on_open;
  P.boot_cycles = (uint32_t)(boot_ms * (RIG_F_CPU_HZ / 1000.0));
  if (reset_on_open && write_bootloader(P.boot_cycles, err, err_len)) return -1;
  P.master = posix_openpt(O_RDWR | O_NOCTTY);
  if (P.master < 0 || grantpt(P.master) || unlockpt(P.master) || !ptsname(P.master)) {
    snprintf(err, err_len, "--pty: cannot create a pseudo-terminal: %s", strerror(errno));
    return -1;
  }
  snprintf(P.slave, sizeof P.slave, "%s", ptsname(P.master));
  int s = open(P.slave, O_RDWR | O_NOCTTY); /* raw line (no echo, no CR/LF mapping) */
  if (s < 0) {
    snprintf(err, err_len, "--pty: cannot open %s", P.slave);
    return -1;
  }
  struct termios t;
  if (tcgetattr(s, &t) == 0) {
    cfmakeraw(&t);
    tcsetattr(s, TCSANOW, &t);
  }
  close(s); /* from now on POLLHUP until the host opens it */
  P.inotify = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  if (P.inotify >= 0 && inotify_add_watch(P.inotify, P.slave, IN_OPEN) < 0) {
    close(P.inotify);
    P.inotify = -1;
  }
  fcntl(P.master, F_SETFL, fcntl(P.master, F_GETFL) | O_NONBLOCK);
  snprintf(P.link, sizeof P.link, "%s", link);
  unlink(link);
  if (symlink(P.slave, link)) {
    snprintf(err, err_len, "--pty: cannot create the link %s", link);
    return -1;
  }
  P.tx = malloc(TX_BUF_MAX);
  if (!P.tx) {
    snprintf(err, err_len, "--pty: out of memory");
    return -1;
  }
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigaction(SIGTERM, &sa, NULL);
  sigaction(SIGINT, &sa, NULL);
  wall_now(&P.wall0);
  P.cycle0 = P.avr->cycle;
  rig_timer_register(TICK_CYCLES, tick, NULL);
  return 0;
}

void port_finish(void) {
  if (P.master < 0) return;
  flush_tx();
  unlink(P.link);
  close(P.master);
  P.master = -1;
  if (P.inotify >= 0) close(P.inotify);
  P.inotify = -1;
  free(P.tx);
  P.tx = NULL;
}

void port_report(FILE *f) {
  fprintf(f, "{\"link\": ");
  json_str(f, P.link[0] ? P.link : NULL);
  fprintf(f,
          ", \"reset_on_open\": %s, \"boot_ms\": %.3f, \"opens\": %llu, \"resets\": %llu, "
          "\"rx_bytes\": %llu, \"rx_dropped_in_bootloader\": %llu, \"rx_dropped_receiver_off\": %llu, "
          "\"tx_bytes\": %llu, \"tx_dropped_port_closed\": %llu}",
          P.reset_on_open ? "true" : "false", P.boot_cycles / (RIG_F_CPU_HZ / 1000.0),
          (unsigned long long)P.opens, (unsigned long long)P.resets, (unsigned long long)P.rx_bytes,
          (unsigned long long)P.rx_dropped_boot, (unsigned long long)P.rx_dropped_rx_off,
          (unsigned long long)P.tx_bytes, (unsigned long long)P.tx_dropped_closed);
}
