// mag: see mag.h.
#include "mag.h"
#include "board.h"
#include "i2c_bus.h"
#include "sd_fusion.h"
#include "sd_log.h"

namespace mag {
static const uint8_t kHmcAddr = 0x1E, kQmcAddr = 0x0D;

uint8_t detect_and_configure(uint8_t gain, uint8_t id[3]) {
  uint8_t b[3], cfg[3], addr, reg, kind;
  // HMC5883L identification registers A..C (0x0A..0x0C) read "H43" (datasheet Table 17-19)
  if (i2c::read_regs(kHmcAddr, 0x0A, id, 3) && id[0] == 'H' && id[1] == '4' && id[2] == '3') {
    // CRA (1 sample average, 75 Hz, normal bias), CRB (gain GN), mode: single measurement
    // (see read()); registers 0x00..0x02, written in one burst
    kind = SD_MAG_HMC5883L;
    addr = kHmcAddr;
    reg = 0x00;
    cfg[0] = 0x18;
    cfg[1] = (uint8_t)((gain & 7) << 5);
    cfg[2] = 0x01;
  } else if (i2c::read_regs(kQmcAddr, 0x0D, b, 1) && b[0] == 0xFF) {
    // QMC5883L chip id register 0x0D reads 0xFF (datasheet §9.2.6). Soft reset; then
    // control 1 (OSR 512 = 00, RNG 2 G = 00 / 8 G = 01, ODR 100 Hz = 10, continuous = 01),
    // control 2 (0), SET/RESET period (0x01, datasheet): 0x09..0x0B
    if (!i2c::write_reg(kQmcAddr, 0x0A, 0x80)) return SD_MAG_NONE;
    kind = SD_MAG_QMC5883L;
    addr = kQmcAddr;
    reg = 0x09;
    cfg[0] = (uint8_t)(((gain & 1) << 4) | 0x08 | 0x01);
    cfg[1] = 0x00;
    cfg[2] = 0x01;
    id[0] = kQmcAddr;
    id[1] = id[2] = 0;
  } else {
    id[0] = id[1] = id[2] = 0;
    return SD_MAG_NONE;
  }
  // the first two registers read back (HMC: rate and gain; QMC: control 1 and 2): the
  // header states what the chip holds, or there is no part. (The HMC's mode register is not
  // read: that locks its data registers, datasheet Table 16.)
  if (!i2c::write_regs(addr, reg, cfg, 3) || !i2c::read_regs(addr, reg, b, 2) || b[0] != cfg[0] ||
      b[1] != cfg[1])
    return SD_MAG_NONE;
  return kind;
}

uint16_t poll_hz(uint8_t kind) { return kind == SD_MAG_QMC5883L ? 200 : 75; }

uint32_t min_spacing_us(uint8_t kind) { return kind == SD_MAG_QMC5883L ? 0 : 7000; }

result_t read(uint8_t kind, int16_t out[3], uint8_t *overflow) {
  uint8_t b[6];
  *overflow = 0;
  uint8_t hi, inc, step;  // MSB of chip x, to the next axis, to the LSB
  if (kind == SD_MAG_HMC5883L) {
    // data output X, Z, Y, MSB first (registers 0x03..0x08)
    // Single-measurement mode, triggered at 75 Hz: the GY-87 does not wire the HMC's DRDY
    // pin and its RDY bit only says "not being written" (datasheet Table 16), so in
    // continuous mode the firmware could not tell a new conversion from an old one. Each
    // read takes the result of the previous trigger (>= 7 ms ago, datasheet: 6 ms) and
    // starts the next conversion: every reading is fresh, exactly. Its overflow code
    // (-4096) is flagged from the values (sd_log_sample_flags), on every axis.
    if (!i2c::read_regs(kHmcAddr, 0x03, b, 6) || !i2c::write_reg(kHmcAddr, 0x02, 0x01)) return READ_FAIL;
    hi = 0;  // X at 0, Y at 4, Z at 2 (MSB, then LSB)
    inc = 4;
    step = 1;
  } else if (kind == SD_MAG_QMC5883L) {
    uint8_t st;
    if (!i2c::read_regs(kQmcAddr, 0x06, &st, 1)) return READ_FAIL;
    if (!(st & 0x01)) return READ_NOT_READY;                      // DRDY
    if (!i2c::read_regs(kQmcAddr, 0x00, b, 6)) return READ_FAIL;  // X, Y, Z LSB first
    if (st & 0x02) *overflow = 1;                                 // OVL
    hi = 1;                                                       // X, Y, Z at 1, 3, 5 (MSB after LSB)
    inc = 2;
    step = 0xFF;  // LSB = MSB - 1
  } else {
    return READ_FAIL;
  }
  for (uint8_t i = 0; i < 3; i++) {
    out[i] = (int16_t)(((uint16_t)b[hi] << 8) | b[(uint8_t)(hi + step)]);
    hi = (uint8_t)(hi + inc);
    if (hi >= 6) hi = (uint8_t)(hi - 6);
  }
  sd_log_chip_to_body(out);
  return READ_OK;
}
}  // namespace mag
