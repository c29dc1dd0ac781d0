"""SD end to end with the product image (`make firmware-sd`, `pio run -e uno`: SdFat's
SdSpiCard under the core's sd_fat32) on the virtual rig, with a card image formatted like
a user's card (strapdown.sim.make_sd_image: FAT32, 32 KiB clusters, 2.5 GiB sparse).

What a user relies on when they pull the card (docs/firmware.md "SD backend"):
one LOGnnnnn.BIN per run, fsck-clean, lossless at 250 Hz through a 250 ms card stall, the
same bytes as the serial stream, raw data equal to the rig's ground truth, fusion that
replays bit-exactly, and every block that reached the card readable after a power cut.

Needs the git-ignored SdFat copy and build/firmware/strapdown-sd.elf; skipped with the
reason otherwise (CI has no SdFat). The backend alone is also tested by
tests/rig/test_rig_sd.py::test_sd_backend_* with a small check firmware."""

import shutil
import subprocess

import numpy as np
import pytest
from test_firmware_helpers import FW_SD_ELF, SDFAT_DIR, assert_lossless_run, fsck_clean, read, run

from strapdown import core

RATE_HZ = 250
# `start` at 0.05 s, then the file (mount, directory scan, the preallocation's FAT chain:
# 64 FAT sectors x 2 copies on this card) and the MPU setup: sample 0 within 1 s
SD_START_OFFSET_MAX_S = 1.0


def _need_sd_build():
    if not SDFAT_DIR.is_dir():
        pytest.skip(f"SdFat not installed ({SDFAT_DIR} absent; see docs/firmware.md)")
    if not FW_SD_ELF.is_file():
        pytest.skip(f"{FW_SD_ELF} missing: run `make firmware-sd`")
    for tool in ("mkfs.vfat", "fsck.fat", "mcopy", "mdir"):
        if not shutil.which(tool):
            pytest.skip(f"needs {tool} (dosfstools, mtools)")


def _uart(tmp_path, name, lines):
    p = tmp_path / f"{name}-uart.txt"
    p.write_text("".join(f"@{t:g} {cmd}\n" for t, cmd in lines))
    return str(p)


def _sd_run(tmp_path, name, scenario, seconds, lines, **opts):
    _need_sd_build()
    from strapdown.sim.runner import make_sd_image

    img = make_sd_image(tmp_path / f"{name}.img")
    res = run(
        tmp_path,
        name,
        scenario,
        seconds=seconds,
        firmware=FW_SD_ELF,
        sd_image=str(img),
        uart_in=_uart(tmp_path, name, lines),
        **opts,
    )
    return res, img


def _files(img):
    out = subprocess.run(["mdir", "-b", "-i", str(img), "::"], capture_output=True, text=True).stdout
    return sorted(l.strip().lstrip(":/") for l in out.splitlines() if l.strip().upper().endswith(".BIN"))


def _file(img, name, dst):
    subprocess.run(["mcopy", "-o", "-i", str(img), f"::{name}", str(dst)], check=True, capture_output=True)
    import strapdown

    return strapdown.read_log(str(dst))


def _verify(log):
    from strapdown.log.verify import verify_log

    rep = verify_log(log)
    return rep["ok"], "; ".join(f"{c['name']}: {c['detail']}" for c in rep["checks"] if c["ok"] is False)


@pytest.fixture(scope="module")
def sd_static(tmp_path_factory):
    t = tmp_path_factory.mktemp("sd")
    return _sd_run(t, "static", "static", 4.0, [(0.05, "start"), (3.4, "stop")])


@pytest.fixture(scope="module")
def sd_paper_both(tmp_path_factory):
    t = tmp_path_factory.mktemp("sd")
    return _sd_run(
        t,
        "paper",
        "paper",
        4.0,
        [(0.05, "set backend both"), (0.1, "start"), (3.4, "stop")],
        scenario_options={"errors": "none"},
    )


def test_one_fsck_clean_file_per_run_that_is_the_whole_log(sd_static):
    res, img = sd_static
    assert _files(img) == ["LOG00001.BIN"]
    ok, out = fsck_clean(img)
    assert ok, out
    log = read(res)
    h = log.header
    assert h.storage_backend == "sd" and h.run_number == 1
    assert h.sample_rate_hz == RATE_HZ and h.mpu_whoami == 0x68
    integ = log.integrity
    # stopped: the file was truncated to its blocks (no erased tail, no torn block)
    assert integ.trailing_erased_blocks == 0 and not integ.torn_tail
    assert integ.file_size % 512 == 0
    ok, why = _verify(log)
    assert ok, why


def test_sd_run_is_lossless_and_counts_every_sample(sd_static):
    res, _ = sd_static
    log = read(res)
    # `stop` at 3.4 s flushes the open block: every sample up to it is in the file
    assert_lossless_run(log, 3.4, RATE_HZ, SD_START_OFFSET_MAX_S)
    assert res.rig_report["sd"]["write_errors"] == 0


def test_sd_file_and_serial_stream_carry_the_same_blocks(sd_paper_both):
    res, _ = sd_paper_both
    import strapdown

    log = read(res)
    assert log.header.storage_backend == "both"
    assert len(log.records) > 500
    ser = strapdown.read_log(f"{res.out_dir}/log.bin")  # the serial stream
    np.testing.assert_array_equal(ser.sample_index, log.sample_index)
    np.testing.assert_array_equal(ser.records, log.records)
    assert ser._header_raw == log._header_raw and len(log._header_raw) == 512  # the header block too


def test_sd_raw_records_match_ground_truth_and_fusion_replays(sd_paper_both):
    res, _ = sd_paper_both
    sim = __import__("strapdown.sim", fromlist=["truth_at"])
    log = read(res)
    assert log.integrity.lost_samples == 0 and log.integrity.sample_gaps == []
    tr = sim.truth_at(log, res.truth_path, res.rig_report)
    h = log.header
    rec = log.records
    assert np.max(np.abs(rec["accel"] - np.asarray(tr["specific_force_g"]) * h.lsb_per_g)) <= 2.0
    assert np.max(np.abs(rec["gyro"] - np.asarray(tr["rate_dps"]) * h.lsb_per_dps)) <= 2.0
    fixed = core.replay_fixed(log)
    np.testing.assert_array_equal(fixed["cf_bam16"], rec["cf"])
    np.testing.assert_array_equal(fixed["kf_bam16"], rec["kf"])


def test_a_250ms_card_stall_loses_nothing(tmp_path):
    # the SD specification's maximum write-busy time; the MPU FIFO (85 samples, 340 ms)
    # holds the samples meanwhile (docs/firmware.md "buffering")
    res, img = _sd_run(
        tmp_path, "stall", "static", 4.0, [(0.05, "start"), (3.4, "stop")], faults=["sd-stall@2.0+250"]
    )
    assert res.rig_report["sd"]["stalls_applied"] == 1
    log = read(res)
    integ = log.integrity
    assert integ.lost_samples == 0 and integ.fifo_overflows == 0 and integ.sample_gaps == []
    assert integ.bad_blocks == [] and integ.sequence_gaps == []
    ok, out = fsck_clean(img)
    assert ok, out


def test_each_run_gets_the_next_file(tmp_path):
    res, img = _sd_run(
        tmp_path, "runs", "static", 4.0, [(0.05, "start"), (1.5, "stop"), (2.0, "start"), (3.4, "stop")]
    )
    assert _files(img) == ["LOG00001.BIN", "LOG00002.BIN"]
    ok, out = fsck_clean(img)
    assert ok, out
    for k, name in enumerate(("LOG00001.BIN", "LOG00002.BIN"), start=1):
        log = _file(img, name, tmp_path / name)
        assert log.header.run_number == k
        assert log.integrity.lost_samples == 0 and log.sample_index[0] == 0
        ok, why = _verify(log)
        assert ok, (name, why)


def test_power_cut_keeps_every_block_that_reached_the_card(tmp_path):
    # no `stop`: the rig ends mid-run, as a battery dying would. The directory entry
    # already holds the preallocated size; the blocks written are all readable.
    res, img = _sd_run(tmp_path, "cut", "static", 3.0, [(0.05, "start")])
    ok, out = fsck_clean(img)
    assert ok, out
    log = read(res)
    integ = log.integrity
    assert integ.bad_blocks == [] and integ.lost_samples == 0 and integ.sample_gaps == []
    assert integ.trailing_erased_blocks > 0  # the unused preallocation reads erased
    written = res.rig_report["sd"]["blocks_written"]
    # data blocks + header in the file; the rest of the card writes were FAT/dir/FSInfo
    assert 0 < integ.valid_blocks <= written
    ok, why = _verify(log)
    assert ok, why


def test_after_a_power_cut_the_logger_starts_the_next_file_by_itself(tmp_path):
    # battery operation: run 1 ends by a power cut; on the next power-up the firmware
    # autostarts (autostart_s 5 s, default) into LOG00002.BIN with the reset cause in its
    # header, and LOG00001.BIN still holds every block of run 1
    res1, img = _sd_run(tmp_path, "before", "static", 2.5, [(0.05, "start")])
    run(tmp_path, "after", "static", seconds=8.0, firmware=FW_SD_ELF, sd_image=str(img), start="autostart")
    assert _files(img) == ["LOG00001.BIN", "LOG00002.BIN"]
    ok, out = fsck_clean(img)
    assert ok, out
    first = _file(img, "LOG00001.BIN", tmp_path / "1.bin")
    second = _file(img, "LOG00002.BIN", tmp_path / "2.bin")
    assert first.header.run_number == 1 and second.header.run_number == 2
    assert second.header.reset_cause_names == ["power-on"]
    t0 = second.header.start_mcu_time_us / 1e6
    assert 5.0 <= t0 < 5.0 + SD_START_OFFSET_MAX_S  # autostart after 5 s
    for log in (first, second):
        assert log.integrity.lost_samples == 0 and log.integrity.sample_gaps == []
        assert log.integrity.bad_blocks == []
        ok, why = _verify(log)
        assert ok, why
    assert len(first.records) > 250 and len(second.records) > 500


def test_sd_image_load_within_the_budget(tmp_path):
    # the budget: whole-loop CPU load <= 25 % at 250 Hz, steady state (after the KF's ~7 s
    # covariance transient), the product image logging to the card (default backend sd);
    # 1 - sleep / cycles from the rig (strapdown.sim.runner.cpu_load). Measured 0.246.
    from strapdown.sim.runner import run_loads

    res, img = _sd_run(tmp_path, "load", "paper", 11.5, [(0.05, "start"), (11.2, "stop")])
    log = _file(img, "LOG00001.BIN", tmp_path / "load.bin")
    assert log.integrity.lost_samples == 0 and log.integrity.fifo_overflows == 0
    steady, _ = run_loads(res.rig_report, log.header.start_mcu_time_us / 1e6, 11.1)
    assert steady is not None and steady <= 0.25, steady
