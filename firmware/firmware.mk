# Offline firmware build (Debian gcc-avr 5.4 + arduino-core-avr), included by the top Makefile.
# Targets: firmware (serial backend, what CI builds), firmware-sd (SdFat + serial; needs the
# git-ignored .pio/libdeps/uno/SdFat copy), bench-firmware (budgets on the virtual rig).
# Flags follow PlatformIO's [env:uno] (docs/firmware.md).
FW_ARDUINO   ?= /usr/share/arduino/hardware/arduino/avr
FW_SRC_DIR   := $(ROOT)/firmware/src
FW_CORE_DIR  := $(ROOT)/firmware/lib/strapdown
FW_OUT       := $(BUILD)/firmware
FW_SDFAT_DIR := $(ROOT)/.pio/libdeps/uno/SdFat/src
# Flash: 32768 - 512 B Optiboot. RAM budget: 2048 B minus >= 256 B kept free for the stack
# goal and minus the stack the loop needs (measured, docs/budgets.md).
FW_FLASH_MAX := 32256
FW_RAM_MAX   := 1700
FW_RAM_MAX_SD := 1792

FW_CC  := avr-gcc
FW_CXX := avr-g++
# gcc-ar: the archives hold LTO objects (it passes the LTO plugin to ar)
FW_AR  := avr-gcc-ar
FW_MCU := -mmcu=atmega328p -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR
# Link-time optimisation over the whole image (firmware, core, Arduino core, SdFat): 780 B
# smaller than per-object -Os here (docs/budgets.md). The target options given at compile time
# (-mcall-prologues -mstrict-X -fno-jump-tables) are carried into the LTO objects; -mrelax
# must also be on the link line, since it is what makes the driver pass --relax to ld.
FW_LTO := -flto -fno-fat-lto-objects
# Size options for the whole image, from the flag sweep in docs/budgets.md: no inlining of
# "small" functions and no interprocedural SRA (-350 B on the SD image), two loop/CSE
# passes off (-60 B). The hot paths keep their explicit inlines (SD_INLINE in the core).
FW_SIZE_OPT := -fno-inline-small-functions -fno-ipa-sra -fno-move-loop-invariants -fno-gcse
FW_OPT := -Os -g -ffunction-sections -fdata-sections -mcall-prologues -mrelax -mstrict-X -fno-jump-tables \
          $(FW_LTO) $(FW_SIZE_OPT)
# the glue is not speed critical: no inlining at all there
FW_GLUE_OPT := -fno-inline
FW_WARN := -Wall -Wextra -Wno-unused-parameter
FW_INC := -I$(FW_ARDUINO)/cores/arduino -I$(FW_ARDUINO)/variants/standard \
          -I$(FW_ARDUINO)/libraries/Wire/src -I$(FW_ARDUINO)/libraries/Wire/src/utility \
          -I$(FW_ARDUINO)/libraries/SPI/src -I$(FW_ARDUINO)/libraries/EEPROM/src -I$(FW_CORE_DIR)
FW_CFLAGS   := $(FW_MCU) $(FW_OPT) -std=gnu11
FW_CXXFLAGS := $(FW_MCU) $(FW_OPT) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fno-rtti
FW_LDFLAGS  = $(FW_MCU) -Os $(FW_LTO) -mrelax -Wl,--gc-sections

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
FW_CHECK_SIZE = set -e; sz=$$(avr-size -A $(1)); \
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
	@$(FW_CXX) $(FW_CXXFLAGS) $(FW_WARN) -Werror $(FW_QF_CORE) $(2) -I$(FW_CORE_DIR) -c $$< -o $$@
endef
# Quaternion filter (issue 7) off in the default and SD images: the core is built without it
# (SD_FUSION_QF=0, sd_fusion.h: no filter code, no filter state, the run settings say
# "qf disabled"); the qf image clears it.
FW_QF_CORE  := -DSD_FUSION_QF=0
# extra -D flags for test variants (e.g. the clock-wrap build of the reliability campaign)
FW_EXTRA_DEFS ?=
# The full 256-entry CRC table (sd_crc.h: 1 KB of flash, ~1.5k cycles per sample less) where
# the flash allows: the serial image; the qf and SD images keep the 128-byte split tables.
FW_CRC_DEFS := -DSD_CRC_TABLE256=1
FW_SERIAL_DEFS := -DSD_BACKEND_SDFAT=0 $(FW_CRC_DEFS)
# SdFat configuration (SdFatConfig.h): no dedicated-SPI paths (-318 B), our register-level
# SPI master and CS pin functions instead of Arduino's SPI library and digitalWrite (~450 B).
FW_SDFAT_CFG   := -DENABLE_DEDICATED_SPI=0 -DSPI_DRIVER_SELECT=3 -DSD_CHIP_SELECT_MODE=2
FW_SD_DEFS     := -DSD_BACKEND_SDFAT=1 $(FW_SDFAT_CFG) -I$(FW_SDFAT_DIR)
$(eval $(call FW_VARIANT,serial,$(FW_SERIAL_DEFS)))
$(eval $(call FW_VARIANT,sd,$(FW_SD_DEFS)))

FW_OBJS = $(patsubst $(FW_SRC_DIR)/%.cpp,$(FW_OUT)/$(1)/%.o,$(wildcard $(FW_SRC_DIR)/*.cpp)) \
          $(patsubst $(FW_CORE_DIR)/%.cpp,$(FW_OUT)/$(1)/core_%.o,$(wildcard $(FW_CORE_DIR)/*.cpp))

$(FW_OUT)/strapdown.elf: $(call FW_OBJS,serial) $(FW_OUT)/libarduino.a $(FW_OUT)/flags.txt
	@echo "  LD  $(notdir $@)"
	@$(FW_CXX) $(FW_LDFLAGS) -o $@ $(call FW_OBJS,serial) $(FW_OUT)/libarduino.a -lm
%.hex: %.elf
	@avr-objcopy -O ihex -R .eeprom $< $@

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
	  echo "firmware-sd: SdFat not found at $(FW_SDFAT_DIR) (git-ignored; see DEVELOPERS.md)"; exit 1; fi
	@$(MAKE) --no-print-directory $(FW_OUT)/strapdown-sd.elf $(FW_OUT)/strapdown-sd.hex
	@$(call FW_CHECK_SIZE,$(FW_OUT)/strapdown-sd.elf,$(FW_FLASH_MAX),$(FW_RAM_MAX_SD))

# ---- budgets on the virtual rig -> build/bench/results.json ----
# depends on the ELF, not on the size check: the bench reports flash even when it is over
bench-firmware: $(FW_OUT)/strapdown.elf rig
	-@$(call FW_CHECK_SIZE,$(FW_OUT)/strapdown.elf,$(FW_FLASH_MAX),$(FW_RAM_MAX))
	$(PY) $(ROOT)/firmware/src/tools/bench_firmware.py --root $(ROOT) --results $(BUILD)/bench/results.json

# ---- quaternion-filter image (issue 7): serial streaming + CF + KF + QF, no SD backend ----
# The same sources with the qf built in (SD_FUSION_QF unset): fits the UNO only
# without the SD backend (docs/budgets.md). Own output folder: build/firmware-qf/.
FW_QF_OUT := $(BUILD)/firmware-qf
firmware-qf:
	@$(MAKE) --no-print-directory firmware FW_OUT=$(FW_QF_OUT) FW_QF_CORE= FW_CRC_DEFS=
