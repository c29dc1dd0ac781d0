/* I2C bus between simavr's TWI master (ATmega328P) and the simulated GY-87 parts.
 *
 * simavr 1.6 TWI protocol (avr_twi.c): the master raises TWI_IRQ_OUTPUT with
 *   COND_START + addr (address phase, addr = SLA+R/W), COND_WRITE + data,
 *   COND_READ (+ COND_ACK when the master will ACK), COND_STOP;
 * a slave answers synchronously on TWI_IRQ_INPUT with COND_ACK (data bit0 = ACK)
 * or COND_READ + data.
 *
 * Two corrections on top of simavr 1.6 (both done by wrapping the TWCR write
 * handler, no per-cycle work):
 *  - bus timing: simavr schedules every byte 9 us after TWINT is cleared whatever
 *    TWBR says; the rig reschedules the TWI status timer to the real bit time
 *    (ATmega328P datasheet 22.5.2: SCL = F_CPU / (16 + 2 * TWBR * 4^TWPS)):
 *    START 1 SCL period, address or data byte 9 SCL periods.
 *  - status after SLA+W: simavr 1.6 reports 0x28/0x30 (data ACK/NACK) instead of
 *    0x18/0x20 (SLA+W ACK/NACK, datasheet table 22-2); the rig corrects it so a
 *    NACKed address is reported as such (Wire: endTransmission() == 2).
 *  - TWINT: simavr 1.6 leaves a TWINT written as 1 set (the vector is sticky); the
 *    rig clears it, as the hardware does, so polling drivers work too.
 * SDA held low (fault): a START never completes (no TWINT; the firmware's Wire
 * timeout must catch it); a byte in flight ends in arbitration lost (0x38).
 */
#include "rig.h"
#include <stdlib.h>
#include <string.h>
#include <simavr/avr_twi.h>

#define TWBR_ADDR 0xB8
#define TWSR_ADDR 0xB9
#define TWCR_ADDR 0xBC
#define MAX_DEVS  8

static struct {
  rig_t *rig;
  avr_t *avr;
  avr_twi_t *twi;
  avr_irq_t *irq_in, *irq_out;
  avr_io_write_t orig_twcr_write;
  void *orig_twcr_param;
  avr_cycle_timer_t twi_state_timer; /* simavr's static timer, found in the pool */
  i2c_dev_t *devs[MAX_DEVS];
  int n_devs;
  i2c_dev_t *cur; /* device addressed in the open transaction */
  int event;      /* what the last TWCR write sent on the bus */
  uint64_t sda_low_from, sda_low_to;
  uint64_t transactions, nacks_unknown, starts_stuck, arb_lost;
  int trace;
} bus;

enum { EV_NONE = 0, EV_ADDR_W, EV_ADDR_R, EV_DATA };

void i2c_set_sda_low(uint64_t from_cycle, uint64_t to_cycle) {
  bus.sda_low_from = from_cycle;
  bus.sda_low_to = to_cycle;
}

static int sda_low_now(void) {
  uint64_t c = bus.avr->cycle;
  return c >= bus.sda_low_from && c < bus.sda_low_to;
}

int i2c_busy_with(const i2c_dev_t *d) { return bus.cur == d; }

void i2c_attach(i2c_dev_t *d) {
  if (bus.n_devs < MAX_DEVS) bus.devs[bus.n_devs++] = d;
}

i2c_dev_t *i2c_find(const char *name) {
  for (int i = 0; i < bus.n_devs; i++)
    if (strcmp(bus.devs[i]->name, name) == 0) return bus.devs[i];
  return NULL;
}

static void reply_ack(int ack) { avr_raise_irq(bus.irq_in, avr_twi_irq_msg(TWI_COND_ACK, 0, ack ? 1 : 0)); }

static void end_transaction(void) {
  if (bus.cur && bus.cur->stop) bus.cur->stop(bus.cur);
  bus.cur = NULL;
}

static void twi_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  avr_twi_msg_irq_t m;
  m.u.v = value;
  uint8_t msg = m.u.twi.msg;
  if (bus.trace)
    fprintf(stderr, "i2c %llu out msg=%02x addr=%02x data=%02x\n", (unsigned long long)bus.avr->cycle, msg,
            m.u.twi.addr, m.u.twi.data);

  if (msg & TWI_COND_STOP) {
    end_transaction();
    return;
  }
  if (msg & TWI_COND_START) { /* address phase (START or repeated START) */
    end_transaction();
    uint8_t sla = m.u.twi.addr;
    int is_read = sla & 1;
    bus.event = is_read ? EV_ADDR_R : EV_ADDR_W;
    bus.transactions++;
    if (sda_low_now()) return; /* nobody can ACK; fixed up as ARB_LOST */
    i2c_dev_t *hit = NULL;
    for (int i = 0; i < bus.n_devs; i++) {
      i2c_dev_t *d = bus.devs[i];
      if (d->addr7 == (sla >> 1) && (!d->on_bus || d->on_bus(d))) {
        hit = d;
        break;
      }
    }
    if (!hit) {
      bus.nacks_unknown++;
      return;
    }
    hit->transactions++;
    if (hit->absent || fault_i2c_nack(hit, bus.avr->cycle)) {
      hit->nacks++;
      return;
    }
    if (hit->start && !hit->start(hit, is_read)) {
      hit->nacks++;
      return;
    }
    bus.cur = hit;
    reply_ack(1);
    return;
  }
  if (msg & TWI_COND_WRITE) {
    bus.event = EV_DATA;
    if (!bus.cur || sda_low_now()) return;
    bus.cur->bytes_written++;
    int ack = bus.cur->write ? bus.cur->write(bus.cur, m.u.twi.data) : 0;
    if (ack)
      reply_ack(1);
    else
      bus.cur->nacks++;
    return;
  }
  if (msg & TWI_COND_READ) {
    bus.event = EV_DATA;
    uint8_t v = 0xFF; /* released bus reads as 1s (pull-ups) */
    if (sda_low_now())
      v = 0x00;
    else if (bus.cur) {
      bus.cur->bytes_read++;
      v = bus.cur->read ? bus.cur->read(bus.cur, (msg & TWI_COND_ACK) != 0) : 0xFF;
    }
    avr_raise_irq(bus.irq_in, avr_twi_irq_msg(TWI_COND_READ, 0, v));
    return;
  }
}

static uint32_t scl_period_cycles(void) {
  /* ATmega328P datasheet 22.5.2 */
  uint8_t twbr = bus.avr->data[TWBR_ADDR];
  uint8_t twps = bus.avr->data[TWSR_ADDR] & 3;
  return 16u + 2u * twbr * (1u << (2 * twps));
}

static avr_cycle_timer_slot_p find_twi_slot(void) {
  for (avr_cycle_timer_slot_p t = bus.avr->cycle_timers.timer; t; t = t->next)
    if (t->param == bus.twi) return t;
  return NULL;
}

static void twcr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  avr_cycle_timer_slot_p before = find_twi_slot();
  avr_cycle_count_t before_when = before ? before->when : 0;
  bus.event = EV_NONE;
  bus.orig_twcr_write(avr, addr, v, param);
  /* simavr 1.6 keeps a written TWINT = 1 in TWCR (the TWI vector is "sticky"), so
     * polling code would see TWINT at once; writing one clears it (datasheet 22.9.2). */
  if (v & (1u << bus.twi->twi.raised.bit)) avr_regbit_clear(avr, bus.twi->twi.raised);
  avr_cycle_timer_slot_p s = find_twi_slot();
  if (!s) return;
  if (before && before == s && before_when == s->when && bus.event == EV_NONE)
    return; /* nothing new scheduled */
  if (!bus.twi_state_timer) bus.twi_state_timer = s->timer;
  uint8_t next = bus.twi->next_twstate;
  if (bus.trace)
    fprintf(stderr, "i2c %llu twcr=%02x event=%d next=%02x\n", (unsigned long long)avr->cycle, v, bus.event,
            next);
  uint32_t delay;
  if (bus.event == EV_NONE) {
    if (next == 0x08 || next == 0x10) { /* START / repeated START */
      if (sda_low_now()) {              /* bus busy: START waits forever */
        avr_cycle_timer_cancel(avr, bus.twi_state_timer, bus.twi);
        bus.starts_stuck++;
        return;
      }
      delay = scl_period_cycles();
    } else {
      return;
    }
  } else {
    delay = 9u * scl_period_cycles();
    if (bus.event == EV_ADDR_W) { /* simavr 1.6 status fix */
      if (next == 0x28)
        bus.twi->next_twstate = 0x18;
      else if (next == 0x30)
        bus.twi->next_twstate = 0x20;
    }
    if (sda_low_now()) {
      bus.twi->next_twstate = 0x38; /* arbitration lost */
      bus.arb_lost++;
      end_transaction();
    }
  }
  avr_cycle_timer_register(avr, delay, bus.twi_state_timer, bus.twi);
}

void i2c_init(rig_t *rig) {
  memset(&bus, 0, sizeof bus);
  bus.rig = rig;
  bus.avr = rig_avr(rig);
  bus.sda_low_from = bus.sda_low_to = UINT64_MAX;
  bus.trace = getenv("RIG_TRACE_I2C") != NULL;
  avr_t *avr = bus.avr;
  int io = AVR_DATA_TO_IO(TWCR_ADDR);
  bus.twi = (avr_twi_t *)avr->io[io].w.param;
  bus.orig_twcr_write = avr->io[io].w.c;
  bus.orig_twcr_param = avr->io[io].w.param;
  avr->io[io].w.c = twcr_write;
  bus.irq_in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
  bus.irq_out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
  avr_irq_register_notify(bus.irq_out, twi_out, NULL);
}

void i2c_report(FILE *f) {
  fprintf(f, "{\"scl_hz_end\": %.1f, ", (double)RIG_F_CPU_HZ / scl_period_cycles());
  fprintf(f,
          "\"transactions\": %llu, \"nacks_no_device\": %llu, "
          "\"starts_blocked_sda_low\": %llu, \"arbitration_lost\": %llu, \"devices\": {",
          (unsigned long long)bus.transactions, (unsigned long long)bus.nacks_unknown,
          (unsigned long long)bus.starts_stuck, (unsigned long long)bus.arb_lost);
  for (int i = 0; i < bus.n_devs; i++) {
    i2c_dev_t *d = bus.devs[i];
    fprintf(f,
            "%s\"%s\": {\"part\": \"%s\", \"addr\": %u, \"transactions\": %llu, "
            "\"nacks\": %llu, \"fault_nacks\": %llu, \"bytes_written\": %llu, "
            "\"bytes_read\": %llu, \"absent\": %s}",
            i ? ", " : "", d->name, d->part, d->addr7, (unsigned long long)d->transactions,
            (unsigned long long)d->nacks, (unsigned long long)d->fault_nacks,
            (unsigned long long)d->bytes_written, (unsigned long long)d->bytes_read,
            d->absent ? "true" : "false");
  }
  fprintf(f, "}}");
}
