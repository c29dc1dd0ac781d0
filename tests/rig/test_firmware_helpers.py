"""Shared helpers of the firmware rig tests (tests/rig/test_firmware_*.py; no tests here)."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FW_ELF = ROOT / "build" / "firmware" / "strapdown.elf"
FW_SD_ELF = ROOT / "build" / "firmware" / "strapdown-sd.elf"
RIG_BIN = ROOT / "build" / "rig" / "strapdown-rig"
SDFAT_DIR = ROOT / ".pio" / "libdeps" / "uno" / "SdFat" / "src"

# docs/firmware.md "Start of a run": `start` is sent at 0.05 s; the firmware configures
# the MPU twice (boot, run start: 2 x ~120 ms of reset waits), so sample 0 is at ~0.25 s.
START_OFFSET_MAX_S = 0.40
# Records a stopped run may still hold back: the unfinished block (<= 9), the block on the
# wire (10) and the FIFO content (a few samples).
TAIL_RECORDS_MAX = 24
# A block's storage stage above this means the CRC of the block is too slow for 250 Hz
# (docs/budgets.md "Known blocker"): the firmware then falls behind and counts losses.
STORAGE_STAGE_REALTIME_MAX_CYCLES = 16e6 * 0.010


def need_rig():
    if not FW_ELF.is_file():
        pytest.skip(f"{FW_ELF} missing: run `make firmware`")
    if not RIG_BIN.is_file():
        pytest.skip(f"{RIG_BIN} missing: run `make rig`")


def sim():
    import strapdown.sim as sim_mod

    return sim_mod


def run(tmp_path, name, scenario="static", seconds=3.0, firmware=None, **opts):
    need_rig()
    out = tmp_path / name
    res = sim().run(
        scenario,
        seconds=seconds,
        seed=opts.pop("seed", 1),
        out_dir=str(out),
        firmware=str(firmware or FW_ELF),
        rig=str(RIG_BIN),
        build=False,
        progress=False,
        timeout_s=120,
        **opts,
    )
    assert res.rig_report.get("crashed") is False, res.rig_report
    return res


def read(res):
    import strapdown

    assert res.log_path, f"no log in {res.out_dir} (see report.txt)"
    return strapdown.read_log(res.log_path)


def assert_lossless_run(log, end_s, rate_hz, start_max_s):
    """Every block valid, no gap, nothing lost, indices 0, 1, 2 ..., and the sample count =
    rate x (end - start time) within the documented tail (TAIL_RECORDS_MAX)."""
    integ = log.integrity
    assert integ.bad_blocks == [] and integ.sequence_gaps == []
    assert integ.lost_samples == 0 and integ.fifo_overflows == 0 and integ.sample_gaps == []
    si = log.sample_index
    assert si[0] == 0 and np.all(np.diff(si) == 1)
    t0 = log.header.start_mcu_time_us / 1e6
    assert 0.05 < t0 < start_max_s
    expected = rate_hz * (end_s - t0)
    assert expected - TAIL_RECORDS_MAX <= len(si) <= expected + 1


def fsck_clean(img):
    """fsck.fat -n exits 0 and reports nothing but its banner and the file count."""
    r = subprocess.run(["fsck.fat", "-n", str(img)], capture_output=True, text=True)
    lines = [ln for ln in r.stdout.splitlines() if not ln.startswith("fsck.fat ") and " files, " not in ln]
    return r.returncode == 0 and not lines, r.stdout


def text_lines(res):
    data = Path(res.serial_path).read_bytes()
    out = []
    for raw in data.split(b"\n"):
        i = raw.rfind(b"# ")
        if i < 0:
            i = raw.rfind(b"ok ")
        if i < 0:
            i = raw.rfind(b"err ")
        if i >= 0:
            out.append(raw[i:].decode("ascii", "replace"))
    return out


def assert_realtime(res):
    """The storage stage keeps up with 250 Hz (simavr cycles: deterministic)."""
    st = res.rig_report["stages"]["storage"]
    assert st["mean_pulse_cycles"] <= STORAGE_STAGE_REALTIME_MAX_CYCLES or not st["pulses"], (
        "storage stage %.1f ms per block (sd_crc32 on the AVR): the 250 Hz loop falls behind; "
        "see docs/budgets.md" % (st["mean_pulse_cycles"] / 16e3)
    )
