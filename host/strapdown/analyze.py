"""The paper's §4 comparison of one log, recomputed in float (what `strapdown analyze`,
`strapdown demo`, the figures of strapdown.plots and the developer benchmarks share).

Owns: compute() -- the methods of strapdown.methods on Log.calibrated() data over the
longest gap-free segment, against ground truth when given (RMSE per method, eq. 11 NED
acceleration error and the vibration check of strapdown.analysis), the constant sweep;
the Markdown tables of its result; the log-derived inputs of the methods (the header's
settings, filter constants, declination, rate) and the truth resampled at the records.

Truth alignment: strapdown.sim.truth_at puts record i at scenario time
t_first + i * period, from the rig report (rig-report.json beside the truth file) when it
gives them, else the header rate and an offset estimated from |gyro| vs the true |rate|.
"""

from __future__ import annotations

import os

import numpy as np

from . import analysis, methods, sim
from .errors import UserError
from .evaluate import preset_constants


def recommended_params() -> dict:
    """The float CF/KF constants of the firmware's `preset recommended` (read from the core,
    sd_params.cpp; docs/tuning.md has the riser sweep behind them), eq. 2 prediction as on board."""
    alpha, r_deg2, q_angle = preset_constants(True)
    return dict(methods.PAPER, alpha=alpha, r_deg2=r_deg2, q_angle_per_s=q_angle)


SWEEP_ALPHA = (0.8, 0.9, 0.95, 0.98, 0.99, 0.995)
SWEEP_KF = (
    (0.03, 0.001),
    (0.003, 0.001),
    (0.3, 0.001),
    (0.03, 0.01),
    (0.03, 0.1),
    (0.3, 0.01),
    (0.3, 0.1),
    (3.0, 0.1),
)

SWEEP_ALPHA_KIN = (0.95, 0.98, 0.99, 0.995)

LABELS = {
    "accel_mag": "accel/mag angles (eqs. 4-9)",
    "gyro_integration": "gyro integration (eq. 2)",
    "quat_integration": "quaternion integration (eqs. 13-18)",
    "cf": "complementary filter (eqs. 19-21)",
    "kf": "Kalman filter (eqs. 22-33)",
    "vqf": "VQF",
    "madgwick": "Madgwick (ahrs)",
    "mahony": "Mahony (ahrs)",
    "fusion": "xio Fusion (imufusion)",
    "onboard_cf": "onboard CF (logged)",
    "onboard_kf": "onboard KF (logged)",
    "onboard_quat": "onboard quaternion filter (logged)",
    "truth_attitude": "true attitude (accelerometer errors only)",
}


def hget(header, name, default=None):
    """Header attribute or dict key."""
    if isinstance(header, dict):
        return header.get(name, default)
    return getattr(header, name, default)


def settings_of(log) -> dict:
    """The header's settings when the header is trusted for them, else {}."""
    if hasattr(log, "known") and not log.known("settings"):
        return {}
    s = hget(log.header, "settings", None) or {}
    return dict(s)


def rate_hz(log) -> float:
    """The nominal rate of a trusted header, else the rate the block timestamps show."""
    r = log.nominal_rate_hz if hasattr(log, "nominal_rate_hz") else hget(log.header, "sample_rate_hz", None)
    if not r and hasattr(log, "clock"):
        r = log.clock["rate_hz"]
    return float(r or 250)


def fitted_rate_hz(log) -> float:
    """Sensor rate from the time axis (sample index / fitted sensor clock) when usable."""
    t = np.asarray(getattr(log, "time_s", []), dtype=float)
    idx = np.asarray(getattr(log, "sample_index", []), dtype=float)
    if len(t) > 10 and t[-1] > t[0] and idx[-1] > idx[0]:
        return float((idx[-1] - idx[0]) / (t[-1] - t[0]))
    return rate_hz(log)


def declination_deg(log) -> float:
    return float(settings_of(log).get("declination_bam16", 0)) * 180.0 / 32768.0


def filter_params(log) -> dict:
    """The CF/KF constants stored in the log, in the units of strapdown.methods."""
    s = settings_of(log)
    p = {}
    if "cf_alpha_q16" in s:
        p["alpha"] = s["cf_alpha_q16"] / 65536.0
    if "kf_r_udeg2" in s:
        p["r_deg2"] = s["kf_r_udeg2"] * 1e-6
    if "kf_q_angle_udeg2_per_s" in s:
        p["q_angle_per_s"] = s["kf_q_angle_udeg2_per_s"] * 1e-6
    if "kf_q_bias_udps2_per_s" in s:
        p["q_bias_per_s"] = s["kf_q_bias_udps2_per_s"] * 1e-6
    if "movmean_taps" in s:
        p["movmean_taps"] = int(s["movmean_taps"])
    return p


def truth_for_log(log, truth_path, rig_report=None):
    """Ground truth (strapdown.sim's truth.npz) resampled at every record of `log`, with
    strapdown.sim.truth_at: record i is at scenario time t_first + i * period, taken from
    the rig report (rig-report.json next to the truth file, or `rig_report`) when it
    states them, else period = 1 / header rate and t_first estimated by matching |gyro|
    to the true |rate| (docs/scenarios.md). Returns the truth_at dict (euler_deg,
    quat_wxyz, accel_ned_mps2, ..., 'alignment')."""
    if not os.path.exists(truth_path):
        raise UserError(f"{truth_path}: no such truth file")
    tr = sim.read_truth(truth_path)
    if rig_report is None:
        cand = os.path.join(os.path.dirname(os.path.abspath(truth_path)), "rig-report.json")
        rig_report = cand if os.path.exists(cand) else None
    return sim.truth_at(log, tr, rig_report)


def params_for(log, preset):
    if preset == "paper":
        return dict(methods.PAPER)
    if preset == "recommended":
        return recommended_params()
    p = dict(methods.PAPER)
    p.update(filter_params(log))
    return p


def compute(log, truth_path=None, preset="log", decl=None, skip_s=0.0, external=True, sweep=False):
    segs = log.segments()
    if not segs:
        raise UserError("log has no samples")
    a, b = max(segs, key=lambda s: s[1] - s[0])
    if b - a < 10:
        raise UserError("longest gap-free segment has fewer than 10 samples")
    rate = fitted_rate_hz(log)
    dt = 1.0 / rate
    d = log.calibrated()
    acc, gyr, mag = (d[k][a:b] for k in ("accel_mps2", "gyro_dps", "mag_gauss"))
    dec = declination_deg(log) if decl is None else decl
    prm = params_for(log, preset)
    res = methods.paper_methods(acc, gyr, mag, dt, dec, **prm)
    euler = {k: v for k, v in res.items() if not k.endswith("_q")}
    quats = {"quat_integration": res["quat_integration_q"]}
    euler["onboard_cf"] = np.asarray(log.cf_deg, dtype=float)[a:b]
    euler["onboard_kf"] = np.asarray(log.kf_deg, dtype=float)[a:b]
    q_log = np.asarray(log.quat, dtype=float)[a:b]
    if np.any(q_log != 0):
        quats["onboard_quat"] = q_log
        euler["onboard_quat"] = methods.quat_to_euler_deg(
            np.where(np.linalg.norm(q_log, axis=1, keepdims=True) > 0, q_log, [1.0, 0, 0, 0])
        )
    skipped = {}
    if external:
        ext, skipped = methods.external_methods(acc, gyr, mag, dt, dec)
        for k, q in ext.items():
            quats[k] = q
            euler[k] = methods.quat_to_euler_deg(q)
    out = {
        "segment": [int(a), int(b)],
        "samples": int(b - a),
        "rate_hz": rate,
        "preset": preset,
        "params": prm,
        "declination_deg": dec,
        "skipped": skipped,
        "euler": euler,
        "quats": quats,
        "time_s": np.asarray(log.time_s, dtype=float)[a:b],
    }
    if truth_path:
        tr = truth_for_log(log, truth_path)
        te = np.asarray(tr["euler_deg"], dtype=float)[a:b]
        tq = np.asarray(tr["quat_wxyz"], dtype=float)[a:b]
        valid = np.all(np.isfinite(te), axis=1)
        valid &= out["time_s"] - out["time_s"][0] >= skip_s
        if not valid.any():
            raise UserError("the truth does not overlap the log's samples")
        table = {}
        for k, e in euler.items():
            r = analysis.rmse_deg(e[valid], te[valid])
            q = quats.get(k)
            if q is None:
                q = methods.euler_to_quat(e)
            ang = methods.quat_angle_deg(q[valid], tq[valid])
            table[k] = {
                "roll": float(r[0]),
                "pitch": float(r[1]),
                "heading": float(r[2]),
                "total_rms": float(np.sqrt(np.mean(ang**2))),
                "total_max": float(ang.max()),
            }
        out["rmse"] = table
        out["vibration"] = vibration_table(acc, euler, quats, tr, a, b, valid, rate)
        out["truth_alignment"] = tr.get("alignment")
        out["truth_euler"] = te
        out["truth_valid"] = valid
        if sweep:
            out["sweep"] = run_sweep(acc, gyr, mag, dt, dec, te, valid, prm)
    return out


def vibration_table(acc, euler, quats, tr, a, b, valid, rate):
    """Per method: the NED acceleration error and whether `spectrum` finds the true vibration
    frequencies in it (analysis.vibration_check); `truth attitude` is the floor set by the
    accelerometer's own errors (the true attitude rotating the measured specific force)."""
    if "accel_ned_mps2" not in tr:
        return {}
    true_ned = np.asarray(tr["accel_ned_mps2"], dtype=float)[a:b][valid]
    out = {}
    tq = np.asarray(tr["quat_wxyz"], dtype=float)[a:b]
    cands = dict(quats)
    cands.update({k: methods.euler_to_quat(e) for k, e in euler.items() if k not in quats})
    cands["truth_attitude"] = tq
    for k, q in cands.items():
        q = np.where(np.isfinite(q) & (np.linalg.norm(q, axis=1, keepdims=True) > 0), q, [1.0, 0, 0, 0])
        ned = methods.accel_to_ned(acc, quat=q)[valid]
        out[k] = analysis.vibration_check(ned, true_ned, rate)
    return out


def vibration_markdown(vib) -> str:
    lines = [
        "| method | north err rms (m/s^2) | east | down | true frequencies found |",
        "|---|---:|---:|---:|---|",
    ]
    for k, v in vib.items():
        e = v["rms_error_mps2"]
        f = {True: "yes", False: "no", None: "-"}[v["found"]]
        lines.append(f"| {LABELS.get(k, k)} | {e[0]:.3f} | {e[1]:.3f} | {e[2]:.3f} | {f} |")
    return "\n".join(lines)


def run_sweep(acc, gyr, mag, dt, dec, te, valid, prm):
    """RMSE (roll, pitch, heading, mean) of the float CF over alpha and of the float KF
    over (R, Q_angle); the other constants as in `prm`."""
    taps = prm.get("movmean_taps", 10)
    ac, gy, mg = (methods.moving_mean(x, taps) for x in (acc, gyr, mag))
    meas = methods.accel_mag_euler_deg(ac, mg, dec)
    rows = []
    for al in SWEEP_ALPHA:
        r = analysis.rmse_deg(methods.complementary(gy, meas, dt, al)[valid], te[valid])
        rows.append(
            {
                "filter": "cf",
                "alpha": al,
                "roll": r[0],
                "pitch": r[1],
                "heading": r[2],
                "mean": float(np.mean(r)),
                "time_constant_s": dt * al / (1 - al),
            }
        )
    for rr, qa in SWEEP_KF:
        r = analysis.rmse_deg(
            methods.kalman(gy, meas, dt, rr, qa, prm.get("q_bias_per_s", 0.003))[valid], te[valid]
        )
        rows.append(
            {
                "filter": "kf",
                "r_deg2": rr,
                "q_angle_per_s": qa,
                "roll": r[0],
                "pitch": r[1],
                "heading": r[2],
                "mean": float(np.mean(r)),
            }
        )
    # the same filters predicting with the exact Euler kinematics instead of eq. 2
    for al in SWEEP_ALPHA_KIN:
        r = analysis.rmse_deg(methods.complementary(gy, meas, dt, al, kinematic=True)[valid], te[valid])
        rows.append(
            {
                "filter": "cf-kin",
                "alpha": al,
                "roll": r[0],
                "pitch": r[1],
                "heading": r[2],
                "mean": float(np.mean(r)),
                "time_constant_s": dt * al / (1 - al),
            }
        )

    return [
        {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in row.items()} for row in rows
    ]


def rmse_markdown(rmse) -> str:
    lines = [
        "| method | roll RMSE (deg) | pitch RMSE (deg) | heading RMSE (deg) | total RMS (deg) | total max (deg) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for k, v in rmse.items():
        lines.append(
            f"| {LABELS.get(k, k)} | {v['roll']:.3f} | {v['pitch']:.3f} | {v['heading']:.3f} | "
            f"{v['total_rms']:.3f} | {v['total_max']:.2f} |"
        )
    return "\n".join(lines)


def sweep_markdown(rows) -> str:
    out = [
        "| filter | constants | roll | pitch | heading | mean RMSE (deg) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        c = (
            f"alpha {r['alpha']} (tau {r['time_constant_s'] * 1000:.0f} ms)"
            if r["filter"].startswith("cf")
            else f"R {r['r_deg2']} deg^2, Q_angle {r['q_angle_per_s']} dt"
        )
        out.append(
            f"| {r['filter'].upper()} | {c} | {r['roll']:.3f} | {r['pitch']:.3f} | {r['heading']:.3f} | "
            f"{r['mean']:.3f} |"
        )
    return "\n".join(out)


def markdown(rep, log_path, truth_path) -> str:
    p = rep["params"]
    s = [
        f"# Orientation analysis of `{os.path.basename(log_path)}`",
        "",
        f"{rep['samples']} samples at {rep['rate_hz']:.3f} Hz (longest gap-free segment), float "
        f"constants `{rep['preset']}`: alpha {p['alpha']}, KF R {p['r_deg2']} deg^2, Q_angle "
        f"{p['q_angle_per_s']} dt, moving mean {p.get('movmean_taps', 10)} taps"
        f"{', CF with exact Euler kinematics' if p.get('kinematic') else ''}, declination "
        f"{rep['declination_deg']:.2f} deg.",
        "",
    ]
    if rep.get("skipped"):
        s += ["Not run: " + ", ".join(f"{k} ({v})" for k, v in rep["skipped"].items()), ""]
    if "rmse" in rep:
        al = rep.get("truth_alignment") or {}
        s += [
            f"Ground truth `{truth_path}`, aligned by {al.get('method', '?')} (t_first "
            f"{al.get('t_first_s', float('nan')):.4f} s, period {al.get('period_s', float('nan')) * 1e3:.4f} ms).",
            "",
            rmse_markdown(rep["rmse"]),
            "",
        ]
    if rep.get("vibration"):
        s += [
            "NED acceleration (eq. 11 with each method's attitude) against the truth; true frequencies: "
            "the dominant NED frequencies of the truth that `spectrum` finds in the estimate:",
            "",
            vibration_markdown(rep["vibration"]),
            "",
        ]
    if "sweep" in rep:
        s += ["## Constant sweep", "", sweep_markdown(rep["sweep"]), ""]
    return "\n".join(s)
