// sd_params: the EEPROM parameter image (magic, version, fusion settings blob, firmware
// settings, CRC-32). Pure functions over a byte image; the firmware does the EEPROM I/O
// (write with EEPROM.update so unchanged bytes are not rewritten). Layout: docs/commands.md.
#ifndef SD_PARAMS_H
#define SD_PARAMS_H
#include <stdint.h>
#include "sd_fusion.h"

#define SD_PARAMS_IMAGE_SIZE  128  // bytes at EEPROM address SD_PARAMS_EEPROM_ADDR
#define SD_PARAMS_EEPROM_ADDR 0
#define SD_PARAMS_VERSION     2  // 2: max_duration_s (version 1 images load: it was reserved 0)
#define SD_PARAMS_MAGIC       "SDPM"

// Firmware (non-fusion) settings.
struct sd_fw_settings_t {
  uint8_t backend;          // SD_BACKEND_SD / _SERIAL / _BOTH (sd_log.h)
  uint8_t stream;           // 1: also print a text status line every second ('#' line, between blocks)
  uint16_t autostart_s;     // start logging this many s after power-up; 0 = wait for `start`
  uint8_t sd_cs_pin;        // SD chip select: 8, 9, 10 (default), 14..17 (A0..A3)
  uint8_t dlpf_cfg;         // MPU-6050 DLPF_CFG 1..6 (2 = 94/98 Hz accel/gyro bandwidth)
  uint16_t max_duration_s;  // a run ends by itself after this many s of samples; 0 = no limit
  uint32_t serial_baud;     // 115200, 230400, 250000, 500000 (default), 1000000
};

struct sd_params_t {
  sd_fusion_settings_t fusion;  // packed into the blob with sd_fusion_settings_pack
  sd_fw_settings_t fw;
};

enum sd_params_status_t {
  SD_PARAMS_OK = 0,
  SD_PARAMS_BLANK = 1,        // all bytes 0xFF (erased EEPROM)
  SD_PARAMS_BAD_MAGIC = 2,    // something else lives there
  SD_PARAMS_BAD_VERSION = 3,  // image of another parameter version
  SD_PARAMS_BAD_CRC = 4,      // torn write or corrupted cells
  SD_PARAMS_INVALID = 5,      // CRC fine but a value out of range
};

void sd_params_default(sd_params_t *p);  // paper fusion settings + default firmware settings
// Loads an image. On anything but SD_PARAMS_OK, *p gets the defaults. Returns the status.
int sd_params_load(sd_params_t *p, const uint8_t image[SD_PARAMS_IMAGE_SIZE]);
// Writes the image (magic, version, blob, firmware settings, CRC). Returns 0, or
// SD_PARAMS_INVALID (image untouched) if *p does not validate.
int sd_params_save(const sd_params_t *p, uint8_t image[SD_PARAMS_IMAGE_SIZE]);
// 0 if every value is in range, else SD_PARAMS_INVALID.
int sd_params_validate(const sd_params_t *p);
int sd_params_validate_fw(const sd_fw_settings_t *fw);
int sd_params_validate_fusion(const sd_fusion_settings_t *s);
// Presets change the filter parameters, rate and ranges; calibration and firmware settings stay.
void sd_params_preset_paper(sd_params_t *p);  // paper §3-4: alpha 0.95, R 0.03, Q 0.001*dt, 10 taps
// riser case (docs/tuning.md): alpha 0.998, R 1, Q 0.0003*dt
void sd_params_preset_recommended(sd_params_t *p);

bool sd_params_rate_ok(uint16_t rate_hz);  // divides the MPU's 1 kHz gyro output rate, 50..1000 Hz
bool sd_params_cs_pin_ok(uint8_t pin);
bool sd_params_baud_ok(uint32_t baud);
#endif
