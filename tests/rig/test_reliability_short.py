"""Short reliability campaigns on the virtual rig, part of `make test`.

The same campaign code as `python -m strapdown_tools.reliability --long` (make reliability), at CI size:
a few power cuts, the main sensor faults, command-interface abuse and corrupted EEPROM,
counter wrap (core gtest + host logs + the firmware across its micros() wrap, built with
its clock preset near 2^32 us), capture under garbage/disconnects and logs missing their
header or first data block. SD campaigns
need the SdFat firmware (build/firmware/strapdown-sd.elf) and skip without it.
Every rig run has a wall timeout (strapdown_tools.reliability.rigrun).
"""

import os

import pytest

from strapdown_tools import reliability
from strapdown_tools.reliability import framework, report
from strapdown_tools.reliability.__main__ import main as reliability_main

ROOT = framework.repo_root()
RIG = os.path.join(ROOT, "build", "rig", "strapdown-rig")
FW = os.path.join(ROOT, "build", "firmware", "strapdown.elf")
FW_SD = os.path.join(ROOT, "build", "firmware", "strapdown-sd.elf")
SDFAT = os.path.join(ROOT, ".pio", "libdeps", "uno", "SdFat")

needs_rig = pytest.mark.skipif(
    not (os.path.exists(RIG) and os.path.exists(FW)),
    reason="build/rig/strapdown-rig or build/firmware/strapdown.elf absent " "(make rig firmware)",
)


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("reliability"))


def _run(name, out_dir):
    rows = reliability.run(level="short", only=[name], out_dir=out_dir)
    assert rows, f"campaign {name} produced no rows"
    return rows


def _assert_rows(rows):
    """Every failing row fails the test (a firmware finding is a FAIL row in
    docs/reliability.md and a failing test until fixed)."""
    failed = [r for r in rows if r.status == framework.FAIL]
    assert not failed, "\n".join(
        f"{r.campaign} / {r.fault}: lost {r.samples_lost} of {r.samples_expected}, "
        f"counted {r.lost_counted}; {r.note}"
        for r in failed
    )


def test_campaign_list_and_report_render(out_dir):
    names = [n for n, _ in reliability.campaigns()]
    for n in (
        "fuzz-decoder",
        "fuzz-verify",
        "fuzz-crc-valid",
        "fuzz-stale-splice",
        "fuzz-block-cuts",
        "fuzz-header-swap",
        "capture",
        "counter-wrap",
        "commands",
        "power-cut",
        "sd-faults",
        "sensor-faults",
    ):
        assert n in names
    import datetime

    rows = [
        framework.Row(
            campaign="x", fault="y | z", tries=3, samples_expected=10, samples_lost=0, status=framework.PASS
        ),
        framework.Row(campaign="x", fault="w", status=framework.SKIP, note="because"),
    ]
    text = report.render(
        rows,
        command="python -m strapdown_tools.reliability --short",
        level="short",
        started=datetime.datetime(2026, 1, 1),
        wall_s=1.0,
        root=ROOT,
    )
    assert "python -m strapdown_tools.reliability --short" in text and "2026-01-01" in text
    assert "y \\| z" in text and "SKIP x / w: because" in text


@needs_rig
def test_power_cut_short(out_dir):
    rows = _run("power-cut", out_dir)
    serial = [r for r in rows if "serial" in r.fault][0]
    sd = [r for r in rows if "SD logging" in r.fault][0]
    assert serial.samples_expected > 0
    if not os.path.exists(FW_SD):
        assert sd.status == framework.SKIP and serial.tries >= 5
    else:  # the cut instants are shared by serial and SD
        assert serial.tries + sd.tries >= 6 and sd.samples_expected > 0
    _assert_rows(rows)


@needs_rig
def test_sensor_faults_short(out_dir):
    _assert_rows(_run("sensor-faults", out_dir))


@needs_rig
def test_commands_short(out_dir):
    _assert_rows(_run("commands", out_dir))


def test_counter_wrap_short(out_dir):
    rows = _run("counter-wrap", out_dir)
    core = [r for r in rows if r.fault.startswith("core")][0]
    assert core.status == framework.PASS, core.note
    clock = [r for r in rows if "MCU us clock" in r.fault][0]
    assert clock.status == framework.PASS, clock.note
    for r in rows:
        if r.fault.startswith("host"):  # us clock, sample index and block sequence wraps
            assert r.status == framework.PASS, (r.fault, r.note)
    # the firmware itself across its micros() wrap: a build with the clock preset 5 s before it
    rig = [r for r in rows if r.fault.startswith("rig: firmware with micros() preset")]
    assert len(rig) == 1
    if os.path.exists(RIG) and os.path.exists(FW):
        assert rig[0].status == framework.PASS, rig[0].note
        assert rig[0].samples_expected >= 2400 and rig[0].samples_lost == 0 and rig[0].lost_counted == 0
    else:
        assert rig[0].status == framework.SKIP


@pytest.mark.skipif(
    not os.path.exists(FW_SD) and not os.path.isdir(SDFAT),
    reason="SdFat not installed in .pio/libdeps/uno/SdFat: no SD image for the SD campaigns",
)
def test_sd_faults_short(out_dir):
    _assert_rows(_run("sd-faults", out_dir))


def test_capture_short(out_dir):
    rows = _run("capture", out_dir)
    _assert_rows(rows)
    cut = [r for r in rows if r.fault.startswith("cut start")]
    assert len(cut) == 1 and cut[0].status == framework.PASS and cut[0].tries >= 40, cut[0].note
    stream = [r for r in rows if r.fault.startswith("stream")][0]
    assert stream.status == framework.PASS and stream.samples_lost == 0, stream.note


@pytest.mark.parametrize(
    "name", ["fuzz-crc-valid", "fuzz-stale-splice", "fuzz-block-cuts", "fuzz-header-swap"]
)
def test_structure_fuzz_rows_short(name, out_dir):
    rows = _run(name, out_dir)
    assert len(rows) == 1 and rows[0].tries > 0
    _assert_rows(rows)


def test_cli_list_and_bad_campaign(capsys):
    assert reliability_main(["--list"]) == 0
    out = capsys.readouterr().out
    assert "power-cut" in out and "fuzz-decoder" in out
    assert reliability_main(["--only", "nosuch", "-o", "/tmp/unused-reliability"]) != 0
    err = capsys.readouterr().err
    assert "unknown campaign" in err and "nosuch" in err
