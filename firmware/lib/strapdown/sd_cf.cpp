// sd_cf: see sd_cf.h (paper eqs. 19-21).
#include "sd_cf.h"
#include "sd_fixed.h"

int32_t sd_cf_step_bam32(int32_t angle, int32_t delta, int32_t meas, uint16_t gain_q16) {
  int32_t pred = sd_bam32_add(angle, delta);
  int32_t innov = sd_bam32_diff(meas, pred);  // wrapped to +-180 deg
  return sd_bam32_add(pred, sd_mul_s32_u16_q16(innov, gain_q16));
}

double sd_cf_step_ref(double angle, double delta, double meas, double alpha) {
  double pred = angle + delta;
  double innov = sd_wrap_deg_ref(meas - pred);
  return sd_wrap_deg_ref(pred + (1.0 - alpha) * innov);
}
