"""`verify`: integrity checks of a log and the bit-exact replay of the onboard filters.

Checks (each PASS / WARN / FAIL):
  header       header block present, CRC-valid, every field consistent (docs/log-format.md §3.1)
  run          how the run ended (stopped cleanly / no END block / torn / truncated), blocks
               of other runs (identity, stale tail), END in the middle
  blocks       per-block CRC, magic and fields (bad blocks located by index and offset)
  status       block status flags set by the firmware (which, how many samples)
  sequence     data-block sequence numbers continuous, and the log starts with seq 0
  samples      sample-index continuity (missing ranges listed)
  timestamps   MCU timestamps monotonic across the 32-bit wrap; the true sample rate and the
               timing residuals from a fit of time vs sample index, within the tolerance
               the MPU clock and the firmware's stamping allow (TIMESTAMP_* below)
  lost         the firmware's lost-sample and FIFO-overflow counters are zero
  saturation   no accelerometer / gyro sample at the ADC limits
  stuck        no sensor repeating exactly the same reading for longer than stuck_s
  mag          magnetometer readings keep arriving (freshness)
  replay       the core's fixed-point fusion (strapdown.core, the firmware's own code)
               re-run over the raw samples reproduces every logged CF/KF (and quaternion)
               value exactly; difference to the core's double reference reported
"""

from __future__ import annotations

import math

import numpy as np

from .. import core
from ..errors import UserError
from . import format as lf
from . import integrity as ig
from .reader import unwrap_u32

# Timestamps (docs/firmware.md "Sample timestamps"): record 0's time is the MCU time of the
# latest data-ready edge minus the NOMINAL period times the index difference, over at most
# one MPU FIFO (1024 B / 12 B per packet = 85 samples, MPU-6050 register map §4.7). So a
# block's stamp may be off the fitted line by |rate error| x 85 periods, plus micros()'s
# 4 us resolution and the interrupt latency (TIMESTAMP_BASE_US). More than that: the
# timestamps are not the sample instants (e.g. shifted after an outage).
TIMESTAMP_BASE_US = 100.0
TIMESTAMP_FIFO_SAMPLES = 85
# Rate: the MPU-6050's PLL clock is within +-1 % initially and +-1 % over temperature
# (product spec, electrical characteristics), the UNO's resonator +-0.5 %.
TIMESTAMP_RATE_TOL_PPM = 25000.0

SAT_LIMITS = (-32768, 32767)
REC_MAG_FRESH = lf.REC_MAG_FRESH
REC_MAG_ERROR = lf.REC_MAG_ERROR
REC_ACCEL_SAT = lf.REC_ACCEL_SAT
REC_GYRO_SAT = lf.REC_GYRO_SAT
DAMAGE_REASONS = (ig.REASON_CRC, ig.REASON_FIELD, ig.REASON_MAGIC, ig.REASON_ERASED, ig.REASON_TORN)


def _field(arr, *names, default=None):
    if arr is None:
        return default
    for n in names:
        if arr.dtype.names and n in arr.dtype.names:
            return np.asarray(arr[n])
    return default


def _check(name, ok, detail, level=None, **data):
    """ok: True / False / None (not applicable); level PASS / WARN / FAIL (WARN: not a
    failure, but not clean either)."""
    if level is None:
        level = {True: "PASS", False: "FAIL", None: "----"}[None if ok is None else bool(ok)]
    d = {
        "name": name,
        "ok": None if ok is None and level == "----" else level != "FAIL",
        "level": level,
        "detail": detail,
    }
    d.update(data)
    return d


def _level(verdicts, codes):
    lv = [
        v[0] for v in verdicts if v[1] in codes or any(v[1].startswith(c) for c in codes if c.endswith("_"))
    ]
    if ig.FAIL in lv:
        return "FAIL"
    return "WARN" if ig.WARN in lv else "PASS"


def hget(obj, name, default=None):
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _rows_equal(a, b):
    """Row-wise equality of two (n, 3) arrays (column ANDs: faster than all(axis=1))."""
    return (a[:, 0] == b[:, 0]) & (a[:, 1] == b[:, 1]) & (a[:, 2] == b[:, 2])


def _longest_run(x, at_least=2):
    """Longest run of identical consecutive rows of x (n, 3): (length, start). Runs shorter
    than `at_least` are not searched for (cheap pre-check: a run of L rows has
    x[i] == x[i + L - 1])."""
    x = np.asarray(x)
    n = len(x)
    if n < 2:
        return n, 0
    k = max(int(at_least) - 1, 1)
    if k < n and not _rows_equal(x[k:], x[:-k]).any():
        return 1, 0
    same = _rows_equal(x[1:], x[:-1])
    if not same.any():
        return 1, 0
    d = np.diff(np.r_[0, same.astype(np.int8), 0])
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    j = int(np.argmax(ends - starts))
    return int(ends[j] - starts[j] + 1), int(starts[j])


def integrity_checks(log, rate_nominal, stuck_s=1.0, mag_max_gap_s=0.5):
    integ = log.integrity
    verd = integ.verdicts()
    checks = []
    header_ok = bool(integ.header_ok)
    if integ.header_missing:
        htxt = "header MISSING (no header block in the log: capture started late or its start was cut off)"
    elif integ.header_crc_bad:
        htxt = "header DAMAGED (header block CRC mismatch): none of its fields is used"
    else:
        htxt = "header ok"
        if integ.header_errors:
            htxt = "header fields in ERROR: " + "; ".join(f"{n}: {m}" for n, m in integ.header_errors)
        if integ.header_flags:
            htxt += "; flagged: " + "; ".join(f"{n}: {m}" for n, m in integ.header_flags)
        if integ.identity:
            htxt += f"; identity {integ.identity['kind']} {integ.identity['value']:#x}"
    checks.append(
        _check(
            "header",
            None,
            htxt,
            level=_level(verd, ("header_missing", "header_crc", "header_field", "header_flag")),
            header_ok=header_ok,
            header_missing=integ.header_missing,
            header_crc_bad=integ.header_crc_bad,
            header_errors=integ.header_errors,
            header_flags=integ.header_flags,
            identity=integ.identity,
        )
    )
    run_codes = (
        "stopped_cleanly",
        "no_end",
        "truncated",
        "torn_tail",
        "end_in_middle",
        "foreign",
        "stale_tail",
        "more_runs",
        "empty",
    )
    run_txt = "; ".join(t for lvl, c, t in verd if c in run_codes)
    checks.append(
        _check(
            "run",
            None,
            run_txt,
            level=_level(verd, run_codes),
            verdicts=[{"level": lvl, "code": c, "text": t} for lvl, c, t in verd if c in run_codes],
            stopped_cleanly=integ.stopped_cleanly,
            foreign_blocks=integ.foreign_blocks,
            inconsistent_blocks=integ.inconsistent_blocks,
            stale_tail_blocks=integ.stale_tail_blocks,
            end_in_middle=integ.end_in_middle,
        )
    )

    bad_list = [{"index": i, "offset": o, "reason": r} for i, o, r in integ.bad_blocks if r in DAMAGE_REASONS]
    n_damaged = sum(integ.bad_reason_counts.get(r, 0) for r in DAMAGE_REASONS)
    erased = integ.trailing_erased_blocks
    detail = f"{integ.valid_blocks} valid data blocks in {integ.total_blocks} block slots"
    if n_damaged:
        where = ", ".join(f"#{b['index']}@{b['offset']} {b['reason']}" for b in bad_list[:8])
        detail += f"; {n_damaged} bad: {where}" + (" ..." if n_damaged > 8 else "")
    else:
        detail += ", none damaged"
    if integ.torn_tail:
        detail += f"; torn tail ({integ.torn_tail_bytes} bytes cut off)"
    if erased:
        detail += f"; {erased} trailing erased block(s) (normal end of a pre-allocated file)"
    checks.append(
        _check(
            "blocks",
            None,
            detail,
            level="FAIL" if n_damaged else "WARN" if integ.torn_tail else "PASS",
            bad_blocks=bad_list,
            damaged_blocks=n_damaged,
            torn_tail=integ.torn_tail,
            trailing_erased_blocks=erased,
            header_ok=header_ok,
            header_missing=integ.header_missing,
        )
    )
    st = [(lvl, t) for lvl, c, t in verd if c.startswith("status_")]
    checks.append(
        _check(
            "status",
            None,
            "; ".join(t for _, t in st) if st else "no block flagged by the firmware",
            level=_level(verd, ("status_",)),
            status_flag_blocks=integ.status_flag_blocks,
            status_flag_samples=integ.status_flag_samples,
        )
    )

    seq_gaps = list(hget(integ, "sequence_gaps", []) or [])
    dups = [None] * integ.duplicate_block_count
    reorders = list(hget(integ, "sequence_reorders", []) or [])
    first_seq = hget(integ, "first_seq", None)
    head_missing = int(hget(integ, "missing_first_blocks", 0) or 0)
    seq_detail = f"{len(seq_gaps)} sequence gap(s), {len(dups)} duplicated block(s)"
    if seq_gaps:
        seq_detail += " (" + ", ".join(f"{g[1]} missing after seq {g[0]}" for g in seq_gaps[:5]) + ")"
    if reorders:
        seq_detail += f", {len(reorders)} out-of-order step(s)"
    if head_missing:
        seq_detail = (
            f"FIRST DATA BLOCK MISSING: the log starts at seq {first_seq}, sample "
            f"{hget(integ, 'missing_first_samples', '?')} ({head_missing} data block(s) of the run "
            f"before it are not in the log); " + seq_detail
        )
    checks.append(
        _check(
            "sequence",
            not seq_gaps and not dups and not reorders and not head_missing,
            seq_detail,
            sequence_gaps=[list(map(int, g)) if not isinstance(g, dict) else g for g in seq_gaps],
            duplicated_blocks=len(dups),
            first_seq=first_seq,
            missing_first_blocks=head_missing,
        )
    )

    idx = np.asarray(log.sample_index, dtype=np.int64)
    n = len(idx)
    gaps = []
    if n > 1:
        d = np.diff(idx)
        for i in np.flatnonzero(d != 1):
            gaps.append(
                {"after_sample": int(idx[i]), "next_sample": int(idx[i + 1]), "missing": int(d[i] - 1)}
            )
    missing = sum(g["missing"] for g in gaps if g["missing"] > 0)
    first = int(idx[0]) if n else None
    checks.append(
        _check(
            "samples",
            not gaps and n > 0,
            (f"{n} samples from index {first}" if n else "no samples")
            + (f"; {len(gaps)} discontinuit(ies), {missing} samples missing" if gaps else ", continuous"),
            samples=n,
            first_sample_index=first,
            gaps=gaps[:100],
            missing_samples=missing,
        )
    )

    blocks = log.blocks
    nonempty = blocks[blocks["record_count"] > 0] if len(blocks) else blocks
    t_us = _field(nonempty, "mcu_time_us", "time_us")
    b_idx = _field(nonempty, "first_sample_index", "sample_index")
    if t_us is not None and b_idx is not None and len(t_us) >= 2:
        dt = np.diff(t_us.astype(np.int64)) % (1 << 32)
        back = np.flatnonzero(dt >= (1 << 31))
        t_un = np.r_[0, np.cumsum(np.where(dt >= (1 << 31), dt - (1 << 32), dt))].astype(np.float64)
        wraps = int(np.sum(np.diff(t_us.astype(np.int64)) < 0)) - len(back)
        bi = unwrap_u32(b_idx).astype(np.float64)
        A = np.column_stack([bi - bi[0], np.ones_like(bi)])
        coef, *_ = np.linalg.lstsq(A, t_un, rcond=None)
        resid = t_un - A @ coef
        us_per_sample = coef[0]
        fit_rate = 1e6 / us_per_sample if us_per_sample > 0 else float("nan")
        ppm = (fit_rate / rate_nominal - 1) * 1e6 if rate_nominal else float("nan")
        jmax = float(np.abs(resid).max())
        tol_us = TIMESTAMP_BASE_US + (
            abs(ppm) * 1e-6 if math.isfinite(ppm) else 0.0
        ) * TIMESTAMP_FIFO_SAMPLES * (1e6 / rate_nominal if rate_nominal else 4000.0)
        rate_ok = math.isfinite(ppm) and abs(ppm) <= TIMESTAMP_RATE_TOL_PPM
        problems = []
        if len(back):
            problems.append(f"{len(back)} backward step(s)")
        if jmax > tol_us:
            problems.append(
                f"residual {jmax:.0f} us > tolerance {tol_us:.0f} us: the timestamps are not the "
                "sample instants"
            )
        if not rate_ok:
            problems.append(f"rate {ppm:+.0f} ppm outside the MPU clock's +-{TIMESTAMP_RATE_TOL_PPM:.0f} ppm")
        checks.append(
            _check(
                "timestamps",
                not problems,
                f"{'monotonic' if not len(back) else f'{len(back)} backward step(s)'}, {max(wraps, 0)} "
                f"32-bit wrap(s); true rate {fit_rate:.4f} Hz ({ppm:+.0f} ppm vs {rate_nominal:g} Hz), "
                f"jitter {resid.std():.1f} us rms, {jmax:.1f} us max (tolerance {tol_us:.0f} us)"
                + ("; " + "; ".join(problems) if problems else ""),
                backward_steps=[int(i) for i in back[:20]],
                wraps=max(wraps, 0),
                rate_hz=fit_rate,
                rate_ppm=ppm,
                jitter_rms_us=float(resid.std()),
                jitter_max_us=jmax,
                tolerance_us=tol_us,
            )
        )
    else:
        checks.append(_check("timestamps", None, "fewer than 2 data blocks: no timing fit"))

    lost = _field(blocks, "lost_samples")
    ovf = _field(blocks, "fifo_overflows")
    lost_n = int(lost.max()) if lost is not None and len(lost) else 0
    ovf_n = int(ovf.max()) if ovf is not None and len(ovf) else 0
    checks.append(
        _check(
            "lost",
            lost_n == 0 and ovf_n == 0,
            f"firmware counters: {lost_n} lost samples, {ovf_n} FIFO overflows",
            lost_samples=lost_n,
            fifo_overflows=ovf_n,
        )
    )

    rec = log.records
    flags = np.asarray(rec["flags"]).astype(np.int64) if n else np.zeros(0, np.int64)
    a, g = rec["accel"], rec["gyro"]

    def saturated(x, flag):
        fl = (flags & flag) != 0
        if n and x.min() > SAT_LIMITS[0] and x.max() < SAT_LIMITS[1]:
            return fl  # fast path: nothing at the limits
        at = (x == SAT_LIMITS[0]) | (x == SAT_LIMITS[1])
        return at[:, 0] | at[:, 1] | at[:, 2] | fl

    a_sat = saturated(a, REC_ACCEL_SAT)
    g_sat = saturated(g, REC_GYRO_SAT)
    sat_first = int(idx[np.flatnonzero(a_sat | g_sat)[0]]) if np.any(a_sat | g_sat) else None
    checks.append(
        _check(
            "saturation",
            not np.any(a_sat | g_sat),
            f"{int(a_sat.sum())} accel and {int(g_sat.sum())} gyro samples at the ADC limits"
            + (f", first at sample {sat_first}" if sat_first is not None else ""),
            accel_saturated=int(a_sat.sum()),
            gyro_saturated=int(g_sat.sum()),
            first_sample=sat_first,
        )
    )

    limit = max(int(stuck_s * rate_nominal), 2)
    stuck = {}
    for name, arr in (("accel", a), ("gyro", g)):
        ln, st = _longest_run(np.asarray(arr), limit)
        if ln >= limit:
            stuck[name] = {"samples": ln, "from_sample": int(idx[st])}
    fresh = np.asarray(log.mag_fresh, dtype=bool)
    kind = hget(log.header, "mag_kind", None)
    if kind is None:  # no header: judge from the data
        has_mag = bool(fresh.any())
    else:
        has_mag = kind not in ("none", "", 0)
    if has_mag and fresh.any():
        # the mag value legitimately repeats between fresh readings: look at fresh ones only
        m = np.asarray(rec["mag"])[fresh]
        fresh_rate = fresh.sum() / max(n / rate_nominal, 1e-9)
        mlimit = max(int(stuck_s * fresh_rate), 2)
        ln, st = _longest_run(m, mlimit)
        if ln >= mlimit:
            stuck["mag"] = {"readings": ln, "from_sample": int(idx[np.flatnonzero(fresh)[st]])}
    checks.append(
        _check(
            "stuck",
            not stuck,
            "no stuck sensor"
            if not stuck
            else "stuck: " + ", ".join(f"{k} from sample {v['from_sample']}" for k, v in stuck.items()),
            stuck=stuck,
        )
    )

    if has_mag:
        fi = idx[fresh]
        if len(fi) == 0:
            checks.append(_check("mag", False, "magnetometer present but no fresh reading in the log"))
        else:
            edges = np.r_[idx[0] - 1, fi, idx[-1] + 1] if n else fi
            max_gap = float(np.diff(edges).max()) / rate_nominal
            errs = int(np.sum((flags & REC_MAG_ERROR) != 0))
            rate = len(fi) / max(n / rate_nominal, 1e-9)
            checks.append(
                _check(
                    "mag",
                    max_gap <= mag_max_gap_s and errs == 0,
                    f"{len(fi)} fresh readings ({rate:.1f} Hz), longest gap {max_gap:.3f} s,"
                    f" {errs} samples with read errors",
                    fresh_readings=int(len(fi)),
                    fresh_rate_hz=rate,
                    max_gap_s=max_gap,
                    error_samples=errs,
                )
            )
    else:
        checks.append(_check("mag", None, "no magnetometer in this log"))
    return checks


def _compare(fx, cf_l, kf_l, q_l):
    """Per-record mismatch masks (fast path when everything is equal)."""
    n = len(cf_l)
    same = (
        np.array_equal(fx["cf_bam16"], cf_l)
        and np.array_equal(fx["kf_bam16"], kf_l)
        and (q_l is None or np.array_equal(fx["quat_q14"], q_l))
    )
    if same:
        z = np.zeros(n, bool)
        return z, z, z, z
    bad_cf = ~_rows_equal(fx["cf_bam16"], cf_l)
    bad_kf = ~_rows_equal(fx["kf_bam16"], kf_l)
    bad_q = np.any(fx["quat_q14"] != q_l, axis=1) if q_l is not None else np.zeros(n, bool)
    return bad_cf | bad_kf | bad_q, bad_cf, bad_kf, bad_q


def _max_wrapped_diff(ref_deg, logged_bam16):
    if not len(ref_deg):
        return 0.0
    d = ref_deg - logged_bam16 * (180.0 / 32768.0)
    np.abs(d, out=d)
    m = float(d.max())
    if m > 180.0:  # both within +-180 deg: wrap the difference
        m = float(np.minimum(d, 360.0 - d).max())
    return m


def replay_check(log):
    """Bit-exact replay with the core (strapdown.core = the firmware's own code).

    One replay runs from a fresh sd_fusion_init over every record in file order. A segment
    starting at sample 0 must match it exactly. Later segments (after a sample-index gap)
    and a first segment that does not start at 0 are verified if they match either that
    continued replay (the samples were lost before the filter saw them) or a replay
    restarted at the segment (the firmware re-initialised the filter); otherwise they are
    reported as not replayable: the onboard filter state there is unknown."""
    segs = list(log.segments())
    idx = np.asarray(log.sample_index, dtype=np.int64)
    rec = log.records
    res = {"segments": []}
    if not segs:
        return _check("replay", False, "no samples to replay", **res)
    if log.header is None:
        return _check("replay", False, "no valid header block: the filter settings are unknown", **res)
    ok_avail, why = core.available()
    if not ok_avail:
        return _check("replay", False, f"core library unavailable: {why}", **res)
    counts = _field(log.blocks, "record_count", "count")
    rec_block_start = np.r_[0, np.cumsum(counts.astype(np.int64))] if counts is not None else None
    offsets = _field(log.blocks, "offset", "file_offset")
    quat_logged = bool(np.any(np.asarray(rec["quat"]) != 0))
    try:
        acc, gyr, mag, fresh, blob = core._inputs(log)  # contiguous once, both replays
        arrays = {"accel": acc, "gyro": gyr, "mag": mag, "mag_fresh": fresh, "settings_blob": blob}
        full = core.replay_fixed(arrays)
        ref = core.replay_ref(arrays)
    except UserError as exc:
        return _check("replay", False, f"replay failed: {exc}", **res)
    cf_all, kf_all = np.asarray(rec["cf"]), np.asarray(rec["kf"])
    q_all = np.asarray(rec["quat"]) if quat_logged else None
    total_mism = verified = 0
    all_ok = True
    detail_parts = []
    ref_cf = ref_kf = ref_q = 0.0
    for k, (a, b) in enumerate(segs):
        seg = {"start_sample": int(idx[a]), "stop_sample": int(idx[b - 1]) + 1, "records": int(b - a)}
        cf_l, kf_l = cf_all[a:b], kf_all[a:b]
        q_l = q_all[a:b] if quat_logged else None
        fx = {key: v[a:b] for key, v in full.items()}
        rf = {key: v[a:b] for key, v in ref.items()}
        bad, bad_cf, bad_kf, bad_q = _compare(fx, cf_l, kf_l, q_l)
        mode = "from the log start" if k == 0 else "continued across the gap"
        if bad.any() and k > 0:
            try:
                fx2 = core.replay_fixed(arrays, start=a, stop=b)
            except UserError as exc:
                return _check("replay", False, f"replay failed: {exc}", **res)
            b2 = _compare(fx2, cf_l, kf_l, q_l)
            if not b2[0].any():
                bad, bad_cf, bad_kf, bad_q = b2
                mode = "filter restarted after the gap"
                rf = core.replay_ref(arrays, start=a, stop=b)
        must_match = k == 0 and idx[a] == 0
        nbad = int(bad.sum())
        if nbad and not must_match:
            seg.update(
                replayable=False,
                reason=(
                    "starts after a gap: the onboard filter state there is unknown"
                    if k > 0
                    else f"log starts at sample {int(idx[a])}, not 0: the filter state there is unknown"
                ),
            )
            res["segments"].append(seg)
            if k == 0:
                all_ok = False
            continue
        seg.update(
            replayable=True,
            mode=mode,
            cf_mismatches=int(bad_cf.sum()),
            kf_mismatches=int(bad_kf.sum()),
            mismatches=nbad,
        )
        if quat_logged:
            seg["quat_mismatches"] = int(bad_q.sum())
        if nbad:
            locs = []
            for w in np.flatnonzero(bad)[:20]:
                r = a + int(w)
                loc = {"record": r, "sample": int(idx[r])}
                if rec_block_start is not None:
                    bi = int(np.searchsorted(rec_block_start, r, side="right") - 1)
                    if offsets is not None:
                        loc["block"] = int(offsets[bi] // 512)
                        loc["block_offset"] = int(offsets[bi])
                loc["fields"] = [f for f, m in (("cf", bad_cf), ("kf", bad_kf), ("quat", bad_q)) if m[w]]
                locs.append(loc)
            seg["first_mismatches"] = locs
            all_ok = False
        r = {"cf": _max_wrapped_diff(rf["cf_deg"], cf_l), "kf": _max_wrapped_diff(rf["kf_deg"], kf_l)}
        if quat_logged:
            qd = q_l * (1.0 / 16384.0)
            sgn = np.where(np.einsum("ij,ij->i", qd, rf["quat"]) < 0, -1.0, 1.0)[:, None]
            r["quat_component"] = float(np.abs(qd - sgn * rf["quat"]).max())
            ref_q = max(ref_q, r["quat_component"])
        seg["ref_max_abs_diff_deg"] = r
        ref_cf, ref_kf = max(ref_cf, r["cf"]), max(ref_kf, r["kf"])
        res["segments"].append(seg)
        total_mism += nbad
        verified += b - a
    rep_segs = [s for s in res["segments"] if s["replayable"]]
    not_rep = [s for s in res["segments"] if not s["replayable"]]
    what = "CF, KF" + (", quaternion" if quat_logged else "")
    if rep_segs:
        if total_mism:
            first = next(s for s in rep_segs if s["mismatches"])["first_mismatches"][0]
            detail_parts.append(
                f"{total_mism} of {verified} replayed samples differ (first at sample "
                f"{first['sample']}, block {first.get('block', '?')}: {'/'.join(first['fields'])})"
            )
        else:
            detail_parts.append(f"{verified} samples in {len(rep_segs)} segment(s) bit-exact ({what})")
        detail_parts.append(f"vs float reference max |diff| CF {ref_cf:.4f} deg, KF {ref_kf:.4f} deg")
    if not_rep:
        detail_parts.append(
            f"{len(not_rep)} segment(s), {sum(s['records'] for s in not_rep)} samples "
            "not replayable (filter state unknown after a gap)"
        )
    res.update(
        verified_samples=int(verified),
        mismatches=int(total_mism),
        not_replayable_samples=int(sum(s["records"] for s in not_rep)),
        ref_max_abs_diff_deg={
            "cf": ref_cf,
            "kf": ref_kf,
            **({"quat_component": ref_q} if quat_logged else {}),
        },
    )
    return _check("replay", all_ok and verified > 0, "; ".join(detail_parts), **res)


def verify_log(log, replay=True, stuck_s=1.0, mag_max_gap_s=0.5):
    """All checks of a Log. Returns {"ok", "verdict" (OK / WARN / FAIL), "checks", "integrity"}."""
    for name, v in (("stuck_s", stuck_s), ("mag_max_gap_s", mag_max_gap_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise UserError(f"{name} must be a finite positive number of seconds, got {v!r}")
    rate = log.nominal_rate_hz or _rate_from_blocks(log) or 250.0
    checks = integrity_checks(log, rate, stuck_s, mag_max_gap_s)
    if replay:
        checks.append(replay_check(log))
    ok = all(c["ok"] is not False for c in checks)
    warn = any(c.get("level") == "WARN" for c in checks)
    return {
        "ok": ok,
        "verdict": "FAIL" if not ok else "WARN" if warn else "OK",
        "checks": checks,
        "integrity": log.integrity.verdicts(),
    }


def _rate_from_blocks(log):
    b = log.blocks[log.blocks["record_count"] > 0]
    if len(b) < 2:
        return None
    di = np.diff(unwrap_u32(b["first_sample_index"]))
    dt = np.diff(b["mcu_time_us"].astype(np.int64)) % (1 << 32)
    ok = (di > 0) & (dt > 0)
    return float(1e6 / np.median(dt[ok] / di[ok])) if ok.any() else None
