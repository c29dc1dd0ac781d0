// sd_bmp180: the BMP180's arithmetic (datasheet BST-BMP180-DS000-09): its 11 calibration
// words and the §3.5 integer compensation of the raw readings UT/UP, with a double
// reference of the same formulas. The firmware logs UT/UP and the header's calibration
// words; the host compensates them with this code (sd_replay's sd_bmp180_batch). When the
// conversions are due is acquisition scheduling (sd_acq_baro_*).
#ifndef SD_BMP180_H
#define SD_BMP180_H
#include <stdint.h>

struct sd_bmp180_calib_t {  // E2PROM 0xAA..0xBF (datasheet §3.4), big endian on the bus;
                            // 11 x 16 bit in register order (sd_bmp180_parse_calib relies on it)
  int16_t ac1, ac2, ac3;
  uint16_t ac4, ac5, ac6;
  int16_t b1, b2, mb, mc, md;
};
static_assert(sizeof(sd_bmp180_calib_t) == 22, "BMP180 calibration: 11 words, no padding");
// Parses the 22 calibration bytes; returns 0, or -1 if a word is 0x0000 or 0xFFFF
// (datasheet §3.4: bus/communication error).
int sd_bmp180_parse_calib(sd_bmp180_calib_t *c, const uint8_t raw[22]);
// Datasheet §3.5 integer algorithm. ut: uncompensated temperature, up: uncompensated
// pressure (already shifted right by 8 - oss). Outputs 0.1 degC and Pa.
void sd_bmp180_compensate(const sd_bmp180_calib_t *c, int32_t ut, int32_t up, uint8_t oss, int16_t *temp_c10,
                          int32_t *pressure_pa);
// Double reference of the same formulas (datasheet §3.5 as real arithmetic).
void sd_bmp180_compensate_ref(const sd_bmp180_calib_t *c, double ut, double up, uint8_t oss, double *temp_c,
                              double *pressure_pa);
#endif
