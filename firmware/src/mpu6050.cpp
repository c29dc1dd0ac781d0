// mpu6050: see mpu6050.h. Register numbers and bits: register map rev 4.2 §3-4.
#include "mpu6050.h"
#include <avr/pgmspace.h>
#include <avr/wdt.h>
#include <util/delay.h>
#include "board.h"
#include "i2c_bus.h"
#include "sd_acq.h"

static int16_t neg_sat16(int16_t v) { return v == -32768 ? (int16_t)32767 : (int16_t)-v; }
void sd_board_to_body(int16_t v[3]) {
  v[1] = neg_sat16(v[1]);
  v[2] = neg_sat16(v[2]);
}

namespace mpu {
enum : uint8_t {
  SMPLRT_DIV = 0x19, CONFIG = 0x1A, GYRO_CONFIG = 0x1B, ACCEL_CONFIG = 0x1C, FIFO_EN = 0x23,
  INT_PIN_CFG = 0x37, INT_ENABLE = 0x38, INT_STATUS = 0x3A, ACCEL_XOUT_H = 0x3B,
  TEMP_OUT_H = 0x41, SIGNAL_PATH_RESET = 0x68, USER_CTRL = 0x6A, PWR_MGMT_1 = 0x6B,
  FIFO_COUNTH = 0x72, FIFO_R_W = 0x74, WHO_AM_I = 0x75
};

uint8_t identify() {
  uint8_t id = 0;
  if (!i2c::read_regs(kAddr, WHO_AM_I, &id, 1)) return 0;
  if (id == 0x68 || id == 0x70 || id == 0x72 || id == 0x98) return id;
  return 0;
}

// DLPF_CFG 1..6 gyro bandwidth (register map §4.3): 188, 98, 42, 20, 10, 5 Hz. Anti-aliasing
// rule: the bandwidth must stay below half the sample rate (250 Hz -> 98 Hz, 1 kHz -> 188 Hz).
static uint8_t dlpf_for_rate(uint16_t rate_hz, uint8_t requested) {
  static const uint8_t kBw[7] PROGMEM = {0, 188, 98, 42, 20, 10, 5};
  uint8_t cfg = requested < 1 ? 1 : (requested > 6 ? 6 : requested);
  while (cfg < 6 && 2u * pgm_read_byte(&kBw[cfg]) > rate_hz) cfg++;
  return cfg;
}

bool configure(const config_t &c, applied_t *out) {
  bool ok = i2c::write_reg(kAddr, PWR_MGMT_1, 0x80);     // DEVICE_RESET
  _delay_ms(100);                                       // register map §4.28: wait after reset
  wdt_reset();
  ok &= i2c::write_reg(kAddr, SIGNAL_PATH_RESET, 0x07);  // gyro, accel, temp paths
  _delay_ms(10);
  ok &= i2c::write_reg(kAddr, PWR_MGMT_1, 0x01);         // wake, CLKSEL=1 PLL with X gyro ref
  _delay_ms(10);
  const uint16_t rate = c.rate_hz >= 4 && c.rate_hz <= 1000 ? c.rate_hz : 250;
  const uint8_t div = (uint8_t)(1000u / rate - 1u);      // 1 kHz gyro output rate with DLPF on
  const uint8_t dlpf = dlpf_for_rate(rate, c.dlpf_cfg);
  // SMPLRT_DIV, CONFIG (EXT_SYNC off), GYRO_CONFIG, ACCEL_CONFIG are 0x19..0x1C
  const uint8_t cfg[4] = {div, dlpf, (uint8_t)((c.gyro_range & 3) << 3), (uint8_t)((c.accel_range & 3) << 3)};
  ok &= i2c::write_regs(kAddr, SMPLRT_DIV, cfg, 4);
  ok &= i2c::write_reg(kAddr, USER_CTRL, 0x00);          // I2C master off: bypass usable
  // INT_PIN_CFG (active high, push-pull, 50 us pulse, I2C_BYPASS_EN), INT_ENABLE off
  const uint8_t intcfg[2] = {0x02, 0x00};
  ok &= i2c::write_regs(kAddr, INT_PIN_CFG, intcfg, 2);
  ok &= i2c::write_reg(kAddr, FIFO_EN, 0x00);
  if (out) {
    out->smplrt_div = div;
    out->dlpf_cfg = dlpf;
    out->rate_hz = (uint16_t)(1000u / (1u + div));
  }
  return ok;
}

bool fifo_reset() {
  bool ok = i2c::write_reg(kAddr, USER_CTRL, 0x04);      // FIFO_RESET (self-clearing), FIFO off
  ok &= i2c::write_reg(kAddr, USER_CTRL, 0x40);          // FIFO_EN
  return ok;
}

bool fifo_start() {
  bool ok = i2c::write_reg(kAddr, FIFO_EN, 0x00);
  ok &= fifo_reset();
  ok &= i2c::write_reg(kAddr, FIFO_EN, 0x78);            // XG, YG, ZG, ACCEL (not TEMP)
  ok &= i2c::write_reg(kAddr, INT_ENABLE, 0x01);         // DATA_RDY_EN
  return ok;
}

bool fifo_stop() {
  bool ok = i2c::write_reg(kAddr, INT_ENABLE, 0x00);
  ok &= i2c::write_reg(kAddr, FIFO_EN, 0x00);
  ok &= i2c::write_reg(kAddr, USER_CTRL, 0x04);
  return ok;
}

bool read_fifo_count(uint16_t *bytes) {
  uint8_t b[2];
  if (!i2c::read_regs(kAddr, FIFO_COUNTH, b, 2)) return false;
  *bytes = (uint16_t)(((uint16_t)b[0] << 8) | b[1]);
  return true;
}

bool read_fifo(uint8_t *out, uint8_t n_packets) {
  return i2c::read_regs(kAddr, FIFO_R_W, out, (uint8_t)(n_packets * SD_ACQ_PACKET_BYTES));
}

bool read_temp(int16_t *temp_lsb) {
  uint8_t b[2];
  if (!i2c::read_regs(kAddr, TEMP_OUT_H, b, 2)) return false;
  *temp_lsb = (int16_t)(((uint16_t)b[0] << 8) | b[1]);
  return true;
}

void unpack(const uint8_t *p, int16_t accel[3], int16_t gyro[3]) {
  for (uint8_t i = 0; i < 3; i++) {
    accel[i] = (int16_t)(((uint16_t)p[2 * i] << 8) | p[2 * i + 1]);
    gyro[i] = (int16_t)(((uint16_t)p[6 + 2 * i] << 8) | p[7 + 2 * i]);
  }
  sd_board_to_body(accel);
  sd_board_to_body(gyro);
}
}  // namespace mpu
