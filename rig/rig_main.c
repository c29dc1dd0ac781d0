/* strapdown-rig: the unmodified firmware ELF on simavr's ATmega328P at 16 MHz, wired
 * to a simulated GY-87 (MPU-6050, HMC5883L or QMC5883L, BMP180), an SD card in SPI
 * mode, UART0 capture and pin tracing. Command line: docs/architecture.md section 3,
 * rig/README.md. Everything is event driven (simavr IRQ callbacks and cycle timers);
 * the only per-instruction work is simavr's own core loop. */
#include "rig.h"
#include <errno.h>
#include <stdarg.h>
#include <getopt.h>
#include <gelf.h>
#include <fcntl.h>
#include <libelf.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <simavr/sim_elf.h>
#include <simavr/avr_eeprom.h>
#include <simavr/avr_extint.h>
#include <simavr/sim_time.h>

struct rig {
  avr_t *avr;
  rigin_t in;
  uint64_t rng;
};

static rig_t R;
static uint64_t sleep_cycles, sleep_calls, reset_count;
static void (*orig_reset)(avr_t *);
static void die(const char *msg);

double rig_time_s(const rig_t *rig) {
  (void)rig;
  return (double)R.avr->cycle / RIG_F_CPU_HZ;
}
avr_t *rig_avr(rig_t *rig) {
  (void)rig;
  return R.avr;
}
const rigin_t *rig_input(const rig_t *rig) {
  (void)rig;
  return &R.in;
}
uint64_t rig_rand_u64(rig_t *rig) {
  (void)rig;
  R.rng ^= R.rng >> 12;
  R.rng ^= R.rng << 25;
  R.rng ^= R.rng >> 27; /* xorshift64* */
  return R.rng * 0x2545F4914F6CDD1DULL;
}

void json_str(FILE *f, const char *s) {
  if (!s) {
    fputs("null", f);
    return;
  }
  fputc('"', f);
  for (; s && *s; s++) {
    unsigned char c = (unsigned char)*s;
    if (c == '"' || c == '\\')
      fprintf(f, "\\%c", c);
    else if (c < 0x20)
      fprintf(f, "\\u%04x", c);
    else
      fputc(c, f);
  }
  fputc('"', f);
}

/* simavr's raw sleep callback usleep()s to keep wall time in step with simulated
 * time; the rig runs as fast as it can, so a sleep just accounts the cycles, also binned
 * per 100 ms of simulated time ("sleep_cycles_per_100ms" in the report): the CPU load of
 * any window (1 - sleep / cycles) is then exact to the cycle, ISR entry and exit included,
 * unlike the D6 pin, which the firmware raises a few instructions into each handler. */
#define SLEEP_BIN_CYCLES (RIG_F_CPU_HZ / 10u)
static uint32_t *sleep_bins;
static size_t sleep_n_bins;
static void rig_sleep(avr_t *avr, avr_cycle_count_t how_long) {
  uint64_t c = avr->cycle, left = (uint64_t)how_long + 1;
  sleep_cycles += left;
  sleep_calls++;
  while (left && sleep_bins) {
    size_t b = (size_t)(c / SLEEP_BIN_CYCLES);
    if (b >= sleep_n_bins) break;
    uint64_t room = (uint64_t)(b + 1) * SLEEP_BIN_CYCLES - c, n = left < room ? left : room;
    sleep_bins[b] += (uint32_t)n;
    c += n;
    left -= n;
  }
}

/* ---- timer registry (see rig.h) ---- */
#define MAX_RIG_TIMERS 32
typedef struct {
  rig_timer_fn fn;
  void *param;
  avr_cycle_count_t when;
  int active;
} rig_timer_slot_t;
static rig_timer_slot_t timers[MAX_RIG_TIMERS];

static avr_cycle_count_t timer_tramp(avr_t *avr, avr_cycle_count_t when, void *param) {
  rig_timer_slot_t *t = param;
  avr_cycle_count_t r = t->fn(avr, when, t->param);
  if (!t->active) return 0; /* cancelled from inside its own callback */
  if (r == 0)
    t->active = 0;
  else
    t->when = r;
  return r;
}

static rig_timer_slot_t *timer_slot(rig_timer_fn fn, void *param, int create) {
  rig_timer_slot_t *free_slot = NULL;
  for (int i = 0; i < MAX_RIG_TIMERS; i++) {
    if (timers[i].fn == fn && timers[i].param == param) return &timers[i];
    if (!timers[i].fn && !free_slot) free_slot = &timers[i];
  }
  if (!create) return NULL;
  if (!free_slot) die("internal: out of rig timer slots");
  free_slot->fn = fn;
  free_slot->param = param;
  return free_slot;
}

void rig_timer_register(avr_cycle_count_t delay, rig_timer_fn fn, void *param) {
  rig_timer_slot_t *t = timer_slot(fn, param, 1);
  t->active = 1;
  t->when = R.avr->cycle + delay;
  avr_cycle_timer_register(R.avr, delay, timer_tramp, t);
}

void rig_timer_register_usec(uint32_t us, rig_timer_fn fn, void *param) {
  rig_timer_register(avr_usec_to_cycles(R.avr, us), fn, param);
}

void rig_timer_cancel(rig_timer_fn fn, void *param) {
  rig_timer_slot_t *t = timer_slot(fn, param, 0);
  if (!t) return;
  t->active = 0;
  avr_cycle_timer_cancel(R.avr, timer_tramp, t);
}

/* simavr 1.6 polls a low INT0/INT1 pin every cycle in level-trigger mode (the
 * default ISC = 0) with a malloc'd timer per pin event; D3 (INT1) is a marker pin
 * that is low most of the time. Strict level polling off = falling-edge behaviour
 * for level mode, which costs nothing. */
static void tune_simavr(avr_t *avr) {
  avr_extint_set_strict_lvl_trig(avr, 0, 0);
  avr_extint_set_strict_lvl_trig(avr, 1, 0);
}

static avr_cycle_count_t post_reset(avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)when;
  (void)param;
  tune_simavr(avr);
  pins_reset();
  for (int i = 0; i < MAX_RIG_TIMERS; i++)
    if (timers[i].fn && timers[i].active)
      avr_cycle_timer_register(avr, timers[i].when > avr->cycle ? timers[i].when - avr->cycle : 1,
                               timer_tramp, &timers[i]);
  return 0;
}

static void rig_reset_hook(avr_t *avr) {
  reset_count++;
  if (orig_reset) orig_reset(avr);
  /* the pool is empty now and the peripherals reset after this hook: re-arm later */
  avr_cycle_timer_register(avr, 1, post_reset, NULL);
}

static int log_level = LOG_ERROR;
static void rig_logger(avr_t *avr, const int level, const char *format, va_list ap) {
  (void)avr;
  if (level <= log_level) vfprintf(stderr, format, ap);
}

static void die(const char *msg) {
  fprintf(stderr, "strapdown-rig: %s\n", msg);
  exit(2);
}

/* Firmware symbols for the stack paint scan (libelf). */
static int elf_symbol(const char *path, const char *name, uint32_t *value) {
  int found = 0;
  if (elf_version(EV_CURRENT) == EV_NONE) return 0;
  int fd = open(path, O_RDONLY);
  if (fd < 0) return 0;
  Elf *e = elf_begin(fd, ELF_C_READ, NULL);
  Elf_Scn *scn = NULL;
  while (e && !found && (scn = elf_nextscn(e, scn))) {
    GElf_Shdr sh;
    if (!gelf_getshdr(scn, &sh) || sh.sh_type != SHT_SYMTAB) continue;
    Elf_Data *d = elf_getdata(scn, NULL);
    size_t n = sh.sh_entsize ? sh.sh_size / sh.sh_entsize : 0;
    for (size_t i = 0; d && i < n; i++) {
      GElf_Sym s;
      if (!gelf_getsym(d, (int)i, &s)) continue;
      const char *nm = elf_strptr(e, sh.sh_link, s.st_name);
      if (nm && !strcmp(nm, name)) {
        *value = (uint32_t)s.st_value;
        found = 1;
        break;
      }
    }
  }
  if (e) elf_end(e);
  close(fd);
  return found;
}

static int mkdir_p(const char *path) {
  char buf[4096];
  snprintf(buf, sizeof buf, "%s", path);
  for (char *p = buf + 1; *p; p++)
    if (*p == '/') {
      *p = 0;
      mkdir(buf, 0777);
      *p = '/';
    }
  if (mkdir(buf, 0777) && errno != EEXIST) return -1;
  return 0;
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: strapdown-rig --firmware FW.elf --input SCEN.rigin --out DIR [--seconds S]\n"
          "  [--mpu-whoami 0x68|0x70|0x72|0x98|none] [--mpu-ppm PPM]\n"
          "  [--mag hmc|qmc|none] [--baro bmp180|none]\n"
          "  [--sd-image FILE | --sd none] [--sd-busy-us N] [--eeprom FILE] [--uart-in FILE]\n"
          "  [--fault SPEC]... [--seed N] [--progress] [--verbose] [--no-pins-bin]\n"
          "  [--pty LINK [--pty-no-reset] [--boot-ms MS]]   (live serial port, real time)\n"
          "  strapdown-rig --bmp180-compensate UT,UP,OSS   (datasheet compensation self test)\n"
          "  strapdown-rig --bmp180-invert T_C,P_PA,OSS    (raw values the rig's BMP180 would give)\n"
          "see rig/README.md\n");
}

/* Development aid: RIG_PROFILE=FILE samples the program counter (and notes the deepest
 * stack pointer with the stack above it) every 61 cycles while the
 * CPU runs (not while it sleeps), from RIG_PROFILE_FROM_S simulated seconds on, and writes
 * "byte_address count" lines to FILE at the end (rig/profile.py maps them to
 * functions). Off by default: no timer is registered. */
#define PROF_PERIOD 61
#define PROF_ABOVE  96
static struct {
  uint32_t *hist;
  uint64_t from;
  uint16_t deep_sp; /* the deepest stack seen: SP, PC and the bytes above */
  uint32_t deep_pc;
  uint8_t above[PROF_ABOVE];
} prof = {NULL, 0, 0xFFFF, 0, {0}};
static avr_cycle_count_t prof_tick(avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)param;
  if (avr->cycle >= prof.from && avr->state == cpu_Running && avr->pc < 0x8000) {
    prof.hist[avr->pc >> 1]++;
    uint16_t sp = (uint16_t)(avr->data[R_SPL] | (avr->data[R_SPH] << 8));
    if (sp < prof.deep_sp) {
      prof.deep_sp = sp;
      prof.deep_pc = avr->pc;
      for (int i = 0; i < PROF_ABOVE; i++)
        prof.above[i] = sp + 1 + i <= avr->ramend ? avr->data[sp + 1 + i] : 0;
    }
  }
  return when + PROF_PERIOD;
}
static void prof_write(const char *path) {
  FILE *f = fopen(path, "w");
  if (!f) return;
  for (uint32_t i = 0; i < 0x4000; i++)
    if (prof.hist[i]) fprintf(f, "%u %u\n", (unsigned)(i << 1), (unsigned)prof.hist[i]);
  fprintf(f, "# deepest sp 0x%04x pc 0x%05x above", (unsigned)prof.deep_sp, (unsigned)prof.deep_pc);
  for (int i = 0; i < PROF_ABOVE; i++) fprintf(f, " %02x", prof.above[i]);
  fprintf(f, "\n");
  fclose(f);
}

int main(int argc, char **argv) {
  const char *fw_path = NULL, *in_path = NULL, *out_dir = NULL, *sd_path = NULL, *eeprom_path = NULL,
             *uart_in = NULL, *mag = "hmc", *baro = "bmp180", *pty_link = NULL;
  double seconds = -1, ppm = 0;
  int whoami = 0x68, sd_none = 0, progress = 0, verbose = 0, no_pins_bin = 0, pty_reset = 1;
  double boot_ms = 1375.0; /* Optiboot after an external reset (port.c) */
  uint32_t sd_busy_us = 500;
  uint64_t seed = 1;
  char err[512];

  enum {
    O_FW = 1,
    O_IN,
    O_OUT,
    O_SEC,
    O_WHO,
    O_PPM,
    O_MAG,
    O_BARO,
    O_SDIMG,
    O_SD,
    O_BUSY,
    O_EE,
    O_UIN,
    O_FAULT,
    O_SEED,
    O_PROG,
    O_VERB,
    O_BMPC,
    O_HELP,
    O_NOPINS,
    O_BMPI,
    O_PTY,
    O_PTY_NORESET,
    O_BOOTMS
  };
  static const struct option opts[] = {{"firmware", 1, 0, O_FW},
                                       {"input", 1, 0, O_IN},
                                       {"out", 1, 0, O_OUT},
                                       {"seconds", 1, 0, O_SEC},
                                       {"mpu-whoami", 1, 0, O_WHO},
                                       {"mpu-ppm", 1, 0, O_PPM},
                                       {"mag", 1, 0, O_MAG},
                                       {"baro", 1, 0, O_BARO},
                                       {"sd-image", 1, 0, O_SDIMG},
                                       {"sd", 1, 0, O_SD},
                                       {"sd-busy-us", 1, 0, O_BUSY},
                                       {"eeprom", 1, 0, O_EE},
                                       {"uart-in", 1, 0, O_UIN},
                                       {"fault", 1, 0, O_FAULT},
                                       {"seed", 1, 0, O_SEED},
                                       {"progress", 0, 0, O_PROG},
                                       {"verbose", 0, 0, O_VERB},
                                       {"bmp180-compensate", 1, 0, O_BMPC},
                                       {"no-pins-bin", 0, 0, O_NOPINS},
                                       {"bmp180-invert", 1, 0, O_BMPI},
                                       {"help", 0, 0, O_HELP},
                                       {"pty", 1, 0, O_PTY},
                                       {"pty-no-reset", 0, 0, O_PTY_NORESET},
                                       {"boot-ms", 1, 0, O_BOOTMS},
                                       {0, 0, 0, 0}};
  int c;
  char *end;
  while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
    switch (c) {
      case O_FW: fw_path = optarg; break;
      case O_IN: in_path = optarg; break;
      case O_OUT: out_dir = optarg; break;
      case O_SEC:
        seconds = strtod(optarg, &end);
        if (*end || !(seconds > 0)) die("--seconds needs a positive number");
        break;
      case O_WHO:
        if (!strcmp(optarg, "none"))
          whoami = -1;
        else {
          long v = strtol(optarg, &end, 0);
          if (*end || v < 0 || v > 255) die("--mpu-whoami: 0x68|0x70|0x72|0x98|none");
          whoami = (int)v;
        }
        break;
      case O_PPM:
        ppm = strtod(optarg, &end);
        if (*end || fabs(ppm) > 1e5) die("--mpu-ppm: number, |ppm| <= 100000");
        break;
      case O_MAG:
        mag = optarg;
        if (strcmp(mag, "hmc") && strcmp(mag, "qmc") && strcmp(mag, "none")) die("--mag: hmc|qmc|none");
        break;
      case O_BARO:
        baro = optarg;
        if (strcmp(baro, "bmp180") && strcmp(baro, "none")) die("--baro: bmp180|none");
        break;
      case O_SDIMG: sd_path = optarg; break;
      case O_SD:
        if (strcmp(optarg, "none")) die("--sd: only 'none' (use --sd-image FILE for a card)");
        sd_none = 1;
        break;
      case O_BUSY: {
        long v = strtol(optarg, &end, 10);
        if (*end || v < 0 || v > 10000000) die("--sd-busy-us: 0..10000000");
        sd_busy_us = (uint32_t)v;
        break;
      }
      case O_EE: eeprom_path = optarg; break;
      case O_UIN: uart_in = optarg; break;
      case O_FAULT:
        if (faults_add(optarg, err, sizeof err)) die(err);
        break;
      case O_SEED:
        seed = strtoull(optarg, &end, 0);
        if (*end) die("--seed: integer");
        break;
      case O_PROG: progress = 1; break;
      case O_VERB: verbose = 1; break;
      case O_NOPINS: no_pins_bin = 1; break;
      case O_PTY: pty_link = optarg; break;
      case O_PTY_NORESET: pty_reset = 0; break;
      case O_BOOTMS:
        boot_ms = strtod(optarg, &end);
        if (*end || boot_ms < 0 || boot_ms > 10000) die("--boot-ms: 0..10000");
        break;
      case O_BMPC: {
        long ut, up, oss;
        if (sscanf(optarg, "%ld,%ld,%ld", &ut, &up, &oss) != 3 || oss < 0 || oss > 3)
          die("--bmp180-compensate UT,UP,OSS");
        int32_t t, p;
        bmp180_compensate(&bmp180_datasheet_calib, (int32_t)ut, (int32_t)up, (int)oss, &t, &p);
        int32_t iut, iup;
        bmp180_invert(&bmp180_datasheet_calib, t / 10.0, p, (int)oss, &iut, &iup);
        printf(
            "{\"ut\": %ld, \"up\": %ld, \"oss\": %ld, \"t_c10\": %d, \"p_pa\": %d, "
            "\"inverse_ut\": %d, \"inverse_up\": %d}\n",
            ut, up, oss, t, p, iut, iup);
        return 0;
      }
      case O_BMPI: {
        double t_c, p_pa;
        int oss;
        if (sscanf(optarg, "%lf,%lf,%d", &t_c, &p_pa, &oss) != 3 || oss < 0 || oss > 3)
          die("--bmp180-invert T_C,P_PA,OSS");
        int32_t ut, up, t, p;
        bmp180_invert(&bmp180_datasheet_calib, t_c, p_pa, oss, &ut, &up);
        bmp180_compensate(&bmp180_datasheet_calib, ut, up, oss, &t, &p);
        printf("{\"ut\": %d, \"up\": %d, \"oss\": %d, \"t_c10\": %d, \"p_pa\": %d}\n", ut, up, oss, t, p);
        return 0;
      }
      case O_HELP: usage(stdout); return 0;
      default: usage(stderr); return 2;
    }
  }
  if (optind < argc) {
    usage(stderr);
    die("unexpected argument");
  }
  if (!fw_path || !in_path || !out_dir) {
    usage(stderr);
    die("--firmware, --input and --out are required");
  }
  if (sd_path && sd_none) die("--sd-image and --sd none exclude each other");
  R.rng = seed ? seed : 0x9E3779B97F4A7C15ULL;
  log_level = verbose ? LOG_WARNING : LOG_ERROR;
  avr_global_logger_set(rig_logger);

  if (rigin_open(&R.in, in_path, err, sizeof err)) die(err);
  if (seconds < 0) seconds = pty_link ? 3600.0 : (double)R.in.n_rows / R.in.row_rate_hz;
  if (mkdir_p(out_dir)) {
    snprintf(err, sizeof err, "--out: cannot create %s", out_dir);
    die(err);
  }

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (access(fw_path, R_OK) || elf_read_firmware(fw_path, &fw) || !fw.flashsize) {
    snprintf(err, sizeof err, "--firmware %s: not a readable AVR ELF", fw_path);
    die(err);
  }
  R.avr = avr_make_mcu_by_name("atmega328p");
  if (!R.avr) die("simavr has no atmega328p core");
  avr_init(R.avr);
  R.avr->log = verbose ? LOG_WARNING : LOG_NONE;
  strcpy(fw.mmcu, "atmega328p");
  fw.frequency = RIG_F_CPU_HZ;
  avr_load_firmware(R.avr, &fw);
  R.avr->frequency = RIG_F_CPU_HZ;
  R.avr->sleep = rig_sleep;
  orig_reset = R.avr->reset;
  R.avr->reset = rig_reset_hook;
  tune_simavr(R.avr);

  uint8_t ee[1024];
  memset(ee, 0xFF, sizeof ee);
  int ee_loaded = 0;
  if (eeprom_path) {
    FILE *w = fopen(eeprom_path, "ab"); /* must be writable for the save */
    if (!w) {
      snprintf(err, sizeof err, "--eeprom: cannot write %s", eeprom_path);
      die(err);
    }
    fclose(w);
    FILE *f = fopen(eeprom_path, "rb");
    if (f) {
      size_t n = fread(ee, 1, sizeof ee, f);
      fclose(f);
      ee_loaded = n > 0; /* an empty (new) file = erased */
      avr_eeprom_desc_t d = {.ee = ee, .offset = 0, .size = sizeof ee};
      avr_ioctl(R.avr, AVR_IOCTL_EEPROM_SET, &d);
    }
  }

  char path[4096];
  snprintf(path, sizeof path, "%s/pins.bin", out_dir);
  if (pins_init(&R, no_pins_bin ? NULL : path, err, sizeof err)) die(err);
  i2c_init(&R);
  i2c_dev_t *mpu = mpu6050_create(&R, whoami, ppm);
  (void)mpu;
  if (!strcmp(mag, "hmc"))
    hmc5883l_create(&R);
  else if (!strcmp(mag, "qmc"))
    qmc5883l_create(&R);
  if (!strcmp(baro, "bmp180")) bmp180_create(&R);
  snprintf(path, sizeof path, "%s/serial.bin", out_dir);
  if (uart_init(&R, path, uart_in, err, sizeof err)) die(err);
  sd_config_t sdc = {
      .image_path = sd_none ? NULL : sd_path, .busy_us = sd_busy_us, .capacity_blocks = faults_sd_capacity()};
  if (sd_init(&R, &sdc, err, sizeof err)) die(err);
  if (faults_apply(&R, err, sizeof err)) die(err);
  if (pty_link && port_init(&R, pty_link, pty_reset, boot_ms, err, sizeof err)) die(err);

  uint64_t end_cycle = (uint64_t)llround(seconds * RIG_F_CPU_HZ);
  sleep_n_bins = (size_t)(end_cycle / SLEEP_BIN_CYCLES) + 1;
  sleep_bins = calloc(sleep_n_bins, sizeof *sleep_bins);
  uint64_t cut = faults_power_cut_cycle();
  int power_cut = cut < end_cycle;
  if (power_cut) end_cycle = cut;

  struct timespec t0, t1, c0, c1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
  uint64_t next_progress = RIG_F_CPU_HZ;
  int state = cpu_Running;
  avr_t *avr = R.avr;
  const char *prof_path = getenv("RIG_PROFILE");
  if (prof_path) {
    prof.hist = calloc(0x4000, sizeof *prof.hist);
    const char *from = getenv("RIG_PROFILE_FROM_S");
    prof.from = (uint64_t)llround((from ? atof(from) : 0.0) * RIG_F_CPU_HZ);
    if (prof.hist) avr_cycle_timer_register(avr, PROF_PERIOD, prof_tick, NULL);
  }
  while (avr->cycle < end_cycle && !port_stop_requested()) {
    state = avr_run(avr);
    port_poll_reset();
    if (state == cpu_Done || state == cpu_Crashed) break;
    if (progress && avr->cycle >= next_progress) {
      fprintf(stderr, "progress %.3f %.3f\n", (double)avr->cycle / RIG_F_CPU_HZ, seconds);
      next_progress += RIG_F_CPU_HZ;
    }
  }
  clock_gettime(CLOCK_MONOTONIC, &t1);
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
  double wall = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
  double cpu = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
  uint64_t run_cycles = avr->cycle;
  if (prof.hist) prof_write(prof_path);
  if (power_cut && run_cycles >= cut) faults_note_applied("power-cut", NULL);

  /* stack high-water: free RAM painted 0xA5 from _end / __bss_end upwards at boot */
  /* paint base = end of all static data: the highest of __bss_end, _end and
     * __heap_start (.noinit sits after .bss) */
  uint32_t sym = 0, best = 0;
  int have_sym = 0;
  static const char *const names[] = {"__bss_end", "_end", "__heap_start"};
  for (int i = 0; i < 3; i++)
    if (elf_symbol(fw_path, names[i], &sym)) {
      have_sym = 1;
      if ((sym & 0xFFFF) > best) best = sym & 0xFFFF;
    }
  uint32_t paint_base = best, ramend = avr->ramend, untouched = 0;
  if (have_sym)
    for (uint32_t a = paint_base; a <= ramend && avr->data[a] == 0xA5; a++) untouched++;

  /* EEPROM persistence (also after a power cut: completed writes survive) */
  if (eeprom_path) {
    avr_eeprom_desc_t d = {.ee = NULL, .offset = 0, .size = sizeof ee};
    avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d); /* simavr 1.6 returns -1 even on success */
    if (d.ee) memcpy(ee, d.ee, sizeof ee);
    FILE *f = fopen(eeprom_path, "wb");
    if (!f || fwrite(ee, 1, sizeof ee, f) != sizeof ee)
      fprintf(stderr, "strapdown-rig: cannot write --eeprom %s\n", eeprom_path);
    if (f) fclose(f);
  }
  pins_finish(run_cycles);
  uart_finish();
  port_finish();
  sd_close();

  snprintf(path, sizeof path, "%s/rig-report.json", out_dir);
  FILE *f = fopen(path, "w");
  if (!f) die("cannot write rig-report.json");
  double sim_s = (double)run_cycles / RIG_F_CPU_HZ;
  const char *st = state == cpu_Crashed             ? "crashed"
                   : state == cpu_Done              ? "stopped_sleep_cli"
                   : port_stop_requested()          ? "signal"
                   : power_cut && run_cycles >= cut ? "power_cut"
                                                    : "time_limit";
  fprintf(f, "{\n  \"rig_version\": 1,\n  \"firmware\": ");
  json_str(f, fw_path);
  fprintf(f, ",\n  \"input\": ");
  json_str(f, in_path);
  fprintf(f,
          ",\n  \"f_cpu_hz\": %u,\n  \"cycles\": %llu,\n  \"simulated_seconds\": %.9f,\n"
          "  \"requested_seconds\": %.9f,\n  \"wall_seconds\": %.6f,\n  \"speed_ratio\": %.4f,\n"
          "  \"cpu_seconds\": %.6f,\n  \"speed_ratio_cpu\": %.4f,\n"
          "  \"end_reason\": \"%s\",\n  \"crashed\": %s,\n  \"power_cut\": %s,\n"
          "  \"sleep_cycles\": %llu,\n  \"sleep_fraction\": %.6f,\n  \"resets\": %llu,\n",
          RIG_F_CPU_HZ, (unsigned long long)run_cycles, sim_s, seconds, wall, wall > 0 ? sim_s / wall : 0.0,
          cpu, cpu > 0 ? sim_s / cpu : 0.0, st, state == cpu_Crashed ? "true" : "false",
          power_cut && run_cycles >= cut ? "true" : "false", (unsigned long long)sleep_cycles,
          run_cycles ? (double)sleep_cycles / run_cycles : 0.0, (unsigned long long)reset_count);
  fprintf(f, "  \"pc_end\": %u,\n  \"sp_end\": %u,\n", avr->pc,
          (unsigned)(avr->data[R_SPL] | avr->data[R_SPH] << 8));
  fprintf(f, "  \"cpu_load\": %.6f,\n  \"led_transitions\": %llu,\n", pins_busy_fraction(run_cycles),
          (unsigned long long)pins_led_transitions());
  if (have_sym)
    fprintf(f,
            "  \"stack_paint_base\": %u,\n  \"ram_end\": %u,\n  \"stack_free_min_bytes\": %u,\n"
            "  \"stack_paint_found\": %s,\n",
            paint_base, ramend, untouched, untouched ? "true" : "false");
  else
    fprintf(f, "  \"stack_free_min_bytes\": null,\n  \"stack_paint_found\": false,\n");
  fprintf(f, "  \"sleep_bin_cycles\": %u,\n  \"sleep_cycles_per_100ms\": [", (unsigned)SLEEP_BIN_CYCLES);
  size_t used_bins = (size_t)((run_cycles + SLEEP_BIN_CYCLES - 1) / SLEEP_BIN_CYCLES);
  for (size_t i = 0; sleep_bins && i < used_bins && i < sleep_n_bins; i++)
    fprintf(f, "%s%u", i ? ", " : "", (unsigned)sleep_bins[i]);
  fprintf(f, "],\n");
  fprintf(f, "  \"stages\": ");
  pins_report(f, run_cycles);
  fprintf(f, ",\n  \"i2c\": ");
  i2c_report(f);
  fprintf(f, ",\n  \"mpu\": ");
  mpu6050_report(f);
  fprintf(f, ",\n  \"mag\": ");
  mag_report(f);
  fprintf(f, ",\n  \"baro\": ");
  bmp180_report(f);
  fprintf(f, ",\n  \"sd\": ");
  sd_report(f);
  fprintf(f, ",\n  \"uart\": ");
  uart_report(f);
  fprintf(f, ",\n  \"port\": ");
  port_report(f);
  fprintf(f, ",\n  \"eeprom\": {\"file\": ");
  json_str(f, eeprom_path);
  fprintf(f, ", \"loaded\": %s}", ee_loaded ? "true" : "false");
  fprintf(f, ",\n  \"faults\": ");
  faults_report(f);
  fprintf(f, "\n}\n");
  fclose(f);
  rigin_close(&R.in);
  if (state == cpu_Crashed) {
    fprintf(stderr, "strapdown-rig: firmware crashed at %.6f s (pc 0x%x)\n", sim_s, avr->pc);
    return 3;
  }
  return 0;
}
