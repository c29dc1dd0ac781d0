"""Structure-aware fuzzing of the log reader and `verify`: damage that keeps every CRC valid.

Campaign rows:
  fuzz-crc-valid     one header or data-block field changed and its CRC recomputed (layout,
                     ranges, scales, kinds, rate, settings blob, calibration beyond range,
                     BMP180 words 0/0xFFFF, identity; seq, sample index, time, count, type,
                     status, lost counter, run identity of a block)
  fuzz-stale-splice  SD images after a power cut on a reused card: this run's first k blocks,
                     then the blocks of an older recording (same run number; 1.2: another
                     run_id; 1.0/1.1: another time base), optionally torn at the junction or
                     spliced into the middle
  fuzz-block-cuts    truncation at block boundaries (optionally + an erased tail or 1..511
                     torn bytes)
  fuzz-header-swap   this run's data under the header of another board (other ranges,
                     calibration and identity)

Oracle, for every damaged input: every sample that the reader presents (records, sample
index, the physical columns of `export` where not NaN) equals the original sample with the
same index; `verify` raises nothing; a damaged input is never judged clean (verdict OK)
unless its presented content is the whole original. Out of scope, stated in the row: a
CRC-valid header field whose every value is legal and that no other field constrains
(BMP180 oversampling, calibration words, offsets within their range) is the firmware's word.
"""

from __future__ import annotations

import os
import struct
import time
import traceback
import zlib
from typing import Dict, List

import numpy as np

from strapdown.errors import LogFormatError, UserError
from strapdown.log import Log, writer
from strapdown.log import format as lf
from strapdown.log.reader import PHYSICAL_COLUMNS
from strapdown.log.verify import verify_log

from .framework import FAIL, PASS, Row

NAMES = ("fuzz-crc-valid", "fuzz-stale-splice", "fuzz-block-cuts", "fuzz-header-swap")
DESCRIPTIONS = {
    "fuzz-crc-valid": "one header / block field changed with its CRC recomputed: nothing wrong presented as valid",
    "fuzz-stale-splice": "blocks of an older run behind (or inside) this run on a reused card: never merged",
    "fuzz-block-cuts": "files cut at block boundaries (+ erased tail / torn bytes): loss never judged clean",
    "fuzz-header-swap": "another board's header on this run's data: nothing presented in its units",
}
B = 512
_U32 = 1 << 32
BMP180_WORDS = (408, 65464, 51153, 32741, 32757, 23153, 6190, 4, 32768, 56825, 2868)  # datasheet example


def _crc(buf: bytearray, off: int):
    struct.pack_into("<I", buf, off + 508, zlib.crc32(bytes(buf[off : off + 508])))


# ---------------------------------------------------------------------------------------
# bases


def make_base(
    name: str,
    seed: int,
    minor: int,
    run_id: int = 0x5EED0001,
    run_number: int = 7,
    n: int = 127,
    t0_us: int = 1_000_000,
    gap=(45, 13),
    end: bool = True,
    settings=None,
):
    """A valid log (format 1.`minor`) with a sample gap counted as lost, baro raw (minor >= 1)."""
    recs = writer.make_records(n, seed=seed)
    recs["baro_pa"] = 23843 + (np.arange(n) % 7)  # raw UP of ~1 bar (oss 0)
    recs["baro_temp_c10"] = 27898
    idx = np.arange(n, dtype=np.int64)
    if gap:
        idx[gap[0] :] += gap[1]
    hk = dict(version=(1, minor), bmp180_calib=BMP180_WORDS, baro_oss=0, run_number=run_number)
    if settings is not None:
        hk["settings_blob"] = settings
    return writer.make_log(
        recs,
        sample_index=idx,
        t0_us=t0_us,
        run_number=run_number,
        end=end,
        run_id=run_id if minor >= 2 else None,
        header_kwargs=hk,
    )


class Original:
    """A base decoded once: raw records and physical columns by sample index."""

    def __init__(self, data: bytes):
        log = Log.from_bytes(data)
        if log.integrity.header_errors or log.integrity.bad_block_count or log.integrity.foreign_blocks:
            raise RuntimeError(f"base not clean: {log.integrity.summary()}")
        self.data = data
        self.log = log
        self.raw = np.ascontiguousarray(log.records).view(np.uint8).reshape(-1, 48)
        self.pos = {int(s) % _U32: i for i, s in enumerate(log.sample_index.tolist())}
        self.cols = log.columns()
        self.n = len(log.records)


PHYS = PHYSICAL_COLUMNS


def check(orig: Original, data: bytes, must_not_be_clean: bool) -> Dict:
    """The oracle on one damaged input: {'wrong', 'unhandled', 'clean_verdict', 'presented'}."""
    res = {"wrong": 0, "unhandled": None, "clean_verdict": False, "presented": 0, "format_error": False}
    try:
        log = Log.from_bytes(data, name="fuzz")
    except LogFormatError:
        res["format_error"] = True
        return res
    except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
        res["unhandled"] = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=3)[-400:]
        return res
    try:
        cols = log.columns()
        for fn in (log.calibrated, lambda: log.baro_pa, lambda: log.time_s):
            try:
                fn()
            except LogFormatError:
                pass
        rep = verify_log(log, replay=False)
        res["clean_verdict"] = rep["verdict"] == "OK"
        log.integrity.to_dict()
    except (LogFormatError, UserError) as exc:
        res["unhandled"] = f"{type(exc).__name__} from a decoded log: {exc}"
        return res
    except Exception as exc:  # noqa: BLE001
        res["unhandled"] = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=3)[-400:]
        return res
    sidx = (np.asarray(log.sample_index, np.int64) % _U32).tolist()
    pos = np.fromiter((orig.pos.get(s, -1) for s in sidx), np.int64, len(sidx))
    res["presented"] = len(sidx)
    got = (
        np.ascontiguousarray(log.records).view(np.uint8).reshape(-1, 48)
        if len(sidx)
        else np.zeros((0, 48), np.uint8)
    )
    known = pos >= 0
    wrong = ~known
    if known.any():
        wrong[known] |= ~np.all(got[known] == orig.raw[pos[known]], axis=1)
        for c in PHYS:
            v = cols[c][known]
            o = orig.cols[c][pos[known]]
            fin = np.isfinite(v)
            bad = fin & ~(np.isfinite(o) & (v == np.where(np.isfinite(o), o, 0)))
            wrong[np.flatnonzero(known)[bad]] = True
    res["wrong"] = int(wrong.sum())
    if must_not_be_clean and res["clean_verdict"] and res["presented"] == orig.n and data == orig.data:
        must_not_be_clean = False
    if must_not_be_clean and res["clean_verdict"]:
        res["clean_despite_damage"] = True
    return res


# ---------------------------------------------------------------------------------------
# mutators: (rng, original bytes, meta) -> (bytes, kind, must_not_be_clean)

HEADER_FIELDS = [  # (name, offset, size)
    ("version_minor", 5, 1),
    ("block_size", 6, 2),
    ("records_per_block", 30, 1),
    ("record_size", 31, 1),
    ("sample_rate_hz", 40, 2),
    ("gyro_range", 44, 1),
    ("accel_range", 45, 1),
    ("mag_kind", 46, 1),
    ("mag_gain", 47, 1),
    ("gyro_lsb_per_kdps", 48, 4),
    ("accel_lsb_per_g", 52, 4),
    ("mag_lsb_per_gauss", 56, 4),
    ("temp_lsb_per_c100", 60, 2),
    ("temp_offset_c100", 62, 2),
    ("baro_present", 68, 1),
    ("baro_chip_id", 69, 1),
    ("blob.sample_rate_hz", 96, 2),
    ("blob.gyro_range", 98, 1),
    ("blob.accel_range", 99, 1),
    ("blob.mag_kind", 100, 1),
    ("blob.mag_gain", 101, 1),
    ("blob.movmean_taps", 102, 1),
    ("blob.flags", 103, 1),
    ("settings_size", 192, 2),
    ("run_id", 196, 4),
    ("run_number", 24, 4),
]
BLOCK_FIELDS = [
    ("seq", 4, 4),
    ("first_sample_index", 8, 4),
    ("mcu_time_us", 12, 4),
    ("record_count", 16, 1),
    ("block_type", 17, 1),
    ("status", 18, 2),
    ("lost_samples", 20, 4),
    ("identity", 24, 4),
    ("identity_hi", 26, 2),
]


def _new_value(rng, old: int, size: int) -> int:
    top = (1 << (8 * size)) - 1
    choice = int(rng.integers(0, 4))
    if choice == 0:
        v = old + int(rng.choice([-3, -2, -1, 1, 2, 3]))
    elif choice == 1:
        v = old ^ (1 << int(rng.integers(0, 8 * size)))
    elif choice == 2:
        v = int(rng.choice([0, 1, top, top >> 1]))
    else:
        v = int(rng.integers(0, top + 1))
    v &= top
    return v if v != old else (old + 1) & top


def m_crc_valid(rng, data: bytes):
    b = bytearray(data)
    nblk = len(b) // B
    if rng.random() < 0.4:
        name, off, size = HEADER_FIELDS[int(rng.integers(0, len(HEADER_FIELDS)))]
        old = int.from_bytes(b[off : off + size], "little")
        b[off : off + size] = _new_value(rng, old, size).to_bytes(size, "little")
        _crc(b, 0)
        return bytes(b), "header." + name
    if rng.random() < 0.15:  # calibration beyond its range / BMP180 word 0 or 0xFFFF
        k = int(rng.integers(0, 3))
        if k == 0:
            off = 72 + 2 * int(rng.integers(0, 11))
            b[off : off + 2] = int(rng.choice([0, 0xFFFF])).to_bytes(2, "little")
            kind = "header.bmp180_word"
        else:
            off = 96 + (24 if k == 1 else 30) + 2 * int(rng.integers(0, 3))
            b[off : off + 2] = struct.pack("<h", int(rng.choice([-1, 1])) * int(rng.integers(9000, 32767)))
            kind = "header.calibration_range"
        _crc(b, 0)
        return bytes(b), kind
    k = int(rng.integers(1, nblk))
    name, off, size = BLOCK_FIELDS[int(rng.integers(0, len(BLOCK_FIELDS)))]
    o = k * B + off
    old = int.from_bytes(b[o : o + size], "little")
    b[o : o + size] = _new_value(rng, old, size).to_bytes(size, "little")
    _crc(b, k * B)
    return bytes(b), "block." + name


def m_stale_splice(rng, data: bytes, minor: int, seed: int):
    """This run's first k blocks, then an older run's blocks from slot k+1 on."""
    nblk = len(data) // B
    old_n = int(rng.integers(130, 300))
    same_time = minor >= 2 and rng.random() < 0.5  # 1.2: even an identical time base
    t0 = (
        1_000_000
        if same_time
        else 1_000_000 + int(rng.choice([-1, 1])) * int(rng.integers(50_000, 5_000_000))
    )
    old = make_base(
        "old",
        seed + 17,
        minor,
        run_id=0x5EED0001 ^ (1 + int(rng.integers(0, 1 << 31))),
        run_number=7,
        n=old_n,
        t0_us=t0,
        gap=None if rng.random() < 0.5 else (45, 13),
        end=rng.random() < 0.5,
    )
    # 1.0/1.1: this run keeps its first complete block (the chain's anchor); 1.2: anything
    lo = 2 if minor < 2 else 1
    k = int(rng.integers(lo + (1 if minor < 2 else 0), nblk + 1))
    mode = int(rng.integers(0, 3))
    if mode == 0:  # power cut: the old run behind this one
        out = data[: k * B] + old[k * B :]
        kind = "splice-tail"
    elif mode == 1:  # ... with the block at the junction torn
        k = max(k, 2)  # (a torn header: a file without identity)
        cut = int(rng.integers(1, B))
        out = data[: (k - 1) * B] + data[(k - 1) * B : (k - 1) * B + cut] + old[(k - 1) * B + cut :]
        kind = "splice-torn"
    else:  # an old block in the middle of this run
        j = int(rng.integers(lo, min(nblk, len(old) // B)))
        out = data[: j * B] + old[j * B : (j + 1) * B] + data[(j + 1) * B :]
        kind = "splice-middle"
    return out, kind


def m_block_cut(rng, data: bytes):
    nblk = len(data) // B
    k = int(rng.integers(1, nblk))
    out = data[: k * B]
    mode = int(rng.integers(0, 3))
    if mode == 1:
        out += bytes([int(rng.choice([0, 0xFF]))]) * (B * int(rng.integers(1, 64)))
        return out, "cut+erased"
    if mode == 2:
        out += data[k * B : k * B + int(rng.integers(1, B))]
        return out, "cut+torn"
    return out, "cut"


def m_header_swap(rng, data: bytes, minor: int, seed: int):
    """The header of another board: other ranges / gain / calibration and identity."""
    s = lf.decode_settings(data[96:192])
    s.update(
        gyro_range=int(rng.integers(0, 4)),
        accel_range=int(rng.integers(0, 4)),
        mag_gain=int(rng.integers(0, 8)),
        gyro_bias_lsb=[int(x) for x in rng.integers(-300, 300, 3)],
        accel_offset_lsb=[int(x) for x in rng.integers(-300, 300, 3)],
    )
    if s["gyro_range"] == 0 and s["accel_range"] == 0 and s["mag_gain"] == 0:
        s["accel_range"] = 1
    blob = lf.encode_settings(s)
    other = writer.header_block(
        run_number=7 if minor >= 2 else 8 + int(rng.integers(0, 1000)),
        settings_blob=blob,
        version=(1, minor),
        bmp180_calib=BMP180_WORDS,
        run_id=0x5EED0001 ^ (1 + int(rng.integers(0, 1 << 31))),
        firmware_version="other-board",
    )
    return other + data[B:], "header-swap"


# ---------------------------------------------------------------------------------------
# campaign


def run_class(cls: str, n_cases: int, seed: int, fail_dir: str = None, time_budget_s: float = 0.0) -> Dict:
    rng = np.random.default_rng(seed)
    bases = {}
    for minor in (1, 2):
        for serial in (False, True):
            if serial and cls != "fuzz-crc-valid":
                continue
            data = make_base("base", seed, minor)
            if cls != "fuzz-block-cuts" and not serial:
                data += b"\xff" * (B * 3)  # an erased preallocated tail
            if serial:
                blocks = [data[i : i + B] for i in range(0, len(data), B)]
                data = b"".join(blk + b"ok\n" for blk in blocks)
            bases[(minor, serial)] = (data, Original(data))
    keys = list(bases)
    st = {
        "cases": 0,
        "wrong": 0,
        "unhandled": 0,
        "clean_despite_damage": 0,
        "presented": 0,
        "kinds": {},
        "failures": [],
        "max_case_s": 0.0,
        "format_errors": 0,
    }
    t_start = time.monotonic()
    for k in range(n_cases):
        if time_budget_s and time.monotonic() - t_start > time_budget_s:
            break
        minor, serial = keys[k % len(keys)]
        data, orig = bases[(minor, serial)]
        if cls == "fuzz-crc-valid":
            if serial:  # block fields of a serial capture: mutate a block in place
                d2, kind = m_crc_valid_serial(rng, data)
            else:
                d2, kind = m_crc_valid(rng, data)
        elif cls == "fuzz-stale-splice":
            d2, kind = m_stale_splice(rng, data, minor, seed + k)
        elif cls == "fuzz-block-cuts":
            d2, kind = m_block_cut(rng, data)
        else:
            d2, kind = m_header_swap(rng, data, minor, seed + k)
        t0 = time.monotonic()
        r = check(orig, d2, must_not_be_clean=d2 != data and cls in ("fuzz-stale-splice", "fuzz-block-cuts"))
        st["max_case_s"] = max(st["max_case_s"], time.monotonic() - t0)
        st["cases"] += 1
        kind = f"1.{minor}{'-serial' if serial else ''} {kind}"
        st["kinds"][kind.split(" ", 1)[1]] = st["kinds"].get(kind.split(" ", 1)[1], 0) + 1
        st["wrong"] += r["wrong"]
        st["presented"] += r["presented"]
        st["unhandled"] += bool(r["unhandled"])
        st["format_errors"] += bool(r["format_error"])
        bad_clean = bool(r.get("clean_despite_damage"))
        st["clean_despite_damage"] += bad_clean
        if r["wrong"] or r["unhandled"] or bad_clean:
            fn = None
            if fail_dir:
                os.makedirs(fail_dir, exist_ok=True)
                fn = os.path.join(fail_dir, f"{cls}-{seed}-{k}.bin")
                with open(fn, "wb") as fh:
                    fh.write(d2)
            if len(st["failures"]) < 20:
                st["failures"].append(
                    {
                        "kind": kind,
                        "file": fn,
                        "wrong": r["wrong"],
                        "unhandled": r["unhandled"],
                        "clean_despite_damage": bad_clean,
                    }
                )
    return st


def m_crc_valid_serial(rng, data: bytes):
    b = bytearray(data)
    starts = [i for i in range(len(b) - B + 1) if b[i : i + 4] == b"SDLD"]
    o = starts[int(rng.integers(0, len(starts)))]
    name, off, size = BLOCK_FIELDS[int(rng.integers(0, len(BLOCK_FIELDS)))]
    old = int.from_bytes(b[o + off : o + off + size], "little")
    b[o + off : o + off + size] = _new_value(rng, old, size).to_bytes(size, "little")
    _crc(b, o)
    return bytes(b), "block." + name


def _row(name: str, st: Dict) -> Row:
    ok = st["wrong"] == 0 and st["unhandled"] == 0 and st["clean_despite_damage"] == 0
    note = (
        f"{st['wrong']} samples presented wrong; {st['clean_despite_damage']} damaged inputs judged clean; "
        f"{st['unhandled']} unhandled; {st['format_errors']} rejected as not a log; {st['presented']} samples "
        f"presented in all; max case {st['max_case_s'] * 1000:.0f} ms; cases: "
        + ", ".join(f"{k} {v}" for k, v in sorted(st["kinds"].items()))
    )
    if name == "fuzz-crc-valid":
        note += (
            "; not mutated (every value legal, constrained by no other field: the firmware's word): BMP180 "
            "oversampling and calibration words other than 0/0xFFFF, offsets inside their range"
        )
    if name == "fuzz-stale-splice":
        note += (
            "; 1.0/1.1 (identity = run number + structure): the older run differs in its time base (by "
            "50 ms..5 s) and this run keeps its first complete block, the chain's anchor: two runs of one run "
            "number with the same micros() timing, or an older block in place of this run's first one, cannot "
            "be told apart by structure; 1.2's run_id tells them (every splice point, half of the 1.2 cases "
            "with an identical time base)"
        )
    if st["failures"]:
        f0 = st["failures"][0]
        note += (
            f"; first failure {f0['kind']} {f0['file']}: wrong={f0['wrong']} {(f0['unhandled'] or '')[:200]}"
        )
    return Row(
        campaign=name,
        fault=DESCRIPTIONS[name],
        tries=st["cases"],
        samples_expected=None,
        samples_recovered=None,
        samples_lost=None,
        lost_counted=None,
        recoveries=f"{st['unhandled']} unhandled exceptions",
        claim="every sample presented as valid equals the original with the same index; damage never "
        "judged clean",
        status=PASS if ok else FAIL,
        note=note,
    )


def _run(name, ctx):
    n = ctx.pick(300, 5000, 50000)
    st = run_class(name, n, ctx.seed + NAMES.index(name), os.path.join(ctx.out_dir, "fuzz-failures"))
    return [_row(name, st)]


def run_fuzz_crc_valid(ctx) -> List[Row]:
    return _run("fuzz-crc-valid", ctx)


def run_fuzz_stale_splice(ctx) -> List[Row]:
    return _run("fuzz-stale-splice", ctx)


def run_fuzz_block_cuts(ctx) -> List[Row]:
    return _run("fuzz-block-cuts", ctx)


def run_fuzz_header_swap(ctx) -> List[Row]:
    return _run("fuzz-header-swap", ctx)
