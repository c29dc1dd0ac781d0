// sd_sensor: what the core knows of the GY-87's sensors: the range and kind codes of the
// settings and the log, the one table of their scales (LSB per unit), and one sample as
// read (after the board's axis mapping). The fusion, the calibration, the quaternion
// filter's settings, the log header and (through sd_replay's extern "C" export) the host
// all take their scales from here. Below every other module of the core.
// Scale factors from the datasheets:
//   MPU-6050 (Product Specification PS-MPU-6000A-00 rev 3.4, §6.1/6.2): gyro FS_SEL 0..3 =
//     131, 65.5, 32.8, 16.4 LSB/(deg/s); accel AFS_SEL 0..3 = 16384, 8192, 4096, 2048 LSB/g.
//   HMC5883L (datasheet Table 9, CRB GN 0..7): 1370, 1090, 820, 660, 440, 390, 330,
//     230 LSB/gauss for +-0.88 .. +-8.1 Ga. It is a 12-bit ADC (-2048..2047, -4096 =
//     overflow). The paper's Table 1 pairs +-8 gauss with 1370 LSB/gauss and calls it
//     8-bit: 1370 belongs to +-0.88 Ga, +-8.1 Ga is 230 LSB/Ga.
//   QMC5883L (datasheet §9.2.2, RNG): 12000 LSB/G at +-2 G, 3000 LSB/G at +-8 G.
#ifndef SD_SENSOR_H
#define SD_SENSOR_H
#include <stdint.h>

enum sd_gyro_range_t { SD_GYRO_250DPS = 0, SD_GYRO_500DPS = 1, SD_GYRO_1000DPS = 2, SD_GYRO_2000DPS = 3 };
enum sd_accel_range_t { SD_ACCEL_2G = 0, SD_ACCEL_4G = 1, SD_ACCEL_8G = 2, SD_ACCEL_16G = 3 };
enum sd_mag_kind_t { SD_MAG_NONE = 0, SD_MAG_HMC5883L = 1, SD_MAG_QMC5883L = 2 };

// 0 for a code outside the table.
uint16_t sd_gyro_lsb_per_dps_x10(uint8_t gyro_range);               // 1310, 655, 328, 164
uint16_t sd_accel_lsb_per_g(uint8_t accel_range);                   // 16384 .. 2048
uint16_t sd_mag_lsb_per_gauss(uint8_t mag_kind, uint8_t mag_gain);  // 0 also for SD_MAG_NONE

struct sd_raw_sample_t {  // one MPU sample as read, after axis mapping
  int16_t accel_lsb[3];
  int16_t gyro_lsb[3];
  int16_t mag_lsb[3];  // x, y, z in magnetometer LSB (gain from settings)
  uint8_t mag_fresh;   // 1 if a new magnetometer reading arrived with this sample
};
#endif
