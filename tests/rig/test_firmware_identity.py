"""What the log says of itself and of the chips (log format 1.2, docs/log-format.md): every
run has its own identity in the header and in every data block, serial runs too; the
header states the settings the sensors hold, read back at `start` (docs/firmware.md
"Start of a run")."""

import struct
from pathlib import Path

import numpy as np
import pytest
from test_firmware_helpers import read, run, text_lines

HDR_RUN_ID, HDR_BOOT_COUNT, BLK_RUN_ID = 196, 200, 24


def _ids(path):
    """(header run_id, header boot_count, [run_id of every data block]) from the raw file."""
    data = Path(path).read_bytes()
    assert data[:4] == b"SDLH" and data[5] == 2, "not a format 1.2 header"
    run_id, boot = struct.unpack_from("<II", data, HDR_RUN_ID)
    blocks = [
        struct.unpack_from("<I", data, o + BLK_RUN_ID)[0]
        for o in range(512, len(data) - 511, 512)
        if data[o : o + 4] == b"SDLD"
    ]
    return run_id, boot, blocks


def _uart(tmp_path, lines):
    p = tmp_path / "uart-in.txt"
    p.write_text("".join(f"@{t:g} {c}\n" for t, c in lines))
    return str(p)


def test_serial_runs_of_one_boot_have_distinct_identities(tmp_path):
    """Three runs on the serial line in one boot (same run number: the boot counter): each
    header has a non-zero run_id that all its blocks carry, and no two runs share one."""
    uart = _uart(
        tmp_path,
        [(0.05, "start"), (0.9, "stop"), (1.1, "start"), (1.9, "stop"), (2.1, "start"), (2.9, "stop")],
    )
    res = run(tmp_path, "three", "static", seconds=3.2, uart_in=uart)
    logs = [res.log_path] + list(res.extra_logs)
    assert len(logs) == 3, logs
    seen = []
    for p in logs:
        run_id, boot, blocks = _ids(p)
        assert run_id != 0  # boot: 0 on an erased EEPROM
        assert blocks and all(b == run_id for b in blocks), (hex(run_id), {hex(b) for b in blocks})
        log = read(type(res)(**{**res.__dict__, "log_path": p}))
        assert log.integrity.bad_blocks == [] and log.integrity.stopped_cleanly
        seen.append((run_id, boot, log.header.run_number))
    assert len({s[0] for s in seen}) == 3, seen  # three identities
    assert len({s[1] for s in seen}) == 1  # one boot
    assert len({s[2] for s in seen}) == 1  # one run number


def test_a_block_of_another_run_is_refused_by_identity(tmp_path):
    """A data block of another run spliced in with this run's sequence number and sample
    index (a stale block on a reused card) is not taken: its run_id differs."""
    res = run(tmp_path, "a", "static", seconds=1.5)
    # the other recording: an earlier boot of the same logger (boot counter 5 in EEPROM,
    # address 1020). (Two power-ups of the rig from an erased EEPROM are identical, SRAM
    # included, so they would share an identity; real SRAM starts in a random state.)
    ee = tmp_path / "ee.bin"
    ee.write_bytes(b"\xff" * 1020 + struct.pack("<I", 5))
    other = run(tmp_path, "b", "static", seconds=1.5, seed=2, eeprom=str(ee))
    assert _ids(other.log_path)[1] == 6
    a, b = bytearray(Path(res.log_path).read_bytes()), Path(other.log_path).read_bytes()
    assert _ids(res.log_path)[0] != _ids(other.log_path)[0]
    a[3 * 512 : 4 * 512] = b[3 * 512 : 4 * 512]  # same seq, same index, other run
    spliced = tmp_path / "spliced.bin"
    spliced.write_bytes(bytes(a))
    import strapdown

    log = strapdown.read_log(str(spliced))
    assert log.integrity.other_run_blocks == 1
    assert (log.blocks["seq"] == 2).sum() == 0  # the foreign block is not data


def _gain_run(tmp_path, gain):
    uart = _uart(tmp_path, [(0.05, f"set mag_gain {gain}"), (0.1, "start")])
    res = run(tmp_path, f"g{gain}", "static", seconds=1.5, uart_in=uart)
    assert f"ok mag_gain {gain}" in text_lines(res)
    log = read(res)
    fresh = (log.records["flags"] & 1) != 0
    field_g = np.median(log.records["mag"][fresh].astype(float), axis=0) / log.header.lsb_per_gauss
    return res, log, field_g


@pytest.mark.parametrize("gain", [1, 5])
def test_mag_gain_set_before_start_reaches_the_chip(tmp_path, gain):
    """`set mag_gain N` then `start`: the HMC5883L's CRB holds gain N (the rig reads the
    register), the header says N with the datasheet scale, and the field the host decodes
    with it is the one a run at the power-up gain decodes (a header that misstated the
    gain was off by 1.26x at gain 1, 3.5x at gain 5)."""
    _, _, ref = _gain_run(tmp_path, 0)
    res, log, field = _gain_run(tmp_path, gain)
    assert res.rig_report["mag"]["crb"] == gain << 5
    h = log.header
    assert h.mag_gain == gain and h.settings["mag_gain"] == gain
    assert h.lsb_per_gauss == [1370, 1090, 820, 660, 440, 390, 330, 230][gain]
    np.testing.assert_allclose(field, ref, rtol=0.03, atol=0.004)


def test_mpu_ranges_in_the_header_are_the_chips(tmp_path):
    uart = _uart(tmp_path, [(0.05, "set gyro_range_dps 1000"), (0.2, "set accel_range_g 4"), (0.35, "start")])
    res = run(tmp_path, "ranges", "static", seconds=1.5, uart_in=uart)
    rep = res.rig_report["mpu"]
    h = read(res).header
    assert rep["gyro_fs_sel"] == 2 and rep["accel_afs_sel"] == 1
    assert h.settings["gyro_range"] == 2 and h.settings["accel_range"] == 1
    assert h.smplrt_div == rep["smplrt_div"] and h.dlpf_cfg == rep["dlpf_cfg"]
