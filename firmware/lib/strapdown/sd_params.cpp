// sd_params: EEPROM image of the settings (layout in docs/commands.md, "EEPROM image").
#include "sd_params.h"
#include <stddef.h>
#include <string.h>
#include "sd_crc.h"
#include "sd_log.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "sd_params copies little-endian fields as they lie in memory"
#endif

namespace {
// Image offsets (docs/commands.md "EEPROM image"); the header (bytes 0..7) is two u32 words.
enum { P_MAGIC = 0, P_VERSION = 4, P_BLOB = 8, P_FW = 104, P_BAUD = 112, P_CRC = 124 };
const uint32_t k_magic = 0x4D504453UL;  // "SDPM" little-endian
const uint32_t k_version_size = (uint32_t)SD_PARAMS_VERSION | (uint32_t)SD_PARAMS_IMAGE_SIZE << 16;
const uint32_t k_version_size_mask = 0xFFFF00FFUL;  // byte 5 is reserved (not checked on load)
// version 1: the same layout with bytes 110..111 reserved (written 0 = max_duration_s off)
const uint32_t k_version1_size = 1u | (uint32_t)SD_PARAMS_IMAGE_SIZE << 16;
static_assert(SD_PARAMS_MAGIC[0] == 'S' && SD_PARAMS_MAGIC[1] == 'D' && SD_PARAMS_MAGIC[2] == 'P' &&
                  SD_PARAMS_MAGIC[3] == 'M',
              "k_magic");
// bytes 104..115 of the image are sd_fw_settings_t as it lies in RAM (no padding)
static_assert(offsetof(sd_fw_settings_t, stream) == 1 && offsetof(sd_fw_settings_t, autostart_s) == 2 &&
                  offsetof(sd_fw_settings_t, sd_cs_pin) == 4 && offsetof(sd_fw_settings_t, dlpf_cfg) == 5 &&
                  offsetof(sd_fw_settings_t, max_duration_s) == 6 &&
                  offsetof(sd_fw_settings_t, serial_baud) == P_BAUD - P_FW && sizeof(sd_fw_settings_t) == 12,
              "image bytes 104..115");
uint32_t get32(const uint8_t *p) {
  uint32_t v;
  memcpy(&v, p, 4);
  return v;
}

void fw_default(sd_fw_settings_t *fw) {
  fw->backend = SD_BACKEND_SD;  // stream, max_duration_s: 0 (sd_params_default clears all)
  fw->autostart_s = 5;
  fw->sd_cs_pin = 10;
  fw->dlpf_cfg = 2;            // MPU-6050 register map §4.3: 94 Hz accel / 98 Hz gyro
  fw->serial_baud = 500000UL;  // 250 Hz x 512/10 B = 12.8 kB/s needs > 128 kbaud
}

// Presets: the defaults' filter settings; what belongs to the board and the site
// (mag kind, flags, declination, calibration: declination_bam16 .. mag_soft_iron_q14) stays.
void filter_preset(sd_fusion_settings_t *s, bool recommended) {
  sd_fusion_settings_t d;
  sd_fusion_settings_default(&d);
  d.mag_kind = s->mag_kind;
  d.flags = s->flags;
  const size_t from = offsetof(sd_fusion_settings_t, declination_bam16);
  const size_t to = offsetof(sd_fusion_settings_t, mag_soft_iron_q14) + sizeof(s->mag_soft_iron_q14);
  static_assert(to - from == sizeof(s->declination_bam16) + sizeof(s->gyro_bias_lsb) +
                                 sizeof(s->accel_offset_lsb) + sizeof(s->mag_hard_iron_lsb) +
                                 sizeof(s->mag_soft_iron_q14),
                "the kept fields are one block (a field added between them would be kept too)");
  memcpy((uint8_t *)&d + from, (const uint8_t *)s + from, to - from);
  // Recommended for the riser case (small tilts under heave and sway; docs/tuning.md, the
  // firmware's CF/KF replayed over the riser family): a 2 s accelerometer time constant,
  // CF alpha 0.998 (eq. 2; 2.0 deg mean vs 15.8) and KF R 1 deg^2, Q_angle 0.0003 dt (4.6 vs 11.0).
  if (recommended) {
    d.cf_alpha_q16 = 65405u;  // round(0.998 * 65536)
    d.kf_r_udeg2 = 1000000ul;
    d.kf_q_angle_udeg2_per_s = 300ul;
  }
  *s = d;
}
}  // namespace

bool sd_params_rate_ok(uint16_t rate_hz) {
  // MPU-6050 register map §4.2: rate = 1 kHz / (1 + SMPLRT_DIV) with the DLPF on.
  return rate_hz >= 50 && rate_hz <= 1000 && 1000u % rate_hz == 0;
}

bool sd_params_cs_pin_ok(uint8_t pin) {
  // D8, D9, D10 or A0..A3 (14..17): the rest are UART, INT, marker, LED, SPI or I2C pins.
  return pin == 8 || pin == 9 || pin == 10 || (pin >= 14 && pin <= 17);
}

bool sd_params_baud_ok(uint32_t b) {
  return b == 115200UL || b == 230400UL || b == 250000UL || b == 500000UL || b == 1000000UL;
}

int sd_params_validate_fw(const sd_fw_settings_t *fw) {
  if (!fw) return SD_PARAMS_INVALID;
  if (fw->backend < SD_BACKEND_SD || fw->backend > SD_BACKEND_BOTH) return SD_PARAMS_INVALID;
  if (fw->stream > 1 || fw->autostart_s > 3600) return SD_PARAMS_INVALID;
  if (!sd_params_cs_pin_ok(fw->sd_cs_pin)) return SD_PARAMS_INVALID;
  if (fw->dlpf_cfg < 1 || fw->dlpf_cfg > 6) return SD_PARAMS_INVALID;
  if (!sd_params_baud_ok(fw->serial_baud)) return SD_PARAMS_INVALID;
  return SD_PARAMS_OK;
}

int sd_params_validate_fusion(const sd_fusion_settings_t *s) {
  // sd_fusion_settings_check (the core's limits) covers the ranges, mag kind and gain of a
  // present magnetometer, taps 1..16, flags and R > 0 (R = 0: Kalman gain 1, no filtering),
  // Q; left here: the rate must divide the MPU's 1 kHz, and the gain when no mag is known.
  if (!s || sd_fusion_settings_check(s) != 0) return SD_PARAMS_INVALID;
  if (!sd_params_rate_ok(s->sample_rate_hz) || s->mag_gain > 7) return SD_PARAMS_INVALID;
  return SD_PARAMS_OK;
}

int sd_params_validate(const sd_params_t *p) {
  if (!p) return SD_PARAMS_INVALID;
  if (sd_params_validate_fusion(&p->fusion) != SD_PARAMS_OK) return SD_PARAMS_INVALID;
  return sd_params_validate_fw(&p->fw);
}

void sd_params_default(sd_params_t *p) {
  memset(p, 0, sizeof(*p));
  sd_fusion_settings_default(&p->fusion);
  fw_default(&p->fw);
}

void sd_params_preset_paper(sd_params_t *p) { filter_preset(&p->fusion, false); }
void sd_params_preset_recommended(sd_params_t *p) { filter_preset(&p->fusion, true); }

int sd_params_load(sd_params_t *p, const uint8_t *img) {
  sd_params_default(p);
  if (!img) return SD_PARAMS_BLANK;
  uint8_t all = 0xFF;
  for (uint8_t i = 0; i < SD_PARAMS_IMAGE_SIZE; ++i) all &= img[i];
  if (all == 0xFF) return SD_PARAMS_BLANK;
  if (get32(img + P_MAGIC) != k_magic) return SD_PARAMS_BAD_MAGIC;
  const uint32_t vs = get32(img + P_VERSION) & k_version_size_mask;
  if (vs != k_version_size && vs != k_version1_size) return SD_PARAMS_BAD_VERSION;
  if (get32(img + P_CRC) != sd_crc32(img, P_CRC)) return SD_PARAMS_BAD_CRC;
  // unpack leaves the defaults on error; any invalid value: defaults again
  if (sd_fusion_settings_unpack(&p->fusion, img + P_BLOB) == 0) {
    memcpy(&p->fw, img + P_FW, sizeof(p->fw));
    if (sd_params_validate(p) == SD_PARAMS_OK) return SD_PARAMS_OK;
  }
  sd_params_default(p);
  return SD_PARAMS_INVALID;
}

int sd_params_save(const sd_params_t *p, uint8_t *img) {
  if (!img || sd_params_validate(p) != SD_PARAMS_OK) return SD_PARAMS_INVALID;
  memset(img, 0, SD_PARAMS_IMAGE_SIZE);
  memcpy(img + P_MAGIC, &k_magic, 4);
  memcpy(img + P_VERSION, &k_version_size, 4);
  sd_fusion_settings_pack(&p->fusion, img + P_BLOB);
  memcpy(img + P_FW, &p->fw, sizeof(p->fw));
  const uint32_t crc = sd_crc32(img, P_CRC);
  memcpy(img + P_CRC, &crc, 4);
  return SD_PARAMS_OK;
}
