"""Cycle budget of the fixed-point fusion step on the ATmega328P (simavr, deterministic).

Runs the core bench (`make bench-core` builds it: firmware/bench/) and checks
* the AVR fixed-point outputs are bit-exact with the host build of the same core,
* the measured cycles stay under the regression ceiling recorded in docs/filters.md,
The goal of <= 3,000 cycles per fusion step is not met yet: it is a figure of `make bench`
(fusion_step_goal_cycles beside fusion_step_cycles_fixed) and of docs/budgets.md, not a test.
simavr cycle counts are deterministic, so asserting them is allowed (no wall clock).
"""

import json
import os
import shutil
import subprocess

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.path.join(ROOT, "build", "bench")
SIM = os.path.join(BUILD, "bench-core-sim")
ELF = os.path.join(BUILD, "bench_core.elf")
CEILING_CYCLES = 9200  # regression ceiling: measured 8,398 (docs/filters.md)
CEILING_NOMAG_CYCLES = 7000  # mag not fresh: measured 6,384 (no heading, no pitch sin/cos)


@pytest.fixture(scope="module")
def cycles(tmp_path_factory):
    if shutil.which("avr-g++") is None:
        pytest.skip("avr-g++ (gcc-avr) not installed")
    try:
        subprocess.run(
            ["make", "-s", "-C", ROOT, SIM, ELF],
            check=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            timeout=300,
        )
    except subprocess.CalledProcessError as e:
        pytest.fail("building the core bench failed:\n" + e.stdout.decode(errors="replace"))
    out = tmp_path_factory.mktemp("bench") / "core-cycles.json"
    run = subprocess.run(
        [SIM, ELF, "--json", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=300
    )
    text = run.stdout.decode(errors="replace")
    assert out.exists(), text
    data = json.loads(out.read_text())
    data["_stdout"] = text
    data["_rc"] = run.returncode
    return data


def test_avr_matches_host_bit_exactly(cycles):
    assert cycles["core_avr_host_bitexact"] == 1, cycles["_stdout"]
    assert cycles["_rc"] == 0


def test_kf_gain_reaches_steady_state(cycles):
    assert cycles["core_bench_kf_converged"] == 1


def test_fixed_point_is_faster_than_float(cycles):
    for key in ("fusion_step", "cf_3axes", "kf_3axes", "tilt_heading", "atan2", "sincos"):
        assert cycles[key + "_cycles_fixed"] < cycles[key + "_cycles_float"], key


def test_fusion_step_under_regression_ceiling(cycles):
    assert cycles["fusion_step_cycles_fixed"] <= CEILING_CYCLES
    assert cycles["fusion_step_cycles_fixed_max"] <= CEILING_CYCLES * 1.1
    # one 250 Hz sample period is 64,000 cycles; even the KF transient must fit easily
    assert cycles["fusion_step_transient_cycles_fixed_max"] <= 32000


def test_step_without_fresh_mag_skips_heading_work(cycles):
    # sin/cos(pitch) and the heading run only when the magnetometer sample is fresh
    assert cycles["fusion_step_nomag_fresh_cycles_fixed"] <= CEILING_NOMAG_CYCLES
    assert cycles["fusion_step_nomag_fresh_cycles_fixed"] < cycles["fusion_step_cycles_fixed"]
