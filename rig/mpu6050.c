/* MPU-6050 (InvenSense PS-MPU-6000A rev 3.4 = "PS", RM-MPU-6000A rev 4.2 = "RM";
 * RM references are by register number, e.g. "RM r55" = INT_PIN_CFG).
 * I2C address 0x68 (AD0 low, PS 9.2). Models the registers a driver touches, the
 * internal sample clock (RM r25/r26: gyro output rate 8 kHz when DLPF_CFG = 0 or 7,
 * else 1 kHz; sample rate = gyro rate / (1 + SMPLRT_DIV)) with a configurable ppm
 * error, quantization/saturation per FS_SEL/AFS_SEL (RM r27, r28; PS 6.1, 6.2),
 * temperature (RM r65: temp_c = raw / 340 + 36.53), DATA_RDY / FIFO_OFLOW status (RM r58,
 * cleared on read) and the INT pin (RM r55: active high unless INT_LEVEL, 50 us pulse
 * unless LATCH_INT_EN, INT_RD_CLEAR), the 1024-byte FIFO (RM r35 order, r114/r115: reading
 * FIFO_COUNT_H latches both bytes, r116: when full the oldest data is lost and
 * FIFO_OFLOW_INT is set, an empty FIFO reads the last byte read), sensor registers that
 * follow the internal ones only while the serial interface is idle (RM r59..r72), and the
 * auxiliary-bus bypass (RM r55 I2C_BYPASS_EN = 1 with RM r106 I2C_MST_EN = 0 connects the
 * aux bus -> HMC5883L/QMC5883L of the GY-87). Reset values: RM r107 = 0x40 (asleep).
 * Not modelled: DLPF filtering and group delay, self test, motion detection,
 * the I2C master / slave 0-4 machinery, FSYNC, cycle (low-power accel) mode, noise.
 */
#include "rig.h"
#include <math.h>
#include <string.h>

enum {
  R_SMPLRT_DIV = 0x19,
  R_CONFIG = 0x1A,
  R_GYRO_CONFIG = 0x1B,
  R_ACCEL_CONFIG = 0x1C,
  R_FIFO_EN = 0x23,
  R_INT_PIN_CFG = 0x37,
  R_INT_ENABLE = 0x38,
  R_INT_STATUS = 0x3A,
  R_ACCEL_XOUT_H = 0x3B,
  R_GYRO_ZOUT_L = 0x48,
  R_SIGNAL_PATH_RESET = 0x68,
  R_USER_CTRL = 0x6A,
  R_PWR_MGMT_1 = 0x6B,
  R_PWR_MGMT_2 = 0x6C,
  R_FIFO_COUNTH = 0x72,
  R_FIFO_COUNTL = 0x73,
  R_FIFO_R_W = 0x74,
  R_WHO_AM_I = 0x75,
};
#define FIFO_SIZE    1024
#define INT_PULSE_US 50

static struct {
  rig_t *rig;
  avr_t *avr;
  i2c_dev_t dev;
  int present;
  uint8_t whoami;
  double ppm;
  uint8_t reg[128];
  uint8_t ptr;
  int first_write;      /* next written byte is the register address */
  uint8_t data_int[14]; /* internal sensor registers (updated each sample) */
  int data_pending;     /* user-facing copy deferred until the bus is idle */
  uint8_t fifo[FIFO_SIZE];
  uint32_t fifo_head, fifo_count;
  uint16_t fifo_count_latched;
  uint8_t fifo_last;
  double next_tick; /* cycle of the next gyro-rate tick (double: no drift) */
  uint32_t tick_count;
  int int_level; /* logical INT asserted */
  /* statistics */
  uint64_t samples, fifo_overflows, fifo_bytes_dropped, int_pulses, resets;
  uint64_t first_sample_cycle, last_sample_cycle;
  uint64_t cfg_first_cycle, cfg_last_cycle, cfg_samples; /* since the last rate change */
  uint64_t fifo_first_cycle;
  int fifo_fresh; /* first sample after FIFO reset */
  uint64_t sat_accel, sat_gyro;
} m;

int mpu6050_bypass_active(void) {
  return m.present && (m.reg[R_INT_PIN_CFG] & 0x02) && !(m.reg[R_USER_CTRL] & 0x20);
}

static void drive_int(int asserted) {
  m.int_level = asserted;
  int active_low = (m.reg[R_INT_PIN_CFG] & 0x80) != 0; /* INT_LEVEL */
  pins_set_int(asserted ^ active_low);
}

static avr_cycle_count_t int_pulse_end(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)avr;
  (void)when;
  (void)p;
  if (!(m.reg[R_INT_PIN_CFG] & 0x20)) drive_int(0);
  return 0;
}

static void defaults(void) {
  memset(m.reg, 0, sizeof m.reg);
  m.reg[R_PWR_MGMT_1] = 0x40; /* RM r107 reset value: SLEEP set */
  m.reg[R_WHO_AM_I] = m.whoami;
  memset(m.data_int, 0, sizeof m.data_int);
  m.fifo_head = m.fifo_count = 0;
  m.data_pending = 0;
  if (m.int_level)
    drive_int(0);
  else
    pins_set_int(0);
}

static void put16(uint8_t *p, int16_t v) {
  p[0] = (uint8_t)((uint16_t)v >> 8);
  p[1] = (uint8_t)v;
}

static int16_t quant(double x, double lsb_per_unit, uint64_t *sat) {
  double r = floor(x * lsb_per_unit + 0.5);
  if (r > 32767.0) {
    (*sat)++;
    return 32767;
  }
  if (r < -32768.0) {
    (*sat)++;
    return -32768;
  }
  return (int16_t)r;
}

static void fifo_push(const uint8_t *b, int n) {
  for (int i = 0; i < n; i++) {
    if (m.fifo_count == FIFO_SIZE) { /* RM r116: oldest data lost */
      m.fifo_head = (m.fifo_head + 1) % FIFO_SIZE;
      m.fifo_count--;
      m.fifo_bytes_dropped++;
      if (!(m.reg[R_INT_STATUS] & 0x10)) m.fifo_overflows++;
      m.reg[R_INT_STATUS] |= 0x10; /* FIFO_OFLOW_INT */
    }
    m.fifo[(m.fifo_head + m.fifo_count) % FIFO_SIZE] = b[i];
    m.fifo_count++;
  }
}

static void take_sample(void) {
  rig_row_t row;
  rigin_sample(rig_input(m.rig), rig_time_s(m.rig), &row);
  static const double accel_lsb_per_g[4] = {16384, 8192, 4096, 2048}; /* RM r28 */
  static const double gyro_lsb_per_dps[4] = {131, 65.5, 32.8, 16.4};  /* RM r27 */
  double a_scale = accel_lsb_per_g[(m.reg[R_ACCEL_CONFIG] >> 3) & 3];
  double g_scale = gyro_lsb_per_dps[(m.reg[R_GYRO_CONFIG] >> 3) & 3];
  for (int i = 0; i < 3; i++) {
    put16(&m.data_int[2 * i], quant(row.accel_g[i], a_scale, &m.sat_accel));
    put16(&m.data_int[8 + 2 * i], quant(row.gyro_dps[i], g_scale, &m.sat_gyro));
  }
  uint64_t dummy = 0;
  if (!(m.reg[R_PWR_MGMT_1] & 0x08)) /* TEMP_DIS */
    put16(&m.data_int[6], quant(row.temp_c - 36.53, 340.0, &dummy));
  if (i2c_busy_with(&m.dev))
    m.data_pending = 1;
  else
    memcpy(&m.reg[R_ACCEL_XOUT_H], m.data_int, 14);

  if (m.reg[R_USER_CTRL] & 0x40) { /* FIFO enabled: RM r35 order */
    uint8_t en = m.reg[R_FIFO_EN];
    if (m.fifo_fresh && (en & 0xF8)) {
      m.fifo_first_cycle = m.avr->cycle;
      m.fifo_fresh = 0;
    }
    if (en & 0x08) fifo_push(&m.data_int[0], 6);  /* ACCEL */
    if (en & 0x80) fifo_push(&m.data_int[6], 2);  /* TEMP */
    if (en & 0x40) fifo_push(&m.data_int[8], 2);  /* XG */
    if (en & 0x20) fifo_push(&m.data_int[10], 2); /* YG */
    if (en & 0x10) fifo_push(&m.data_int[12], 2); /* ZG */
  }
  m.reg[R_INT_STATUS] |= 0x01; /* DATA_RDY_INT */
  m.samples++;
  if (!m.first_sample_cycle) m.first_sample_cycle = m.avr->cycle;
  m.last_sample_cycle = m.avr->cycle;
  if (!m.cfg_samples++) m.cfg_first_cycle = m.avr->cycle;
  m.cfg_last_cycle = m.avr->cycle;
  if (m.reg[R_INT_ENABLE] & m.reg[R_INT_STATUS] & 0x11) {
    drive_int(1);
    m.int_pulses++;
    if (!(m.reg[R_INT_PIN_CFG] & 0x20)) rig_timer_register_usec(INT_PULSE_US, int_pulse_end, NULL);
  }
}

static avr_cycle_count_t gyro_tick(avr_t *avr, avr_cycle_count_t when, void *p) {
  (void)when;
  (void)p;
  uint8_t dlpf = m.reg[R_CONFIG] & 7;
  double gyro_rate_hz = (dlpf == 0 || dlpf == 7) ? 8000.0 : 1000.0;
  int running = !(m.reg[R_PWR_MGMT_1] & 0x40) && (m.reg[R_PWR_MGMT_1] & 7) != 7;
  if (running) {
    if (m.tick_count % (1u + m.reg[R_SMPLRT_DIV]) == 0) take_sample();
    m.tick_count++;
  } else {
    m.tick_count = 0;
  }
  m.next_tick += (double)RIG_F_CPU_HZ / (gyro_rate_hz * (1.0 + m.ppm * 1e-6));
  avr_cycle_count_t next = (avr_cycle_count_t)llround(m.next_tick);
  if (next <= avr->cycle) next = avr->cycle + 1;
  return next;
}

static int mpu_start(i2c_dev_t *d, int is_read) {
  (void)d;
  if (!is_read) m.first_write = 1;
  return 1;
}

static void write_reg(uint8_t r, uint8_t v) {
  if (r == R_SMPLRT_DIV || r == R_CONFIG || r == R_PWR_MGMT_1) m.cfg_samples = 0;
  switch (r) {
    case R_PWR_MGMT_1:
      if (v & 0x80) {
        defaults();
        m.resets++;
        return;
      } /* DEVICE_RESET, self clearing */
      m.reg[r] = v;
      return;
    case R_USER_CTRL:
      if (v & 0x04) {
        m.fifo_head = m.fifo_count = 0;
        m.fifo_fresh = 1;
      }                     /* FIFO_RESET */
      m.reg[r] = v & ~0x07; /* reset bits self clear */
      return;
    case R_SIGNAL_PATH_RESET: return;
    case R_INT_STATUS:
    case R_FIFO_COUNTH:
    case R_FIFO_COUNTL:
    case R_WHO_AM_I: return; /* read only */
    case R_FIFO_R_W: fifo_push(&v, 1); return;
    case R_INT_PIN_CFG:
      m.reg[r] = v;
      drive_int(m.int_level); /* INT_LEVEL may flip */
      return;
    default:
      if (r >= R_ACCEL_XOUT_H && r <= R_GYRO_ZOUT_L) return;
      m.reg[r & 0x7F] = v;
  }
}

static int mpu_write(i2c_dev_t *d, uint8_t b) {
  (void)d;
  if (m.first_write) {
    m.ptr = b & 0x7F;
    m.first_write = 0;
    return 1;
  }
  write_reg(m.ptr, b);
  if (m.ptr != R_FIFO_R_W) m.ptr = (m.ptr + 1) & 0x7F;
  return 1;
}

static uint8_t read_reg(uint8_t r) {
  uint8_t v;
  switch (r) {
    case R_INT_STATUS:
      v = m.reg[r];
      m.reg[r] = 0; /* RM r58: cleared on read */
      if (m.reg[R_INT_PIN_CFG] & 0x20) drive_int(0);
      return v;
    case R_FIFO_COUNTH: /* RM r114: reading H latches H and L */
      m.fifo_count_latched = (uint16_t)m.fifo_count;
      return (uint8_t)(m.fifo_count_latched >> 8);
    case R_FIFO_COUNTL: return (uint8_t)m.fifo_count_latched;
    case R_FIFO_R_W:
      if (!m.fifo_count) return m.fifo_last; /* RM r116: empty -> last byte read */
      v = m.fifo_last = m.fifo[m.fifo_head];
      m.fifo_head = (m.fifo_head + 1) % FIFO_SIZE;
      m.fifo_count--;
      return v;
    default: v = m.reg[r & 0x7F];
  }
  /* INT_RD_CLEAR: any read clears the status (RM r55) */
  if ((m.reg[R_INT_PIN_CFG] & 0x10) && m.reg[R_INT_STATUS]) {
    m.reg[R_INT_STATUS] = 0;
    if (m.reg[R_INT_PIN_CFG] & 0x20) drive_int(0);
  }
  return v;
}

static uint8_t mpu_read(i2c_dev_t *d, int master_acks) {
  (void)d;
  (void)master_acks;
  uint8_t v = read_reg(m.ptr);
  if (m.ptr != R_FIFO_R_W) m.ptr = (m.ptr + 1) & 0x7F;
  return v;
}

static void mpu_stop(i2c_dev_t *d) {
  (void)d;
  if (m.data_pending) { /* RM r59..r72: user registers follow when idle */
    memcpy(&m.reg[R_ACCEL_XOUT_H], m.data_int, 14);
    m.data_pending = 0;
  }
}

static void mpu_por(i2c_dev_t *d) {
  (void)d;
  defaults();
  m.cfg_samples = 0;
}

i2c_dev_t *mpu6050_create(rig_t *rig, int whoami, double ppm) {
  memset(&m, 0, sizeof m);
  m.rig = rig;
  m.avr = rig_avr(rig);
  m.present = whoami >= 0;
  m.whoami = whoami >= 0 ? (uint8_t)whoami : 0;
  m.ppm = ppm;
  m.dev.name = "mpu";
  m.dev.part = "MPU-6050";
  m.dev.addr7 = 0x68;
  m.dev.start = mpu_start;
  m.dev.write = mpu_write;
  m.dev.read = mpu_read;
  m.dev.stop = mpu_stop;
  m.dev.power_on_reset = mpu_por;
  m.dev.absent = !m.present;
  defaults();
  m.next_tick = 0;
  rig_timer_register(1, gyro_tick, NULL);
  i2c_attach(&m.dev);
  return &m.dev;
}

void mpu6050_report(FILE *f) {
  double rate = 0;
  if (m.cfg_samples > 1)
    rate = (double)(m.cfg_samples - 1) * RIG_F_CPU_HZ / (double)(m.cfg_last_cycle - m.cfg_first_cycle);
  uint8_t dlpf = m.reg[R_CONFIG] & 7;
  double gyro_rate_hz = (dlpf == 0 || dlpf == 7) ? 8000.0 : 1000.0;
  double period = (1.0 + m.reg[R_SMPLRT_DIV]) / (gyro_rate_hz * (1.0 + m.ppm * 1e-6));
  fprintf(f,
          "{\"present\": %s, \"whoami\": %u, \"ppm\": %.3f, \"samples\": %llu, "
          "\"sample_period_s\": %.12f, \"first_sample_s\": %.9f, \"samples_at_final_rate\": %llu, "
          "\"measured_rate_hz\": %.6f, \"fifo_first_sample_s\": %.9f, "
          "\"int_pulses\": %llu, \"fifo_overflows\": %llu, "
          "\"fifo_bytes_dropped\": %llu, \"fifo_count_end\": %u, \"resets\": %llu, "
          "\"saturated_accel\": %llu, \"saturated_gyro\": %llu, "
          "\"smplrt_div\": %u, \"dlpf_cfg\": %u, \"gyro_fs_sel\": %u, \"accel_afs_sel\": %u, "
          "\"sleeping\": %s, \"bypass\": %s}",
          m.present ? "true" : "false", m.whoami, m.ppm, (unsigned long long)m.samples, period,
          (double)m.cfg_first_cycle / RIG_F_CPU_HZ, (unsigned long long)m.cfg_samples, rate,
          (double)m.fifo_first_cycle / RIG_F_CPU_HZ, (unsigned long long)m.int_pulses,
          (unsigned long long)m.fifo_overflows, (unsigned long long)m.fifo_bytes_dropped, m.fifo_count,
          (unsigned long long)m.resets, (unsigned long long)m.sat_accel, (unsigned long long)m.sat_gyro,
          m.reg[R_SMPLRT_DIV], dlpf, (m.reg[R_GYRO_CONFIG] >> 3) & 3, (m.reg[R_ACCEL_CONFIG] >> 3) & 3,
          (m.reg[R_PWR_MGMT_1] & 0x40) ? "true" : "false", mpu6050_bypass_active() ? "true" : "false");
}
