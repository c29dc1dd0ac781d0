// bmp180: BMP180 barometer I/O (Bosch BST-BMP180-DS000-09). The conversion sequencing
// (sd_acq) and the calibration words and integer compensation (sd_bmp180) are portable;
// this file only moves bytes.
#ifndef SD_BMP180_DRIVER_H
#define SD_BMP180_DRIVER_H
#include <stdint.h>
#include "sd_bmp180.h"

namespace bmp180 {
// Chip id (0x55) and the calibration; returns false if absent or calibration invalid.
bool detect(uint8_t *chip_id, sd_bmp180_calib_t *calib);
bool start_temperature();
bool start_pressure(uint8_t oss);
bool read_ut(int32_t *ut);
bool read_up(uint8_t oss, int32_t *up);
}
#endif
