"""Cycle budget of the quaternion filter on the ATmega328P: builds the AVR bench
(firmware/bench/qf) and runs it under simavr. simavr cycle counts are deterministic, so the
budget is asserted: <= 12,000 cycles per sample in steady state (mean and worst case), and
the hardware-multiplier / shift asm must give exactly the portable C results. The flash of
the fixed-point part, linked with the firmware's flags (qf_size.py), is deterministic too
and is held below its measured size plus a small margin (a regression guard)."""

import json
import os
import shutil
import subprocess

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


@pytest.fixture(scope="module")
def cycles(tmp_path_factory):
    if not shutil.which("avr-g++"):
        pytest.skip("avr-g++ not installed")
    if not os.path.exists("/usr/include/simavr/sim_avr.h"):
        pytest.skip("libsimavr-dev not installed")
    build = str(tmp_path_factory.mktemp("qfbench"))
    mk = os.path.join(ROOT, "firmware", "bench", "qf", "qf.mk")
    elf, sim = (
        os.path.join(build, "bench", "qf", "bench_qf.elf"),
        os.path.join(build, "bench", "qf", "qf-bench-sim"),
    )
    subprocess.run(
        ["make", "-s", "-f", mk, f"ROOT={ROOT}", f"BUILD={build}", elf, sim],
        check=True,
        capture_output=True,
        text=True,
    )
    out = os.path.join(build, "qf.json")
    proc = subprocess.run([sim, elf, "--json", out], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(out) as fh:
        return json.load(fh)


# Measured 6,036 bytes (docs/quaternion-filter.md "Flash"); the guard leaves ~3 % for edits.
QF_FLASH_MAX = 6400


@pytest.fixture(scope="module")
def flash(tmp_path_factory):
    if not shutil.which("avr-g++"):
        pytest.skip("avr-g++ not installed")
    build = str(tmp_path_factory.mktemp("qfsize"))
    out = os.path.join(build, "bench", "qf", "qf-size.json")
    mk = [
        os.path.join(ROOT, "firmware", "firmware.mk"),
        os.path.join(ROOT, "firmware", "bench", "qf", "qf.mk"),
    ]
    subprocess.run(
        ["make", "-s", "-f", mk[0], "-f", mk[1], f"ROOT={ROOT}", f"BUILD={build}", out],
        check=True,
        capture_output=True,
        text=True,
    )
    with open(out) as fh:
        return json.load(fh)["quat_flash_bytes_avr"]


def test_fixed_point_flash_does_not_grow(flash):
    print(f"sd_qf fixed point linked: {flash} bytes")
    assert 1000 < flash <= QF_FLASH_MAX


def test_steady_state_cycles_within_budget(cycles):
    assert cycles["quat_step_cycles_fixed"] <= 12000
    assert cycles["quat_step_cycles_fixed_max"] <= 12000


def test_faster_than_float_reference_on_avr(cycles):
    assert cycles["quat_step_cycles_fixed"] * 2 < cycles["quat_step_cycles_float"]


def test_asm_multiplies_match_portable_c(cycles):
    assert cycles["quat_mul_selftest_ok"] == 1
