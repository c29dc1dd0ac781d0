// mpu6050: see mpu6050.h. Register numbers and bits: register map rev 4.2 §3-4.
#include "mpu6050.h"
#include <avr/pgmspace.h>
#include <avr/wdt.h>
#include <string.h>
#include <util/delay.h>
#include "board.h"
#include "i2c_bus.h"
#include "sd_acq.h"
#include "sd_log.h"

namespace mpu {
enum : uint8_t {
  SMPLRT_DIV = 0x19,
  CONFIG = 0x1A,
  GYRO_CONFIG = 0x1B,
  ACCEL_CONFIG = 0x1C,
  FIFO_EN = 0x23,
  INT_PIN_CFG = 0x37,
  INT_ENABLE = 0x38,
  INT_STATUS = 0x3A,
  ACCEL_XOUT_H = 0x3B,
  TEMP_OUT_H = 0x41,
  SIGNAL_PATH_RESET = 0x68,
  USER_CTRL = 0x6A,
  PWR_MGMT_1 = 0x6B,
  FIFO_COUNTH = 0x72,
  FIFO_R_W = 0x74,
  WHO_AM_I = 0x75
};

uint8_t identify() {
  uint8_t id = 0;
  if (!i2c::read_regs(kAddr, WHO_AM_I, &id, 1)) return 0;
  if (id == 0x68 || id == 0x70 || id == 0x72 || id == 0x98) return id;
  return 0;
}

// DLPF_CFG 1..6 gyro bandwidth (register map §4.3): 188, 98, 42, 20, 10, 5 Hz. Anti-aliasing
// rule: the bandwidth must stay below half the sample rate (250 Hz -> 98 Hz, 1 kHz -> 188 Hz).
FW_INLINE static uint8_t dlpf_for_rate(uint16_t rate_hz, uint8_t requested) {
  static const uint8_t kBw[7] PROGMEM = {0, 188, 98, 42, 20, 10, 5};
  uint8_t cfg = requested < 1 ? 1 : (requested > 6 ? 6 : requested);
  while (cfg < 6 && 2u * pgm_read_byte(&kBw[cfg]) > rate_hz) cfg++;
  return cfg;
}

// Every fixed register write as (register, value) pairs in flash; each operation below is
// a run of them. 0..6: the set-up (the first three followed by the waits of register map
// §4.28: 100 ms after DEVICE_RESET, then 10 ms); 6..10 FIFO start, 7..8 FIFO reset,
// 5..7 FIFO stop.
static const uint8_t kSeq[11][2] PROGMEM = {
    {PWR_MGMT_1, 0x80},         // 0 DEVICE_RESET
    {SIGNAL_PATH_RESET, 0x07},  // 1 gyro, accel, temp paths
    {PWR_MGMT_1, 0x01},         // 2 wake, CLKSEL=1 PLL with X gyro ref
    {USER_CTRL, 0x00},          // 3 I2C master off: bypass usable
    {INT_PIN_CFG, 0x02},        // 4 active high, push-pull, 50 us pulse, I2C_BYPASS_EN
    {INT_ENABLE, 0x00},         // 5 interrupts off
    {FIFO_EN, 0x00},            // 6 nothing into the FIFO
    {USER_CTRL, 0x04},          // 7 FIFO_RESET (self-clearing), FIFO off
    {USER_CTRL, 0x40},          // 8 FIFO_EN
    {FIFO_EN, 0x78},            // 9 XG, YG, ZG, ACCEL (not TEMP): 12 bytes per sample
    {INT_ENABLE, 0x01},         // 10 DATA_RDY_EN
};

// Writes kSeq[first .. first + n - 1], all of them; false when one failed.
static bool write_seq(uint8_t first, uint8_t n) {
  bool ok = true;
  for (const uint8_t *p = kSeq[first]; n; n--, p += 2)
    ok &= i2c::write_reg(kAddr, pgm_read_byte(p), pgm_read_byte(p + 1));
  return ok;
}

hold_t holds(const applied_t &a) {
  uint8_t r[4];
  if (!i2c::read_regs(kAddr, SMPLRT_DIV, r, 4)) return UNREAD;
  return memcmp(r, &a, 4) == 0 ? HOLDS : DIFFERS;
}

bool configure(const config_t &c, applied_t *out) {
  bool ok = true;
  for (uint8_t i = 0; i < 3; i++) {
    ok &= write_seq(i, 1);
    for (uint8_t k = i ? 1 : 10; k; k--) _delay_ms(10);
    wdt_reset();
  }
  ok &= write_seq(3, 4);
  const uint16_t rate = c.rate_hz >= 4 && c.rate_hz <= 1000 ? c.rate_hz : 250;
  const uint8_t div = (uint8_t)(1000u / rate - 1u);  // 1 kHz gyro output rate with DLPF on
  const uint8_t dlpf = dlpf_for_rate(rate, c.dlpf_cfg);
  // SMPLRT_DIV, CONFIG (EXT_SYNC off), GYRO_CONFIG, ACCEL_CONFIG are 0x19..0x1C: written
  // as the applied_t that holds() compares with
  out->smplrt_div = div;
  out->dlpf_cfg = dlpf;
  out->gyro_config = (uint8_t)((c.gyro_range & 3) << 3);
  out->accel_config = (uint8_t)((c.accel_range & 3) << 3);
  out->rate_hz = (uint16_t)(1000u / (1u + div));
  ok &= i2c::write_regs(kAddr, SMPLRT_DIV, &out->smplrt_div, 4);
  return ok && holds(*out) == HOLDS;  // read back: the chip holds what *out says
}

bool fifo_reset() { return write_seq(7, 2); }
bool fifo_start() { return write_seq(6, 5); }
bool fifo_stop() { return write_seq(5, 3); }

// A 16-bit register pair, MSB first (FIFO_COUNTH/L, TEMP_OUT_H/L).
static bool read_be16(uint8_t reg, uint16_t *v) {
  uint8_t b[2];
  if (!i2c::read_regs(kAddr, reg, b, 2)) return false;
  *v = (uint16_t)(((uint16_t)b[0] << 8) | b[1]);
  return true;
}

bool read_fifo_count(uint16_t *bytes) { return read_be16(FIFO_COUNTH, bytes); }

bool read_fifo(uint8_t *out, uint8_t n_packets) {
  return i2c::read_regs(kAddr, FIFO_R_W, out, (uint8_t)(n_packets * SD_ACQ_PACKET_BYTES));
}

bool read_temp(int16_t *temp_lsb) { return read_be16(TEMP_OUT_H, reinterpret_cast<uint16_t *>(temp_lsb)); }

uint16_t unpack(const uint8_t *p, int16_t accel[3], int16_t gyro[3]) {
  for (uint8_t i = 0; i < 3; i++) {
    accel[i] = (int16_t)(((uint16_t)p[2 * i] << 8) | p[2 * i + 1]);
    gyro[i] = (int16_t)(((uint16_t)p[6 + 2 * i] << 8) | p[7 + 2 * i]);
  }
  uint16_t f = 0;
  if (sd_log_chip_to_body(accel)) f |= SD_REC_ACCEL_SAT;
  if (sd_log_chip_to_body(gyro)) f |= SD_REC_GYRO_SAT;
  return f;
}
}  // namespace mpu
