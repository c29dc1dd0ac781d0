# firmware/bench/qf/qf.mk: AVR cycle benchmark of the quaternion filter (make bench-qf).
# Meant to be included by the top Makefile (ROOT, BUILD, PY): -include firmware/bench/qf/qf.mk
# AVR options: firmware/avr.mk.
include $(dir $(lastword $(MAKEFILE_LIST)))../../avr.mk
QF_BENCH_DIR  := $(BUILD)/bench/qf
QF_BENCH_SRC  := $(ROOT)/firmware/bench/qf
QF_CORE_DIR   := $(ROOT)/firmware/lib/strapdown
QF_BENCH_ELF  := $(QF_BENCH_DIR)/bench_qf.elf
QF_BENCH_SIM  := $(QF_BENCH_DIR)/qf-bench-sim
QF_BENCH_JSON := $(QF_BENCH_DIR)/qf-cycles.json
QF_BENCH_FLAGS := $(AVR_PLAIN_CXXFLAGS)
# the filter, its reference and its arithmetic kit (nothing else of the core)
QF_BENCH_CORE := $(addprefix $(QF_CORE_DIR)/,sd_qf.cpp sd_qf_ref.cpp sd_qf_kit.cpp sd_fixed.cpp)

# Flash of the fixed-point part as linked in the UNO image, with the firmware's flags
# (FW_CXXFLAGS from firmware/firmware.mk, included before this file by the top Makefile;
# standalone: make -f firmware/firmware.mk -f firmware/bench/qf/qf.mk ...).
QF_SIZE_JSON  := $(QF_BENCH_DIR)/qf-size.json
QF_PY         := $(if $(PY),$(PY),python3)

.PHONY: bench-qf bench-firmware-qf
$(QF_BENCH_ELF): $(QF_BENCH_SRC)/bench_qf.cpp $(QF_BENCH_CORE) $(wildcard $(QF_CORE_DIR)/*.h)
	@mkdir -p $(QF_BENCH_DIR)
	$(AVR_CXX) $(QF_BENCH_FLAGS) -I$(QF_CORE_DIR) -Wl,--gc-sections -o $@ \
	  $(QF_BENCH_SRC)/bench_qf.cpp $(QF_BENCH_CORE) -lm

$(QF_BENCH_SIM): $(QF_BENCH_SRC)/qf_harness.c $(ROOT)/firmware/bench/bench_sim.h
	@mkdir -p $(QF_BENCH_DIR)
	$(CC) -O2 -Wall -o $@ $< $$(pkg-config --cflags --libs simavr 2>/dev/null || echo -lsimavr) -lelf

$(QF_SIZE_JSON): $(QF_BENCH_SRC)/qf_size.py $(QF_BENCH_CORE) $(wildcard $(QF_CORE_DIR)/*.h)
	@test -n "$(FW_CXXFLAGS)" || { echo "qf.mk: FW_CXXFLAGS unset: include firmware/firmware.mk first"; exit 1; }
	@mkdir -p $(QF_BENCH_DIR)
	$(QF_PY) $(QF_BENCH_SRC)/qf_size.py --flags "$(FW_CXXFLAGS) $(FW_WARN) $(AVR_CORE_WERROR) $(FW_SERIAL_DEFS)" \
	  --core $(QF_CORE_DIR) --out $(QF_BENCH_DIR)/size --json $@ --cxx $(AVR_CXX)

bench-qf: $(QF_BENCH_ELF) $(QF_BENCH_SIM) $(QF_SIZE_JSON) bench-firmware-qf
	$(QF_BENCH_SIM) $(QF_BENCH_ELF) --json $(QF_BENCH_JSON)
	@st=$$($(AVR_NM) -S -C $(QF_BENCH_ELF) | awk '$$4=="qfx"{print ("0x"$$2)+0}'); \
	 echo "sd_qf_t on AVR: $$st bytes"; \
	 $(PY) -m strapdown.benchresults $(BUILD)/bench/results.json --from $(QF_BENCH_JSON); \
	 $(PY) -m strapdown.benchresults $(BUILD)/bench/results.json quat_state_bytes_avr=$$st; \
	 $(PY) -m strapdown.benchresults $(BUILD)/bench/results.json --from $(QF_SIZE_JSON)

# The qf image ON BOARD (make firmware-qf, firmware.mk) on the virtual rig: CPU load, cycles per
# stage, stack, flash, lossless rates, with firmware/src/tools/bench_firmware.py; keys qf_*
# (qf_cpu_load_250hz, qf_fw_cycles_per_sample_fusion, qf_stack_free_min_bytes, qf_flash_bytes, ...).
# Part of `make bench` through bench-qf. docs/quaternion-filter.md "On the UNO (virtual rig)".
# The size check failing (flash over) does not stop the bench: the ELF is written before it.
bench-firmware-qf: rig
	-@$(MAKE) --no-print-directory firmware-qf
	$(QF_PY) $(ROOT)/firmware/src/tools/bench_firmware.py --root $(ROOT) --results $(BUILD)/bench/results.json \
	  --elf $(BUILD)/firmware-qf/strapdown.elf --prefix qf_
