/* Benchmark ids shared by the AVR bench program and the simavr harness.
 * X(id, key, label): key is the results.json stem (suffix _fixed / _float added). */
#ifndef BENCH_IDS_H
#define BENCH_IDS_H
#define BENCH_LIST(X)                                                 \
  X(1, "mul_q30", "multiply Q30 (fixed) / float *")                   \
  X(2, "div_q30", "divide Q30 / float /")                             \
  X(3, "recip", "reciprocal Q15 / float 1/x")                         \
  X(4, "isqrt", "sqrt uint32 / sqrtf")                                \
  X(5, "sincos", "sin+cos bam16 / sinf+cosf")                         \
  X(6, "atan2", "atan2 -> bam32 / atan2f")                            \
  X(7, "movmean", "moving mean push, 3 axes")                         \
  X(8, "accel_tilt", "accel roll+pitch (eqs. 4-5)")                   \
  X(9, "tilt_heading", "tilt-compensated heading (eqs. 7-9)")         \
  X(10, "cf_3axes", "complementary filter, 3 axes (eqs. 19-21)")      \
  X(11, "kf_3axes", "Kalman filter, 3 axes, steady-state gain")       \
  X(12, "kf_cov", "Kalman covariance+gain step (transient only)")     \
  X(13, "fusion_step", "whole fusion step, mag fresh (steady state)") \
  X(14, "fusion_step_nomag_fresh", "fusion step, mag not fresh")      \
  X(15, "fusion_step_transient", "fusion step, KF covariance still running")
#define BENCH_FLOAT_OFFSET 32 /* float twin of id k is k + 32 */
#define BENCH_OVERHEAD_ID  63 /* empty start/stop pair */
/* marker registers (ATmega328P data-space addresses): GPIOR1 = id, GPIOR0 = command */
#define BENCH_REG_CMD       0x3E /* GPIOR0 */
#define BENCH_REG_ID        0x4A /* GPIOR1 */
#define BENCH_CMD_START     1
#define BENCH_CMD_STOP      2
#define BENCH_CMD_CHECK     3 /* GPIOR2 holds the next checksum byte (LSB first) */
#define BENCH_CMD_CONVERGED 4 /* GPIOR2 holds kf_cov.converged */
#define BENCH_CMD_DONE      0xFF
#define BENCH_REG_DATA      0x4B /* GPIOR2 */
#endif
