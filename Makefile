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

.PHONY: all setup test test-native test-py demo bench firmware rig reliability clean help
all: firmware rig

help:
	@echo "make demo         virtual rig records the paper's run; host verifies, analyses, plots (build/demo/)"
	@echo "make test         every test: native core tests, host, virtual rig, short reliability"
	@echo "make firmware     offline firmware image, prints flash / static RAM"
	@echo "make bench        cycle, load and host benchmarks -> build/bench/results.json"
	@echo "make reliability  long fault campaigns -> docs/reliability.md"

# ---- setup ---------------------------------------------------------------
SETUP_STAMP := $(BUILD)/.setup-stamp
setup: $(SETUP_STAMP)
$(SETUP_STAMP): .ci/setup.sh host/pyproject.toml
	bash .ci/setup.sh
	@mkdir -p $(BUILD) && touch $@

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

test-py: setup firmware rig
	$(PY) -m pytest -q tests/host tests/rig

test: test-native test-py

# ---- main job --------------------------------------------------------------
DEMO_DIR := $(BUILD)/demo
demo: setup firmware rig
	$(STRAPDOWN) demo -o $(DEMO_DIR)

bench: setup
	@rm -f $(BUILD)/bench/results.json
	$(MAKE) --no-print-directory bench-core bench-qf bench-rig bench-firmware bench-host
	@echo "== build/bench/results.json"; cat $(BUILD)/bench/results.json; echo

bench-host: setup firmware rig
	$(PY) -m strapdown.bench --results $(BUILD)/bench/results.json
	$(PY) -m strapdown.bench_sparse --results $(BUILD)/bench/results.json --workdir $(BUILD)/bench

reliability: setup firmware rig
	$(STRAPDOWN) reliability --long --report docs/reliability.md -o $(BUILD)/reliability

clean:
	rm -rf $(BUILD)
