// logger: the run and its blocks. Owns the one 512-byte block buffer, the start and stop of
// a run (storage file, acquisition, header block), the data blocks built in place from the
// records acquisition hands over (acq::sink), their status bits and the hand-over to storage.
// May call: acquisition (start/stop; reads its sensors, counters and calibration kind),
// storage, settings, sysinfo, the core (sd_log).
#ifndef SD_LOGGER_H
#define SD_LOGGER_H
#include <stdint.h>
#include "sd_log.h"

namespace logger {
// The one block buffer, built in place. Idle (not logging, storage ready) it is lent as
// scratch: the EEPROM image (settings::load, settings::save).
extern uint8_t block[SD_LOG_BLOCK_SIZE];

struct state_t {
  uint8_t logging;     // blocks go to storage
  uint8_t blk_open;    // `block` holds a begun data block
  uint16_t stack_min;  // least untouched stack seen (sampled every 32 blocks)
  uint32_t run_number;
  uint32_t run_id;  // the run's identity in the header and every block (sd_log_run_id)
  uint32_t seq;
  uint32_t blocks_out;
  uint32_t end_index;  // max_duration_s x rate: the run ends at this sample index (0: never)
};
extern state_t st;

void wait_idle();  // until storage has sent the block buffer
// A run: fresh MPU configuration, fusion state and sample indices (the host replays the
// fusion from sd_fusion_init over the logged raw data), then the header block.
bool start();  // false: the MPU is missing (no run)
void stop();   // the end block, the file closed
}
#endif
