// bmp180: see bmp180.h. Registers: datasheet §5 (0xD0 id, 0xAA.. calibration, 0xF4 control,
// 0xF6..0xF8 output).
#include "bmp180.h"
#include "i2c_bus.h"

namespace bmp180 {
static const uint8_t kAddr = 0x77;

bool detect(uint8_t *chip_id, sd_bmp180_calib_t *calib) {
  uint8_t raw[22];
  *chip_id = 0;
  if (!i2c::read_regs(kAddr, 0xD0, chip_id, 1) || *chip_id != 0x55) return false;
  if (!i2c::read_regs(kAddr, 0xAA, raw, 22)) return false;
  return sd_bmp180_parse_calib(calib, raw) == 0;
}

bool start_temperature() { return i2c::write_reg(kAddr, 0xF4, 0x2E); }
bool start_pressure(uint8_t oss) { return i2c::write_reg(kAddr, 0xF4, (uint8_t)(0x34 + ((oss & 3) << 6))); }

// UT: 2 bytes (0xF6 MSB, 0xF7 LSB); UP: 3 bytes >> (8 - oss) (datasheet §3.5)
static bool read_out(uint8_t n, uint8_t shift, int32_t *v) {
  uint8_t b[3];
  if (!i2c::read_regs(kAddr, 0xF6, b, n)) return false;
  int32_t x = ((int32_t)b[0] << 8) | b[1];
  if (n == 3) x = (x << 8) | b[2];
  *v = x >> shift;
  return true;
}

bool read_ut(int32_t *ut) { return read_out(2, 0, ut); }
bool read_up(uint8_t oss, int32_t *up) { return read_out(3, (uint8_t)(8 - (oss & 3)), up); }
}  // namespace bmp180
