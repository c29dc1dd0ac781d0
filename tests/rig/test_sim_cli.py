"""`strapdown sim` end to end: the real firmware in the real rig on generated scenarios,
decoded with strapdown.read_log and compared with the ground truth (docs/scenarios.md).
Needs build/rig/strapdown-rig and build/firmware/strapdown.elf (`make test` builds both
first); skips with the reason otherwise."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import strapdown
from strapdown import sim

ROOT = Path(__file__).resolve().parents[2]
# STRAPDOWN_RIG / STRAPDOWN_FIRMWARE point the tests at other builds (e.g. make BUILD=...)
RIG = Path(os.environ.get("STRAPDOWN_RIG") or ROOT / "build" / "rig" / "strapdown-rig")
FW = Path(os.environ.get("STRAPDOWN_FIRMWARE") or ROOT / "build" / "firmware" / "strapdown.elf")

pytestmark = [
    pytest.mark.skipif(not RIG.is_file(), reason=f"{RIG} absent (run `make rig`)"),
    pytest.mark.skipif(not FW.is_file(), reason=f"{FW} absent (run `make firmware`)"),
]


def sim_cli(*args):
    cmd = [
        sys.executable,
        "-m",
        "strapdown.cli",
        "sim",
        *args,
        "--firmware",
        str(FW),
        "--rig",
        str(RIG),
        "--no-progress",
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def body_axes_hint(log_v, truth_v):
    """A readable hint when the log matches the truth only in chip axes."""
    chip = truth_v @ sim.MOUNT_GY87.T
    if np.sqrt(np.nanmean((log_v - chip) ** 2)) < np.sqrt(np.nanmean((log_v - truth_v) ** 2)) / 3:
        return " (the log matches the truth in CHIP axes: the firmware does not map chip -> body, docs/scenarios.md)"
    return ""


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim-paper")
    r = sim_cli("paper", "--seconds", "8", "--seed", "1", "--errors", "none", "-o", str(out))
    return out, r


def test_cli_writes_every_output(paper_run):
    out, r = paper_run
    assert r.returncode == 0, r.stderr + r.stdout
    for f in (
        "scenario.rigin",
        "truth.npz",
        "serial.bin",
        "pins.bin",
        "rig-report.json",
        "report.txt",
        "log.bin",
    ):
        assert (out / f).is_file(), f
    text = (out / "report.txt").read_text()
    assert "simulated s per wall s" in text and "CPU load" in text and "lost samples" in text
    for stage in ("acquire", "fusion", "storage", "busy"):
        assert stage in text
    assert text == r.stdout
    rep = json.loads((out / "rig-report.json").read_text())
    assert rep["simulated_seconds"] == pytest.approx(8.0, abs=1e-3)
    assert rep["crashed"] is False


def _aligned(out):
    log = strapdown.read_log(out / "log.bin")
    tr = sim.truth_at(log, out / "truth.npz", out / "rig-report.json")
    ok = ~np.isnan(tr["rate_dps"][:, 0])
    return log, tr, ok


def test_log_is_complete_and_aligns_with_the_truth(paper_run):
    out, r = paper_run
    assert r.returncode == 0, r.stderr
    log, tr, ok = _aligned(out)
    n = len(log.records)
    assert n >= 500, f"only {n} records in 8 s"
    assert log.integrity.bad_blocks == []
    # (lost samples are the firmware's business: tests/rig/test_firmware_*.py)
    assert ok.mean() > 0.95
    assert abs(tr["alignment"]["period_s"] - 0.004) < 1e-6
    # ideal sensors: |gyro| and |f| are frame-independent; what remains is quantization
    # (1/131 deg/s, 1/16384 g) when the records sit at the right scenario times
    g = np.linalg.norm(np.asarray(log.gyro_dps)[ok], axis=1)
    a = np.linalg.norm(np.asarray(log.accel_g)[ok], axis=1)
    g_rms = float(np.sqrt(np.mean((g - np.linalg.norm(tr["rate_dps"][ok], axis=1)) ** 2)))
    a_rms = float(np.sqrt(np.mean((a - np.linalg.norm(tr["specific_force_g"][ok], axis=1)) ** 2)))
    assert g_rms < 0.02, f"|gyro| vs |rate| RMS {g_rms:.4f} deg/s ({tr['alignment']})"
    assert a_rms < 0.001, f"|accel| vs |f| RMS {a_rms:.5f} g"


def test_record_timestamps_agree_with_the_data(paper_run):
    """docs/log-format.md: mcu_time_us is when record 0 was sampled. In the rig the MCU
    clock runs ~1 ms behind scenario time (micros() starts in init()), never a sample."""
    out, r = paper_run
    assert r.returncode == 0, r.stderr
    log, tr, ok = _aligned(out)
    a = tr["alignment"]
    assert "warning" not in a, a["warning"]
    assert 0 <= a["t_first_s"] - a["mcu_clock_t_first_s"] < 2e-3, a


def test_logged_axes_are_the_body_axes(paper_run):
    """docs/architecture.md §1: records hold samples after the GY-87 axis mapping."""
    out, r = paper_run
    assert r.returncode == 0, r.stderr
    log, tr, ok = _aligned(out)
    gyro, rate = np.asarray(log.gyro_dps)[ok], tr["rate_dps"][ok]
    accel, force = np.asarray(log.accel_g)[ok], tr["specific_force_g"][ok]
    g_rms = float(np.sqrt(np.mean((gyro - rate) ** 2)))
    a_rms = float(np.sqrt(np.mean((accel - force) ** 2)))
    assert g_rms < 0.05, f"gyro vs body rate RMS {g_rms:.3f} deg/s" + body_axes_hint(gyro, rate)
    assert a_rms < 0.002, f"accel vs body specific force RMS {a_rms:.4f} g" + body_axes_hint(accel, force)


def test_api_run_with_clone_parts_and_datasheet_errors(tmp_path):
    res = sim.run(
        "static",
        seconds=3,
        seed=2,
        out_dir=tmp_path,
        firmware=FW,
        rig=RIG,
        mag="qmc",
        mpu_whoami="0x70",
        faults=["absent:baro"],
        progress=False,
    )
    assert res.returncode == 0
    assert res.rig_report["mpu"]["whoami"] == 0x70
    assert "absent:baro" in json.dumps(res.rig_report["faults"])
    assert "faults:" in (tmp_path / "report.txt").read_text()
    log = strapdown.read_log(res.log_path)
    assert log.header.mpu_whoami == 0x70
    assert len(log.records) > 250
    # at rest the firmware logs what the sensor measured: the true (drawn) gyro bias
    # (magnitudes per axis: the GY-87 mount only flips signs; axes: test_logged_axes_...)
    tr = sim.read_truth(res.truth_path)
    bias = np.array(tr.meta["true_errors_body"]["gyro_bias_dps"])
    mean = np.asarray(log.gyro_dps).mean(axis=0)
    assert np.allclose(np.abs(mean), np.abs(bias), atol=0.05), f"log gyro mean {mean}, true bias {bias}"


def test_missing_firmware_is_a_clear_error(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "strapdown.cli",
            "sim",
            "static",
            "--seconds",
            "1",
            "--firmware",
            str(tmp_path / "none.elf"),
            "-o",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "none.elf not found" in r.stderr


FW_SD = Path(os.environ.get("STRAPDOWN_FIRMWARE_SD") or ROOT / "build" / "firmware" / "strapdown-sd.elf")


@pytest.mark.skipif(
    not FW_SD.is_file() and not (ROOT / ".pio" / "libdeps" / "uno" / "SdFat").is_dir(),
    reason="SdFat not installed in .pio/libdeps/uno/SdFat: no SD image (make firmware-sd)",
)
def test_sd_run_takes_the_log_off_the_fat_image(tmp_path):
    res = sim.run(
        "static", seconds=4, seed=3, out_dir=tmp_path, firmware=FW_SD, rig=RIG, sd=True, progress=False
    )
    assert res.returncode == 0
    assert res.log_path == str(tmp_path / "sd-log.bin"), (tmp_path / "report.txt").read_text()
    log = strapdown.read_log(res.log_path)
    assert len(log.records) > 250 and log.integrity.bad_blocks == []
