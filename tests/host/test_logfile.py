"""strapdown.log.Log: round trip with the Python writer and every recovery case of
docs/log-format.md §8 (torn tail, erased tail, bad blocks, cut files, serial garbage,
duplicates, foreign runs, not-a-log, unknown major version)."""

import numpy as np
import pytest

import strapdown
from strapdown.errors import LogFormatError
from strapdown.log import Log
from strapdown.log import format as lf
from strapdown.log import writer as lw

B = lf.BLOCK_SIZE
N = 95  # 10 data blocks: 9 full + 1 partial END block


@pytest.fixture(scope="module")
def recs():
    return lw.make_records(N, seed=3)


@pytest.fixture(scope="module")
def good(recs):
    return lw.make_log(recs, run_number=7)


def blocks_of(data):
    return [data[i : i + B] for i in range(0, len(data), B)]


def test_round_trip_file(tmp_path, recs, good):
    p = tmp_path / "LOG00007.BIN"
    p.write_bytes(good)
    log = strapdown.read_log(p)
    np.testing.assert_array_equal(log.records, recs)
    np.testing.assert_array_equal(log.sample_index, np.arange(N))
    rep = log.integrity
    assert rep.ok and rep.valid_blocks == 10 and rep.records == N and rep.total_blocks == 11
    assert rep.stopped_cleanly and rep.header_ok and not rep.resynced
    assert log.header.run_number == 7 and log.header.sample_rate_hz == 250
    assert log.segments() == [(0, N)]
    assert log.clock["rate_hz"] == pytest.approx(250.0)
    np.testing.assert_allclose(log.time_s, np.arange(N) / 250.0)
    assert log.accel_mps2.shape == (N, 3) and log.gyro_dps.shape == (N, 3)
    assert np.isfinite(log.baro_pa).all()
    assert len(log) == N
    assert log.blocks["offset"].tolist() == [B * (i + 1) for i in range(10)]


def test_clock_fit_recovers_a_crystal_error_across_the_32bit_wrap(recs):
    # MPU clock 0.3 % fast, micros() starts 30 ms before its wrap.
    data = lw.make_log(lw.make_records(2000), rate_hz=250.75, t0_us=2**32 - 30000)
    log = Log.from_bytes(data)
    assert log.clock["rate_hz"] == pytest.approx(250.75, rel=1e-6)
    assert log.clock["residual_max_us"] < 1.0


def test_sample_gaps_and_segments():
    idx = np.r_[0:25, 40:60, 61:70]
    log = Log.from_bytes(lw.make_log(lw.make_records(len(idx)), sample_index=idx))
    assert log.integrity.sample_gaps == [(25, 40), (60, 61)]
    assert log.integrity.missing_samples == 16
    assert log.segments() == [(0, 25), (25, 45), (45, 54)]
    np.testing.assert_array_equal(log.sample_index, idx)


@pytest.mark.parametrize("fill", [0x00, 0xFF])
def test_trailing_erased_blocks_of_a_preallocated_file(good, recs, fill):
    log = Log.from_bytes(good + bytes([fill]) * (B * 6))
    np.testing.assert_array_equal(log.records, recs)
    assert log.integrity.trailing_erased_blocks == 6
    assert log.integrity.bad_blocks == [] and log.integrity.ok


def test_torn_last_block(good, recs):
    cut = good + lw.data_block(recs[:3], seq=10, first_sample_index=N, mcu_time_us=0, run_number=7)[:300]
    log = Log.from_bytes(cut)
    np.testing.assert_array_equal(log.records, recs)
    assert log.integrity.torn_tail and log.integrity.torn_tail_bytes == 300
    assert not log.integrity.ok


def test_corrupted_block_in_the_middle_is_named(good, recs):
    d = bytearray(good)
    d[4 * B + 200] ^= 0x40  # data block seq 3 (file block 4)
    log = Log.from_bytes(bytes(d))
    assert log.integrity.bad_blocks == [(4, 4 * B, "crc mismatch")]
    assert log.integrity.sequence_gaps == [(2, 1)]
    assert log.integrity.sample_gaps == [(30, 40)]
    keep = np.r_[0:30, 40:N]
    np.testing.assert_array_equal(log.records, recs[keep])


def test_garbage_and_erased_blocks_in_the_middle(good, recs):
    bl = blocks_of(good)
    bl[2] = b"\x55" * B  # no magic at all
    bl[5] = b"\xff" * B  # never written
    log = Log.from_bytes(b"".join(bl))
    reasons = {i: r for i, _, r in log.integrity.bad_blocks}
    assert reasons[2].startswith("no block magic")
    assert reasons[5].startswith("erased")
    assert log.integrity.trailing_erased_blocks == 0
    assert len(log.records) == N - 20


def test_header_damaged_data_still_decoded_but_header_contributes_nothing(good, recs):
    d = bytearray(good)
    d[10] ^= 0xFF  # firmware version text: CRC fails, scales still consistent
    log = Log.from_bytes(bytes(d))
    np.testing.assert_array_equal(log.records, recs)
    assert not log.integrity.header_ok and log.header is None and not log.damaged_header.crc_ok
    assert log.integrity.header_crc_bad and not log.integrity.header_missing
    assert log.integrity.bad_blocks == [(0, 0, "header block crc mismatch")]
    with pytest.raises(LogFormatError, match="damaged"):
        _ = log.accel_g  # even a plausible damaged header is not used
    assert np.isnan(log.baro_pa).all() and log.integrity.verdict() == "FAIL"


@pytest.mark.parametrize("pos,val", [(48, 0), (52, 0), (30, 11), (44, 9)])
def test_implausible_damaged_header_is_not_used_for_units(good, recs, pos, val):
    d = bytearray(good)
    d[pos : pos + 4] = bytes([val, 0, 0, 0])  # scale factor / layout / range code garbage, CRC fails
    log = Log.from_bytes(bytes(d))
    np.testing.assert_array_equal(log.records, recs)
    assert log.header is None and log.damaged_header is not None
    with pytest.raises(LogFormatError):
        _ = log.gyro_dps
    assert log.integrity.bad_blocks == [(0, 0, "header block crc mismatch")]


def test_damaged_header_with_a_foreign_major_byte_keeps_the_data(good, recs):
    d = bytearray(good)
    d[4] = 9  # major version byte hit, CRC fails
    log = Log.from_bytes(bytes(d))
    np.testing.assert_array_equal(log.records, recs)
    assert log.header is None


def test_header_missing_raw_data_kept_units_refused(good, recs):
    log = Log.from_bytes(good[B:])  # capture started after the header block
    np.testing.assert_array_equal(log.records, recs)
    assert log.header is None and not log.integrity.header_ok
    np.testing.assert_allclose(log.cf_deg, recs["cf"].astype(float) * 180 / 32768)  # needs no header
    with pytest.raises(LogFormatError, match="header block missing"):
        _ = log.accel_mps2


def test_serial_capture_with_text_between_blocks_resyncs(good, recs):
    parts = [b"# strapdown booting\r\n"]
    for k, blk in enumerate(blocks_of(good)):
        parts.append(blk)
        if k % 3 == 1:
            parts.append(b"ok status\n")
    log = Log.from_bytes(b"".join(parts))
    np.testing.assert_array_equal(log.records, recs)
    assert log.integrity.resynced and log.integrity.bad_blocks == []
    assert "# strapdown booting" in log.integrity.text_lines and "ok status" in log.integrity.text_lines
    assert log.integrity.garbage_bytes == sum(len(p) for p in parts) - len(good)


def test_serial_capture_with_a_damaged_block_and_a_lost_stretch(good, recs):
    bl = blocks_of(good)
    damaged = bytearray(bl[3])
    damaged[100] ^= 1
    stream = (
        b"xx"
        + bl[0]
        + bl[1]
        + b"\n"
        + bl[2]
        + bytes(damaged)
        + b"junk"
        + bl[4][:200]
        + bl[5]
        + b"".join(bl[6:])
    )
    log = Log.from_bytes(stream)
    offs = {r: o for _, o, r in log.integrity.bad_blocks}
    assert offs["crc mismatch"] == 2 + 3 * B + 1
    assert log.integrity.resynced
    np.testing.assert_array_equal(log.records, recs[np.r_[0:20, 40:N]])
    assert log.integrity.sequence_gaps == [(1, 2)]


def test_duplicated_blocks_are_dropped_and_reported(good, recs):
    bl = blocks_of(good)
    data = b"".join(bl[:6] + bl[4:6] + bl[6:])  # a reconnect replayed two blocks
    log = Log.from_bytes(data)
    np.testing.assert_array_equal(log.records, recs)
    assert [(i, s) for i, _, s in log.integrity.duplicate_blocks] == [(6, 3), (7, 4)]
    assert not log.integrity.ok


def test_stale_blocks_of_another_run_are_not_mixed_in(good, recs):
    old = lw.make_log(lw.make_records(200, seed=9), run_number=6)
    data = good + old[len(good) :]  # old run's blocks behind the new ones
    log = Log.from_bytes(data)
    np.testing.assert_array_equal(log.records, recs)
    assert log.integrity.other_run_blocks == 10
    assert all(r == "block of another run" for _, _, r in log.integrity.bad_blocks)


def test_firmware_counters_and_status_flags():
    r = lw.make_records(30)
    data = lw.header_block(run_number=1) + b"".join(
        lw.data_block(
            r[i * 10 : (i + 1) * 10],
            seq=i,
            first_sample_index=i * 13,
            mcu_time_us=i * 13 * 4000,
            status=lf.BLK_BARO_MISSING if i == 1 else 0,
            lost_samples=3 * i,
            fifo_overflows=i,
        )
        for i in range(3)
    )
    rep = Log.from_bytes(data).integrity
    assert rep.lost_samples == 6 and rep.fifo_overflows == 2
    assert rep.to_dict()["status_flag_names"] == ["baro_missing"]
    assert not rep.stopped_cleanly and not rep.ok


def test_empty_end_block_is_valid():
    data = lw.make_log(lw.make_records(20), end=False) + lw.data_block(
        [], seq=2, first_sample_index=20, mcu_time_us=80000, block_type=lf.BLOCK_END
    )
    log = Log.from_bytes(data)
    assert len(log.records) == 20 and log.integrity.stopped_cleanly and log.integrity.bad_blocks == []


@pytest.mark.parametrize(
    "payload", [b"hello world\n" * 100, bytes(4096), b"\xff" * 2048, b"SDLD" + bytes(600)]
)
def test_not_a_log_is_a_clear_error(tmp_path, payload):
    p = tmp_path / "x.bin"
    p.write_bytes(payload)
    with pytest.raises(LogFormatError, match="not a Strapdown log"):
        strapdown.read_log(p)


def test_empty_and_missing_files(tmp_path):
    p = tmp_path / "empty.bin"
    p.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty"):
        strapdown.read_log(p)
    with pytest.raises(LogFormatError, match="cannot read"):
        strapdown.read_log(tmp_path / "nope.bin")


def test_unknown_major_version_is_rejected_clearly(recs):
    data = lw.header_block(version=(2, 0)) + lw.make_log(recs)[B:]
    with pytest.raises(LogFormatError, match=r"unsupported Strapdown log format version 2\.0"):
        Log.from_bytes(data)


def test_newer_minor_version_is_accepted(recs):
    log = Log.from_bytes(lw.make_log(recs, run_id=0x1234ABCD, header_kwargs=dict(version=(1, 7))))
    assert log.header.format_version == (1, 7)
    assert len(log.records) == N


def test_every_cut_point_decodes_every_complete_block(good, recs):
    for cut in list(range(1, 3 * B + 7)) + list(range(len(good) - 600, len(good) + 1, 7)):
        if cut < B:
            # Only part of the header: nothing to decode.
            with pytest.raises(LogFormatError):
                Log.from_bytes(good[:cut])
            continue
        log = Log.from_bytes(good[:cut])
        full = cut // B - 1
        assert log.integrity.valid_blocks == full
        n = min(10 * full, N)
        np.testing.assert_array_equal(log.records, recs[:n])
        assert log.integrity.torn_tail == (cut % B > 0)  # even 1-3 bytes of a block


def test_to_pandas(good):
    pd = pytest.importorskip("pandas")
    df = Log.from_bytes(good).to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == N
    assert {
        "time_s",
        "ax_mps2",
        "gz_dps",
        "cf_roll_deg",
        "kf_heading_deg",
        "qw",
        "valid",
        "block_status",
    } <= set(df.columns)


def test_integrity_dict_is_json_serialisable(good):
    import json

    rep = Log.from_bytes(good[:-100]).integrity
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["torn_tail"] and "bad_blocks" in d and d["ok"] is False
    assert "torn" in rep.summary()
