// The one scale table (sd_sensor) and its extern "C" export for the host (sd_replay.h).
#include <gtest/gtest.h>
#include "sd_replay.h"
#include "sd_sensor.h"

TEST(Sensor, DatasheetScaleFactors) {
  const double gyro[4] = {131, 65.5, 32.8, 16.4};  // MPU-6050 FS_SEL 0..3
  for (int r = 0; r < 4; ++r) EXPECT_DOUBLE_EQ(sd_gyro_lsb_per_dps_x10((uint8_t)r) / 10.0, gyro[r]);
  const uint16_t accel[4] = {16384, 8192, 4096, 2048};  // AFS_SEL 0..3
  for (int r = 0; r < 4; ++r) EXPECT_EQ(sd_accel_lsb_per_g((uint8_t)r), accel[r]);
  const uint16_t hmc[8] = {1370, 1090, 820, 660, 440, 390, 330, 230};  // HMC5883L Table 9
  for (int g = 0; g < 8; ++g) EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_HMC5883L, (uint8_t)g), hmc[g]);
  EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_QMC5883L, 0), 12000);
  EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_QMC5883L, 1), 3000);
  // invalid selections give 0, never garbage
  EXPECT_EQ(sd_gyro_lsb_per_dps_x10(4), 0);
  EXPECT_EQ(sd_accel_lsb_per_g(4), 0);
  EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_HMC5883L, 8), 0);
  EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_QMC5883L, 2), 0);
  EXPECT_EQ(sd_mag_lsb_per_gauss(SD_MAG_NONE, 0), 0);
  EXPECT_EQ(sd_mag_lsb_per_gauss(7, 0), 0);
}

TEST(Sensor, HostExportIsTheSameTable) {
  for (int r = -1; r < 6; ++r) {
    EXPECT_EQ(sd_scale_gyro_lsb_per_dps_x10(r), r >= 0 ? sd_gyro_lsb_per_dps_x10((uint8_t)r) : 0) << r;
    EXPECT_EQ(sd_scale_accel_lsb_per_g(r), r >= 0 ? sd_accel_lsb_per_g((uint8_t)r) : 0) << r;
  }
  for (int kind = -1; kind < 4; ++kind)
    for (int gain = -1; gain < 10; ++gain)
      EXPECT_EQ(sd_scale_mag_lsb_per_gauss(kind, gain),
                kind >= 0 && gain >= 0 ? sd_mag_lsb_per_gauss((uint8_t)kind, (uint8_t)gain) : 0)
          << kind << " " << gain;
  // out-of-range ints are not truncated into valid codes (256 + 0 is not gyro range 0)
  EXPECT_EQ(sd_scale_gyro_lsb_per_dps_x10(256), 0);
  EXPECT_EQ(sd_scale_mag_lsb_per_gauss(SD_MAG_HMC5883L, 256), 0);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
