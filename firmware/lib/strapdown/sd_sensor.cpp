// sd_sensor: the scale table (see sd_sensor.h for the datasheet sources).
#include "sd_sensor.h"
#include "sd_flash.h"

static const uint16_t k_gyro_lsb_x10[4] SD_FLASH = {1310, 655, 328, 164};
static const uint16_t k_hmc_lsb_per_gauss[8] SD_FLASH = {1370, 1090, 820, 660, 440, 390, 330, 230};
static const uint16_t k_qmc_lsb_per_gauss[2] SD_FLASH = {12000, 3000};

uint16_t sd_gyro_lsb_per_dps_x10(uint8_t r) { return r < 4 ? sd_flash_u16(&k_gyro_lsb_x10[r]) : 0; }
// not inlined: the calibration's end and the log header each had a copy (-10 B on the UNO)
__attribute__((noinline)) uint16_t sd_accel_lsb_per_g(uint8_t r) {
  return r < 4 ? (uint16_t)(16384u >> r) : 0;
}
uint16_t sd_mag_lsb_per_gauss(uint8_t kind, uint8_t gain) {
  if (kind == SD_MAG_HMC5883L) return gain < 8 ? sd_flash_u16(&k_hmc_lsb_per_gauss[gain]) : 0;
  if (kind == SD_MAG_QMC5883L) return gain < 2 ? sd_flash_u16(&k_qmc_lsb_per_gauss[gain]) : 0;
  return 0;
}
