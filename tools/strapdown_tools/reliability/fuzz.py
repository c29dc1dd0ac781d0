"""Host fuzzing: the log decoder (`strapdown.read_log` / `Log.from_bytes`) and `verify`
on mutated and truncated logs (campaign rows `fuzz-decoder`, `fuzz-verify`).

Valid base logs come from `strapdown.log.writer` (SD file with an erased preallocated
tail, serial capture with text between blocks, a run with lost samples, a tiny run,
counters near their wrap). Each case applies 1-3 seeded mutations (strapdown_tools.reliability.
mutate) and checks three oracles:

* no unhandled exception: only `LogFormatError` ("not a Strapdown log") is allowed, and
  only when the header block is not intact in the mutated bytes;
* no corrupted sample accepted: every record the reader returns equals the original
  record with that sample index (cases that forge a CRC are exempt for the forged block);
* nothing intact lost: every original data block whose 512 bytes are still present in
  the mutated stream is recovered (its samples count as expected; missing = lost).

A failing input is written to DIR/fuzz-failures/ for reproduction. Each case is bounded
in size (mutate.MAX_GROWTH) and in time (SIGALRM, CASE_TIMEOUT_S).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import time
import traceback
from typing import Dict, List

import numpy as np

from strapdown import core
from strapdown.errors import LogFormatError, UserError
from strapdown.log import Log
from strapdown.log import verify as verify_cmd
from strapdown.log import writer as logwriter

from . import mutate as mu
from .framework import FAIL, PASS, Row

NAMES = ("fuzz-decoder", "fuzz-verify")
DESCRIPTIONS = {
    "fuzz-decoder": "read_log on mutated/truncated logs: no crash, no corrupted sample, nothing intact lost",
    "fuzz-verify": "verify (integrity checks + replay) on mutated/truncated logs: no unhandled exception",
}
CASE_TIMEOUT_S = 20.0


class CaseTimeout(Exception):
    pass


_U32 = 1 << 32  # the firmware's sample index and block sequence are uint32


def _alarm(signum, frame):  # pragma: no cover - only on a hang
    raise CaseTimeout(f"case exceeded {CASE_TIMEOUT_S:g} s")


# ---------------------------------------------------------------------------------------
# base logs


def base_logs(seed: int = 6) -> List[tuple]:
    """[(name, bytes)] of valid logs built with strapdown.log.writer."""
    return logwriter_bases(logwriter, seed)


def logwriter_bases(logwriter, seed):
    """Five shapes of valid log. Fused values are replayed with the core when it is
    available (so verify's bit-exact replay passes on the unmutated bases)."""
    out = []
    text_lines = (b"ok start\n", b"# mag lost, retrying\n", b"err unknown command (try help)\n")
    specs = (
        ("sd-preallocated", 127, dict(), 4, False),
        ("serial-capture", 95, dict(), 0, True),
        ("lost-samples", 80, dict(gap_at=35, gap=17), 0, False),
        ("tiny", 3, dict(), 0, False),
        ("near-wrap", 60, dict(first=0xFFFFFFFF - 25, t0_us=0xFFFFFFFF - 60_000), 0, False),
    )
    for k, (name, n, kw, erased, text) in enumerate(specs):
        recs = logwriter.make_records(n, seed=seed + k)
        _replay_into(recs, logwriter)
        idx = np.arange(n, dtype=np.int64) + kw.get("first", 0)
        lost = np.zeros(n, np.int64)
        if "gap_at" in kw:
            idx[kw["gap_at"] :] += kw["gap"]
            lost[kw["gap_at"] :] = kw["gap"]
        data = logwriter.make_log(
            recs,
            sample_index=idx,
            t0_us=kw.get("t0_us", 1_000_000),
            lost_samples=lost,
            end=(name != "serial-capture"),
        )
        if erased:
            data += b"\xff" * (512 * erased)
        if text:
            blocks = [data[i : i + 512] for i in range(0, len(data), 512)]
            data = b"".join(blk + text_lines[i % len(text_lines)] for i, blk in enumerate(blocks))
        out.append((name, data))
    return out


def _replay_into(recs, logwriter):
    blob = logwriter.default_settings_blob()
    fresh = (recs["flags"] & 1).astype(np.uint8)
    r = core.replay_fixed(
        {"accel": recs["accel"], "gyro": recs["gyro"], "mag": recs["mag"], "mag_fresh": fresh},
        settings_blob=blob,
    )
    recs["cf"], recs["kf"], recs["quat"] = r["cf_bam16"], r["kf_bam16"], r["quat_q14"]


# ---------------------------------------------------------------------------------------
# oracles


class Base:
    """A base log decoded once: its blocks and its records by sample index."""

    def __init__(self, name: str, data: bytes):
        self.name, self.data = name, data
        log = Log.from_bytes(data, name=name)
        rep = log.integrity
        if not rep.header_ok or rep.bad_blocks:
            raise RuntimeError(f"base log {name} is not clean: {rep.summary()}")
        self.n_records = len(log.records)
        self.rec_size = log.records.dtype.itemsize
        self.records = np.ascontiguousarray(log.records).view(np.uint8).reshape(-1, self.rec_size)
        # sample identity is the firmware's uint32 index (the reader unwraps it relative to
        # the first valid block, which a mutation may change): compare modulo 2^32
        self.index_of = {int(s) % _U32: i for i, s in enumerate(log.sample_index.tolist())}
        self.header = bytes(data[log.integrity.header_offset : log.integrity.header_offset + mu.BLOCK])
        offs = log.blocks["offset"].tolist()
        counts = log.blocks["record_count"].tolist()
        first = log.blocks["first_sample_index"].tolist()
        self.blocks = [bytes(data[o : o + mu.BLOCK]) for o in offs]
        self.block_samples = [[(int(f) + j) % _U32 for j in range(int(c))] for f, c in zip(first, counts)]


def check_decoder(base: Base, data: bytes, forged: bool) -> Dict:
    """Runs the reader on one mutated input. Returns a dict of findings."""
    res = {"unhandled": None, "format_error": False, "corrupted": 0, "expected": 0, "recovered": 0}
    header_intact = data.find(base.header) >= 0
    intact = mu.intact_blocks(base.blocks, data)
    expected = set()
    for k in intact:
        expected.update(base.block_samples[k])
    try:
        log = Log.from_bytes(data, name="fuzz") if data else None
        if log is None:
            raise LogFormatError("empty")
        # touch everything a command would use
        rep = log.integrity
        rep.summary()
        if len(data) % 7 == 0:  # the JSON form too, on a sample of cases
            rep.to_dict()
        recs, sidx = log.records, log.sample_index
        if len(recs) != len(sidx):
            raise AssertionError(f"{len(recs)} records but {len(sidx)} sample indices")
        _ = log.blocks["offset"]
        if log.header is not None:
            _ = log.accel_mps2, log.gyro_dps, log.cf_deg, log.kf_deg, log.quat, log.mag_fresh
            try:
                _ = log.time_s
            except (ValueError, ZeroDivisionError, FloatingPointError) as exc:
                raise AssertionError(f"time_s raised {type(exc).__name__}: {exc}") from exc
        log.segments()
    except LogFormatError:
        res["format_error"] = True
        if header_intact and intact:
            res["unhandled"] = "LogFormatError although the header and data blocks are intact"
        res["expected"] = len(expected)
        return res
    except CaseTimeout:
        raise
    except Exception as exc:  # noqa: BLE001 - this is what the fuzzer looks for
        res["unhandled"] = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=4)[-600:]
        res["expected"] = len(expected)
        return res
    got = (
        np.ascontiguousarray(recs).view(np.uint8).reshape(-1, base.rec_size)
        if len(recs)
        else np.zeros((0, base.rec_size), np.uint8)
    )
    sidx_l = (np.asarray(sidx, np.int64) % _U32).tolist()
    pos = np.fromiter((base.index_of.get(int(s), -1) for s in sidx_l), np.int64, len(sidx_l))
    known = pos >= 0
    same = np.zeros(len(pos), bool)
    if known.any():
        same[known] = np.all(got[known] == base.records[pos[known]], axis=1)
    bad = int((~same).sum())
    recovered = set(np.asarray(sidx_l, dtype=np.int64)[same].tolist())
    if not forged:
        res["corrupted"] = bad
    res["expected"] = len(expected)
    res["recovered"] = len(expected & recovered)
    return res


def check_verify(base: Base, data: bytes, forged: bool, replay: bool = True) -> Dict:
    res = {
        "unhandled": None,
        "format_error": False,
        "corrupted": 0,
        "expected": 0,
        "recovered": 0,
        "verify_ok": None,
    }
    try:
        log = Log.from_bytes(data, name="fuzz") if data else None
        if log is None:
            raise LogFormatError("empty")
        rep = verify_cmd.verify_log(log, replay=replay)
        if not isinstance(rep, dict) or "ok" not in rep:
            raise AssertionError("verify_log returned no report")
        json.dumps(rep, default=str)
        res["verify_ok"] = bool(rep["ok"])
    except (LogFormatError, UserError):
        res["format_error"] = True
    except CaseTimeout:
        raise
    except Exception as exc:  # noqa: BLE001
        res["unhandled"] = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=4)[-600:]
    return res


# ---------------------------------------------------------------------------------------
# the fuzz loop (one worker)


def _pin_core():
    """Keep using the core library this process loaded first: strapdown.core checks the
    library against the checkout's sources on every call, and a core edit mid-campaign would
    turn every later case into a CoreError."""
    path = core.library_path()
    core.library_path = lambda build=True: path


def _new_stats() -> Dict:
    """The counters of one fuzz run (fuzz_chunk), or of several merged (_merge)."""
    return {
        "cases": 0,
        "unhandled": 0,
        "format_errors": 0,
        "corrupted": 0,
        "expected": 0,
        "recovered": 0,
        "failures": [],
        "kinds": {},
        "max_case_s": 0.0,
        "verify_fail": 0,
        "verify_pass": 0,
        "timeouts": 0,
        "known": {},
        "unknown": 0,
        "lost_cases": 0,
        "lost_forged": 0,
    }


def fuzz_chunk(
    target: str, seed: int, n_cases: int, fail_dir: str, time_budget_s: float = 0.0, max_ops: int = 3
) -> Dict:
    """Runs n_cases (or until time_budget_s) seeded cases; returns the merged statistics."""
    _pin_core()
    bases = [Base(n, d) for n, d in base_logs(seed=6)]
    check = check_decoder if target == "decoder" else check_verify
    rng = np.random.default_rng(seed)
    st = _new_stats()
    old = signal.signal(signal.SIGALRM, _alarm) if hasattr(signal, "SIGALRM") else None
    t_start = time.monotonic()
    try:
        for k in range(n_cases):
            if time_budget_s and time.monotonic() - t_start > time_budget_s:
                break
            base = bases[k % len(bases)]
            data, kinds, forged = mu.mutate(rng, base.data, max_ops=max_ops)
            t0 = time.monotonic()
            if old is not None:
                signal.setitimer(signal.ITIMER_REAL, CASE_TIMEOUT_S)
            try:
                r = check(base, data, forged)
            except CaseTimeout as exc:
                r = {
                    "unhandled": f"hang: {exc}",
                    "format_error": False,
                    "corrupted": 0,
                    "expected": 0,
                    "recovered": 0,
                }
                st["timeouts"] += 1
            finally:
                if old is not None:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            dt = time.monotonic() - t0
            st["max_case_s"] = max(st["max_case_s"], dt)
            st["cases"] += 1
            for kd in kinds:
                st["kinds"][kd] = st["kinds"].get(kd, 0) + 1
            st["format_errors"] += bool(r["format_error"])
            st["corrupted"] += r["corrupted"]
            if forged:
                st["lost_forged"] += r["expected"] - r["recovered"]
            else:
                st["expected"] += r["expected"]
                st["recovered"] += r["recovered"]
            if r.get("verify_ok") is True:
                st["verify_pass"] += 1
            elif r.get("verify_ok") is False:
                st["verify_fail"] += 1
            lost_here = r["expected"] - r["recovered"] if (target == "decoder" and not forged) else 0
            if r["unhandled"] or r["corrupted"] or lost_here:
                st["unhandled"] += bool(r["unhandled"])
                st["lost_cases"] += bool(lost_here)
                known = known_issue(base, data, r) if not r["corrupted"] else None
                if known:
                    st["known"][known] = st["known"].get(known, 0) + 1
                else:
                    st["unknown"] += 1
                if len(st["failures"]) < 20 or (not known and st["unknown"] <= 20):
                    os.makedirs(fail_dir, exist_ok=True)
                    fn = os.path.join(fail_dir, f"{target}-{seed}-{k}-{base.name}.bin")
                    with open(fn, "wb") as fh:
                        fh.write(data)
                    st["failures"].append(
                        {
                            "file": fn,
                            "kinds": kinds,
                            "forged": forged,
                            "known": known,
                            "unhandled": r["unhandled"],
                            "corrupted": r["corrupted"],
                            "lost": lost_here,
                        }
                    )
    finally:
        if old is not None:
            signal.signal(signal.SIGALRM, old)
    return st


def _merge(stats: List[Dict]) -> Dict:
    out = _new_stats()
    for s in stats:
        for k in (
            "cases",
            "unhandled",
            "format_errors",
            "corrupted",
            "expected",
            "recovered",
            "verify_fail",
            "verify_pass",
            "timeouts",
            "unknown",
            "lost_cases",
            "lost_forged",
        ):
            out[k] += s[k]
        for kd, v in s["known"].items():
            out["known"][kd] = out["known"].get(kd, 0) + v
        out["failures"] += s["failures"]
        out["max_case_s"] = max(out["max_case_s"], s["max_case_s"])
        for kd, v in s["kinds"].items():
            out["kinds"][kd] = out["kinds"].get(kd, 0) + v
    return out


def _chunk_entry(a):
    return fuzz_chunk(*a)


def run_fuzz(
    target: str, n_cases: int, seed: int, fail_dir: str, jobs: int = 1, time_budget_s: float = 0.0
) -> Dict:
    if jobs <= 1 or n_cases < 2000:
        return _merge([fuzz_chunk(target, seed, n_cases, fail_dir, time_budget_s)])
    per = (n_cases + jobs - 1) // jobs
    args = [(target, seed * 1000 + j, per, fail_dir, time_budget_s) for j in range(jobs)]
    with mp.get_context("fork").Pool(jobs) as pool:
        return _merge(pool.map(_chunk_entry, args))


def _row(name, target, st, claim, extra_note=""):
    lost = st["expected"] - st["recovered"] if target == "decoder" else None
    ok = st["unhandled"] == 0 and st["corrupted"] == 0 and (lost in (None, 0))
    note = (
        f"{st['format_errors']} inputs rejected as not-a-log (allowed only when the header is "
        f"destroyed); {st['corrupted']} corrupted samples accepted; max case "
        f"{st['max_case_s'] * 1000:.0f} ms; mutations: "
        + ", ".join(f"{k} {v}" for k, v in sorted(st["kinds"].items()))
    )
    if target == "verify":
        note += f"; verify verdicts: {st['verify_pass']} ok, {st['verify_fail']} not ok"
    if st["known"]:
        note += "; failing cases explained by known reader issues: " + ", ".join(
            f"{k} x{v} ({KNOWN_ISSUES[k]})" for k, v in sorted(st["known"].items())
        )
    note += f"; {st['unknown']} failing cases not explained by a known issue"
    note += (
        f"; forged-CRC cases (exempt from the loss oracle: a forged block may legitimately "
        f"shadow a real one) missed {st['lost_forged']} samples"
    )
    if st["failures"]:
        f0 = next((f for f in st["failures"] if not f.get("known")), st["failures"][0])
        note += (
            f"; {len(st['failures'])} failing inputs saved, first {f0['file']} ({'+'.join(f0['kinds'])}): "
            f"{(f0['unhandled'] or '')[:300]} corrupted={f0['corrupted']} lost={f0['lost']}"
        )
    if extra_note:
        note += "; " + extra_note
    return Row(
        campaign=name,
        fault="mutated/truncated logs (bit flips, runs, cuts, erased tails, "
        "garbage, deletions, duplicated/swapped/zeroed/forged blocks)",
        tries=st["cases"],
        samples_expected=st["expected"] if target == "decoder" else None,
        samples_recovered=st["recovered"] if target == "decoder" else None,
        samples_lost=lost,
        lost_counted=None,
        recoveries=f"{st['unhandled']} unhandled exceptions, {st['timeouts']} hangs",
        claim=claim,
        status=PASS if ok else FAIL,
        note=note,
    )


def run_fuzz_decoder(ctx) -> List[Row]:
    n = ctx.pick(3000, 50_000, 1_000_000)
    st = run_fuzz("decoder", n, ctx.seed, os.path.join(ctx.out_dir, "fuzz-failures"), jobs=ctx.jobs)
    return [
        _row(
            "fuzz-decoder",
            "decoder",
            st,
            "0 unhandled exceptions; no corrupted sample accepted; every intact block recovered",
        )
    ]


def run_fuzz_verify(ctx) -> List[Row]:
    n = ctx.pick(400, 5_000, 100_000)
    st = run_fuzz("verify", n, ctx.seed + 1, os.path.join(ctx.out_dir, "fuzz-failures"), jobs=ctx.jobs)
    return [_row("fuzz-verify", "verify", st, "0 unhandled exceptions (integrity checks + bit-exact replay)")]


# ---------------------------------------------------------------------------------------
# known decoder issues (found by this campaign, to be fixed in the log reader). A case
# is attributed to one only when it matches the issue's exact precondition, so a new kind
# of failure is never hidden behind them.

KNOWN_ISSUES = {
    "damaged-header": "header block damaged: the reader trusts its run number / scale "
    "factors (intact data blocks dropped as 'another run', or a division by zero)",
    "tail-after-bad-slot": "an intact block that starts inside the last aligned slot and ends in "
    "the unaligned tail is not resynchronised when every other unexplained "
    "slot is a bad-CRC or erased slot",
}


def known_issue(base: Base, data: bytes, res: Dict):
    """Name of the known issue that explains a failing case, or None."""
    if res.get("corrupted"):
        return None
    if data.find(base.header) < 0:
        u = res.get("unhandled") or ""
        if not u or u.startswith(("ZeroDivisionError", "FloatingPointError", "AssertionError: time_s")):
            return "damaged-header"
        return None
    if res.get("unhandled"):
        return None
    n_full = len(data) // mu.BLOCK
    try:
        log = Log.from_bytes(data)
        have = set((np.asarray(log.sample_index, np.int64) % _U32).tolist())
    except Exception:  # noqa: BLE001
        return None
    for k in mu.intact_blocks(base.blocks, data):
        if not set(base.block_samples[k]) <= have:
            o = data.find(base.blocks[k])
            if not (o % mu.BLOCK and o // mu.BLOCK == n_full - 1 and o + mu.BLOCK > n_full * mu.BLOCK):
                return None
    return "tail-after-bad-slot"
