/* Pin tracing with cycle timestamps (UNO pin map, docs/architecture.md section 3).
 * Traced: D2 (MPU INT, driven by the rig), D3 acquire, D4 fusion, D5 storage,
 * D6 busy (CPU load), D7 LED, D10 SD chip select.
 * DIR/pins.bin: 16-byte header "SDPINS1\0", uint32 f_cpu_hz, uint32 record_size (12);
 * then records {uint64 cycle, uint8 arduino_pin, uint8 level, uint16 0}, little-endian,
 * one per level change, starting with the initial level (0) of every traced pin at
 * cycle 0. Marker pins are outputs: the trace follows PORTD (simavr IOPORT IRQs). */
#include "rig.h"
#include <string.h>
#include <simavr/avr_ioport.h>

typedef struct {
  int dpin;
  char port;
  int bit;
  const char *stage;
  int level;
  uint64_t rise_cycle, high_cycles, pulses, max_pulse, transitions;
  avr_irq_t *irq;
} traced_pin_t;

static traced_pin_t tp[] = {
    {2, 'D', 2, "mpu_int", 0, 0, 0, 0, 0, 0, NULL}, {3, 'D', 3, "acquire", 0, 0, 0, 0, 0, 0, NULL},
    {4, 'D', 4, "fusion", 0, 0, 0, 0, 0, 0, NULL},  {5, 'D', 5, "storage", 0, 0, 0, 0, 0, 0, NULL},
    {6, 'D', 6, "busy", 0, 0, 0, 0, 0, 0, NULL},    {7, 'D', 7, "led", 0, 0, 0, 0, 0, 0, NULL},
    {10, 'B', 2, "sd_cs", 0, 0, 0, 0, 0, 0, NULL},
};
#define N_TP (sizeof tp / sizeof tp[0])

static struct {
  avr_t *avr;
  FILE *f;
  int int_level;
} P;

static void rec(const traced_pin_t *t, uint64_t cycle) {
  if (!P.f) return;
  uint8_t b[12];
  for (int i = 0; i < 8; i++) b[i] = (uint8_t)(cycle >> (8 * i));
  b[8] = (uint8_t)t->dpin;
  b[9] = (uint8_t)t->level;
  b[10] = b[11] = 0;
  fwrite(b, 1, sizeof b, P.f);
}

static void pin_changed(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  traced_pin_t *t = (traced_pin_t *)param;
  int lv = (int)(value & 1);
  if (lv == t->level) return;
  uint64_t c = P.avr->cycle;
  t->level = lv;
  t->transitions++;
  if (lv)
    t->rise_cycle = c;
  else {
    uint64_t w = c - t->rise_cycle;
    t->high_cycles += w;
    t->pulses++;
    if (w > t->max_pulse) t->max_pulse = w;
  }
  rec(t, c);
}

int pins_init(rig_t *rig, const char *path, char *err, size_t err_len) {
  P.avr = rig_avr(rig);
  P.f = path ? fopen(path, "wb") : NULL;
  if (path && !P.f) {
    snprintf(err, err_len, "cannot write %s", path);
    return -1;
  }
  static char buf[1 << 16];
  if (P.f) {
    setvbuf(P.f, buf, _IOFBF, sizeof buf);
    uint8_t h[16] = {'S', 'D', 'P', 'I', 'N', 'S', '1', 0};
    uint32_t f_cpu = RIG_F_CPU_HZ, rs = 12;
    for (int i = 0; i < 4; i++) {
      h[8 + i] = (uint8_t)(f_cpu >> (8 * i));
      h[12 + i] = (uint8_t)(rs >> (8 * i));
    }
    fwrite(h, 1, sizeof h, P.f);
  }
  for (size_t i = 0; i < N_TP; i++) {
    traced_pin_t *t = &tp[i];
    t->irq = avr_io_getirq(P.avr, AVR_IOCTL_IOPORT_GETIRQ(t->port), t->bit);
    avr_irq_register_notify(t->irq, pin_changed, t);
    rec(t, 0);
  }
  return 0;
}

void pins_set_int(int level) {
  /* The MPU drives D2 push-pull: tell the port so PORTD writes (pull-up bit) do
     * not override it, then raise the pin (triggers INT0 / pin change in simavr). */
  P.int_level = level;
  avr_ioport_external_t e = {.name = 'D', .mask = 1 << 2, .value = (unsigned)(level ? 1 << 2 : 0)};
  avr_ioctl(P.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &e);
  avr_raise_irq(tp[0].irq, (uint32_t)level);
}

void pins_set_button(int down) {
  /* D9 = PB1: held at 0 while pressed; released, the pin follows the firmware's
     * pull-up (PORTB1 set on an input reads 1) */
  avr_ioport_external_t e = {.name = 'B', .mask = (uint8_t)(down ? 1 << 1 : 0), .value = 0};
  avr_ioctl(P.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('B'), &e);
  avr_raise_irq(avr_io_getirq(P.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), down ? 0 : 1);
}

/* After an MCU reset (the live port's DTR auto-reset): simavr clears PINB with the other
 * registers but keeps each pin IRQ's last value and filters a raise to the value an IRQ
 * holds, so the stop button's pin, high from the firmware's pull-up before the reset, would
 * never read high again when the firmware sets the pull-up anew: the button would read held
 * down and stop the first run. At reset the pull-up is off (PORTB cleared): the pin reads
 * low until the firmware sets it, or low anyway while the button is held. */
void pins_reset(void) { avr_raise_irq(avr_io_getirq(P.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), 0); }

void pins_finish(uint64_t end_cycle) {
  for (size_t i = 0; i < N_TP; i++) {
    traced_pin_t *t = &tp[i];
    if (t->level) { /* close an open pulse at the end of the run */
      uint64_t w = end_cycle - t->rise_cycle;
      t->high_cycles += w;
      t->pulses++;
      if (w > t->max_pulse) t->max_pulse = w;
      t->rise_cycle = end_cycle;
    }
  }
  if (P.f) {
    fclose(P.f);
    P.f = NULL;
  }
}

void pins_report(FILE *f, uint64_t end_cycle) {
  fprintf(f, "{");
  for (size_t i = 0; i < N_TP; i++) {
    traced_pin_t *t = &tp[i];
    double frac = end_cycle ? (double)t->high_cycles / (double)end_cycle : 0.0;
    double mean = t->pulses ? (double)t->high_cycles / (double)t->pulses : 0.0;
    fprintf(f,
            "%s\"%s\": {\"pin\": \"D%d\", \"high_cycles\": %llu, \"pulses\": %llu, "
            "\"max_pulse_cycles\": %llu, \"mean_pulse_cycles\": %.3f, "
            "\"busy_fraction\": %.6f, \"transitions\": %llu, \"level_end\": %d}",
            i ? ", " : "", t->stage, t->dpin, (unsigned long long)t->high_cycles,
            (unsigned long long)t->pulses, (unsigned long long)t->max_pulse, mean, frac,
            (unsigned long long)t->transitions, t->level);
  }
  fprintf(f, "}");
}

double pins_busy_fraction(uint64_t end_cycle) {
  return end_cycle ? (double)tp[4].high_cycles / (double)end_cycle : 0.0;
}
uint64_t pins_led_transitions(void) { return tp[5].transitions; }
int pins_cs_level(void) { return tp[6].level; }
