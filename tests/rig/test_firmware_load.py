"""CPU load of the serial image at 250 Hz on the virtual rig (docs/budgets.md). Cycle
counts from simavr are deterministic, so the budgets here are exact regressions guards,
not timings: the load is 1 - sleep / cycles from the rig's own sleep accounting."""

import pytest
from test_firmware_helpers import assert_lossless_run, read, run

RATE_HZ = 250
SECONDS = 11.0
STEADY_LOAD_BUDGET = 0.25  # the load budget; measured 0.246 (make bench-firmware)
TRANSIENT_LOAD_CEILING = 0.42  # measured 0.394 over the first 7 s after the start


@pytest.fixture(scope="module")
def load_run(tmp_path_factory):
    return run(tmp_path_factory.mktemp("fw"), "paper", "paper", seconds=SECONDS)


def _window_loads(res):
    from strapdown.sim.runner import run_loads

    return run_loads(res.rig_report, read(res).header.start_mcu_time_us / 1e6, SECONDS)


def test_run_is_lossless_and_the_bus_clean(load_run):
    assert_lossless_run(read(load_run), SECONDS, RATE_HZ, 0.3)
    i2c = load_run.rig_report["i2c"]
    assert i2c["starts_blocked_sda_low"] == 0 and i2c["arbitration_lost"] == 0


def test_steady_state_takes_every_magnetometer_reading(load_run):
    # the batches (3 samples, 83 a second) read the slow sensors once each: in steady
    # state that is every one of the HMC5883L's 75 Hz readings
    from strapdown.sim.runner import KF_TRANSIENT_S

    log = read(load_run)
    t = log.sample_index / RATE_HZ + log.header.start_mcu_time_us / 1e6
    steady = t >= log.header.start_mcu_time_us / 1e6 + KF_TRANSIENT_S
    rate = log.mag_fresh[steady].sum() / (steady.sum() / RATE_HZ)
    assert 73 <= rate <= 77, rate


def test_steady_state_load_within_the_budget(load_run):
    steady, transient = _window_loads(load_run)
    assert steady is not None and transient is not None
    assert steady <= STEADY_LOAD_BUDGET, steady
    assert transient <= TRANSIENT_LOAD_CEILING, transient
    assert transient > steady  # the KF covariance steps are real work


def test_busy_pin_does_not_hide_running_time(load_run):
    # D6 is low only across SLEEP (and a few instructions of each handler's entry and exit):
    # over the whole run it must agree with the simulator's own count of awake cycles
    rep = load_run.rig_report
    awake = 1.0 - rep["sleep_fraction"]
    assert abs(rep["cpu_load"] - awake) < 0.04, (rep["cpu_load"], awake)


def test_profile_maps_running_cycles_to_functions(tmp_path, monkeypatch):
    # the development profiler (rig/README.md "Profiling"): only running cycles are sampled
    import subprocess
    import sys

    from test_firmware_helpers import FW_ELF, ROOT

    prof = tmp_path / "prof.txt"
    monkeypatch.setenv("RIG_PROFILE", str(prof))
    monkeypatch.setenv("RIG_PROFILE_FROM_S", "0.5")
    res = run(tmp_path, "prof", "static", seconds=1.5)
    out = subprocess.run(
        [sys.executable, str(ROOT / "rig" / "profile.py"), str(FW_ELF), str(prof)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    total = int(next(l for l in out.splitlines() if "total cycles" in l).split()[0])
    awake = 1.0 - res.rig_report["sleep_fraction"]  # of the whole 1.5 s
    assert "sd_fusion_step" in out or "process_packet" in out
    assert 0 < total <= awake * 1.5 * 16e6
    # the deepest stack sampled, with the call chain found above it
    assert "deepest stack sampled: SP 0x" in out and "return into" in out
