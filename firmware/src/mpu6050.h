// mpu6050: MPU-6050 driver (register map RM-MPU-6000A-00 rev 4.2, product spec PS-MPU-6000A-00
// rev 3.4). Sample clock from the gyro PLL, accel+gyro into the FIFO, data-ready on INT (D2).
#ifndef SD_MPU6050_H
#define SD_MPU6050_H
#include <stdint.h>

namespace mpu {
const uint8_t kAddr = 0x68;  // AD0 low on the GY-87
// WHO_AM_I (0x75) accepted: genuine 0x68 and common clones (e.g. MPU-6500-based 0x70,
// 0x72, 0x98). 0 when nothing answers.
uint8_t identify();
struct config_t {
  uint16_t rate_hz;     // 1000 / (1 + SMPLRT_DIV)
  uint8_t gyro_range;   // FS_SEL 0..3
  uint8_t accel_range;  // AFS_SEL 0..3
  uint8_t dlpf_cfg;     // requested DLPF_CFG 1..6; lowered for the rate (see .cpp)
};
// What configure() wrote (and holds() reads back): the log header records these.
struct applied_t {
  uint8_t smplrt_div;  // registers 0x19..0x1C as written, in register order
  uint8_t dlpf_cfg;
  uint8_t gyro_config;   // FS_SEL << 3
  uint8_t accel_config;  // AFS_SEL << 3
  uint16_t rate_hz;
};
// Reset, PLL clock, bypass on (magnetometer), FIFO and interrupt off, then rate, DLPF and
// ranges into *out and the chip, read back. Blocks ~120 ms. Returns false when a write
// failed or the chip does not hold *out (holds()).
bool configure(const config_t &c, applied_t *out);
// Reads SMPLRT_DIV..ACCEL_CONFIG (0x19..0x1C) back: HOLDS when the chip holds `a`, DIFFERS
// otherwise (a part that lost power or was reset reads 0 there, and CONFIG is never 0 as
// configured: DLPF_CFG >= 1), UNREAD when the read failed.
enum hold_t { UNREAD = 0, DIFFERS = 1, HOLDS = 2 };
hold_t holds(const applied_t &a);
// FIFO reset and enable (accel + gyro, 12 bytes per sample) with the data-ready interrupt.
bool fifo_start();
bool fifo_reset();
bool fifo_stop();
bool read_fifo_count(uint16_t *bytes);
// Reads n packets (n * 12 <= 32 bytes) from FIFO_R_W into out.
bool read_fifo(uint8_t *out, uint8_t n_packets);
bool read_temp(int16_t *temp_lsb);
// Big-endian packet -> accel[3], gyro[3] in body axes (sd_log_chip_to_body); returns the
// saturation flags (SD_REC_ACCEL_SAT / SD_REC_GYRO_SAT) of the chip values.
uint16_t unpack(const uint8_t *pkt, int16_t accel[3], int16_t gyro[3]);
}
#endif
