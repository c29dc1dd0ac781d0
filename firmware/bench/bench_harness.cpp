// simavr harness for the core cycle benchmark: runs bench_core.elf on a simulated
// ATmega328P (16 MHz), timestamps the GPIOR0 start/stop markers with avr->cycle and
// prints cycles per call, fixed vs float, plus a flat JSON for build/bench/results.json.
// It also runs bench_check() of bench_check.h on the host build of the core and
// compares the checksum with the one the AVR reports (bit-exact fixed point).
// usage: bench-core-sim BENCH.elf [--json OUT.json]
#include "bench_sim.h"
#include "bench_check.h"
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "bench_ids.h"

struct acc {
  uint64_t sum;
  uint32_t n;
  uint64_t max;
};
static struct acc acc[64];
static avr_cycle_count_t t0;
static int done;
static uint8_t converged;
static uint32_t avr_check;
static int in_region = -1;  // id of the open region (profiling)
static uint32_t *prof;      // cycles per flash word address, region BENCH_PROFILE_ID
static int avr_check_bytes;

static void on_cmd(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)param;
  avr->data[addr] = v;
  if (v == BENCH_CMD_START) {
    t0 = avr->cycle;
    in_region = avr->data[BENCH_REG_ID] & 63;
  } else if (v == BENCH_CMD_STOP) {
    uint8_t id = avr->data[BENCH_REG_ID] & 63;
    in_region = -1;
    uint64_t d = avr->cycle - t0;
    acc[id].sum += d;
    acc[id].n++;
    if (d > acc[id].max) acc[id].max = d;
  } else if (v == BENCH_CMD_CHECK) {
    avr_check |= (uint32_t)avr->data[BENCH_REG_DATA] << (8 * avr_check_bytes++);
  } else if (v == BENCH_CMD_CONVERGED) {
    converged = avr->data[BENCH_REG_DATA];
  } else if (v == BENCH_CMD_DONE) {
    done = 1;
  }
}

static double mean(int id, double ovh) { return acc[id].n ? (double)acc[id].sum / acc[id].n - ovh : -1.0; }

int main(int argc, char **argv) {
  const char *json = NULL;
  avr_t *avr = bench_sim_load(argc, argv, "bench", &json);
  if (!avr) return 2;
  avr_register_io_write(avr, BENCH_REG_CMD, on_cmd, NULL);
  uint64_t guard = 0;
  const char *prof_path = getenv("BENCH_PROFILE");  // optional: per-address cycle profile
  int prof_id = getenv("BENCH_PROFILE_ID") ? atoi(getenv("BENCH_PROFILE_ID")) : 13;
  if (prof_path) prof = (uint32_t *)calloc(32768, sizeof(uint32_t));
  while (!done) {
    avr_flashaddr_t pc = avr->pc;
    avr_cycle_count_t c0 = avr->cycle;
    int st = avr_run(avr);
    if (prof && in_region == prof_id && pc < 65536) prof[pc >> 1] += (uint32_t)(avr->cycle - c0);
    if (st == cpu_Done || st == cpu_Crashed) break;
    if (++guard > 2000000000ull || avr->cycle > 4000000000ull) break; /* hang guard */
  }
  if (!done) {
    fprintf(stderr, "bench: program did not finish (cycle %llu)\n", (unsigned long long)avr->cycle);
    return 1;
  }
  if (prof) {
    FILE *pf = fopen(prof_path, "w");
    for (int i = 0; pf && i < 32768; ++i)
      if (prof[i]) fprintf(pf, "%x %u\n", i * 2, prof[i]);
    if (pf) fclose(pf);
  }
  double ovh = acc[BENCH_OVERHEAD_ID].n ? (double)acc[BENCH_OVERHEAD_ID].sum / acc[BENCH_OVERHEAD_ID].n : 0;
  printf(
      "ATmega328P @16 MHz under simavr, cycles per call (mean over calls; marker overhead %.0f subtracted)\n",
      ovh);
  printf("%-26s %-44s %10s %10s %8s\n", "key", "what", "fixed", "float", "float/fx");
  FILE *js = json ? fopen(json, "w") : NULL;
  if (json && !js) {
    fprintf(stderr, "bench: cannot write %s\n", json);
    return 2;
  }
  if (js) fprintf(js, "{\n");
  int first = 1;
#define ROW(id, key, label)                                                                 \
  {                                                                                         \
    double f = mean(id, ovh), r = mean(id + BENCH_FLOAT_OFFSET, ovh);                       \
    if (f >= 0) {                                                                           \
      if (r >= 0)                                                                           \
        printf("%-26s %-44s %10.0f %10.0f %8.1f\n", key, label, f, r, r / (f > 0 ? f : 1)); \
      else                                                                                  \
        printf("%-26s %-44s %10.0f %10s %8s\n", key, label, f, "-", "-");                   \
      if (js) {                                                                             \
        fprintf(js, "%s \"%s_cycles_fixed\": %.0f", first ? "" : ",\n", key, f);            \
        first = 0;                                                                          \
        fprintf(js, ",\n \"%s_cycles_fixed_max\": %.0f", key, (double)acc[id].max - ovh);   \
        if (r >= 0) fprintf(js, ",\n \"%s_cycles_float\": %.0f", key, r);                   \
      }                                                                                     \
    }                                                                                       \
  }
  BENCH_LIST(ROW)
  static sd_fusion_t host_f;
  uint32_t host_check = bench_check(&host_f);
  int bitexact = avr_check_bytes == 4 && avr_check == host_check;
  printf("KF gain stationary before the steady-state rows: %s\n", converged ? "yes" : "NO");
  printf(
      "fixed-point outputs bit-exact AVR vs host (%d fusion steps + primitives): %s "
      "(avr %08lx host %08lx)\n",
      BENCH_CHECK_STEPS, bitexact ? "yes" : "NO", (unsigned long)avr_check, (unsigned long)host_check);
  printf("total simulated cycles: %llu\n", (unsigned long long)avr->cycle);
  if (js) {
    fprintf(js, ",\n \"core_bench_kf_converged\": %d", converged ? 1 : 0);
    fprintf(js, ",\n \"core_avr_host_bitexact\": %d\n}\n", bitexact);
    fclose(js);
  }
  return bitexact ? 0 : 3;
}
