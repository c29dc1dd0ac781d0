"""Ground truth `truth.npz` (docs/architecture.md §4) and its alignment to log records.

Arrays: t_s, quat_wxyz (body->NED), euler_deg (roll, pitch, heading; ZYX), rate_dps
(body), accel_ned_mps2, specific_force_g (body), mag_gauss (body, true Earth field),
mag_disturbance_gauss, temp_c, pressure_pa, altitude_m, plus meta_json (a JSON string).

Time mapping (docs/scenarios.md "Aligning a log to the truth"): the rig starts the
simulation at scenario time 0 = row 0. The MPU sample clock then produces sample j at
t_j = t_first + j * period (period = (1 + SMPLRT_DIV) / 1 kHz scaled by the rig's ppm
error). The firmware's record sample index i is j - j0 for the first sample it kept.
The firmware stamps each record with the MCU time of its data-ready edge, and the rig's
MCU clock is exact but starts ~1 ms after reset (Arduino init()), so `truth_at` takes the
MCU time and refines it by matching |gyro| to |rate| within +-50 ms when the scenario moves, falls back to the rig report's mpu.fifo_first_sample_s, and
last to the |gyro| match alone (frame-independent, exact to well under one sample for any
moving scenario).
"""

from __future__ import annotations

import json
from typing import Optional

import numpy as np

from ..errors import UserError
from .trajectory import qnormalize, quat_to_euler_deg

ARRAYS = (
    "t_s",
    "quat_wxyz",
    "euler_deg",
    "rate_dps",
    "accel_ned_mps2",
    "specific_force_g",
    "mag_gauss",
    "mag_disturbance_gauss",
    "temp_c",
    "pressure_pa",
    "altitude_m",
)
REQUIRED = ("t_s", "quat_wxyz", "euler_deg", "rate_dps", "accel_ned_mps2", "specific_force_g", "mag_gauss")


class Truth(dict):
    """dict of arrays with attribute access; `.meta` is the decoded meta_json."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def meta(self) -> dict:
        return self.get("_meta", {})

    @property
    def rate_hz(self) -> float:
        t = self["t_s"]
        return float(self.meta.get("row_rate_hz") or (1.0 / np.median(np.diff(t)) if len(t) > 1 else 1000.0))


def write_truth(path, scenario) -> str:
    arrays = {k: np.asarray(v) for k, v in scenario.truth_arrays().items()}
    arrays["meta_json"] = np.array(json.dumps(scenario.meta, sort_keys=True))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return str(path)


def read_truth(path) -> Truth:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read ground truth {path}: {exc}") from None
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise UserError(f"{path} is not a Strapdown truth file (missing {', '.join(missing)})")
    out = Truth({k: v for k, v in data.items() if k != "meta_json"})
    out["_meta"] = json.loads(str(data["meta_json"])) if "meta_json" in data else {}
    return out


def _as_truth(truth) -> Truth:
    if isinstance(truth, Truth):
        return truth
    if hasattr(truth, "truth_arrays"):  # a Scenario
        t = Truth(truth.truth_arrays())
        t["_meta"] = truth.meta
        return t
    return read_truth(truth)


def interpolate(truth, t_s) -> dict:
    """Truth resampled at times t_s (linear; quaternions normalised lerp with sign
    continuity, Euler recomputed from the quaternion). Times outside the truth are NaN."""
    tr = _as_truth(truth)
    t = np.asarray(t_s, dtype=float)
    tt = tr["t_s"]
    out = {"t_s": t}
    inside = (t >= tt[0]) & (t <= tt[-1])
    for k in ARRAYS:
        if k in ("t_s", "quat_wxyz", "euler_deg") or k not in tr:
            continue
        v = np.asarray(tr[k], dtype=float)
        if v.ndim == 1:
            r = np.interp(t, tt, v)
        else:
            r = np.stack([np.interp(t, tt, v[:, i]) for i in range(v.shape[1])], axis=-1)
        r[~inside] = np.nan
        out[k] = r
    q = np.asarray(tr["quat_wxyz"], dtype=float).copy()
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    qi = qnormalize(np.stack([np.interp(t, tt, q[:, i]) for i in range(4)], axis=-1))
    qi[~inside] = np.nan
    out["quat_wxyz"] = qi
    out["euler_deg"] = quat_to_euler_deg(np.where(np.isnan(qi), 1.0, qi))
    out["euler_deg"][~inside] = np.nan
    return out


def _find_num(report: Optional[dict], key: str) -> Optional[float]:
    if not report:
        return None
    for src in (report.get("mpu") if isinstance(report.get("mpu"), dict) else {}, report):
        if isinstance(src.get(key), (int, float)) and not isinstance(src.get(key), bool):
            return float(src[key])
    return None


def _rig_timing(report: Optional[dict]):
    """(t_first_s, period_s) from a rig-report.json dict, if the rig states them."""
    if not report:
        return None, None
    mpu = report.get("mpu") if isinstance(report.get("mpu"), dict) else {}
    first = None
    for key in ("fifo_first_sample_s", "first_sample_s"):  # index 0 = first FIFO sample
        for src in (mpu, report):
            if first is None and isinstance(src.get(key), (int, float)):
                first = float(src[key])
    period = None
    for key in ("sample_period_s",):
        for src in (mpu, report):
            if period is None and isinstance(src.get(key), (int, float)):
                period = float(src[key])
    if period is None:
        for key in ("measured_rate_hz", "sample_rate_hz", "actual_rate_hz"):
            for src in (mpu, report):
                if period is None and isinstance(src.get(key), (int, float)) and src[key] > 0:
                    period = 1.0 / float(src[key])
    return first, period


def estimate_offset(
    log_gyro_dps: np.ndarray,
    sample_index: np.ndarray,
    period_s: float,
    truth,
    search_s: Optional[float] = None,
    around: Optional[float] = None,
    half_width_s: float = 0.05,
) -> float:
    """Scenario time of sample index 0, by matching |gyro| of the log to |rate| of the truth
    (least squares over a grid of 1 ms, then refined to 0.1 ms)."""
    tr = _as_truth(truth)
    tt = tr["t_s"]
    mag_truth = np.linalg.norm(np.asarray(tr["rate_dps"], float), axis=1)
    g = np.linalg.norm(np.asarray(log_gyro_dps, float), axis=1)
    si = np.asarray(sample_index, dtype=float)
    if len(si) == 0 or mag_truth.max() < 1.0:
        return 0.0
    span = tt[-1] - (si[-1] - si[0]) * period_s
    hi = span if search_s is None else min(span, search_s)
    if hi <= 0:
        hi = min(1.0, tt[-1])

    step = max(1, len(si) // 20000)  # <= 20000 samples per evaluation (long logs)
    si_s, g_s = si[::step], g[::step]

    def cost(off):
        tm = off + si_s * period_s
        ok = (tm >= tt[0]) & (tm <= tt[-1])
        if ok.sum() < max(10, len(si_s) // 4):
            return np.inf
        return float(np.mean((np.interp(tm[ok], tt, mag_truth) - g_s[ok]) ** 2))

    grid = np.arange(0.0, hi + 1e-9, 0.001)
    if around is not None:
        grid = np.arange(around - half_width_s, around + half_width_s + 1e-9, 0.001)
    # coarse pass on a subset of samples for speed
    costs = np.array([cost(o) for o in grid]) if len(grid) <= 20000 else None
    if costs is None:
        coarse = np.arange(0.0, hi + 1e-9, 0.01)
        c = np.array([cost(o) for o in coarse])
        best = coarse[int(np.argmin(c))]
        grid = np.arange(max(0.0, best - 0.02), best + 0.02, 0.001)
        costs = np.array([cost(o) for o in grid])
    best = grid[int(np.argmin(costs))]
    fine = np.arange(best - 0.001, best + 0.001 + 1e-12, 0.0001)
    fc = np.array([cost(o) for o in fine])
    i = int(np.argmin(fc))
    best = float(fine[i])
    if 0 < i < len(fc) - 1 and np.all(np.isfinite(fc[i - 1 : i + 2])):
        den = fc[i - 1] - 2 * fc[i] + fc[i + 1]  # parabola through the minimum
        if den > 0:
            best += 0.5 * 0.0001 * (fc[i - 1] - fc[i + 1]) / den
    return float(best)


def _attr(obj, name):
    try:
        v = getattr(obj, name, None)
    except (UserError, ValueError, ArithmeticError):  # a lazily computed view that cannot be built
        return None
    return None if callable(v) else v


def truth_at(
    log, truth, report=None, t_first_s: Optional[float] = None, period_s: Optional[float] = None
) -> dict:
    """Truth resampled at every record of `log` (a strapdown Log, or a dict with
    'sample_index' and optionally 'gyro_dps', 'sample_rate_hz').

    Time of record with sample index i: t = t_first_s + i * period_s. t_first_s and
    period_s come from the arguments, else from the rig report (dict or path of
    rig-report.json), else period = 1 / header sample rate and t_first from
    `estimate_offset`. Returns the `interpolate` dict plus 'sample_index' and
    'alignment' (how the times were found)."""
    tr = _as_truth(truth)
    if hasattr(report, "rig_report"):  # a SimResult
        report = report.rig_report
    if isinstance(report, (str, bytes)) or hasattr(report, "__fspath__"):
        with open(report) as fh:
            report = json.load(fh)
    mcu_us = None
    if isinstance(log, dict):
        si = np.asarray(log["sample_index"], dtype=np.int64)
        gyro = log.get("gyro_dps")
        rate = log.get("sample_rate_hz")
        mcu_us = log.get("mcu_time_us")
    else:
        si = np.asarray(log.sample_index, dtype=np.int64)
        gyro = _attr(log, "gyro_dps")
        rate = _attr(log, "sample_rate_hz") or _attr(getattr(log, "header", None), "sample_rate_hz")
        mcu_us = _attr(log, "mcu_time_us")
    r_first, r_period = _rig_timing(report)
    how = []
    if period_s is None and r_period:
        period_s = r_period
        how.append("period from rig report")
    if period_s is None:
        if not rate:
            raise UserError("cannot align truth: no sample rate in the log and no period given")
        period_s = 1.0 / float(rate)
        how.append("period from the log's sample rate")
    moving = bool(len(tr["t_s"])) and float(np.abs(np.asarray(tr["rate_dps"], float)).max()) > 1.0
    check = None
    warning = None
    if t_first_s is None and mcu_us is not None and len(si) and len(mcu_us) == len(si):
        # The rig's MCU clock is exact and starts at reset = scenario time 0, and the firmware
        # stamps each record from the data-ready edge (docs/firmware.md): t = mcu time.
        t_mcu = float(np.median(np.asarray(mcu_us, float) / 1e6 - si * period_s))
        t_first_s = t_mcu
        how.append("first-sample time from the MCU clock")
        grid0 = _find_num(report, "first_sample_s")
        gm = None
        if gyro is not None and moving:
            # independent check from the data: |gyro| matched to |rate| around the MCU time
            gm = estimate_offset(gyro, si, period_s, tr, around=t_mcu, half_width_s=0.05)
        if grid0 is not None and r_period:
            # the rig's MPU samples at grid0 + k * period (since its last rate change): snap
            # the MCU estimate (~1 ms late start of micros(), << period / 2) onto that grid
            t_first_s = grid0 + round((t_mcu - grid0) / r_period) * r_period
            how[-1] = "first-sample time from the MCU clock, snapped to the rig's MPU sample grid"
            if gm is not None and abs(gm - t_first_s) > 0.5e-3:
                t_data = grid0 + round((gm - grid0) / r_period) * r_period
                warning = (
                    f"record timestamps disagree with the data by {(t_first_s - t_data) * 1e3:+.3f} ms "
                    f"(firmware time stamp or sample index off?): aligned by the data"
                )
                t_first_s = t_data
                how[-1] = "first-sample time from |gyro| vs |rate|, snapped to the rig's MPU sample grid"
        elif gm is not None:
            # micros() starts in the Arduino init(), after the C start-up and the stack
            # painting (~1 ms after reset): the data decide
            t_first_s = gm
            how[-1] = "first-sample time from the MCU clock, refined by |gyro| vs |rate|"
            if abs(gm - t_mcu) > 2e-3:
                warning = (
                    f"record timestamps disagree with the data by {(t_mcu - gm) * 1e3:+.3f} ms "
                    f"(more than the ~1 ms late start of micros())"
                )
        check = {"mcu_clock": t_mcu} if gm is None else {"mcu_clock": t_mcu, "gyro_match": gm}
    if t_first_s is None and r_first is not None:
        t_first_s = r_first
        how.append("first-sample time from rig report")
    if t_first_s is None and gyro is not None and moving and len(si):
        t_first_s = estimate_offset(gyro, si, period_s, tr)
        how.append("offset estimated from |gyro| vs |rate|")
    if t_first_s is None:
        if gyro is None:
            raise UserError("cannot align truth: no first-sample time and no gyro to match")
        t_first_s = 0.0
        how.append("no motion to match: offset 0")
    out = interpolate(tr, t_first_s + si * period_s)
    out["sample_index"] = si
    out["alignment"] = {
        "t_first_s": float(t_first_s),
        "period_s": float(period_s),
        "method": "; ".join(h for h in how if h),
    }
    if check:
        out["alignment"].update({f"{k}_t_first_s": float(v) for k, v in check.items()})
    if warning:
        out["alignment"]["warning"] = warning
    return out
