"""Virtual rig fault hooks (rig/README.md), observed through the probe firmware."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))
import rigtools as rt  # noqa: E402

NACK = str(0x20)  # TWSR after a NACKed SLA+W


@pytest.fixture(scope="module", autouse=True)
def built():
    rt.ensure_built()


@pytest.fixture(scope="module")
def rigin(tmp_path_factory):
    return rt.constant_rigin(tmp_path_factory.mktemp("in") / "s.rigin")


def run(tmp_path, rigin, *faults, name="o", extra=()):
    args = ["--sd", "none", *extra]
    for f in faults:
        args += ["--fault", f]
    return rt.run_rig(tmp_path / name, rigin, *args)


def test_nack_always(tmp_path, rigin):
    r = run(tmp_path, rigin, "nack:mpu")
    assert r.probe()["MPU_WHOAMI"] == ["ERR", NACK]
    assert "MAG_NONE" in r.probe()  # bypass never enabled
    assert r.report["i2c"]["devices"]["mpu"]["fault_nacks"] >= 1
    assert r.report["faults"][0]["applied"] >= 1


def test_nack_burst_window(tmp_path, rigin):
    ok = run(tmp_path, rigin, name="ok")
    t_bmp = rt.edges(ok.pins(), 7, 0)[0] / rt.F_CPU  # LED falls just before probe_sd()
    # a burst that covers the whole BMP180 section, and one that ends before it
    hit = run(tmp_path, rigin, f"nack:baro@0+{t_bmp * 1000 + 1:.3f}", name="hit")
    miss = run(tmp_path, rigin, "nack:baro@0+1", name="miss")
    assert "BMP_NONE" in hit.probe()
    assert miss.probe()["BMP_ID"] == ["55"]
    assert miss.report["faults"][0]["applied"] == 0


def test_nack_probability_is_seeded(tmp_path, rigin):
    a = run(tmp_path, rigin, "nack:baro~0.3", name="a", extra=("--seed", "7"))
    b = run(tmp_path, rigin, "nack:baro~0.3", name="b", extra=("--seed", "7"))
    da, db = a.report["i2c"]["devices"]["baro"], b.report["i2c"]["devices"]["baro"]
    assert da["fault_nacks"] == db["fault_nacks"] and a.serial == b.serial
    assert 0 < da["fault_nacks"] < da["transactions"]
    assert 0.15 < da["fault_nacks"] / da["transactions"] < 0.45


def test_absent_and_unplugged(tmp_path, rigin):
    r = run(tmp_path, rigin, "absent:mag", name="a")
    assert "MAG_NONE" in r.probe() and r.report["i2c"]["devices"]["mag"]["absent"] is True
    r = run(tmp_path, rigin, "unplug:baro@0", name="u")
    assert "BMP_NONE" in r.probe()
    r = run(tmp_path, rigin, "unplug:baro@0-0.001", name="back")
    assert r.probe()["BMP_ID"] == ["55"]


def test_sda_held_low_blocks_start_then_bus_recovers(tmp_path, rigin):
    r = run(tmp_path, rigin, "sda-low@0+50")
    p = r.probe()
    assert p["MPU_WHOAMI"] == ["ERR", "-1"]  # probe's TWINT timeout fired
    assert r.report["i2c"]["starts_blocked_sda_low"] >= 1
    assert p["BMP_ID"] == ["55"]  # after the window the bus works
    assert "PROBE_DONE" in p


def test_power_cut_at_time_and_cycle(tmp_path, rigin):
    r = run(tmp_path, rigin, "power-cut@0.05", name="t")
    assert r.report["end_reason"] == "power_cut" and r.report["power_cut"] is True
    assert 800000 <= r.report["cycles"] <= 800004
    assert "PROBE_DONE" not in r.probe()
    r = run(tmp_path, rigin, "power-cut:123456", name="c")
    assert 123456 <= r.report["cycles"] <= 123460
    assert r.report["faults"][0]["applied"] == 1


def test_fault_specs_are_validated(tmp_path, rigin):
    import subprocess

    for bad in (
        "nack:mpu@1",
        "nack:mpu~2",
        "sda-low@1",
        "power-cut@-1",
        "unplug:mag@2-1",
        "sd-write-error@1x0",
        "bogus",
    ):
        p = subprocess.run(
            [
                str(rt.RIG),
                "--firmware",
                str(rt.PROBE),
                "--input",
                str(rigin),
                "--out",
                str(tmp_path / "x"),
                "--fault",
                bad,
            ],
            capture_output=True,
            text=True,
        )
        assert p.returncode == 2 and "bad --fault" in p.stderr, bad


def test_unplug_replug_brings_the_part_back_with_power_on_defaults(tmp_path):
    """probe_wdt configures the MPU, counts INT pulses, resets by watchdog and counts
    again without configuring: a replugged MPU is asleep again (PWR_MGMT_1 = 0x40)."""
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.3)
    fw = rt.BUILD / "probe_wdt.elf"
    ok = rt.run_rig(tmp_path / "ok", rigin, "--sd", "none", firmware=fw)
    t_reset = [c for c, p, l in ok.pins() if p == 2 and l == 1]
    r = rt.run_rig(tmp_path / "u", rigin, "--sd", "none", "--fault", "unplug:mpu@0.040-0.041", firmware=fw)
    assert r.lines[2] == "BOOT 1 wdt"
    assert int(r.lines[1].split()[1]) >= 5 and r.lines[3] == "INT 0"
    assert r.report["mpu"]["sleeping"] is True
    assert t_reset  # the undisturbed run had INT pulses throughout
