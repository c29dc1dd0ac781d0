# Virtual rig (rig/): simavr ATmega328P + simulated GY-87 + SD card, its probe firmware,
# and (when SdFat is present) an SdFat check firmware. Included by the top-level Makefile
# (ROOT, BUILD, PY available). Target `rig` builds everything the rig tests need.
# AVR options of the probe and SdFat check firmware: firmware/avr.mk.
include $(dir $(lastword $(MAKEFILE_LIST)))../firmware/avr.mk
RIG_BUILD   := $(BUILD)/rig
RIG_BIN     := $(RIG_BUILD)/strapdown-rig
RIG_SRCS    := $(wildcard $(ROOT)/rig/*.c)
RIG_HDRS    := $(wildcard $(ROOT)/rig/*.h)
RIG_CFLAGS  := -std=c11 -O2 -g -Wall -Wextra -Wno-unused-parameter -D_GNU_SOURCE -I/usr/include/simavr
RIG_LIBS    := -lsimavr -lelf -lm
PROBE_ELF   := $(RIG_BUILD)/probe.elf
PROBE_SRCS  := $(wildcard $(ROOT)/rig/probe/*.c)
PROBE_CFLAGS := $(AVR_MCU) -Os $(AVR_C_STD) $(AVR_WARN)
PROBE_WDT_ELF := $(RIG_BUILD)/probe_wdt.elf

# SdFat check firmware (optional: SdFat comes from PlatformIO, see DEVELOPERS.md)
RIG_SDFAT_DIR := $(AVR_SDFAT_ROOT)
RIG_ARDUINO   := $(AVR_ARDUINO)
RIG_SDFAT_ELF := $(RIG_BUILD)/sdfat_check.elf
RIG_SDFAT_OBJ := $(RIG_BUILD)/sdfat-obj
ifneq ($(wildcard $(RIG_SDFAT_DIR)/src/SdFat.h),)
RIG_SDFAT_TARGET := $(RIG_SDFAT_ELF)
endif
# WString.cpp needs DECIMAL_DIG, missing from avr-gcc 5.4's <float.h> in C++; unused here.
RIG_SDFAT_SRCS := $(ROOT)/rig/fatcheck/sdfat_check.cpp \
  $(wildcard $(RIG_ARDUINO)/cores/arduino/*.c) \
  $(filter-out %/WString.cpp,$(wildcard $(RIG_ARDUINO)/cores/arduino/*.cpp)) \
  $(RIG_ARDUINO)/libraries/SPI/src/SPI.cpp \
  $(shell find $(RIG_SDFAT_DIR)/src -name '*.cpp' 2>/dev/null)
RIG_SDFAT_OBJS := $(patsubst %,$(RIG_SDFAT_OBJ)%.o,$(RIG_SDFAT_SRCS))
# SdFat's default configuration here (the rig's card model is checked against stock SdFat)
RIG_SDFAT_FLAGS := $(AVR_MCU) $(AVR_ARDUINO_DEFS) $(AVR_PLAIN_OPT) $(AVR_ARDUINO_INC) -I$(AVR_SDFAT_DIR)

.PHONY: rig rig-probe
rig: $(RIG_BIN) $(PROBE_ELF) $(PROBE_WDT_ELF) $(RIG_SDFAT_TARGET)
rig-probe: $(PROBE_ELF) $(PROBE_WDT_ELF)

$(RIG_BIN): $(RIG_SRCS) $(RIG_HDRS) $(ROOT)/rig/rig.mk
	@mkdir -p $(RIG_BUILD)
	cc $(RIG_CFLAGS) -o $@ $(RIG_SRCS) $(RIG_LIBS)

$(PROBE_ELF): $(PROBE_SRCS) $(ROOT)/rig/rig.mk
	@mkdir -p $(RIG_BUILD)
	$(AVR_CC) $(PROBE_CFLAGS) -o $@ $(PROBE_SRCS)
	@$(AVR_SIZE) $@ | tail -1

$(PROBE_WDT_ELF): $(ROOT)/rig/probe/wdt/probe_wdt.c $(ROOT)/rig/rig.mk
	@mkdir -p $(RIG_BUILD)
	$(AVR_CC) $(PROBE_CFLAGS) -o $@ $<

$(RIG_SDFAT_OBJ)/%.c.o: /%.c
	@mkdir -p $(dir $@)
	@$(AVR_CC) $(RIG_SDFAT_FLAGS) $(AVR_C_STD) -c $< -o $@

$(RIG_SDFAT_OBJ)/%.cpp.o: /%.cpp
	@mkdir -p $(dir $@)
	@$(AVR_CXX) $(RIG_SDFAT_FLAGS) $(AVR_CXX_STD) -c $< -o $@

$(RIG_SDFAT_ELF): $(RIG_SDFAT_OBJS)
	$(AVR_CC) $(AVR_PLAIN_LDFLAGS) -o $@ $^
	@$(AVR_SIZE) $@ | tail -1

# Rig speed benchmark (simulated s per wall / CPU s) -> build/bench/results.json
.PHONY: bench-rig
bench-rig: rig
	$(PY) $(ROOT)/rig/bench_rig.py $(BUILD)/bench/results.json
