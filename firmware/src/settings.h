// settings: the parameters in RAM (sd_params_t, edited by the console's commands), their
// EEPROM image and the boot counter stored beside it.
// May call: the core (sd_params) and avr-libc's EEPROM routines; nothing else in the glue.
#ifndef SD_SETTINGS_H
#define SD_SETTINGS_H
#include <stdint.h>
#include "sd_params.h"

// EEPROM: parameter image at SD_PARAMS_EEPROM_ADDR (sd_params), boot counter at the end.
#define SD_EEPROM_BOOT_COUNT_ADDR 1020

namespace settings {
extern sd_params_t params;   // the parameters every module reads; the console edits them
extern uint8_t load_status;  // sd_params_status_t of the boot-time load
extern uint32_t boot_count;  // boots since the EEPROM was erased (fallback run number)
// The EEPROM image is staged in `scratch` (SD_PARAMS_IMAGE_SIZE bytes: the idle block buffer).
void load(uint8_t *scratch);
bool save(uint8_t *scratch);  // false: the parameters are invalid (nothing written)
void count_boot();
}
#endif
