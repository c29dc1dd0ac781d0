// qf_off: the default (serial) and SD images are built WITHOUT the quaternion filter
// (issue 7): its fixed-point code (6 KB) fits only in the qf image (`make firmware-qf`,
// serial backend only; docs/budgets.md).
// firmware.mk links with -Wl,--wrap for sd_qf_init / sd_qf_update and the three settings
// functions, so the core's calls land here and the filter's code is dropped by
// --gc-sections. The firmware also clears
// settings.qf.enabled before sd_fusion_init and before writing the log header, so the
// header's settings blob says "filter off" and the host's bit-exact replay agrees with the
// zero quaternion logged (sd_qf.h: enabled 0 -> quaternion output is zero).
#include "sd_fusion.h"

#if SD_FW_QF_OFF
// The wrapped (mangled) names: __wrap_<mangled>.
extern "C" void __wrap__Z10sd_qf_initP7sd_qf_tPK20sd_fusion_settings_t(sd_qf_t *qf, const sd_fusion_settings_t *) {
  uint8_t *p = (uint8_t *)qf;
  for (uint16_t i = 0; i < sizeof(*qf); i++) p[i] = 0;
}
extern "C" void __wrap__Z12sd_qf_updateP7sd_qf_tPK20sd_fusion_settings_tPK15sd_raw_sample_tPi(
    sd_qf_t *, const sd_fusion_settings_t *, const sd_raw_sample_t *, int16_t quat_q14[4]) {
  quat_q14[0] = quat_q14[1] = quat_q14[2] = quat_q14[3] = 0;
}

// The filter's settings too: all zero = "enabled 0" (sd_qf.h), in RAM, in the EEPROM image
// and in the header blob; the host unpacks that blob with the real sd_qf code.
static void qf_zero(void *p) {
  uint8_t *b = (uint8_t *)p;
  for (uint8_t i = 0; i < SD_QF_SETTINGS_SIZE; i++) b[i] = 0;
}
extern "C" void __wrap__Z22sd_qf_settings_defaultP16sd_qf_settings_t(sd_qf_settings_t *qs) { qf_zero(qs); }
extern "C" void __wrap__Z19sd_qf_settings_packPK16sd_qf_settings_tPh(const sd_qf_settings_t *,
                                                                     uint8_t out[SD_QF_SETTINGS_SIZE]) {
  qf_zero(out);
}
extern "C" void __wrap__Z21sd_qf_settings_unpackP16sd_qf_settings_tPKh(sd_qf_settings_t *qs, const uint8_t *) {
  qf_zero(qs);
}
#endif
