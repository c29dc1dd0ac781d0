# Offline firmware build, included by the top Makefile. The AVR options (toolchain, MCU,
# Arduino core, SdFat, optimisation, warnings) are firmware/avr.mk's, shared with the benches
# and the rig and kept in step with platformio.ini (tests/host/test_build_config.py).
# Targets: firmware (serial backend, what CI builds), firmware-sd (SdFat + serial; needs the
# git-ignored .pio/libdeps/uno/SdFat copy), firmware-qf, bench-firmware (budgets on the rig).
include $(dir $(lastword $(MAKEFILE_LIST)))avr.mk
FW_ARDUINO   := $(AVR_ARDUINO)
FW_SRC_DIR   := $(ROOT)/firmware/src
FW_CORE_DIR  := $(ROOT)/firmware/lib/strapdown
FW_OUT       := $(BUILD)/firmware
FW_SDFAT_DIR := $(AVR_SDFAT_DIR)
# Flash: 32768 - 512 B Optiboot. RAM budget: 2048 B minus >= 256 B kept free for the stack
# goal and minus the stack the loop needs (measured, docs/budgets.md).
FW_FLASH_MAX := 32256
FW_RAM_MAX   := 1700
FW_RAM_MAX_SD := 1792

FW_CC  := $(AVR_CC)
FW_CXX := $(AVR_CXX)
# gcc-ar: the archives hold LTO objects (it passes the LTO plugin to ar)
FW_AR  := $(AVR_AR)
FW_MCU := $(AVR_MCU) $(AVR_ARDUINO_DEFS)
FW_GLUE_OPT := $(AVR_GLUE_OPT)
FW_WARN := $(AVR_WARN)
FW_INC := $(AVR_ARDUINO_INC) -I$(FW_CORE_DIR)
FW_CFLAGS   := $(FW_MCU) $(AVR_OPT) $(AVR_C_STD)
FW_CXXFLAGS := $(FW_MCU) $(AVR_OPT) $(AVR_CXX_STD)
FW_LDFLAGS  = $(AVR_LDFLAGS)

# Arduino core (+ SPI for SD) as an archive: only the objects referenced are linked
# (the firmware has its own UART driver, so HardwareSerial is never pulled in). WString.cpp
# needs DECIMAL_DIG, which avr-gcc 5.4's <float.h> lacks in C++; String is not used.
FW_ARD_C   := $(wildcard $(FW_ARDUINO)/cores/arduino/*.c)
FW_ARD_CXX := $(filter-out %/WString.cpp,$(wildcard $(FW_ARDUINO)/cores/arduino/*.cpp)) \
              $(FW_ARDUINO)/libraries/SPI/src/SPI.cpp
FW_ARD_S   := $(wildcard $(FW_ARDUINO)/cores/arduino/*.S)
FW_ARD_OBJ := $(patsubst $(FW_ARDUINO)/%,$(FW_OUT)/arduino/%.o,$(FW_ARD_C) $(FW_ARD_CXX) $(FW_ARD_S))

FW_APP_SRC := $(wildcard $(FW_SRC_DIR)/*.cpp) $(wildcard $(FW_CORE_DIR)/*.cpp)
FW_HDRS    := $(wildcard $(FW_SRC_DIR)/*.h) $(wildcard $(FW_CORE_DIR)/*.h)

.PHONY: firmware firmware-sd firmware-qf bench-firmware firmware-size
firmware: $(FW_OUT)/strapdown.elf $(FW_OUT)/strapdown.hex
	@$(call FW_CHECK_SIZE,$(FW_OUT)/strapdown.elf,$(FW_FLASH_MAX),$(FW_RAM_MAX))

$(FW_OUT)/arduino/%.c.o: $(FW_ARDUINO)/%.c $(FW_OUT)/flags.txt
	@mkdir -p $(dir $@)
	@$(FW_CC) $(FW_CFLAGS) -w $(FW_INC) -c $< -o $@
$(FW_OUT)/arduino/%.cpp.o: $(FW_ARDUINO)/%.cpp $(FW_OUT)/flags.txt
	@mkdir -p $(dir $@)
	@$(FW_CXX) $(FW_CXXFLAGS) -w $(FW_INC) -c $< -o $@
$(FW_OUT)/arduino/%.S.o: $(FW_ARDUINO)/%.S $(FW_OUT)/flags.txt
	@mkdir -p $(dir $@)
	@$(FW_CC) $(FW_MCU) -x assembler-with-cpp $(FW_INC) -c $< -o $@
$(FW_OUT)/libarduino.a: $(FW_ARD_OBJ)
	@rm -f $@
	@$(FW_AR) rcs $@ $^

# avr-size on every build; fails over the flash limit or the stated static-RAM budget.
# $(1) elf, $(2) flash max, $(3) static RAM max
FW_CHECK_SIZE = set -e; sz=$$($(AVR_SIZE) -A $(1)); \
  text=$$(echo "$$sz" | awk '$$1==".text"{print $$2}'); data=$$(echo "$$sz" | awk '$$1==".data"{print $$2}'); \
  bss=$$(echo "$$sz" | awk '$$1==".bss"{print $$2}'); noinit=$$(echo "$$sz" | awk '$$1==".noinit"{print $$2}'); \
  flash=$$((text + data)); ram=$$((data + bss + $${noinit:-0})); \
  echo "$(notdir $(1)): flash $$flash / $(2) B, static RAM $$ram / $(3) B (budget), stack+free $$((2048 - ram)) B"; \
  if [ $$flash -gt $(2) ]; then echo "ERROR: flash over $(2) B (32 KB minus the 512 B Optiboot; docs/budgets.md)"; exit 1; fi; \
  if [ $$ram -gt $(3) ]; then echo "ERROR: static RAM over the $(3) B budget"; exit 1; fi

# Every object depends on a stamp of the flags it was built with, so a changed flag (or
# FW_EXTRA_DEFS, FW_QF_CORE, a make variable on the command line) rebuilds instead of
# linking objects built with other options.
FW_FLAGS_SIG = $(FW_CXXFLAGS) | $(FW_GLUE_OPT) | $(FW_QF_CORE) | $(FW_CRC_DEFS) | $(FW_EXTRA_DEFS) | $(FW_SDFAT_CFG) | $(FW_LDFLAGS)
$(FW_OUT)/flags.txt: FORCE
	@mkdir -p $(dir $@)
	@echo '$(FW_FLAGS_SIG)' | cmp -s - $@ || echo '$(FW_FLAGS_SIG)' > $@
.PHONY: FORCE
FORCE:

# One translation unit list, compiled per variant (serial only / SdFat + serial).
define FW_VARIANT
$(FW_OUT)/$(1)/%.o: $(FW_SRC_DIR)/%.cpp $(FW_HDRS) $(FW_OUT)/flags.txt
	@mkdir -p $$(dir $$@)
	@echo "  CXX [$(1)] $$(notdir $$<)"
	@$(FW_CXX) $(FW_CXXFLAGS) $(FW_GLUE_OPT) $(FW_WARN) $(FW_QF_CORE) $(FW_EXTRA_DEFS) $(2) $(FW_INC) -c $$< -o $$@
$(FW_OUT)/$(1)/core_%.o: $(FW_CORE_DIR)/%.cpp $(FW_HDRS) $(FW_OUT)/flags.txt
	@mkdir -p $$(dir $$@)
	@echo "  CXX [$(1)] $$(notdir $$<)"
	@$(FW_CXX) $(FW_CXXFLAGS) $(FW_WARN) $(AVR_CORE_WERROR) $(FW_QF_CORE) $(2) -I$(FW_CORE_DIR) -c $$< -o $$@
endef
# Quaternion filter off in the default and SD images: the core is built without it
# (SD_FUSION_QF=0, sd_fusion.h: no filter code, no filter state, the run settings say
# "qf disabled"); the qf image clears it.
FW_QF_CORE  := -DSD_FUSION_QF=0
# extra -D flags for test variants (e.g. the clock-wrap build of the reliability campaign)
FW_EXTRA_DEFS ?=
# The full 256-entry CRC table (sd_crc.h: 1 KB of flash, ~1.5k cycles per sample less) where
# the flash allows: the serial image; the qf and SD images keep the 128-byte split tables.
FW_CRC_DEFS := -DSD_CRC_TABLE256=1
FW_SERIAL_DEFS := -DSD_BACKEND_SDFAT=0 $(FW_CRC_DEFS)
# SdFat configuration (SdFatConfig.h options, avr.mk)
FW_SDFAT_CFG   := $(AVR_SDFAT_DEFS)
FW_SD_DEFS     := -DSD_BACKEND_SDFAT=1 $(FW_SDFAT_CFG) -I$(FW_SDFAT_DIR)
$(eval $(call FW_VARIANT,serial,$(FW_SERIAL_DEFS)))
$(eval $(call FW_VARIANT,sd,$(FW_SD_DEFS)))

FW_OBJS = $(patsubst $(FW_SRC_DIR)/%.cpp,$(FW_OUT)/$(1)/%.o,$(wildcard $(FW_SRC_DIR)/*.cpp)) \
          $(patsubst $(FW_CORE_DIR)/%.cpp,$(FW_OUT)/$(1)/core_%.o,$(wildcard $(FW_CORE_DIR)/*.cpp))

$(FW_OUT)/strapdown.elf: $(call FW_OBJS,serial) $(FW_OUT)/libarduino.a $(FW_OUT)/flags.txt
	@echo "  LD  $(notdir $@)"
	@$(FW_CXX) $(FW_LDFLAGS) -o $@ $(call FW_OBJS,serial) $(FW_OUT)/libarduino.a -lm
%.hex: %.elf
	@$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

# ---- SdFat variant (only where the git-ignored SdFat copy exists) ----
FW_SDFAT_SRC := $(shell test -d $(FW_SDFAT_DIR) && find $(FW_SDFAT_DIR) -name '*.cpp')
FW_SDFAT_OBJ := $(patsubst $(FW_SDFAT_DIR)/%.cpp,$(FW_OUT)/sdfat/%.o,$(FW_SDFAT_SRC))
$(FW_OUT)/sdfat/%.o: $(FW_SDFAT_DIR)/%.cpp $(FW_OUT)/flags.txt
	@mkdir -p $(dir $@)
	@$(FW_CXX) $(FW_CXXFLAGS) -w $(FW_SDFAT_CFG) $(FW_INC) -I$(FW_SDFAT_DIR) -c $< -o $@
$(FW_OUT)/libsdfat.a: $(FW_SDFAT_OBJ)
	@rm -f $@
	@$(FW_AR) rcs $@ $^
$(FW_OUT)/strapdown-sd.elf: $(call FW_OBJS,sd) $(FW_OUT)/libsdfat.a $(FW_OUT)/libarduino.a $(FW_OUT)/flags.txt
	@echo "  LD  $(notdir $@)"
	@$(FW_CXX) $(FW_LDFLAGS) -o $@ $(call FW_OBJS,sd) $(FW_OUT)/libsdfat.a $(FW_OUT)/libarduino.a -lm

firmware-sd:
	@if [ ! -d "$(FW_SDFAT_DIR)" ]; then \
	  echo "firmware-sd: SdFat not found at $(FW_SDFAT_DIR) (git-ignored; see docs/firmware.md "SD backend")"; exit 1; fi
	@$(MAKE) --no-print-directory $(FW_OUT)/strapdown-sd.elf $(FW_OUT)/strapdown-sd.hex
	@$(call FW_CHECK_SIZE,$(FW_OUT)/strapdown-sd.elf,$(FW_FLASH_MAX),$(FW_RAM_MAX_SD))

# ---- budgets on the virtual rig -> build/bench/results.json ----
# depends on the ELF, not on the size check: the bench reports flash even when it is over
bench-firmware: $(FW_OUT)/strapdown.elf rig
	-@$(call FW_CHECK_SIZE,$(FW_OUT)/strapdown.elf,$(FW_FLASH_MAX),$(FW_RAM_MAX))
	$(PY) $(ROOT)/firmware/bench/bench_firmware.py --root $(ROOT) --results $(BUILD)/bench/results.json \
	  --nm $(AVR_NM) --size $(AVR_SIZE)

# ---- quaternion-filter image: serial streaming + CF + KF + QF, no SD backend ----
# The same sources with the qf built in (SD_FUSION_QF unset): fits the UNO only
# without the SD backend (docs/budgets.md). Own output folder: build/firmware-qf/.
FW_QF_OUT := $(BUILD)/firmware-qf
firmware-qf:
	@$(MAKE) --no-print-directory firmware FW_OUT=$(FW_QF_OUT) FW_QF_CORE= FW_CRC_DEFS=
