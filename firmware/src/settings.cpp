// settings: see settings.h.
#include "settings.h"
#include <avr/eeprom.h>

namespace settings {
sd_params_t params;
uint8_t load_status;
uint32_t boot_count;

void load(uint8_t *scratch) {
  eeprom_read_block(scratch, (const void *)SD_PARAMS_EEPROM_ADDR, SD_PARAMS_IMAGE_SIZE);
  load_status = (uint8_t)sd_params_load(&params, scratch);
}

bool save(uint8_t *scratch) {
  if (sd_params_save(&params, scratch) != 0) return false;
  eeprom_update_block(scratch, (void *)SD_PARAMS_EEPROM_ADDR, SD_PARAMS_IMAGE_SIZE);
  return true;
}

void count_boot() {
  boot_count = eeprom_read_dword((const uint32_t *)SD_EEPROM_BOOT_COUNT_ADDR) + 1u;  // erased: 0
  eeprom_update_dword((uint32_t *)SD_EEPROM_BOOT_COUNT_ADDR, boot_count);
}
}  // namespace settings
