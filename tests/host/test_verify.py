"""strapdown verify: integrity checks and bit-exact replay on good and damaged logs."""

import json
import struct
import zlib

import hostlog_util as u
import numpy as np
import pytest

from strapdown import cli, core, read_log
from strapdown.commands import verify
from strapdown.log import Log


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("verify")
    path, truth, arrays, _ = u.motion_log(str(d), seconds=12)
    return path


def run_json(capsys, path, *extra):
    rc = cli.main(["verify", str(path), "--json", *extra])
    out = capsys.readouterr().out
    return rc, json.loads(out)


def checks(rep):
    return {c["name"]: c for c in rep["checks"]}


def rewrite_crc(block: bytearray):
    block[508:512] = struct.pack("<I", zlib.crc32(bytes(block[:508])) & 0xFFFFFFFF)


def test_good_log_verifies_bit_exact(good, capsys):
    rc, rep = run_json(capsys, good)
    assert rc == 0 and rep["ok"]
    c = checks(rep)
    assert c["replay"]["ok"] and c["replay"]["verified_samples"] == 3000 and c["replay"]["mismatches"] == 0
    ref = c["replay"]["segments"][0]["ref_max_abs_diff_deg"]
    assert 0 <= ref["cf"] < 0.5 and 0 <= ref["kf"] < 0.5
    assert c["timestamps"]["rate_hz"] == pytest.approx(250.0, abs=1e-6)
    assert c["mag"]["fresh_rate_hz"] == pytest.approx(250 / 3, rel=0.01)


def test_text_output_and_exit_code(good, capsys):
    assert cli.main(["verify", str(good)]) == 0
    out = capsys.readouterr().out
    assert "PASS  replay" in out and "verify: OK" in out


def test_flipped_fused_value_is_detected_and_located(good, tmp_path, capsys):
    data = bytearray(open(good, "rb").read())
    blk = 7  # data block 6 (file block 7), record 3
    off = blk * 512 + 28 + 3 * 48 + 28 + 2  # cf pitch of record 3
    data[off] ^= 0x01
    b = bytearray(data[blk * 512 : (blk + 1) * 512])
    rewrite_crc(b)
    data[blk * 512 : (blk + 1) * 512] = b
    p = tmp_path / "flip.bin"
    p.write_bytes(bytes(data))
    rc, rep = run_json(capsys, p)
    assert rc == 1 and not rep["ok"]
    r = checks(rep)["replay"]
    assert r["mismatches"] == 1
    m = r["segments"][0]["first_mismatches"][0]
    assert m["sample"] == 63 and m["block"] == blk and m["fields"] == ["cf"]
    assert checks(rep)["blocks"]["ok"]  # the CRC is valid: only the replay sees it


def test_corrupted_middle_block_is_located_and_rest_not_replayable(good, tmp_path, capsys):
    data = bytearray(open(good, "rb").read())
    data[20 * 512 + 100] ^= 0xFF  # CRC now wrong in file block 20
    p = tmp_path / "bad.bin"
    p.write_bytes(bytes(data))
    rc, rep = run_json(capsys, p)
    assert rc == 1
    c = checks(rep)
    assert not c["blocks"]["ok"]
    assert [b["index"] for b in c["blocks"]["bad_blocks"]] == [20]
    assert c["blocks"]["bad_blocks"][0]["offset"] == 20 * 512
    assert not c["samples"]["ok"] and c["samples"]["missing_samples"] == 10
    r = c["replay"]
    segs = r["segments"]
    assert segs[0]["replayable"] and segs[0]["mismatches"] == 0 and segs[0]["records"] == 190
    assert not segs[1]["replayable"] and r["not_replayable_samples"] == 3000 - 200


def test_torn_tail_and_erased_tail(good, tmp_path, capsys):
    data = open(good, "rb").read()
    p = tmp_path / "torn.bin"
    p.write_bytes(data[:-300])
    rc, rep = run_json(capsys, p)
    # a power cut while writing: not a failure, not clean either; what was recovered is stated
    assert rc == 0 and rep["verdict"] == "WARN" and "torn" in checks(rep)["blocks"]["detail"]
    assert checks(rep)["run"]["level"] == "WARN" and "ended without END block" in checks(rep)["run"]["detail"]
    assert "samples recovered" in checks(rep)["run"]["detail"]
    p2 = tmp_path / "erased.bin"
    p2.write_bytes(data + b"\xff" * 512 * 3)
    rc, rep = run_json(capsys, p2)
    assert rc == 0, checks(rep)["blocks"]
    assert checks(rep)["blocks"]["trailing_erased_blocks"] == 3


def test_saturation_and_stuck_sensor_fail(tmp_path, capsys):
    arrays, _ = u.bench.synthetic_motion(8, seed=3)
    arrays["accel"][100:110, 0] = 32767
    arrays["gyro"][1000:1400] = arrays["gyro"][1000]  # 1.6 s frozen
    p = tmp_path / "sat.bin"
    u.bench.write_synthetic_log(str(p), arrays)
    rc, rep = run_json(capsys, p)
    c = checks(rep)
    assert rc == 1
    assert not c["saturation"]["ok"] and c["saturation"]["accel_saturated"] == 10
    assert not c["stuck"]["ok"] and c["stuck"]["stuck"]["gyro"]["from_sample"] == 1000
    assert c["replay"]["ok"]


def test_mag_freshness_fails_when_readings_stop(tmp_path, capsys):
    arrays, _ = u.bench.synthetic_motion(8, seed=3)
    arrays["mag_fresh"][500:] = 0
    p = tmp_path / "nomag.bin"
    u.bench.write_synthetic_log(str(p), arrays)
    rc, rep = run_json(capsys, p)
    assert rc == 1 and not checks(rep)["mag"]["ok"]


def test_timestamp_wrap_is_monotonic(tmp_path, capsys):
    arrays, _ = u.bench.synthetic_motion(8, seed=3)
    p = tmp_path / "wrap.bin"
    u.bench.write_synthetic_log(str(p), arrays, t0_us=(1 << 32) - 3_000_000)  # wraps after 3 s
    rc, rep = run_json(capsys, p)
    c = checks(rep)["timestamps"]
    assert rc == 0 and c["ok"] and c["wraps"] == 1 and c["rate_hz"] == pytest.approx(250, abs=1e-6)


def test_not_a_log_and_missing_file(tmp_path, capsys):
    p = tmp_path / "junk.bin"
    p.write_bytes(b"hello world\n" * 100)
    assert cli.main(["verify", str(p)]) != 0
    err = capsys.readouterr().err
    assert "not a Strapdown log" in err and err.count("\n") == 1
    assert cli.main(["verify", str(tmp_path / "nope.bin")]) != 0
    assert "no such file" in capsys.readouterr().err


def test_replay_binding_matches_logged_values_directly(good):
    log = read_log(good)
    fx = core.replay_fixed(log)
    assert np.array_equal(fx["cf_bam16"], log.records["cf"]) and np.array_equal(
        fx["kf_bam16"], log.records["kf"]
    )
    rf = core.replay_ref(log)
    assert np.max(np.abs(rf["cf_deg"] - log.cf_deg)) < 0.5
    with pytest.raises(core.CoreError):
        core.replay_fixed(log, settings_blob=b"\x00" * 10)


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(min_value=1, max_value=3000 * 48), flips=st.lists(st.integers(0, 10**6), max_size=4))
def test_mutated_or_truncated_logs_never_crash(good, tmp_path, capsys, cut, flips):
    data = bytearray(open(good, "rb").read()[: cut + 512])
    for f in flips:
        data[f % len(data)] ^= 0x5A
    p = tmp_path / "m.bin"
    p.write_bytes(bytes(data))
    rc = cli.main(["verify", str(p), "--json"])
    out, err = capsys.readouterr()
    assert rc in (0, 1)
    if out:
        rep = json.loads(out)
        assert rep["ok"] == (rc == 0)
    else:
        assert err.count("\n") == 1 and "error" in err


def test_samples_lost_before_the_filter_replay_across_the_gap(tmp_path, capsys):
    """The firmware's filter never saw lost samples: the replay continues over the gap."""
    arrays, _ = u.bench.synthetic_motion(6, seed=4)
    keep = np.ones(len(arrays["accel"]), bool)
    keep[500:537] = False  # a FIFO overflow dropped 37 samples
    kept = {k: v[keep] for k, v in arrays.items()}
    p = tmp_path / "lost.bin"
    u.bench.write_synthetic_log(str(p), kept, sample_index=np.flatnonzero(keep))
    rc, rep = run_json(capsys, p)
    c = checks(rep)
    assert rc == 1 and not c["samples"]["ok"] and c["samples"]["missing_samples"] == 37
    r = c["replay"]
    assert r["ok"] and r["verified_samples"] == keep.sum() and r["not_replayable_samples"] == 0
    assert r["segments"][1]["mode"] == "continued across the gap"


# ---- a log missing its header or its first data block (seq 0) is flagged, never silent


def test_missing_first_data_block_fails_sequence(good, tmp_path, capsys):
    data = open(good, "rb").read()
    p = tmp_path / "nofirst.bin"
    p.write_bytes(data[:512] + data[3 * 512 :])  # header kept, seq 0 and 1 cut out
    rc, rep = run_json(capsys, p)
    c = checks(rep)
    assert rc == 1 and not rep["ok"]
    assert c["blocks"]["ok"]  # every present block is fine
    s = c["sequence"]
    assert not s["ok"] and s["first_seq"] == 2 and s["missing_first_blocks"] == 2 and s["sequence_gaps"] == []
    assert "FIRST DATA BLOCK MISSING" in s["detail"] and "seq 2" in s["detail"] and "sample 20" in s["detail"]
    assert c["samples"]["first_sample_index"] == 20
    assert cli.main(["verify", str(p), "--no-replay"]) == 1
    assert "FAIL  sequence" in capsys.readouterr().out


def test_missing_header_is_named_missing_not_damaged(good, tmp_path, capsys):
    data = open(good, "rb").read()
    p = tmp_path / "nohdr.bin"
    p.write_bytes(data[512:])
    rc, rep = run_json(capsys, p)
    c = checks(rep)
    assert rc == 1 and not c["header"]["ok"] and c["header"]["header_missing"]
    assert "MISSING" in c["header"]["detail"] and c["sequence"]["ok"]
    assert not c["replay"]["ok"] and "header" in c["replay"]["detail"]
    log = read_log(str(p))
    assert log.integrity.header_missing and log.integrity.missing_first_blocks == 0
    # a damaged header is reported as damaged, not missing
    d = bytearray(data)
    d[300] ^= 0x01
    p2 = tmp_path / "badhdr.bin"
    p2.write_bytes(bytes(d))
    rc, rep = run_json(capsys, p2)
    b = checks(rep)["header"]
    assert rc == 1 and not b["ok"] and not b["header_missing"] and "DAMAGED" in b["detail"]


def test_log_cut_at_any_byte_of_its_start_is_flagged(good, tmp_path, capsys):
    """A capture that began at byte o: header gone; the data blocks cut or skipped are
    counted exactly as missing first blocks, the intact ones all decoded."""
    data = open(good, "rb").read()
    for o in (1, 511, 512, 513, 700, 1023, 1024, 1500, 2048 + 17):
        log = read_log_bytes(data[o:])
        rep = log.integrity
        first_whole = -(-o // 512)  # file block index of the first intact block
        assert rep.header_missing and not rep.ok, o
        assert rep.missing_first_blocks == max(first_whole - 1, 0), o
        assert len(log.records) == 3000 - 10 * max(first_whole - 1, 0), o
        v = checks(verify.verify_log(log, replay=False))
        assert not v["header"]["ok"] and (v["sequence"]["ok"] == (first_whole <= 1)), o


def read_log_bytes(b):
    return Log.from_bytes(b)
