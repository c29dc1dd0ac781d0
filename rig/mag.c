/* Magnetometers behind the MPU-6050 auxiliary bus of the GY-87: reachable only while
 * the MPU bypass is active (mpu6050_bypass_active()).
 *
 * HMC5883L (Honeywell HMC5883L datasheet rev E, "HMC", section "Registers"): address
 * 0x1E; Configuration Register A (averaging MA, output rate DO 0.75..75 Hz),
 * Configuration Register B (gain GN: 1370, 1090, 820, 660, 440, 390, 330, 230 LSB/gauss,
 * output range 0xF800..0x07FF, -4096 when a channel overflows), Mode Register
 * (continuous / single / idle), data X, Z, Y big-endian (regs 3..8), Status Register
 * (LOCK, RDY), identification 'H','4','3' (regs 10..12). The register pointer
 * increments by 1 after every access; invalid addresses read 0 and ignore writes
 * ("Register Access"; the 9 -> 3 roll-back is the older HMC5883's, not the L's).
 * RDY is cleared while the device writes new data (250 us) then set; LOCK is set
 * when some but not all six data registers were read (or the mode register was read),
 * and blocks data updates until all six are read or the mode / CRA register is written.
 * Single measurement ("Modes of Operation"): data after 6 ms, then the mode register
 * reads idle.
 *
 * QMC5883L (QST QMC5883L datasheet 1.0, "QMC"): address 0x0D; data X, Y, Z
 * little-endian (0x00..0x05), status 0x06 (DRDY, OVL, DOR), temperature 0x07/0x08,
 * control 1 0x09 (OSR, RNG 2 G / 8 G = 12000 / 3000 LSB/G, ODR 10/50/100/200 Hz,
 * MODE standby / continuous), control 2 0x0A (SOFT_RST, ROL_PNT, INT_ENB), SET/RESET
 * period 0x0B, chip id 0x0D = 0xFF. Reading any data register clears DRDY and DOR.
 *
 * Not modelled: averaging noise reduction, self-test bias (HMC MS bits), HMC DRDY
 * pin, high-speed I2C bit, QMC interrupt pin, QMC temperature offset calibration.
 */
#include "rig.h"
#include <math.h>
#include <string.h>

static int mag_on_bus(i2c_dev_t *d) {
  (void)d;
  return mpu6050_bypass_active();
}

/* ======================= HMC5883L ======================= */
static struct {
  rig_t *rig;
  avr_t *avr;
  i2c_dev_t dev;
  uint8_t reg[13];
  uint8_t ptr;
  int first_write;
  uint8_t read_mask; /* data registers 3..8 read since last update */
  int lock, rdy;
  uint64_t measurements, updates_blocked, overflows;
} h;

enum { H_CRA = 0, H_CRB = 1, H_MODE = 2, H_DATA = 3, H_SR = 9, H_IDA = 10 };
static const double hmc_gain[8] = {1370, 1090, 820, 660, 440, 390, 330, 230};
static const double hmc_rate_hz[8] = {0.75, 1.5, 3, 7.5, 15, 30, 75, 75};

static avr_cycle_count_t hmc_write_data(avr_t *avr, avr_cycle_count_t when, void *p);

static int16_t hmc_count(double gauss, double gain) {
  double r = floor(gauss * gain + 0.5);
  if (r < -2048.0 || r > 2047.0) {
    h.overflows++;
    return -4096;
  } /* HMC data output registers */
  return (int16_t)r;
}

static void hmc_measure_now(void) {
  /* RDY low for 250 us while the device writes (HMC status register) */
  h.rdy = 0;
  h.measurements++;
  rig_timer_register_usec(250, hmc_write_data, NULL);
}

static avr_cycle_count_t hmc_write_data(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  (void)p;
  if (h.lock) {
    h.updates_blocked++;
    h.rdy = 1;
    return 0;
  }
  rig_row_t row;
  rigin_sample(rig_input(h.rig), rig_time_s(h.rig), &row);
  double gain = hmc_gain[h.reg[H_CRB] >> 5];
  int16_t x = hmc_count(row.mag_gauss[0], gain);
  int16_t y = hmc_count(row.mag_gauss[1], gain);
  int16_t z = hmc_count(row.mag_gauss[2], gain);
  int16_t v[3] = {x, z, y}; /* register order X, Z, Y */
  for (int i = 0; i < 3; i++) {
    h.reg[H_DATA + 2 * i] = (uint8_t)((uint16_t)v[i] >> 8);
    h.reg[H_DATA + 2 * i + 1] = (uint8_t)v[i];
  }
  h.read_mask = 0;
  h.rdy = 1;
  if ((h.reg[H_MODE] & 3) == 1) h.reg[H_MODE] = (h.reg[H_MODE] & ~3) | 3; /* single -> idle */
  return 0;
}

static avr_cycle_count_t hmc_tick(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)p;
  if ((h.reg[H_MODE] & 3) != 0) return 0; /* not continuous: timer stops */
  hmc_measure_now();
  double period = RIG_F_CPU_HZ / hmc_rate_hz[(h.reg[H_CRA] >> 2) & 7];
  (void)avr;
  return when + (avr_cycle_count_t)period;
}

static void hmc_mode_changed(void) {
  h.lock = 0;
  rig_timer_cancel(hmc_tick, NULL);
  uint8_t md = h.reg[H_MODE] & 3;
  if (md == 0)
    rig_timer_register(1, hmc_tick, NULL);
  else if (md == 1) {
    /* single measurement: result after 6 ms; RDY low meanwhile */
    h.rdy = 0;
    h.measurements++;
    rig_timer_register_usec(6000, hmc_write_data, NULL);
  }
}

static int hmc_start(i2c_dev_t *d, int is_read) {
  (void)d;
  if (!is_read) h.first_write = 1;
  return 1;
}

static int hmc_write(i2c_dev_t *d, uint8_t b) {
  (void)d;
  if (h.first_write) {
    h.ptr = b;
    h.first_write = 0;
    return 1;
  }
  if (h.ptr <= H_MODE) {
    h.reg[h.ptr] = b;
    if (h.ptr == H_CRA) h.lock = 0;
    if (h.ptr == H_MODE) hmc_mode_changed();
  }
  h.ptr = (uint8_t)(h.ptr + 1);
  return 1;
}

static uint8_t hmc_read(i2c_dev_t *d, int master_acks) {
  (void)d;
  (void)master_acks;
  uint8_t r = h.ptr, v = 0;
  if (r == H_SR)
    v = (uint8_t)((h.lock ? 2 : 0) | (h.rdy ? 1 : 0));
  else if (r <= 12)
    v = h.reg[r]; /* invalid addresses read 0 */
  if (r >= H_DATA && r <= 8) {
    h.read_mask |= (uint8_t)(1u << (r - H_DATA));
    h.lock = h.read_mask != 0x3F;
    if (h.read_mask == 0x3F) h.read_mask = 0;
  } else if (r == H_MODE) {
    h.lock = 1; /* HMC status register: reading mode locks */
  }
  h.ptr = (uint8_t)(r + 1); /* HMC "Register Access": +1 after each read */
  return v;
}

static void hmc_defaults(void) {
  memset(h.reg, 0, sizeof h.reg);
  h.reg[H_CRA] = 0x10;
  h.reg[H_CRB] = 0x20;
  h.reg[H_MODE] = 0x01; /* HMC defaults */
  h.reg[10] = 'H';
  h.reg[11] = '4';
  h.reg[12] = '3';
  h.lock = 0;
  h.rdy = 0;
  h.read_mask = 0;
  rig_timer_cancel(hmc_write_data, NULL);
}

static void hmc_por(i2c_dev_t *d) {
  (void)d;
  hmc_defaults();
  hmc_mode_changed();
}

i2c_dev_t *hmc5883l_create(rig_t *rig) {
  memset(&h, 0, sizeof h);
  h.rig = rig;
  h.avr = rig_avr(rig);
  hmc_defaults();
  h.dev.name = "mag";
  h.dev.part = "HMC5883L";
  h.dev.addr7 = 0x1E;
  h.dev.start = hmc_start;
  h.dev.write = hmc_write;
  h.dev.read = hmc_read;
  h.dev.on_bus = mag_on_bus;
  h.dev.power_on_reset = hmc_por;
  hmc_mode_changed(); /* power-on single measurement */
  i2c_attach(&h.dev);
  return &h.dev;
}

/* ======================= QMC5883L ======================= */
static struct {
  rig_t *rig;
  avr_t *avr;
  i2c_dev_t dev;
  uint8_t reg[14];
  uint8_t ptr;
  int first_write;
  uint64_t measurements, overruns, overflows;
} q;

enum { Q_DATA = 0, Q_STATUS = 6, Q_TEMP = 7, Q_CTRL1 = 9, Q_CTRL2 = 10, Q_SETRESET = 11, Q_ID = 13 };
static const double qmc_rate_hz[4] = {10, 50, 100, 200};

static avr_cycle_count_t qmc_tick(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)p;
  if ((q.reg[Q_CTRL1] & 3) != 1) return 0; /* standby */
  rig_row_t row;
  rigin_sample(rig_input(q.rig), rig_time_s(q.rig), &row);
  int rng8 = (q.reg[Q_CTRL1] >> 4) & 1;
  double lsb = rng8 ? 3000.0 : 12000.0, full = rng8 ? 8.0 : 2.0;
  uint8_t st = q.reg[Q_STATUS];
  if (st & 1) {
    st |= 4;
    q.overruns++;
  } /* DOR: previous data never read */
  st = (uint8_t)((st & 4) | 1);
  for (int i = 0; i < 3; i++) {
    double g = row.mag_gauss[i];
    if (fabs(g) > full) {
      st |= 2;
      q.overflows++;
    } /* OVL */
    double r = floor(g * lsb + 0.5);
    if (r > 32767) r = 32767;
    if (r < -32768) r = -32768;
    int16_t v = (int16_t)r;
    q.reg[Q_DATA + 2 * i] = (uint8_t)v;
    q.reg[Q_DATA + 2 * i + 1] = (uint8_t)((uint16_t)v >> 8);
  }
  int16_t t = (int16_t)floor(row.temp_c * 100.0 + 0.5); /* 100 LSB/degC, offset unset */
  q.reg[Q_TEMP] = (uint8_t)t;
  q.reg[Q_TEMP + 1] = (uint8_t)((uint16_t)t >> 8);
  q.reg[Q_STATUS] = st;
  q.measurements++;
  return when + (avr_cycle_count_t)(RIG_F_CPU_HZ / qmc_rate_hz[(q.reg[Q_CTRL1] >> 2) & 3]);
}

static void qmc_defaults(void) {
  memset(q.reg, 0, sizeof q.reg);
  q.reg[Q_ID] = 0xFF;
  rig_timer_cancel(qmc_tick, NULL);
}

static int qmc_start(i2c_dev_t *d, int is_read) {
  (void)d;
  if (!is_read) q.first_write = 1;
  return 1;
}

static int qmc_write(i2c_dev_t *d, uint8_t b) {
  (void)d;
  if (q.first_write) {
    q.ptr = b;
    q.first_write = 0;
    return 1;
  }
  uint8_t r = q.ptr;
  if (r == Q_CTRL1) {
    q.reg[r] = b;
    rig_timer_cancel(qmc_tick, NULL);
    if ((b & 3) == 1)
      rig_timer_register((avr_cycle_count_t)(RIG_F_CPU_HZ / qmc_rate_hz[(b >> 2) & 3]), qmc_tick, NULL);
  } else if (r == Q_CTRL2) {
    if (b & 0x80) {
      qmc_defaults();
    } /* SOFT_RST */
    else
      q.reg[r] = b & 0x41;
  } else if (r == Q_SETRESET || r == 0x0C) {
    q.reg[r] = b;
  }
  q.ptr = (uint8_t)(r + 1);
  return 1;
}

static uint8_t qmc_read(i2c_dev_t *d, int master_acks) {
  (void)d;
  (void)master_acks;
  uint8_t r = q.ptr, v = r < sizeof q.reg ? q.reg[r] : 0;
  if (r <= 5) q.reg[Q_STATUS] &= (uint8_t)~5; /* reading data clears DRDY, DOR */
  if ((q.reg[Q_CTRL2] & 0x40) && r == Q_STATUS)
    q.ptr = 0; /* ROL_PNT */
  else
    q.ptr = (uint8_t)(r + 1);
  return v;
}

static void qmc_por(i2c_dev_t *d) {
  (void)d;
  qmc_defaults();
}

i2c_dev_t *qmc5883l_create(rig_t *rig) {
  memset(&q, 0, sizeof q);
  q.rig = rig;
  q.avr = rig_avr(rig);
  qmc_defaults();
  q.dev.name = "mag";
  q.dev.part = "QMC5883L";
  q.dev.addr7 = 0x0D;
  q.dev.start = qmc_start;
  q.dev.write = qmc_write;
  q.dev.read = qmc_read;
  q.dev.on_bus = mag_on_bus;
  q.dev.power_on_reset = qmc_por;
  i2c_attach(&q.dev);
  return &q.dev;
}

void mag_report(FILE *f) {
  if (h.dev.name)
    fprintf(f,
            "{\"part\": \"HMC5883L\", \"measurements\": %llu, \"updates_blocked_by_lock\": %llu, "
            "\"overflow_readings\": %llu, \"cra\": %u, \"crb\": %u, \"mode\": %u}",
            (unsigned long long)h.measurements, (unsigned long long)h.updates_blocked,
            (unsigned long long)h.overflows, h.reg[0], h.reg[1], h.reg[2]);
  else if (q.dev.name)
    fprintf(f,
            "{\"part\": \"QMC5883L\", \"measurements\": %llu, \"overruns\": %llu, "
            "\"overflow_readings\": %llu, \"ctrl1\": %u}",
            (unsigned long long)q.measurements, (unsigned long long)q.overruns,
            (unsigned long long)q.overflows, q.reg[Q_CTRL1]);
  else
    fprintf(f, "null");
}
