# Strapdown: the offline path (Debian packages only). See README.md.
# Every target installs what it needs through `setup` (idempotent, quick when all is there).
SHELL := /bin/bash
ROOT  := $(abspath .)
BUILD := $(ROOT)/build
VENV  := $(ROOT)/.venv
PY    := $(VENV)/bin/python
STRAPDOWN := $(VENV)/bin/strapdown
JOBS  ?= $(shell nproc)
export PATH := $(VENV)/bin:$(PATH)

.PHONY: all setup test test-native test-native-asan test-py test-wheel demo bench bench-flash firmware rig \
        reliability format lint clean help
all: firmware rig

help:
	@echo "make demo         virtual rig records the paper's run; host verifies, analyses, plots (build/demo/)"
	@echo "make test         every test: native core tests, host, virtual rig, short reliability"
	@echo "make firmware     offline firmware image, prints flash / static RAM"
	@echo "make bench        cycle, load and host benchmarks -> build/bench/results.json"
	@echo "make reliability  long fault campaigns -> docs/reliability.md"
	@echo "make test-wheel   sdist -> wheel -> fresh venv outside the checkout, no compiler: verify logs"
	@echo "make lint         ruff check + ruff format --check + clang-format --dry-run"
	@echo "make format       ruff format + clang-format -i (the whole tree)"

# ---- setup ---------------------------------------------------------------
SETUP_STAMP := $(BUILD)/.setup-stamp
# The core compiled into the editable package (host/setup.py), rebuilt when a core source
# changes; strapdown.core refuses a library older than the sources.
CORE_LIB  := $(ROOT)/host/strapdown/_strapdown_core.so
CORE_SRCS := $(wildcard $(ROOT)/firmware/lib/strapdown/*.cpp $(ROOT)/firmware/lib/strapdown/*.h)
setup: $(SETUP_STAMP) $(CORE_LIB)
$(SETUP_STAMP): .ci/setup.sh host/pyproject.toml host/setup.py tools/pyproject.toml
	bash .ci/setup.sh
	@mkdir -p $(BUILD) && touch $@
$(CORE_LIB): $(CORE_SRCS) host/setup.py | $(SETUP_STAMP)
	cd host && $(PY) setup.py -q build_ext --inplace --force

# ---- component makefiles (each owns its targets) -------------------------
-include firmware/firmware.mk
-include firmware/bench/bench.mk
-include firmware/bench/qf/qf.mk
-include rig/rig.mk

# ---- tests ---------------------------------------------------------------
NATIVE_BUILD := $(BUILD)/native
test-native: setup
	cmake -S tests/native -B $(NATIVE_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	cmake --build $(NATIVE_BUILD) -j $(JOBS)
	cd $(NATIVE_BUILD) && ctest --output-on-failure -j $(JOBS)

# the same tests with the sanitizers: any undefined behaviour or memory error aborts
NATIVE_ASAN_BUILD := $(BUILD)/native-asan
test-native-asan: setup
	cmake -S tests/native -B $(NATIVE_ASAN_BUILD) -DCMAKE_BUILD_TYPE=Debug -DSD_SANITIZE=ON >/dev/null
	cmake --build $(NATIVE_ASAN_BUILD) -j $(JOBS)
	cd $(NATIVE_ASAN_BUILD) && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ctest --output-on-failure -j $(JOBS)

# -ra: every skip and failure summarised; tests/conftest.py fails the run on a skip whose
# reason is not on its allow-list and prints the skip list at the end.
# the SD image too when SdFat is present (its tests skip, with the reason, only without it)
FW_SD_IF_SDFAT := $(if $(wildcard $(ROOT)/.pio/libdeps/uno/SdFat/src/SdFat.h),firmware-sd)
test-py: setup firmware rig $(FW_SD_IF_SDFAT)
	STRAPDOWN_STRICT_SKIPS=1 $(PY) -m pytest -q -ra tests/host tests/rig

# The package as a user installs it (.ci/check-wheel.sh), on the golden log and a rig log.
WHEEL_RIG := $(BUILD)/wheel/rig
test-wheel: setup firmware rig
	$(STRAPDOWN) sim paper --seconds 4 --no-progress -o $(WHEEL_RIG) >/dev/null
	nice bash .ci/check-wheel.sh $(WHEEL_RIG)/log.bin

test: test-native test-native-asan test-py test-wheel

# ---- house habits: one style for Python (ruff, host/pyproject.toml) and C/C++ (.clang-format)
CXX_FILES = $(shell git ls-files 'firmware/*.cpp' 'firmware/*.h' 'rig/*.c' 'rig/*.h' 'rig/*.cpp' \
              'tests/native/*.cpp' 'tests/native/*.h' 'tests/rig/*.cpp')
lint: setup
	$(VENV)/bin/ruff check --config host/pyproject.toml host tools tests
	$(VENV)/bin/ruff format --config host/pyproject.toml --check host tools tests
	clang-format --dry-run --Werror $(CXX_FILES)

format: setup
	$(VENV)/bin/ruff format --config host/pyproject.toml host tools tests
	clang-format -i $(CXX_FILES)

# ---- main job --------------------------------------------------------------
DEMO_DIR := $(BUILD)/demo
demo: setup firmware rig
	$(STRAPDOWN) demo -o $(DEMO_DIR)

# Goals not met yet are figures beside the measured ones (docs/budgets.md), not xfails.
BENCH_GOALS := fusion_step_goal_cycles=3000 stack_free_goal_bytes=256
bench: setup
	@rm -f $(BUILD)/bench/results.json
	$(MAKE) --no-print-directory bench-core bench-qf bench-rig bench-firmware bench-flash bench-host
	$(PY) -m strapdown_tools.benchresults $(BUILD)/bench/results.json $(BENCH_GOALS)
	@echo "== build/bench/results.json"; cat $(BUILD)/bench/results.json; echo

# flash left in every image under avr-gcc 5.4 and 7.3 (flash_free_min_bytes; goal >= 1,024 B)
bench-flash: setup
	bash .ci/setup.sh --users-compiler
	$(PY) .ci/firmware_sizes.py --results $(BUILD)/bench/results.json || true

bench-host: setup firmware rig
	$(PY) -m strapdown_tools.bench --results $(BUILD)/bench/results.json
	$(PY) -m strapdown_tools.bench_sparse --results $(BUILD)/bench/results.json --workdir $(BUILD)/bench

reliability: setup firmware rig
	$(PY) -m strapdown_tools.reliability --long --report docs/reliability.md -o $(BUILD)/reliability

clean:
	rm -rf $(BUILD)
