"""Integrity classes of the log library: identity, header trust, header field checks, the
verdicts of `verify`, every command showing integrity, bounded memory, no tracebacks."""

import json
import math
import os
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

import strapdown
from strapdown import cli
from strapdown.log import Log, verify_log
from strapdown.log import format as lf
from strapdown.log import writer as lw

B = 512
N = 95


def fix_crc(b: bytearray, off: int = 0):
    struct.pack_into("<I", b, off + 508, zlib.crc32(bytes(b[off : off + 508])))


@pytest.fixture
def recs():
    return lw.make_records(N, seed=4)


@pytest.fixture
def good(recs):
    return lw.make_log(recs, run_number=7)


def checks(rep):
    return {c["name"]: c for c in rep["checks"]}


# ---- identity ---------------------------------------------------------------------------


def test_serial_runs_of_run_number_0_are_not_merged():
    a = lw.make_log(
        lw.make_records(40, seed=1), run_number=0, end=False, header_kwargs=dict(storage_backend=2)
    )
    b = lw.make_log(lw.make_records(40, seed=2), run_number=0, header_kwargs=dict(storage_backend=2))
    log = Log.from_bytes(a + b"ok start\n" + b)
    assert len(log.records) == 40 and log.integrity.extra_headers == 1
    assert log.integrity.foreign_blocks == (len(b) // B) - 1
    np.testing.assert_array_equal(log.records, lw.make_records(40, seed=1))


def test_blocks_before_the_header_are_an_earlier_run():
    late = lw.make_log(lw.make_records(30, seed=1), run_number=0)[B:]  # no header: a late capture
    new = lw.make_log(lw.make_records(30, seed=2), run_number=0)
    log = Log.from_bytes(late + new)
    np.testing.assert_array_equal(log.records, lw.make_records(30, seed=2))
    assert log.integrity.foreign_blocks == len(late) // B


def test_reversed_blocks_decode_in_sequence_order(good, recs):
    bl = [good[i : i + B] for i in range(0, len(good), B)]
    log = Log.from_bytes(bl[0] + b"".join(reversed(bl[1:])))
    np.testing.assert_array_equal(log.records, recs)
    assert log.integrity.reordered_blocks > 0 and np.all(np.diff(log.time_s) > 0)


# ---- header trust -----------------------------------------------------------------------


def test_bad_crc_header_contributes_nothing_and_every_command_warns(good, tmp_path, capsys):
    d = bytearray(good)
    d[96 + 24] ^= 0x04  # a calibration word (gyro bias): plausible, CRC now wrong
    p = tmp_path / "badhdr.bin"
    p.write_bytes(bytes(d))
    log = strapdown.read_log(p)
    assert log.header is None and log.integrity.header_crc_bad
    for view in ("accel_mps2", "gyro_dps", "mag_gauss", "temp_c"):
        with pytest.raises(strapdown.errors.LogFormatError):
            getattr(log, view)
    with pytest.raises(strapdown.errors.LogFormatError):
        log.calibrated()
    assert np.isnan(log.baro_pa).all()
    cols = log.columns()
    assert np.isnan(cols["ax_mps2"]).all() and not cols["valid"].any()
    assert cli.main(["export", str(p), "-o", str(tmp_path / "x.csv")]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning" in err and "DAMAGED" in err
    assert cli.main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "integrity     FAIL" in out and "damaged (CRC mismatch), not used" in out


@pytest.mark.parametrize(
    "field,off,size,value,qty",
    [
        ("accel_scale", 52, 4, 8192, "accel"),  # contradicts range code 0
        ("gyro_scale", 48, 4, 65500, "gyro"),
        ("mag_scale", 56, 4, 1370, "mag"),  # gain 0 of the settings: 1370; header says 1090 -> swap
        ("mag_kind", 46, 1, 7, "mag"),
        ("accel_range", 45, 1, 9, "accel"),
        ("layout", 30, 1, 11, "accel"),
        ("rate", 40, 2, 0, "rate"),
        ("rate", 40, 2, 65535, "rate"),
        ("temp_scale", 60, 2, 34001, "temp"),
        ("settings_mismatch", 99, 1, 2, "settings"),  # blob accel_range
    ],
)
def test_crc_valid_header_fields_are_checked(field, off, size, value, qty):
    blob = lw.default_settings_blob()
    s = lf.decode_settings(blob)
    s["mag_gain"] = 1  # header scale 1090
    h = bytearray(lw.header_block(settings_blob=lf.encode_settings(s)))
    if int.from_bytes(h[off : off + size], "little") == value:
        value ^= 1
    h[off : off + size] = value.to_bytes(size, "little")
    fix_crc(h)
    log = Log.from_bytes(
        bytes(h)
        + lw.make_log(lw.make_records(30), header_kwargs=dict(settings_blob=lf.encode_settings(s)))[B:]
    )
    assert log.integrity.header_ok and log.integrity.header_errors, log.integrity.header_flags
    assert field in [n for n, _ in log.integrity.header_errors]
    assert qty in log.header.unknown and not log.known(qty)
    assert log.integrity.verdict() == "FAIL"
    if qty in ("accel", "gyro", "mag", "temp"):
        view = {"accel": "accel_mps2", "gyro": "gyro_dps", "mag": "mag_gauss", "temp": "temp_c"}[qty]
        with pytest.raises(strapdown.errors.LogFormatError, match="header field error"):
            getattr(log, view)


def test_a_clean_header_has_no_errors_or_flags(good):
    log = Log.from_bytes(good)
    assert log.integrity.header_errors == [] and log.integrity.header_flags == []
    assert log.integrity.verdict() == "OK"


# ---- verify verdicts ----------------------------------------------------------------------


def verdict_codes(log):
    return {c: lvl for lvl, c, _ in log.integrity.verdicts()}


def test_verdict_stopped_cleanly(good):
    assert verdict_codes(Log.from_bytes(good)) == {"stopped_cleanly": "OK"}


def test_verdict_power_cut_is_warn_with_what_was_recovered(recs):
    data = lw.make_log(recs, end=False) + b"\xff" * (B * 8)  # preallocated, no END
    log = Log.from_bytes(data)
    v = verdict_codes(log)
    assert v == {"no_end": "WARN"}
    rep = verify_log(log, replay=False)
    assert rep["ok"] and rep["verdict"] == "WARN"
    assert f"{N} samples recovered" in checks(rep)["run"]["detail"]


def test_verdict_truncated_at_a_block_boundary_fails(good):
    for k in (2, 5, len(good) // B - 1):
        log = Log.from_bytes(good[: k * B])  # an SD file copied short: no erased tail, no END
        assert verdict_codes(log)["truncated"] == "FAIL"
        assert not verify_log(log, replay=False)["ok"]


@pytest.mark.parametrize("cut", [1, 2, 3, 300])
def test_verdict_torn_tail_even_1_to_3_bytes(good, cut):
    log = Log.from_bytes(good + good[B : B + cut])
    assert log.integrity.torn_tail and log.integrity.torn_tail_bytes == cut
    assert verdict_codes(log)["torn_tail"] == "WARN"


def test_verdict_blocks_flagged_by_the_firmware_name_flags_and_samples(recs):
    st = np.zeros(N, np.int64)
    st[20:30] = lf.BLK_FIFO_OVERFLOW | lf.BLK_LOW_STACK
    st[50:60] = lf.BLK_MAG_MISSING
    log = Log.from_bytes(lw.make_log(recs, status=st))
    v = verdict_codes(log)
    assert v["status_fifo_overflow"] == "FAIL" and v["status_low_stack"] == "FAIL"
    assert v["status_mag_missing"] == "WARN"
    assert log.integrity.status_flag_samples == {"fifo_overflow": 10, "low_stack": 10, "mag_missing": 10}
    c = checks(verify_log(log, replay=False))["status"]
    assert c["level"] == "FAIL" and "fifo_overflow (10 samples)" in c["detail"]


def test_verdict_end_in_the_middle_v12():
    data = bytearray(lw.make_log(lw.make_records(50), run_id=0x1234567))
    data[3 * B + 17] = lf.BLOCK_END
    fix_crc(data, 3 * B)
    log = Log.from_bytes(bytes(data))
    assert len(log.records) == 50 and verdict_codes(log)["end_in_middle"] == "FAIL"


def test_verdict_foreign_blocks_mixed_in_fail_stale_tail_warns():
    a = lw.make_log(lw.make_records(60, seed=1), run_id=0xAAAA0001, end=False)
    b = lw.make_log(lw.make_records(80, seed=2), run_id=0xBBBB0002)
    mixed = a[: 3 * B] + b[3 * B : 4 * B] + a[4 * B :]
    log = Log.from_bytes(mixed)
    assert verdict_codes(log)["foreign"] == "FAIL" and log.integrity.foreign_blocks == 1
    tail = a + b[len(a) :]
    log = Log.from_bytes(tail)
    assert verdict_codes(log)["stale_tail"] == "WARN" and len(log.records) == 60


def _timed_log(shift_after_us=0.0, ppm=0.0, n=5000):
    """A 250 Hz run with an outage gap at sample 2000 (100 samples, counted), block times
    from a clock `ppm` fast, and the blocks after the gap stamped `shift_after_us` early."""
    recs = lw.make_records(n)
    idx = np.arange(n, dtype=np.int64)
    idx[2000:] += 100
    blocks, hdr = [], lw.header_block(run_number=1)
    i = seq = 0
    while i < n:
        j = min(i + 10, n)
        if i < 2000 < j:
            j = 2000
        t = idx[i] * 4000.0 * (1 + ppm * 1e-6) + (-shift_after_us if idx[i] >= 2100 else 0)
        blocks.append(
            lw.data_block(
                recs[i:j],
                seq=seq,
                first_sample_index=int(idx[i]),
                mcu_time_us=int(round(t)),
                lost_samples=100 if idx[i] >= 2100 else 0,
                block_type=lf.BLOCK_END if j == n else lf.BLOCK_DATA,
            )
        )
        i, seq = j, seq + 1
    return Log.from_bytes(hdr + b"".join(blocks))


def test_timestamp_check_fails_on_a_shift_after_an_outage():
    good = checks(verify_log(_timed_log(0.0, ppm=100.0), replay=False))["timestamps"]
    assert good["ok"] and good["jitter_max_us"] < 5
    for ppm in (0.0, 509.0):  # the outage finding: +509 ppm, ~1.4 ms jitter
        bad = _timed_log(2700.0, ppm=ppm)
        c = checks(verify_log(bad, replay=False))["timestamps"]
        assert len(bad.records) == 5000  # the reader keeps them: the firmware's word
        assert not c["ok"] and "not the sample instants" in c["detail"]
        assert c["jitter_max_us"] > 1000 > c["tolerance_us"]
        assert c["tolerance_us"] == pytest.approx(100 + abs(c["rate_ppm"]) * 1e-6 * 85 * 4000, rel=1e-6)


# ---- command behaviour ------------------------------------------------------------------


@pytest.fixture
def log_file(tmp_path, good):
    p = tmp_path / "log.bin"
    p.write_bytes(good)
    return p


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0", "x"])
def test_option_values_are_validated(log_file, value, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["verify", str(log_file), "--no-replay", "--stuck-s", value])
    assert e.value.code == 2 and "stuck-s" in capsys.readouterr().err


def test_export_output_traps_are_one_line(log_file, tmp_path, capsys):
    for out, what in (
        (str(tmp_path), "is a directory"),
        (str(tmp_path / "no" / "x.csv"), "does not exist"),
        (str(log_file), "refusing to overwrite"),
    ):
        assert cli.main(["export", str(log_file), "-o", out]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and what in err, err
    assert log_file.read_bytes()[:4] == b"SDLH"
    if os.path.exists("/dev/full"):
        assert cli.main(["export", str(log_file), "-o", "/dev/full"]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "cannot write" in err


def test_plot_output_that_is_a_file_is_refused(log_file, tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert cli.main(["plot", str(log_file), "-o", str(f)]) == 1
    assert "not a directory" in capsys.readouterr().err


def test_pipes_and_stdin_are_read(log_file, tmp_path, good):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    writer = subprocess.Popen(["sh", "-c", f"cat '{log_file}' > '{fifo}'"])
    cp = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "info", "--json", str(fifo)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    writer.wait(timeout=60)
    assert cp.returncode == 0, cp.stderr
    assert json.loads(cp.stdout)["samples"] == N
    cp = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "info", "--json", "-"],
        input=good,
        capture_output=True,
        env=env,
        timeout=60,
    )
    assert cp.returncode == 0 and json.loads(cp.stdout)["samples"] == N
    cp = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "info", "-"],
        input=b"",
        capture_output=True,
        env=env,
        timeout=60,
    )
    assert cp.returncode == 1 and b"empty" in cp.stderr and cp.stderr.count(b"\n") == 1


def test_export_carries_validity_and_flag_columns(log_file, tmp_path):
    out = tmp_path / "x.npz"
    assert cli.main(["export", str(log_file), "-o", str(out)]) == 0
    z = np.load(out)
    assert z["valid"].all() and "block_status" in z and str(z["integrity"]) == "OK"


def test_info_prints_the_integrity_summary(log_file, capsys):
    assert cli.main(["info", str(log_file)]) == 0
    out = capsys.readouterr().out
    assert "integrity     OK" in out and "stopped cleanly" in out


# ---- bounded memory ---------------------------------------------------------------------


def test_sparse_card_image_is_read_in_bounded_memory(tmp_path, good):
    img = tmp_path / "card.img"
    with open(img, "wb") as fh:
        fh.write(good)
        fh.truncate(4 << 30)  # 4 GiB, sparse
    code = (
        "import resource, strapdown; l = strapdown.read_log(%r); "
        "print(len(l.records), l.integrity.trailing_erased_blocks, "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)" % str(img)
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    cp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    n, erased, rss_kib = map(int, cp.stdout.split())
    assert n == N and erased == (4 << 30) // B - len(good) // B
    assert rss_kib < 256 * 1024


def test_chunked_reading_equals_reading_at_once(good, recs):
    data = good + b"ok\n" + good[B : 3 * B] + b"\xff" * 3000
    a = Log.from_bytes(data)
    import io

    b = Log(path="x", _fh=io.BytesIO(data), chunk_bytes=700)
    np.testing.assert_array_equal(a.records, b.records)
    assert a.integrity.to_dict() == b.integrity.to_dict()


def test_to_xarray_and_pandas(good):
    pytest.importorskip("xarray")
    log = Log.from_bytes(good)
    ds = log.to_xarray()
    assert ds.sizes["sample_index"] == N and ds.attrs["integrity"] == "OK"
    assert math.isclose(float(ds["ax_mps2"][0]), float(log.accel_mps2[0, 0]))
    df = log.to_pandas()
    assert len(df) == N and df.attrs["integrity"] == "OK"


def test_a_gap_counted_in_the_block_finished_early_is_the_firmwares_way():
    """The firmware finishes the block at a gap early and its lost counter may already hold
    the gap (seen on the rig after an MPU outage): nothing is rejected, nothing flagged."""
    r = lw.make_records(34)
    h = lw.header_block(run_number=1)
    blocks = [
        lw.data_block(r[0:10], seq=0, first_sample_index=0, mcu_time_us=0),
        lw.data_block(
            r[10:14],
            seq=1,
            first_sample_index=10,
            mcu_time_us=40000,
            lost_samples=63,
            status=lf.BLK_MPU_MISSING,
        ),
        lw.data_block(r[14:24], seq=2, first_sample_index=77, mcu_time_us=77 * 4000, lost_samples=63),
        lw.data_block(
            r[24:34],
            seq=3,
            first_sample_index=87,
            mcu_time_us=87 * 4000,
            lost_samples=63,
            block_type=lf.BLOCK_END,
        ),
    ]
    log = Log.from_bytes(h + b"".join(blocks))
    assert len(log.records) == 34 and log.integrity.inconsistent_blocks == 0
    assert log.integrity.lost_counter_mismatch == 0 and log.integrity.missing_samples == 63
    # the same counter on a FULL block cannot have been counted ahead: that block is not the firmware's
    blocks[1] = lw.data_block(r[10:20], seq=1, first_sample_index=10, mcu_time_us=40000, lost_samples=63)
    log = Log.from_bytes(
        h
        + b"".join(blocks[:2])
        + lw.data_block(r[20:30], seq=2, first_sample_index=20, mcu_time_us=80000, lost_samples=63)
    )
    assert log.integrity.inconsistent_blocks >= 1


def _shifted_index_log(block, shift, minor):
    """A format 1.`minor` log (a gap counted lost, a short END block) whose data block number
    `block` has its first_sample_index moved by `shift`, its CRC recomputed."""
    n = 127
    r = lw.make_records(n, seed=9)
    idx = np.arange(n, dtype=np.int64)
    idx[45:] += 13  # 13 samples lost, counted: a genuine gap
    kw = dict(version=(1, minor), run_number=7)
    good = lw.make_log(
        r,
        sample_index=idx,
        t0_us=1_000_000,
        run_number=7,
        header_kwargs=kw,
        run_id=0x5EED0001 if minor >= lf.MINOR_RUN_ID else None,
    )
    b = bytearray(good)
    o = (1 + block) * B
    first = int.from_bytes(b[o + 8 : o + 12], "little")
    b[o + 8 : o + 12] = ((first + shift) & 0xFFFFFFFF).to_bytes(4, "little")
    fix_crc(b, o)
    return good, bytes(b), dict(zip(idx.tolist(), (bytes(x) for x in r.view(np.uint8).reshape(n, -1))))


@pytest.mark.parametrize("minor", [1, 2])
@pytest.mark.parametrize("shift", [-3, -1, 1, 2])
def test_a_shifted_first_sample_index_with_a_valid_crc_is_never_presented(minor, shift):
    """One block's first_sample_index changed and its CRC recomputed: whatever block it is
    (first, around the gap, the last full one, the END block), no record is presented at
    an index that is not its own; the unchanged log, gap included, is accepted whole."""
    good, _, by_index = _shifted_index_log(0, 0, minor)
    log = Log.from_bytes(good)
    assert len(log.records) == 127 and log.integrity.inconsistent_blocks == 0
    assert log.integrity.missing_samples == 13 and log.integrity.lost_counter_mismatch == 0
    nblk = len(good) // B - 1
    for k in range(nblk):
        _, bad, _ = _shifted_index_log(k, shift, minor)
        log = Log.from_bytes(bad)
        raw = np.ascontiguousarray(log.records).view(np.uint8).reshape(len(log.records), -1)
        got = dict(zip(log.sample_index.tolist(), (bytes(x) for x in raw)))
        wrong = [i for i, rec in got.items() if by_index.get(i) != rec]
        assert not wrong, (k, shift, wrong[:5], log.integrity.summary())
        assert log.integrity.verdict() != "OK"


def test_a_shifted_end_block_keeps_the_block_before_it():
    """The END block's index one sample early (overlapping the block before): the END block
    is the odd one (the block before it follows its predecessor exactly), not that one."""
    good, bad, by_index = _shifted_index_log(13, -1, 1)
    log = Log.from_bytes(bad)
    assert len(log.records) == 125 and max(log.sample_index) == 137
    assert log.integrity.stale_tail_blocks == 1 and not log.integrity.stopped_cleanly
