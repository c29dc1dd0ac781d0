# firmware/bench/bench.mk: AVR cycle benchmark of the portable core (make bench-core).
# Included by the top-level Makefile (ROOT, BUILD, PY available); AVR options: firmware/avr.mk.
include $(dir $(lastword $(MAKEFILE_LIST)))../avr.mk
BENCH_DIR      := $(BUILD)/bench
BENCH_SRC_DIR  := $(ROOT)/firmware/bench
CORE_DIR       := $(ROOT)/firmware/lib/strapdown
# the modules the fusion step uses (explicit: the bench does not depend on other parts);
# the fusion is built without the quaternion filter (SD_FUSION_QF=0, as in the serial and
# SD images; make bench-qf measures the filter): of sd_qf only the settings functions of
# the fusion settings blob are used (the filter code is not linked on the AVR).
BENCH_CORE_SRCS := $(addprefix $(CORE_DIR)/,sd_fixed.cpp sd_calib.cpp sd_movmean.cpp \
                   sd_attitude.cpp sd_cf.cpp sd_kf.cpp sd_quat.cpp sd_fusion.cpp sd_qf.cpp sd_qf_kit.cpp)
BENCH_DEFS     := -DSD_FUSION_QF=0
BENCH_ELF      := $(BENCH_DIR)/bench_core.elf
BENCH_SIM      := $(BENCH_DIR)/bench-core-sim
BENCH_JSON     := $(BENCH_DIR)/core-cycles.json
BENCH_AVR_FLAGS := $(AVR_PLAIN_CXXFLAGS) $(BENCH_DEFS)

.PHONY: bench-core bench-core-build
bench-core-build: $(BENCH_ELF) $(BENCH_SIM)

$(BENCH_ELF): $(BENCH_SRC_DIR)/bench_core.cpp $(BENCH_SRC_DIR)/bench_ids.h $(BENCH_SRC_DIR)/bench_check.h $(BENCH_CORE_SRCS) $(wildcard $(CORE_DIR)/*.h)
	@mkdir -p $(BENCH_DIR)
	$(AVR_CXX) $(BENCH_AVR_FLAGS) -I$(CORE_DIR) -I$(BENCH_SRC_DIR) -Wl,--gc-sections -o $@ \
	  $(BENCH_SRC_DIR)/bench_core.cpp $(BENCH_CORE_SRCS) -lm
	@$(AVR_SIZE) $@ | tail -1 | awk '{printf "bench_core.elf: flash %d bytes, static RAM %d bytes\n", $$1+$$2, $$2+$$3}'

# the harness links the HOST build of the same core sources (bit-exactness check)
$(BENCH_SIM): $(BENCH_SRC_DIR)/bench_harness.cpp $(BENCH_SRC_DIR)/bench_sim.h $(BENCH_SRC_DIR)/bench_ids.h $(BENCH_SRC_DIR)/bench_check.h $(BENCH_CORE_SRCS) $(wildcard $(CORE_DIR)/*.h)
	@mkdir -p $(BENCH_DIR)
	$(CXX) -O2 -std=gnu++11 -Wall $(BENCH_DEFS) -I$(BENCH_SRC_DIR) -I$(CORE_DIR) -o $@ $(BENCH_SRC_DIR)/bench_harness.cpp \
	  $(BENCH_CORE_SRCS) $$(pkg-config --cflags --libs simavr 2>/dev/null || echo -lsimavr) -lelf

bench-core: $(BENCH_ELF) $(BENCH_SIM)
	$(BENCH_SIM) $(BENCH_ELF) --json $(BENCH_JSON)
	@fx=$$((16#$$($(AVR_NM) -S -C $(BENCH_ELF) | awk '$$4=="fx"{print $$2}'))); \
	 fr=$$((16#$$($(AVR_NM) -S -C $(BENCH_ELF) | awk '$$4=="fr"{print $$2}'))); \
	 echo "sd_fusion_t on AVR: $$fx bytes, sd_fusion_ref_t: $$fr bytes"; \
	 $(PY) -m strapdown.benchresults $(BUILD)/bench/results.json --from $(BENCH_JSON); \
	 $(PY) -m strapdown.benchresults $(BUILD)/bench/results.json fusion_state_bytes_avr=$$fx fusion_ref_state_bytes_avr=$$fr
