/* bench_sim.h: the simavr set-up shared by the cycle-benchmark harnesses
 * (bench_harness.cpp for the core, qf/qf_harness.c for the quaternion filter).
 * Parses `BENCH.elf [--json OUT.json]`, loads the ELF on an ATmega328P at 16 MHz and
 * returns the core, or prints a one-line error (prefixed with `tag`) and returns NULL. */
#ifndef BENCH_SIM_H
#define BENCH_SIM_H
#ifdef __cplusplus
extern "C" {
#endif
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>
#ifdef __cplusplus
}
#endif
#include <stdio.h>
#include <string.h>

static avr_t *bench_sim_load(int argc, char **argv, const char *tag, const char **json) {
  const char *elf = NULL;
  *json = NULL;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--json") && i + 1 < argc)
      *json = argv[++i];
    else
      elf = argv[i];
  }
  if (!elf) {
    fprintf(stderr, "usage: %s BENCH.elf [--json OUT.json]\n", argv[0]);
    return NULL;
  }
  static elf_firmware_t fw;
  memset(&fw, 0, sizeof(fw));
  if (elf_read_firmware(elf, &fw)) {
    fprintf(stderr, "%s: cannot read %s\n", tag, elf);
    return NULL;
  }
  avr_t *avr = avr_make_mcu_by_name("atmega328p");
  if (!avr) {
    fprintf(stderr, "%s: no atmega328p core in simavr\n", tag);
    return NULL;
  }
  avr_init(avr);
  avr->frequency = 16000000;
  avr->log = 0;
  avr_load_firmware(avr, &fw);
  return avr;
}
#endif
