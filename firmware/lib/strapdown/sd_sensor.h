// sd_sensor: what the core knows of the GY-87's sensors: the range and kind codes of the
// settings and the log, and one sample as read (after the board's axis mapping).
// Below every other module of the core: includes nothing of it.
#ifndef SD_SENSOR_H
#define SD_SENSOR_H
#include <stdint.h>

enum sd_gyro_range_t { SD_GYRO_250DPS = 0, SD_GYRO_500DPS = 1, SD_GYRO_1000DPS = 2, SD_GYRO_2000DPS = 3 };
enum sd_accel_range_t { SD_ACCEL_2G = 0, SD_ACCEL_4G = 1, SD_ACCEL_8G = 2, SD_ACCEL_16G = 3 };
enum sd_mag_kind_t { SD_MAG_NONE = 0, SD_MAG_HMC5883L = 1, SD_MAG_QMC5883L = 2 };

struct sd_raw_sample_t {            // one MPU sample as read, after axis mapping
  int16_t accel_lsb[3];
  int16_t gyro_lsb[3];
  int16_t mag_lsb[3];               // x, y, z in magnetometer LSB (gain from settings)
  uint8_t mag_fresh;                // 1 if a new magnetometer reading arrived with this sample
};
#endif
