/* Fault hooks (--fault SPEC, repeatable). Grammar (also in rig/README.md):
 *   nack:DEV            DEV NACKs every transaction            DEV = mpu | mag | baro
 *   nack:DEV@T+MS       NACK burst from T s for MS ms
 *   nack:DEV~P          each transaction NACKs with probability P (--seed)
 *   absent:DEV          DEV absent from boot
 *   unplug:DEV@T[-T2]   unplugged at T s, replugged at T2 s (default: never)
 *   sda-low@T+MS        SDA held low for MS ms from T s
 *   sd-stall@T+MS       the first write busy period starting at/after T lasts MS ms
 *   sd-absent           no card in the socket
 *   sd-remove@T         card removed at T s
 *   sd-write-error@T[xN] the next N (default 1) data blocks after T get "write error"
 *   sd-full:BLOCKS      card capacity BLOCKS blocks (access beyond: address error)
 *   power-cut@T         power lost at T s;  power-cut:N  at cycle N
 *   button@T+MS         the stop button (D9 to GND) held down from T s for MS ms
 */
#include "rig.h"
#include <stdlib.h>
#include <string.h>
#include <math.h>

#define MAX_FAULTS 64
typedef enum {
  F_NACK,
  F_NACK_BURST,
  F_NACK_PROB,
  F_ABSENT,
  F_UNPLUG,
  F_SDA_LOW,
  F_SD_STALL,
  F_SD_ABSENT,
  F_SD_REMOVE,
  F_SD_WERR,
  F_SD_FULL,
  F_POWER,
  F_BUTTON
} fkind_t;

typedef struct {
  fkind_t kind;
  char spec[96];
  char dev[8];
  double t, t2, ms, p;
  int64_t n;
  i2c_dev_t *d;
  uint64_t from, to; /* cycles */
  uint64_t applied;
} fault_t;

static fault_t F[MAX_FAULTS];
static int nF;
static uint64_t power_cycle = UINT64_MAX;
static int sd_absent_flag;

static int parse_dev(const char *s, char *dev, const char **rest) {
  size_t n = strcspn(s, "@~");
  if (n == 0 || n >= 8) return -1;
  memcpy(dev, s, n);
  dev[n] = 0;
  if (strcmp(dev, "mpu") && strcmp(dev, "mag") && strcmp(dev, "baro")) return -1;
  *rest = s + n;
  return 0;
}

static int parse_at_ms(const char *s, double *t, double *ms) {
  char *e;
  if (*s != '@') return -1;
  *t = strtod(s + 1, &e);
  if (e == s + 1 || *e != '+') return -1;
  const char *m = e + 1;
  *ms = strtod(m, &e);
  if (e == m || (*e && strcmp(e, "ms"))) return -1;
  return (*t >= 0 && *ms >= 0) ? 0 : -1;
}

int faults_add(const char *spec, char *err, size_t err_len) {
  if (nF >= MAX_FAULTS) {
    snprintf(err, err_len, "too many --fault options");
    return -1;
  }
  fault_t *f = &F[nF];
  memset(f, 0, sizeof *f);
  snprintf(f->spec, sizeof f->spec, "%s", spec);
  const char *r;
  char *e;
  int ok = -1;
  if (!strncmp(spec, "nack:", 5)) {
    if (parse_dev(spec + 5, f->dev, &r) == 0) {
      if (!*r) {
        f->kind = F_NACK;
        ok = 0;
      } else if (*r == '@') {
        f->kind = F_NACK_BURST;
        ok = parse_at_ms(r, &f->t, &f->ms);
      } else if (*r == '~') {
        f->kind = F_NACK_PROB;
        f->p = strtod(r + 1, &e);
        ok = (e != r + 1 && !*e && f->p >= 0 && f->p <= 1) ? 0 : -1;
      }
    }
  } else if (!strncmp(spec, "absent:", 7)) {
    if (parse_dev(spec + 7, f->dev, &r) == 0 && !*r) {
      f->kind = F_ABSENT;
      ok = 0;
    }
  } else if (!strncmp(spec, "unplug:", 7)) {
    if (parse_dev(spec + 7, f->dev, &r) == 0 && *r == '@') {
      f->kind = F_UNPLUG;
      f->t = strtod(r + 1, &e);
      f->t2 = INFINITY;
      if (e != r + 1) {
        ok = 0;
        if (*e == '-') {
          const char *s2 = e + 1;
          f->t2 = strtod(s2, &e);
          if (e == s2 || f->t2 < f->t) ok = -1;
        }
        if (*e) ok = -1;
      }
    }
  } else if (!strncmp(spec, "sda-low", 7)) {
    f->kind = F_SDA_LOW;
    ok = parse_at_ms(spec + 7, &f->t, &f->ms);
  } else if (!strncmp(spec, "sd-stall", 8)) {
    f->kind = F_SD_STALL;
    ok = parse_at_ms(spec + 8, &f->t, &f->ms);
  } else if (!strcmp(spec, "sd-absent")) {
    f->kind = F_SD_ABSENT;
    ok = 0;
  } else if (!strncmp(spec, "sd-remove@", 10)) {
    f->kind = F_SD_REMOVE;
    f->t = strtod(spec + 10, &e);
    ok = (e != spec + 10 && !*e) ? 0 : -1;
  } else if (!strncmp(spec, "sd-write-error@", 15)) {
    f->kind = F_SD_WERR;
    f->t = strtod(spec + 15, &e);
    f->n = 1;
    ok = (e != spec + 15) ? 0 : -1;
    if (!ok && *e == 'x') {
      const char *s2 = e + 1;
      f->n = strtoll(s2, &e, 10);
      if (e == s2 || f->n < 1) ok = -1;
    }
    if (*e) ok = -1;
  } else if (!strncmp(spec, "sd-full:", 8)) {
    f->kind = F_SD_FULL;
    f->n = strtoll(spec + 8, &e, 10);
    ok = (e != spec + 8 && !*e && f->n >= 0) ? 0 : -1;
  } else if (!strncmp(spec, "button", 6)) {
    f->kind = F_BUTTON;
    ok = parse_at_ms(spec + 6, &f->t, &f->ms);
  } else if (!strncmp(spec, "power-cut@", 10)) {
    f->kind = F_POWER;
    f->t = strtod(spec + 10, &e);
    ok = (e != spec + 10 && !*e && f->t >= 0) ? 0 : -1;
    if (!ok) {
      uint64_t c = (uint64_t)llround(f->t * RIG_F_CPU_HZ);
      if (c < power_cycle) power_cycle = c;
    }
  } else if (!strncmp(spec, "power-cut:", 10)) {
    f->kind = F_POWER;
    f->n = strtoll(spec + 10, &e, 10);
    ok = (e != spec + 10 && !*e && f->n >= 0) ? 0 : -1;
    if (!ok && (uint64_t)f->n < power_cycle) power_cycle = (uint64_t)f->n;
  }
  if (ok) {
    snprintf(err, err_len,
             "bad --fault '%s' (see rig/README.md: e.g. nack:mpu@1.5+20, "
             "absent:mag, sda-low@2+50, sd-stall@3+250, power-cut@4.2, button@2+200)",
             spec);
    return -1;
  }
  nF++;
  return 0;
}

static uint64_t cyc(double t) { return isinf(t) ? UINT64_MAX : (uint64_t)llround(t * RIG_F_CPU_HZ); }

/* unplug / replug: the part loses power, so it comes back with its power-on defaults
 * (and, for the MPU, asleep: no INT pulses while it is away) */
static avr_cycle_count_t unplug_cb(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  fault_t *f = p;
  if (f->d->power_on_reset) f->d->power_on_reset(f->d);
  return 0;
}
static avr_cycle_count_t replug_cb(avr_t *avr, avr_cycle_count_t when, void *p) {
  return unplug_cb(avr, when, p);
}

/* the stop button: pressed (D9 pulled to GND) and released (the pin's pull-up) */
static avr_cycle_count_t button_down_cb(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  ((fault_t *)p)->applied++;
  pins_set_button(1);
  return 0;
}
static avr_cycle_count_t button_up_cb(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  (void)p;
  pins_set_button(0);
  return 0;
}

int faults_apply(rig_t *rig, char *err, size_t err_len) {
  (void)rig;
  for (int i = 0; i < nF; i++) {
    fault_t *f = &F[i];
    if (f->dev[0]) {
      f->d = i2c_find(f->dev);
      if (!f->d) {
        snprintf(err, err_len, "--fault %s: no device '%s' in this rig", f->spec, f->dev);
        return -1;
      }
    }
    switch (f->kind) {
      case F_ABSENT:
        f->d->absent = 1;
        f->applied = 1;
        break;
      case F_NACK_BURST:
        f->from = cyc(f->t);
        f->to = cyc(f->t + f->ms / 1000.0);
        break;
      case F_UNPLUG:
        f->from = cyc(f->t);
        f->to = cyc(f->t2);
        rig_timer_register(f->from ? f->from : 1, unplug_cb, f);
        if (f->to != UINT64_MAX) rig_timer_register(f->to, replug_cb, f);
        break;
      case F_SDA_LOW:
        f->from = cyc(f->t);
        f->to = cyc(f->t + f->ms / 1000.0);
        i2c_set_sda_low(f->from, f->to);
        f->applied = 1;
        break;
      case F_SD_STALL: sd_fault_stall(f->t, f->ms); break;
      case F_SD_ABSENT:
        sd_absent_flag = 1;
        f->applied = 1;
        break;
      case F_SD_REMOVE: sd_fault_remove(f->t); break;
      case F_SD_WERR: sd_fault_write_error(f->t, (int)f->n); break;
      case F_BUTTON:
        f->from = cyc(f->t);
        f->to = cyc(f->t + f->ms / 1000.0);
        rig_timer_register(f->from ? f->from : 1, button_down_cb, f);
        rig_timer_register(f->to > f->from ? f->to : f->from + 1, button_up_cb, f);
        break;
      default: break;
    }
  }
  return 0;
}

int faults_sd_absent(void) {
  for (int i = 0; i < nF; i++)
    if (F[i].kind == F_SD_ABSENT) {
      F[i].applied = 1;
      return 1;
    }
  return sd_absent_flag;
}

int64_t faults_sd_capacity(void) {
  int64_t cap = -1;
  for (int i = 0; i < nF; i++)
    if (F[i].kind == F_SD_FULL) cap = F[i].n;
  return cap;
}

uint64_t faults_power_cut_cycle(void) { return power_cycle; }

int fault_i2c_nack(i2c_dev_t *d, uint64_t cycle) {
  int nack = 0;
  for (int i = 0; i < nF; i++) {
    fault_t *f = &F[i];
    if (f->d != d) continue;
    int hit = 0;
    switch (f->kind) {
      case F_NACK: hit = 1; break;
      case F_NACK_BURST:
      case F_UNPLUG: hit = cycle >= f->from && cycle < f->to; break;
      case F_NACK_PROB: hit = (double)(rig_rand_u64(NULL) >> 11) * (1.0 / 9007199254740992.0) < f->p; break;
      default: break;
    }
    if (hit) {
      f->applied++;
      nack = 1;
    }
  }
  if (nack) d->fault_nacks++;
  return nack;
}

static uint64_t sd_applied[3]; /* stall, remove, write error: counted by sd.c */
void faults_note_applied(const char *kind, const char *dev) {
  (void)dev;
  for (int i = 0; i < nF; i++) {
    fault_t *f = &F[i];
    if ((!strcmp(kind, "sd-stall") && f->kind == F_SD_STALL) ||
        (!strcmp(kind, "sd-remove") && f->kind == F_SD_REMOVE) ||
        (!strcmp(kind, "sd-write-error") && f->kind == F_SD_WERR) ||
        (!strcmp(kind, "sd-full") && f->kind == F_SD_FULL) ||
        (!strcmp(kind, "power-cut") && f->kind == F_POWER)) {
      f->applied++;
      return;
    }
  }
  (void)sd_applied;
}

void faults_report(FILE *f) {
  fprintf(f, "[");
  for (int i = 0; i < nF; i++) {
    fprintf(f, "%s{\"spec\": ", i ? ", " : "");
    json_str(f, F[i].spec);
    fprintf(f, ", \"applied\": %llu}", (unsigned long long)F[i].applied);
  }
  fprintf(f, "]");
}
