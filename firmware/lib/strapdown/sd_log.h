// sd_log: the byte layout of the Strapdown log (docs/architecture.md §2, byte-exact spec in
// docs/log-format.md). 512-byte blocks, little-endian, each ending in CRC-32 (sd_crc) of
// its first 508 bytes. Block 0 of a file is the header block; every later block is a data
// block of 10 records of 48 bytes. The same blocks go to SD and to the serial stream.
//
// Firmware use (one caller-owned 512-byte buffer, built IN PLACE, no copies):
//   sd_log_build_header(buf, &info);                     -> write buf (block 0)
//   sd_log_block_begin(buf, seq, first_index, t_us, run_id);
//   while (!sd_log_block_full(buf)) sd_log_block_append(buf, &rec);
//   sd_log_block_finish(buf, SD_LOG_BLOCK_DATA, status, lost, overflows); -> write buf
// At `stop` the last (possibly partial, possibly empty) block is finished with
// SD_LOG_BLOCK_END ("stopped cleanly").
#ifndef SD_LOG_H
#define SD_LOG_H
#include <stddef.h>
#include <stdint.h>
#include "sd_fusion.h"

#define SD_LOG_BLOCK_SIZE        512
#define SD_LOG_CRC_OFFSET        508  // CRC-32 of bytes 0..507, stored LE at 508
#define SD_LOG_BLOCK_HEADER_SIZE 28
#define SD_LOG_RECORD_SIZE       48
#define SD_LOG_RECORDS_PER_BLOCK 10  // 28 + 10 * 48 = 508
#define SD_LOG_VERSION_MAJOR     1   // incompatible layout change -> host rejects
#define SD_LOG_VERSION_MINOR     2   // compatible additions (reserved bytes used)
// Minor 1: the record's baro fields carry the BMP180's raw readings (baro_pa = UP, already
// >> (8 - oss); baro_temp_c10 = UT as uint16); the host applies the datasheet §3.5 integer
// compensation (sd_bmp180_compensate, the same core code) with the header's calibration.
// Minor 0 logs hold compensated Pa / 0.1 degC.
#define SD_LOG_MINOR_BARO_RAW 1
// Minor 2: the run identity. Header: run_id (u32 @196), boot_count (u32 @200); data block:
// run_id (u32 @24, replacing fifo_overflows u16 @24 + run_number u16 @26) and the cumulative
// FIFO overflow count modulo 256 in status bits 8..15. A block whose run_id is not the
// header's belongs to another recording (a reused card, a merged file).
#define SD_LOG_MINOR_RUN_ID       2
#define SD_LOG_STATUS_FLAGS_MASK  0x7Fu  // status bits 0..6: SD_BLK_*; bit 7 reserved 0
#define SD_LOG_STATUS_OVF_SHIFT   8      // status bits 8..15: FIFO overflows mod 256
#define SD_LOG_FW_VERSION_LEN     16     // NUL-padded ASCII
#define SD_LOG_BMP180_CALIB_WORDS 11     // AC1..AC6, B1, B2, MB, MC, MD (BMP180 datasheet §3.4)

// Magic (first 4 bytes of a block, ASCII).
#define SD_LOG_MAGIC_HEADER "SDLH"
#define SD_LOG_MAGIC_DATA   "SDLD"

// Data block types (byte 17).
enum sd_log_block_type_t {
  SD_LOG_BLOCK_DATA = 1,  // normal data block
  SD_LOG_BLOCK_END = 2,   // last block of a run: logging stopped cleanly
};

// Record flags (uint16 at record offset 26). Bits 11..15 reserved, written 0.
// Saturation and overflow are properties of the CHIP reading, before the board's axis flip
// (sd_log_chip_to_body): every axis and both signs alike.
enum {
  SD_REC_MAG_FRESH = 1u << 0,     // a new magnetometer reading arrived with this sample
  SD_REC_MAG_OVERFLOW = 1u << 1,  // HMC5883L read -4096 on a chip axis (body: -4096 on x,
                                  // +4096 on y/z after the flip), or the QMC's OVL bit
  SD_REC_BARO_FRESH = 1u << 2,    // baro_pa / baro_temp_c10 updated with this sample
  SD_REC_MPU_ERROR = 1u << 3,     // MPU read failed: accel/gyro/temp repeat the last good value
  SD_REC_MAG_ERROR = 1u << 4,     // magnetometer missing / read failed: mag holds last value
  SD_REC_BARO_ERROR = 1u << 5,    // barometer missing / read failed: baro holds last value
  SD_REC_ACCEL_SAT = 1u << 6,     // an accel chip axis at -32768 or +32767 (out of range)
  SD_REC_GYRO_SAT = 1u << 7,      // a gyro chip axis at -32768 or +32767 (out of range)
  SD_REC_AFTER_GAP = 1u << 8,     // samples were lost right before this one
  SD_REC_CALIBRATING = 1u << 9,   // a calibration was running
  SD_REC_BARO_VALID = 1u << 10,   // baro fields hold a real reading (at least one so far)
};

// Block status flags (uint16 at block offset 18), state while the block was filled.
enum {
  SD_BLK_MPU_MISSING = 1u << 0,
  SD_BLK_MAG_MISSING = 1u << 1,
  SD_BLK_BARO_MISSING = 1u << 2,
  SD_BLK_STORAGE_ERROR = 1u << 3,  // a write to SD failed (block may exist on serial only)
  SD_BLK_FIFO_OVERFLOW = 1u << 4,  // the MPU FIFO overflowed while this block was filled
  SD_BLK_CALIBRATING = 1u << 5,
  SD_BLK_LOW_STACK = 1u << 6,  // stack painting found less than the safety margin
};

// Storage backend bits (header byte 29; also sd_params backend).
enum { SD_BACKEND_SD = 1, SD_BACKEND_SERIAL = 2, SD_BACKEND_BOTH = 3 };

// Reset cause bits as in the ATmega328P MCUSR register (datasheet §10.9.1).
enum { SD_RESET_POWER_ON = 1, SD_RESET_EXTERNAL = 2, SD_RESET_BROWN_OUT = 4, SD_RESET_WATCHDOG = 8 };

// One record as the firmware fills it. `raw.mag_fresh` is OR-ed into the MAG_FRESH flag.
struct sd_log_record_t {
  sd_raw_sample_t raw;    // accel, gyro, mag in sensor LSB (after axis mapping)
  int16_t temp_lsb;       // MPU-6050 TEMP_OUT raw (degC = lsb/340 + 36.53)
  int32_t baro_pa;        // BMP180 raw UP >> (8 - oss) (minor 1; held when not fresh)
  int16_t baro_temp_c10;  // BMP180 raw UT as uint16 (minor 1); the host compensates
  uint16_t flags;         // SD_REC_*
  sd_fused_t fused;       // CF, KF angles (bam16), quaternion (q14)
};

// Everything the header block records (block 0). Pointers are read, not kept.
struct sd_log_header_info_t {
  char firmware_version[SD_LOG_FW_VERSION_LEN];  // NUL-padded (need not be terminated)
  uint32_t run_number;                           // file number (LOG00042.BIN -> 42); serial-only: boot count
  uint8_t reset_cause;                           // SD_RESET_* (MCUSR at boot)
  uint8_t storage_backend;                       // SD_BACKEND_*
  uint32_t start_mcu_time_us;                    // micros() when logging started
  uint32_t start_uptime_ms;                      // millis() when logging started
  uint16_t sample_rate_hz;                       // nominal rate actually configured
  uint8_t smplrt_div;                            // MPU-6050 register 0x19 as written
  uint8_t dlpf_cfg;                              // MPU-6050 CONFIG DLPF_CFG 0..6 as written
  uint32_t gyro_lsb_per_kdps;                    // gyro scale, LSB per 1000 deg/s (131000 at +-250 deg/s)
  uint32_t accel_lsb_per_g;                      // 16384 at +-2 g
  uint32_t mag_lsb_per_gauss;                    // 1090 for HMC gain 1, 12000 for QMC 2 G, 0 if no mag
  uint16_t temp_lsb_per_c100;                    // 34000 (MPU-6050 register map §4.18: 340 LSB/degC)
  int16_t temp_offset_c100;                      // 3653  (36.53 degC at raw 0)
  uint8_t mpu_whoami;                            // 0x68 genuine, 0x70/0x72/0x98 clones, 0 if none
  uint8_t mag_id[3];                             // HMC: ID regs A,B,C ("H43"); QMC: chip id 0x0D, 0, 0
  uint8_t baro_present;                          // 1 if a BMP180 answered
  uint8_t baro_chip_id;                          // BMP180 register 0xD0 (0x55)
  uint8_t baro_oss;                              // BMP180 oversampling setting 0..3
  uint16_t bmp180_calib[SD_LOG_BMP180_CALIB_WORDS];  // as read (AC4..AC6 unsigned, rest signed)
  uint32_t run_id;                                   // parse only: the run's identity (sd_log_header_seal)
  uint32_t boot_count;                               // parse only: EEPROM boot counter at the run's start
  const sd_fusion_settings_t *settings;              // packed into the 96-byte blob (sd_fusion_settings_pack)
};

// Block header fields of a data block (parsed view).
struct sd_log_block_header_t {
  uint32_t seq;                 // data-block sequence number, 0 for the first data block
  uint32_t first_sample_index;  // sample index of record 0 (counts every MPU sample, lost ones too)
  uint32_t mcu_time_us;         // micros() when record 0 was sampled (wraps at 2^32)
  uint8_t record_count;         // 0..10 valid records
  uint8_t block_type;           // sd_log_block_type_t
  uint16_t status;              // SD_BLK_* (bits 0..6) | overflows mod 256 << 8
  uint32_t lost_samples;        // cumulative since start of the run
  uint8_t fifo_overflows;       // cumulative since start of the run, modulo 256
  uint32_t run_id;              // the header's run_id
};

enum sd_log_status_t {
  SD_LOG_OK = 0,
  SD_LOG_ERR_NULL = -1,
  SD_LOG_ERR_MAGIC = -2,  // not a block of this kind
  SD_LOG_ERR_CRC = -3,
  SD_LOG_ERR_VERSION = -4,   // unknown major version
  SD_LOG_ERR_FIELD = -5,     // a field out of range (record count, block type, sizes)
  SD_LOG_ERR_SETTINGS = -6,  // settings blob rejected by sd_fusion_settings_unpack
};

// Header block, run_id and boot_count 0 (sd_log_header_seal writes them). Returns SD_LOG_OK
// or SD_LOG_ERR_NULL.
int sd_log_build_header(uint8_t block[SD_LOG_BLOCK_SIZE], const sd_log_header_info_t *info);
// Validates and decodes a header block; `settings` may be null. info->settings is set to
// `settings`. Returns SD_LOG_OK or a negative sd_log_status_t.
int sd_log_parse_header(const uint8_t block[SD_LOG_BLOCK_SIZE], sd_log_header_info_t *info,
                        sd_fusion_settings_t *settings);

// Data blocks, built in place.
void sd_log_block_begin(uint8_t block[SD_LOG_BLOCK_SIZE], uint32_t seq, uint32_t first_sample_index,
                        uint32_t mcu_time_us, uint32_t run_id);
// Appends one record; returns the new record count, or 0 if the block was already full.
uint8_t sd_log_block_append(uint8_t block[SD_LOG_BLOCK_SIZE], const sd_log_record_t *rec);
static inline uint8_t sd_log_block_count(const uint8_t block[SD_LOG_BLOCK_SIZE]) { return block[16]; }
static inline bool sd_log_block_full(const uint8_t block[SD_LOG_BLOCK_SIZE]) {
  return block[16] >= SD_LOG_RECORDS_PER_BLOCK;
}
// Writes type, status (SD_BLK_* bits; fifo_overflows modulo 256 into bits 8..15) and the
// lost counter, zeroes unused record slots, writes the CRC.
void sd_log_block_finish(uint8_t block[SD_LOG_BLOCK_SIZE], uint8_t block_type, uint16_t status,
                         uint32_t lost_samples, uint16_t fifo_overflows);
// Gives a header block fresh from sd_log_build_header its identity, rewrites its CRC:
// boot_count at 200, then run_id at 196 = the CRC-32 (sd_crc) of the block's bytes
// 0..507 with run_id still 0, XOR `entropy`; 1 where that is 0 (0 = "no identity"). The
// block holds the boot counter, the
// run number and the start time (micros at the header), so two runs of one boot differ by
// their start time and runs of two boots by the counter; the entropy (sysinfo: the SRAM
// found at reset) separates boots of an erased EEPROM. Returns run_id.
uint32_t sd_log_header_seal(uint8_t block[SD_LOG_BLOCK_SIZE], uint32_t boot_count, uint32_t entropy);

// Validation / decoding (tests, tools, rig).
int sd_log_block_check(const uint8_t block[SD_LOG_BLOCK_SIZE]);  // data block: magic, CRC, fields
int sd_log_block_parse(const uint8_t block[SD_LOG_BLOCK_SIZE], sd_log_block_header_t *hdr);
// Decodes record i (0..count-1) of a data block; returns SD_LOG_OK or SD_LOG_ERR_FIELD.
int sd_log_record_unpack(const uint8_t block[SD_LOG_BLOCK_SIZE], uint8_t i, sd_log_record_t *rec);

// Flags a record gets from its body-axis data alone: the HMC5883L overflow on any axis and
// either sign (sd_mag_overflow3, the test the fusion input uses too) and MAG_FRESH. Saturation is not
// decidable on body values (the flip maps chip -32768 and -32767 both to +32767): it comes
// from sd_log_chip_to_body. `mag_kind` is sd_mag_kind_t.
uint16_t sd_log_sample_flags(const sd_raw_sample_t *raw, uint8_t mag_kind);
// GY-87 chip axes -> body axes (x forward, y right, z down): body = diag(1, -1, -1) chip,
// saturating (-(-32768) -> +32767). Returns 1 when a CHIP value was at -32768 or +32767
// (out of range), judged before the flip: every axis, both signs.
uint8_t sd_log_chip_to_body(int16_t v[3]);
// Scale factors for the header from the MPU/mag range codes (MPU-6050 register map §4.4/4.5,
// HMC5883L datasheet Table 9, QMC5883L datasheet §9.2.3). 0 for an invalid code.
#endif
