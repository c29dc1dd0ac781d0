// acquisition: the sensors and the samples. Owns the MPU-6050 FIFO paced by its data-ready
// line (INT0), the slow sensors (magnetometer, MPU temperature, BMP180 sequence), their
// health and retries, the fusion step of every sample and the calibration sums; one pass
// (acq::poll) turns what the FIFO holds into records.
// May call: the sensor drivers (mpu6050, mag, bmp180, clock), uart (the "# mpu lost" event
// lines), storage::ready, the core (sd_acq, sd_fusion, sd_log record flags), settings.
// Records go up only through acq::sink below, which logger.cpp implements.
#ifndef SD_ACQUISITION_H
#define SD_ACQUISITION_H
#include <stdint.h>
#include "mpu6050.h"
#include "sd_acq.h"
#include "sd_bmp180.h"
#include "sd_fusion.h"
#include "sd_log.h"

#define SD_BARO_OSS 3  // BMP180 ultra high resolution (datasheet Table 3)

namespace acq {
// Samples are read and processed kBatch at a time: one FIFO count read, one loop pass and
// one wake-up per batch instead of per sample (docs/firmware.md "Acquisition"). At 250 Hz
// that is 12 ms of latency, nothing compared with the FIFO's 340 ms; the records keep their
// own sample indices and times. 3, not more: the slow sensors are read once per batch,
// with its newest sample, and 83 batches a second still take every 75 Hz HMC5883L reading.
const uint8_t kBatch = 3;

// What was found on the bus (read by the logger's header and the console's status).
struct sensors_t {
  uint8_t whoami;    // MPU WHO_AM_I (0 = none found; 0x70/0x72/0x98 = clone), kept
                     // through an outage (the part that comes back holding its
                     // configuration is the one found)
  uint8_t mag_kind;  // sd_mag_kind_t
  uint8_t mag_id[3];
  uint8_t baro_present;  // 1 found, 2 at least one valid reading
  uint8_t baro_chip_id;
  sd_bmp180_calib_t baro_calib;
  mpu::applied_t mpu_cfg;
  sd_acq_health_t mpu_h, mag_h, baro_h;
};
extern sensors_t sensors;

enum { CAL_NONE = 0, CAL_STATIC = 1, CAL_MAG = 2 };
// Sums of a running calibration, fed by every sample (console.cpp begins, ends and applies
// them; `kind` also flags the records and blocks as calibrating).
struct cal_sums_t {
  uint8_t kind;  // CAL_*
  uint32_t n;
  int32_t sum[6];  // accel[3] then gyro[3] (static)
  int16_t mag_min[3], mag_max[3];
};
extern cal_sums_t cal;

struct state_t {
  uint8_t acquiring;  // MPU FIFO running (logging or calibrating)
  uint8_t int_ok;     // data-ready edges seen
  uint8_t mag_due;
  uint8_t temp_due;
  uint8_t slow_ticks;    // samples since the slow sensors were last read; 0xFF: none yet
  uint8_t slow_now;      // the next record gets the slow readings just taken
  uint8_t fifo_realign;  // a FIFO read failed part-way: reset the FIFO before reading on
  uint16_t slow_flags;   // their record flags
  uint8_t block_events;  // SD_BLK_* seen since the logger last closed a block (it clears them)
  uint16_t period_us;
  uint32_t last_fifo_poll_us;
  uint32_t last_sample_us;  // time of the newest sample taken (MPU outage accounting)
  uint32_t last_drdy_seen;
  uint32_t last_mag_us;
  uint32_t mag_spacing_us;  // minimum time between magnetometer reads
  uint32_t samples;
  sd_acq_divider_t mag_div, temp_div;
  sd_acq_baro_t baro;
  sd_log_record_t rec;  // held values (mag, baro, temp) + the record being built
  int32_t baro_ut;
};
extern state_t st;
extern sd_acq_t fifo;  // sample indices, lost samples, overflows (sd_acq)
extern sd_fusion_t fusion;

void sensors_setup();  // boot: MPU, then the magnetometer behind its bypass, BMP180
void sensors_retry();  // absent sensors looked for again (sd_acq_health)
// (Re)configures the MPU from the parameters, initialises the fusion and starts the FIFO;
// sample index 0 is the first sample after this FIFO reset.
bool start();
void stop();
void poll();  // one pass: what the FIFO holds, up to the end of the current block

// The consumer of the records (logger.cpp): the only calls acquisition makes up a layer.
namespace sink {
uint8_t open_records();  // records in the block being built (0: none)
uint16_t room();         // records the consumer takes now (no limit while not logging)
void close_block();      // a gap: the open block ends early
void take(const sd_log_record_t &r, uint32_t index, uint32_t t_us);
void pass_done();  // end of a pass (a full block is handed to storage)
}
}
#endif
