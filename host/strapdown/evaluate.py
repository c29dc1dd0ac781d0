"""Evaluation of every orientation method on a folder of recordings with a reference
(`strapdown evaluate DATASET_DIR`, docs/quaternion-filter.md "Evaluation on recorded data").

Owns: finding the recordings of a folder (each a directory with scenario.rigin + truth.npz,
as `strapdown.sim.recordings` and `strapdown sim` write them), running each through the qf
firmware image on the virtual rig (or, without the rig, sampling the rows on the host the
way the rig's parts do), and the figures per method: total orientation RMSE (angle of
q_est^-1 q_true), inclination RMSE, the standing error after the last motion, and the
fraction of true rest in which the qf detects rest. Two floors that no filter can beat on a
recording: the attitude of the sensors themselves over the last rest (accelerometer and
magnetometer averaged, eqs. 7-9) against the reference, and the NED acceleration error with
the reference attitude (what the accelerometer's own errors leave; an estimate that levels a
biased accelerometer can come out slightly below it).

Methods (the same logged / sampled raw data for all): the on-board qf (the logged
quaternion; without the rig the fixed-point core through its ctypes binding, which is
bit-exact with the firmware), its double reference, VQF (Laidig & Seel 2023), Madgwick
(ahrs), and the paper's CF / KF on board with the paper preset (logged angles; without the
rig the core's fixed-point replay) and with `preset recommended` (the core's fixed-point
replay of the same raw samples with that preset's settings: what the firmware logs after
`preset recommended`).
"""

from __future__ import annotations

import json
import os
import time
from typing import Dict, List, Optional

import numpy as np

from . import analysis, core, sim
from . import compare as Q
from . import methods as M
from .log import format as lf
from .log import read_log
from .quat import qrot_inv
from .sim import make_scenario, rigfile
from .sim.runner import repo_root
from .sim.scenarios import Scenario, riser_family
from .sim.truth import interpolate, read_truth

SKIP_S = 2.0  # start-up excluded from every figure (filters converging)
REST_RATE_DPS = 2.0  # true rest: |rate| below this ...
REST_MIN_S = 1.0  # ... for at least this long
REST_ACC_G = 0.05  # ... and the accelerometer within this of 1 g
REST_ACC_STD_G = 0.01  # ... and still (0.5 s moving standard deviation of its magnitude)
REST_GYRO_STD_DPS = 0.5  # ... and the gyro still (0.5 s moving standard deviation per axis)
STAND_MIN_S = 1.0  # the standing error: the last true rest of at least this long
ACCEL_RANGE_CODE = {2: 0, 4: 1, 8: 2, 16: 3}  # `set accel_range_g` -> sd_accel_range_t
GYRO_RANGE_CODE = {250: 0, 500: 1, 1000: 2, 2000: 3}  # `set gyro_range_dps` -> sd_gyro_range_t
METHODS = (
    "qf_onboard",
    "qf_ref",
    "vqf",
    "madgwick",
    "cf_onboard",
    "kf_onboard",
    "cf_recommended",
    "kf_recommended",
)
LABELS = {
    "qf_onboard": "on-board qf",
    "qf_ref": "qf double ref",
    "vqf": "VQF",
    "madgwick": "Madgwick",
    "cf_onboard": "CF paper",
    "kf_onboard": "KF paper",
    "cf_recommended": "CF rec.",
    "kf_recommended": "KF rec.",
}


class EvaluateError(Exception):
    pass


# ---------------------------------------------------------------------------
# recordings of a folder


def find_recordings(dataset_dir) -> List[str]:
    """Every directory under dataset_dir (itself included) holding scenario.rigin + truth.npz."""
    out = []
    for root, dirs, files in os.walk(dataset_dir, followlinks=True):
        dirs.sort()
        if "scenario.rigin" in files and "truth.npz" in files:
            out.append(root)
    return sorted(out)


def load_recording(rec_dir) -> Scenario:
    """A Scenario rebuilt from a recording directory (rows + truth + meta)."""
    rate, rows = rigfile.read_rigin(os.path.join(rec_dir, "scenario.rigin"))
    tr = read_truth(os.path.join(rec_dir, "truth.npz"))
    meta = dict(tr.meta)
    n = min(len(rows), len(tr["t_s"]))
    z = np.zeros(n)
    get = lambda k, shape: np.asarray(tr[k])[:n] if k in tr else (np.zeros((n, 3)) if shape == 3 else z)
    name = meta.get("scenario") or os.path.basename(os.path.normpath(rec_dir))
    return Scenario(
        name,
        int(meta.get("seed", 0)),
        int(rate),
        np.asarray(tr["t_s"])[:n],
        np.asarray(tr["quat_wxyz"])[:n],
        np.asarray(tr["euler_deg"])[:n],
        get("rate_dps", 3),
        get("accel_ned_mps2", 3),
        get("specific_force_g", 3),
        get("mag_gauss", 3),
        get("mag_disturbance_gauss", 3),
        get("temp_c", 1),
        get("pressure_pa", 1),
        get("altitude_m", 1),
        np.asarray(rows[:n]),
        meta,
    )


def recording_commands(meta: dict) -> List[str]:
    """The firmware settings a recording needs (ranges, static gyro calibration); a
    simulated scenario gets its calibration like `make demo` (compare.calibration_commands)."""
    rec = meta.get("recording")
    if rec:
        return list(rec.get("commands", []))
    out = list(meta.get("firmware_settings", []))  # ranges a scenario needs (strapdown.sim)
    if "true_errors_chip" in meta:
        out += Q.calibration_commands(meta)
    return out


def _settings(cmds: List[str]) -> dict:
    s = {"gyro_range_dps": 250, "accel_range_g": 2, "gyro_bias": [0, 0, 0]}
    for c in cmds:
        p = c.split()
        if len(p) == 3 and p[0] == "set":
            if p[1] in ("gyro_range_dps", "accel_range_g"):
                s[p[1]] = int(p[2])
            elif p[1].startswith("gyro_bias_"):
                s["gyro_bias"]["xyz".index(p[1][-1])] = int(p[2])
            elif p[1].startswith(("accel_offset_", "mag_hard_iron_", "mag_si_", "soft_iron", "declination")):
                s.setdefault("unsupported_host", []).append(p[1])
    return s


# ---------------------------------------------------------------------------
# host sampling (no rig): what the firmware would see


HOST_T0_S = 0.46  # the rig's first record after the settings and `start` (0.44-0.48 s)


def host_raw(
    sc: Scenario, cmds: List[str], rate_hz: int = 250, mag_rate_hz: float = 75.0, t0_s: float = HOST_T0_S
) -> dict:
    """The raw dict of compare.make_raw from a recording's rows: the MPU-6050 at rate_hz and
    the HMC5883L at mag_rate_hz (held, gain 0, 12 bit, -4096 on overflow = not fresh)
    sampled by linear interpolation of the rows as the rig's parts do, quantised, axes
    chip -> body, the commands' gyro bias subtracted (as the core's calibrate does). An
    approximation of the rig (sample instants, the MPU's rate error and the boot delay
    differ): the rig is the reference."""
    s = _settings(cmds)
    if "true_errors_chip" in sc.meta and "recording" not in sc.meta:
        # a simulated scenario: its true static calibration applied as the firmware would
        # (compare.make_raw), at the ranges of its settings
        raw = Q.make_raw(
            sc,
            rate_hz=rate_hz,
            mag_rate_hz=mag_rate_hz,
            gyro_range=GYRO_RANGE_CODE[s["gyro_range_dps"]],
            accel_range=ACCEL_RANGE_CODE[s["accel_range_g"]],
            mag_gain=0,
        )
        ti = interpolate(sc, raw["t_s"])
        raw["truth_rate_dps"], raw["truth_accel_ned_mps2"] = ti["rate_dps"], ti["accel_ned_mps2"]
        return raw
    g_sens = Q.gyro_lsb_per_dps(GYRO_RANGE_CODE[s["gyro_range_dps"]])
    a_sens = 16384.0 / (s["accel_range_g"] // 2)
    smp = sc.imu_samples(
        rate_hz=rate_hz,
        mag_rate_hz=mag_rate_hz,
        t0_s=t0_s,
        gyro_lsb_per_dps=g_sens,
        accel_lsb_per_g=a_sens,
        mag_lsb_per_gauss=Q.mag_lsb_per_gauss(0),
    )
    gyro = smp["gyro_lsb"].astype(np.int32) - np.asarray(s["gyro_bias"], np.int32)
    mag = smp["mag_lsb"].astype(np.int32)
    fresh = np.asarray(smp["mag_fresh"], bool) & ~np.any(mag == -4096, axis=1)
    tr = interpolate(sc, smp["t_s"])
    t = smp["t_s"] - t0_s  # time since the first record, as in a log
    sat = lambda x: np.clip(x, -32768, 32767).astype(np.int16)
    return {
        "rate_hz": rate_hz,
        "t_s": t,
        "gyro_lsb": sat(gyro),
        "accel_lsb": sat(smp["accel_lsb"]),
        "mag_lsb": sat(mag),
        "mag_fresh": fresh.astype(np.uint8),
        "gyro_range": GYRO_RANGE_CODE[s["gyro_range_dps"]],
        "accel_range": ACCEL_RANGE_CODE[s["accel_range_g"]],
        "mag_kind": 1,
        "mag_gain": 0,
        "declination_deg": 0.0,
        "declination_bam16": 0,
        "lsb_per_dps": g_sens,
        "lsb_per_g": a_sens,
        "lsb_per_gauss": Q.mag_lsb_per_gauss(0),
        "truth_quat": tr["quat_wxyz"],
        "truth_rate_dps": tr["rate_dps"],
        "truth_accel_ned_mps2": tr["accel_ned_mps2"],
    }


# ---------------------------------------------------------------------------
# figures


def _moving_std(x, n):
    """Centred moving standard deviation over n samples (fewer at the ends)."""
    k = np.ones(n)
    c = np.convolve(np.ones(len(x)), k, mode="same")
    m = np.convolve(x, k, mode="same") / c
    return np.sqrt(np.maximum(np.convolve(x * x, k, mode="same") / c - m * m, 0.0))


def rest_mask(
    t_s, rate_dps, accel_g=None, gyro_dps=None, min_s: float = REST_MIN_S, th_dps: float = REST_RATE_DPS
) -> np.ndarray:
    """True rest: the reference rate below th_dps and, when the sensors are given (a slow
    reference misses short moves, and one without positions cannot tell a straight move
    from rest), the accelerometer's magnitude within REST_ACC_G of 1 g with a 0.5 s moving
    standard deviation below REST_ACC_STD_G and the gyro's 0.5 s moving standard deviation
    below REST_GYRO_STD_DPS on every axis; all for at least min_s."""
    still = np.linalg.norm(np.nan_to_num(np.asarray(rate_dps, float), nan=1e9), axis=1) < th_dps
    n = max(3, int(round(0.5 / np.median(np.diff(t_s))))) if len(t_s) > 2 else 3
    if accel_g is not None and len(t_s) > 2:
        an = np.linalg.norm(np.asarray(accel_g, float), axis=1)
        still &= (np.abs(an - 1.0) < REST_ACC_G) & (_moving_std(an, n) < REST_ACC_STD_G)
    if gyro_dps is not None and len(t_s) > 2:
        g = np.asarray(gyro_dps, float)
        for i in range(3):
            still &= _moving_std(g[:, i], n) < REST_GYRO_STD_DPS
    out = np.zeros(len(still), bool)
    i, n = 0, len(still)
    while i < n:
        if still[i]:
            j = i
            while j < n and still[j]:
                j += 1
            if t_s[j - 1] - t_s[i] >= min_s:
                out[i:j] = True
            i = j
        else:
            i += 1
    return out


def inclination_err_deg(q_est, q_true):
    """Angle between the estimated and the true vertical in the body frame."""
    z = np.array([0.0, 0.0, 1.0])
    q_est = np.asarray(q_est, float)
    a = qrot_inv(q_est / np.linalg.norm(q_est, axis=1, keepdims=True), z)
    b = qrot_inv(np.asarray(q_true, float), z)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))


def sensors_end_standing_deg(raw: dict, rest, after) -> float:
    """The floor of the standing error: the attitude of the sensors themselves over the last
    true rest after the motion (mean accelerometer and magnetometer, eqs. 7-9, as a filter
    converged on them would hold) against the reference there; NaN when the recording does
    not end at rest. Above the goal, no filter that trusts its sensors at rest can meet it."""
    idx = np.flatnonzero(after)
    if not len(idx):
        return float("nan")
    fresh = np.asarray(raw["mag_fresh"], bool)[idx]
    if not fresh.any():
        return float("nan")
    _, acc, mag = Q.physical(raw)
    e0 = M.accel_mag_euler_deg(acc[idx].mean(0)[None], mag[idx][fresh].mean(0)[None], raw["declination_deg"])
    q = np.repeat(M.euler_to_quat(e0), len(idx), axis=0)
    qt = np.asarray(raw["truth_quat"], float)[idx]
    ok = np.all(np.isfinite(qt), 1)
    return float(np.mean(Q.angle_err_deg(q[ok], qt[ok]))) if ok.any() else float("nan")


def figures(q_est, q_true, t_s, rest, skip_s: float = SKIP_S) -> dict:
    """RMSE (total, inclination), the standing error after the last motion (mean total error
    over the last true rest that follows motion; NaN when the recording does not end at rest)."""
    q_est = np.asarray(q_est, float)
    ok = (t_s >= skip_s) & np.all(np.isfinite(q_true), 1) & (np.linalg.norm(q_est, axis=1) > 0.5)
    if not ok.any():
        return {"rmse_deg": float("nan"), "incl_rmse_deg": float("nan"), "end_standing_deg": float("nan")}
    e = Q.angle_err_deg(q_est[ok], q_true[ok])
    ei = inclination_err_deg(q_est[ok], q_true[ok])
    out = {
        "rmse_deg": float(np.sqrt(np.mean(e**2))),
        "incl_rmse_deg": float(np.sqrt(np.mean(ei**2))),
        "max_deg": float(e.max()),
    }
    r = rest[ok]
    stand = float("nan")
    if r.any() and (~r).any():
        last_move = np.flatnonzero(~r)[-1]
        tail = np.flatnonzero(r)
        tail = tail[tail > last_move]
        if len(tail):
            stand = float(np.mean(e[tail]))
    out["end_standing_deg"] = stand
    return out


MADGWICK_INIT_SAMPLES = 10  # Madgwick starts from the accelerometer/magnetometer attitude of these


def run_madgwick(raw: dict) -> np.ndarray:
    """Madgwick's MARG filter (ahrs, default gain) started from the attitude of the mean of the
    first MADGWICK_INIT_SAMPLES samples (the paper's eq. 7-9 / TRIAD). ahrs' own start
    (`ecompass` of the first sample) with the gravity-direction input that its update needs
    (compare.run_madgwick) starts upside down and takes minutes to recover on short
    recordings."""
    import ahrs

    gyr, acc, mag = Q.physical(raw)
    k = min(MADGWICK_INIT_SAMPLES, len(acc))
    e0 = M.accel_mag_euler_deg(acc[:k].mean(0)[None], mag[:k].mean(0)[None], raw["declination_deg"])
    q = M.euler_to_quat(e0)[0]
    f = ahrs.filters.Madgwick(frequency=float(raw["rate_hz"]))
    g, a, m = gyr * M.D2R, -acc, mag * 1e5
    dec = Q._qz(raw["declination_deg"] * M.D2R)
    q = M.quat_mul(dec * np.array([1.0, -1.0, -1.0, -1.0]), q)  # the filter's frame: magnetic north
    out = np.empty((len(g), 4))
    for i in range(len(g)):
        q = f.updateMARG(q, g[i], a[i], m[i])
        out[i] = q
    return M.quat_mul(dec, out)


def _method_quats(raw: dict, log=None) -> Dict[str, np.ndarray]:
    blob = raw.get("qf_blob")
    out = {}
    q_fx, st, _ = Q.run_qf(raw, True, blob, with_status=True)
    out["qf_onboard"] = (log.records["quat"].astype(float) / 16384.0) if log is not None else q_fx
    out["qf_ref"] = Q.run_qf(raw, False, blob)
    out["_qf_status"] = st
    for name, fn in (("vqf", Q.run_vqf), ("madgwick", run_madgwick)):
        try:
            out[name] = fn(raw)
        except ImportError:
            pass
    if log is not None:
        out["cf_onboard"] = M.euler_to_quat(log.cf_deg)
        out["kf_onboard"] = M.euler_to_quat(log.kf_deg)
    else:
        cf, kf = paper_filters(raw, None, recommended=False)
        out["cf_onboard"], out["kf_onboard"] = M.euler_to_quat(cf), M.euler_to_quat(kf)
    cf, kf = paper_filters(raw, log, recommended=True)
    out["cf_recommended"], out["kf_recommended"] = M.euler_to_quat(cf), M.euler_to_quat(kf)
    return out


PRESET_FILTER_FIELDS = ("cf_alpha_q16", "kf_r_udeg2", "kf_q_angle_udeg2_per_s")


def recommended_filter_settings() -> dict:
    """The CF / KF constants of the firmware's `preset recommended` (sd_params.cpp), read from
    the core library: {cf_alpha_q16, kf_r_udeg2, kf_q_angle_udeg2_per_s}."""
    st = lf.decode_settings(core.recommended_settings_blob())
    return {k: st[k] for k in PRESET_FILTER_FIELDS}


def preset_constants(recommended: bool) -> tuple:
    """(alpha, R deg^2, Q_angle per s) of `preset paper` or `preset recommended`, from the core."""
    st = recommended_filter_settings() if recommended else lf.decode_settings(core.default_settings_blob())
    return (
        round(st["cf_alpha_q16"] / 65536.0, 5),
        round(st["kf_r_udeg2"] * 1e-6, 6),
        round(st["kf_q_angle_udeg2_per_s"] * 1e-6, 6),
    )


def paper_filters(raw: dict, log=None, recommended: bool = False):
    """The firmware's fixed-point CF and KF (roll, pitch, heading in deg) through the core's
    replay (strapdown.core, bit-exact with the UNO), with the paper preset or with `preset
    recommended` (its filter constants read from the core: recommended_filter_settings). From a log:
    its raw records and settings; without: the host-sampled raw data (already calibrated)
    with the firmware's defaults at the raw data's ranges."""
    if log is not None:
        st = lf.decode_settings(bytes(log.header.settings_blob))
        src = log
    else:
        st = lf.decode_settings(core.default_settings_blob())
        st.update(
            {
                "gyro_range": int(raw["gyro_range"]),
                "accel_range": int(raw["accel_range"]),
                "mag_gain": int(raw["mag_gain"]),
                "mag_kind": int(raw["mag_kind"]),
                "sample_rate_hz": int(raw["rate_hz"]),
                "declination_bam16": int(raw["declination_bam16"]),
            }
        )
        src = {
            "accel": raw["accel_lsb"],
            "gyro": raw["gyro_lsb"],
            "mag": raw["mag_lsb"],
            "mag_fresh": raw["mag_fresh"],
        }
    if recommended:
        st.update(recommended_filter_settings())
    blob = lf.encode_settings(st)
    out = core.replay_fixed(src, blob)
    return core.bam16_to_deg(out["cf_bam16"]), core.bam16_to_deg(out["kf_bam16"])


def evaluate_raw(raw: dict, log=None, skip_s: float = SKIP_S) -> dict:
    """Figures per method on one raw data set (host sampling or a rig log's raw samples)."""
    t, qt = raw["t_s"], raw["truth_quat"]
    rest = rest_mask(
        t,
        raw["truth_rate_dps"],
        raw["accel_lsb"].astype(float) / raw["lsb_per_g"],
        raw["gyro_lsb"].astype(float) / raw["lsb_per_dps"],
    )
    qs = _method_quats(raw, log)
    st = qs.pop("_qf_status")
    res = {
        "seconds": float(t[-1] - t[0]) if len(t) else 0.0,
        "rest_true_fraction": float(rest.mean()),
        "methods": {},
    }
    _, acc, _ = Q.physical(raw)
    ned_true = raw.get("truth_accel_ned_mps2")
    keep = t >= skip_s
    for name in METHODS:
        if name in qs:
            res["methods"][name] = figures(qs[name], qt, t, rest, skip_s)
            if ned_true is not None:
                q = np.asarray(qs[name], float)
                q = np.where(np.linalg.norm(q, axis=1, keepdims=True) > 0.5, q, [1.0, 0, 0, 0])
                v = analysis.vibration_check(
                    M.accel_to_ned(acc, quat=q)[keep], np.asarray(ned_true)[keep], raw["rate_hz"]
                )
                res["methods"][name]["ned_rms_error_mps2"] = v["rms_error_mps2"]
                res["methods"][name]["vibration_found"] = v["found"]
    rest_det = (st & 4) != 0  # SD_QF_ST_REST
    res["qf_rest_detected_fraction"] = float(rest_det[rest].mean()) if rest.any() else float("nan")
    # the last true rest after the last motion (NaN when the recording does not end at rest)
    after = np.zeros(len(rest), bool)
    if rest.any() and (~rest).any():
        last_move = np.flatnonzero(~rest)[-1]
        after[last_move + 1 :] = rest[last_move + 1 :]
    res["qf_rest_detected_after_motion"] = float(rest_det[after].mean()) if after.any() else float("nan")
    res["sensors_end_standing_deg"] = sensors_end_standing_deg(raw, rest, after)
    if ned_true is not None:
        v = analysis.vibration_check(
            M.accel_to_ned(acc, quat=np.asarray(qt, float))[keep], np.asarray(ned_true)[keep], raw["rate_hz"]
        )
        res["ned_floor_rms_error_mps2"] = v["rms_error_mps2"]
    res["qf_accel_ignored_moving_fraction"] = (
        float(((st & 16) != 0)[~rest].mean()) if (~rest).any() else float("nan")
    )
    if log is not None:
        _, _, q14 = Q.run_qf(raw, True, raw.get("qf_blob"), with_status=True)
        res["qf_replay_equal"] = int(np.array_equal(q14, log.records["quat"]))
        qfr = qs["qf_ref"]
        res["qf_onboard_vs_ref_rmse_deg"] = float(
            np.sqrt(np.mean(Q.angle_err_deg(qs["qf_onboard"], qfr) ** 2))
        )
    return res


# ---------------------------------------------------------------------------
# one recording


def evaluate_recording(
    rec_dir,
    rig: bool = True,
    out_dir=None,
    firmware=None,
    rig_bin=None,
    skip_s: float = SKIP_S,
    timeout_s: float = 1800,
) -> dict:
    """Figures of one recording; with `rig` the qf image runs it in the virtual rig
    (outputs in out_dir) and the logged outputs are evaluated."""
    sc = load_recording(rec_dir)
    cmds = recording_commands(sc.meta)
    t0 = time.time()
    if not rig:
        raw = host_raw(sc, cmds)
        res = evaluate_raw(raw, None, skip_s)
        res.update({"mode": "host", "wall_s": time.time() - t0})
    else:
        out_dir = str(out_dir or os.path.join("build", "evaluate", sc.name))
        os.makedirs(out_dir, exist_ok=True)
        uart = Q.write_command_schedule(os.path.join(out_dir, "uart-in.txt"), cmds + ["start"])
        root = repo_root()
        if (not firmware or not rig_bin) and root is None:
            raise EvaluateError(
                "no checkout to take build/firmware-qf and build/rig from: give --firmware "
                "(and the rig) or set STRAPDOWN_ROOT"
            )
        firmware = firmware or os.path.join(root, "build", "firmware-qf", "strapdown.elf")
        rig_bin = rig_bin or os.path.join(root, "build", "rig", "strapdown-rig")
        if not os.path.isfile(firmware):
            raise EvaluateError(f"no qf firmware image at {firmware} (make firmware-qf)")
        sim_res = sim.run(
            sc,
            out_dir=out_dir,
            firmware=str(firmware),
            rig=str(rig_bin),
            build=False,
            progress=False,
            uart_in=uart,
            timeout_s=timeout_s,
        )
        if not sim_res.log_path:
            raise EvaluateError(f"{sc.name}: no log from the rig run (see {out_dir}/report.txt)")
        log = read_log(sim_res.log_path)
        if len(log.segments()) != 1:
            raise EvaluateError(f"{sc.name}: the log has sample-index gaps ({len(log.segments())} segments)")
        tr = sim.truth_at(log, sim_res.truth_path, sim_res.rig_report)
        raw = Q.raw_from_log(log, tr["quat_wxyz"])
        raw["truth_rate_dps"], raw["truth_accel_ned_mps2"] = tr["rate_dps"], tr["accel_ned_mps2"]
        res = evaluate_raw(raw, log, skip_s)
        res.update(
            {
                "mode": "rig",
                "wall_s": time.time() - t0,
                "lost_samples": int(log.integrity.lost_samples),
                "records": int(len(log.records)),
                "alignment": tr["alignment"].get("method"),
                "rig_out": out_dir,
            }
        )
        ang = np.asarray(log.header.settings.get("gyro_range", 0))
        res["gyro_range_code"] = int(ang)
    res["name"] = sc.name
    res["dir"] = str(rec_dir)
    res["commands"] = cmds
    rec = sc.meta.get("recording", {})
    res["source"] = rec.get("source", sc.meta.get("generator", ""))
    res["peak_rate_dps"] = sc.meta.get("peak_rate_dps")
    res["peak_specific_force_g"] = sc.meta.get("peak_specific_force_g")
    return res


SWEEP_ALPHA = (0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999)
# (R deg^2, Q_angle per s), both presets' among them (preset_constants); R <= 1 deg^2 (sd_fusion.cpp)
SWEEP_KF = (
    (0.03, 0.001),
    (0.3, 0.001),
    (1.0, 0.001),
    (1.0, 0.0003),
    (0.03, 0.01),
    (0.3, 0.01),
    (1.0, 0.01),
    (0.03, 0.1),
    (0.3, 0.1),
    (1.0, 0.1),
)


def preset_sweep(rig_dirs: List[str], skip_s: float = SKIP_S) -> dict:
    """Total RMSE (deg) of the firmware's CF over SWEEP_ALPHA and KF over SWEEP_KF, through the
    core's bit-exact replay of each rig run's log (the settings of the log otherwise), against
    its truth. rig_dirs: output directories of `evaluate` rig runs (log.bin, truth.npz,
    rig-report.json). Returns {'cf': {alpha: [rmse per run]}, 'kf': {(R, Q): [...]}, 'runs': [...]}."""
    out = {"cf": {a: [] for a in SWEEP_ALPHA}, "kf": {k: [] for k in SWEEP_KF}, "runs": []}
    for d in rig_dirs:
        log = read_log(os.path.join(d, "log.bin"))
        tr = sim.truth_at(log, os.path.join(d, "truth.npz"), os.path.join(d, "rig-report.json"))
        qt = tr["quat_wxyz"]
        t = (log.sample_index - log.sample_index[0]) / float(log.header.sample_rate_hz)
        ok = (t >= skip_s) & np.all(np.isfinite(qt), 1)
        base = lf.decode_settings(bytes(log.header.settings_blob))
        out["runs"].append(os.path.basename(os.path.normpath(d)))

        def rmse_of(st, which, log=log, ok=ok, qt=qt):
            try:
                r = core.replay_fixed(log, lf.encode_settings(st))
            except core.CoreError:  # settings the firmware refuses (sd_params_validate)
                return float("nan")
            q = M.euler_to_quat(core.bam16_to_deg(r[which]))
            return float(np.sqrt(np.mean(Q.angle_err_deg(q[ok], qt[ok]) ** 2)))

        for a in SWEEP_ALPHA:
            st = dict(base, cf_alpha_q16=int(round(a * 65536)))
            out["cf"][a].append(rmse_of(st, "cf_bam16"))
        for rr, qa in SWEEP_KF:
            st = dict(base, kf_r_udeg2=int(round(rr * 1e6)), kf_q_angle_udeg2_per_s=int(round(qa * 1e6)))
            out["kf"][(rr, qa)].append(rmse_of(st, "kf_bam16"))
    return out


def sweep_markdown(sw: dict, title: str) -> str:
    n = len(sw["runs"])
    lines = [
        f"{title}: mean total RMSE (deg) of the on-board CF / KF over {n} runs (core replay of the logs)",
        "",
        "| filter | constants | mean | max |",
        "|---|---|---:|---:|",
    ]
    pa, pr, pq = preset_constants(False)
    ra, rr_, rq = preset_constants(True)

    def tag(paper, rec):
        names = [n for n, hit in (("paper", paper), ("recommended", rec)) if hit]
        return f" ({', '.join(names)})" if names else ""

    for a, v in sw["cf"].items():
        lines.append(f"| CF | alpha {a}{tag(a == pa, a == ra)} | {_f(np.mean(v))} | {_f(np.max(v))} |")
    for (rr, qa), v in sw["kf"].items():
        t = tag((rr, qa) == (pr, pq), (rr, qa) == (rr_, rq))
        lines.append(f"| KF | R {rr}, Q {qa} dt{t} | {_f(np.mean(v))} | {_f(np.max(v))} |")
    return "\n".join(lines)


def write_scenarios(names, out_dir, seed: int = 0) -> List[str]:
    """strapdown.sim scenarios (names, or `riser-family`) written as recordings into out_dir."""
    todo = []
    for n in names:
        if n == "riser-family":
            todo += riser_family()
        else:
            todo.append((n, {}))
    out = []
    for n, opts in todo:
        base = "riser" if n.startswith("riser-") and opts else n
        try:
            sc = make_scenario(base, seed=seed, **opts)
        except ValueError as exc:
            raise EvaluateError(str(exc)) from None
        d = os.path.join(out_dir, n)
        sc.write(d)
        out.append(d)
    return out


def evaluate_dataset(
    dataset_dir,
    rig: bool = True,
    out_dir="build/evaluate",
    limit: Optional[int] = None,
    skip_s: float = SKIP_S,
    log=print,
    **kw,
) -> dict:
    dirs = find_recordings(dataset_dir)
    if not dirs:
        raise EvaluateError(
            f"no recordings (directories with scenario.rigin + truth.npz) under {dataset_dir}"
        )
    if limit:
        dirs = dirs[:limit]
    results = {}
    for d in dirs:
        rel = os.path.relpath(d, dataset_dir)
        rel = os.path.basename(os.path.normpath(dataset_dir)) if rel == "." else rel
        r = evaluate_recording(d, rig=rig, out_dir=os.path.join(out_dir, rel), skip_s=skip_s, **kw)
        results[rel] = r
        qf = r["methods"].get("qf_onboard", {}).get("rmse_deg", float("nan"))
        vq = r["methods"].get("vqf", {}).get("rmse_deg", float("nan"))
        log(
            f"{rel}: {r['seconds']:.1f} s, qf {qf:.2f} deg, VQF {vq:.2f} deg ({r['mode']}, {r['wall_s']:.1f} s wall)"
        )
    return {
        "dataset": str(dataset_dir),
        "mode": "rig" if rig else "host",
        "skip_s": skip_s,
        "recordings": results,
        "mean": mean_table(results),
    }


def mean_table(results: dict) -> dict:
    out = {}
    for m in METHODS:
        for k in ("rmse_deg", "incl_rmse_deg", "end_standing_deg"):
            v = [r["methods"][m][k] for r in results.values() if m in r["methods"]]
            v = [x for x in v if np.isfinite(x)]
            out.setdefault(m, {})[k] = float(np.mean(v)) if v else float("nan")
    v = [
        r["qf_rest_detected_fraction"]
        for r in results.values()
        if np.isfinite(r["qf_rest_detected_fraction"])
    ]
    out["qf_rest_detected_fraction"] = float(np.mean(v)) if v else float("nan")
    v = [r.get("sensors_end_standing_deg", float("nan")) for r in results.values()]
    v = [x for x in v if np.isfinite(x)]
    out["sensors_end_standing_deg"] = float(np.mean(v)) if v else float("nan")
    return out


# ---------------------------------------------------------------------------
# output


def _f(x, nd=2):
    return "-" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def markdown(ev: dict) -> str:
    """Two tables: total RMSE per method (per recording and mean), then the qf's standing
    error after the motion, rest detection and the inclination RMSE beside VQF's."""
    cols = [m for m in METHODS if any(m in r["methods"] for r in ev["recordings"].values())]
    lines = [
        f"Total orientation RMSE (deg), first {ev['skip_s']:g} s excluded; mode: {ev['mode']}",
        "",
        "| recording | s | " + " | ".join(LABELS[c] for c in cols) + " |",
        "|---|---:|" + "---:|" * len(cols),
    ]
    for name, r in ev["recordings"].items():
        lines.append(
            f"| {name} | {r['seconds']:.0f} | "
            + " | ".join(_f(r["methods"].get(c, {}).get("rmse_deg")) for c in cols)
            + " |"
        )
    mean = ev["mean"]
    lines.append(
        f"| **mean of {len(ev['recordings'])}** | | "
        + " | ".join(f"**{_f(mean[c]['rmse_deg'])}**" for c in cols)
        + " |"
    )
    lines += [
        "",
        "Inclination RMSE (deg), standing error after the last motion (deg), rest detection:",
        "",
        "| recording | qf incl | VQF incl | qf end | VQF end | Madgwick end | sensors end | true rest |"
        " qf rest detected | qf rest after motion | qf accel ignored (moving) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in ev["recordings"].items():
        m = r["methods"]
        g = lambda k, f, m=m: m.get(k, {}).get(f)  # noqa: E731
        lines.append(
            f"| {name} | {_f(g('qf_onboard', 'incl_rmse_deg'))} | {_f(g('vqf', 'incl_rmse_deg'))} | "
            f"{_f(g('qf_onboard', 'end_standing_deg'))} | {_f(g('vqf', 'end_standing_deg'))} | "
            f"{_f(g('madgwick', 'end_standing_deg'))} | {_f(r.get('sensors_end_standing_deg'))} | "
            f"{_f(r['rest_true_fraction'])} | "
            f"{_f(r['qf_rest_detected_fraction'])} | {_f(r.get('qf_rest_detected_after_motion'))} | "
            f"{_f(r.get('qf_accel_ignored_moving_fraction'))} |"
        )
    lines.append(
        f"| **mean** | {_f(mean['qf_onboard']['incl_rmse_deg'])} | {_f(mean.get('vqf', {}).get('incl_rmse_deg'))} | "
        f"{_f(mean['qf_onboard']['end_standing_deg'])} | {_f(mean.get('vqf', {}).get('end_standing_deg'))} | "
        f"{_f(mean.get('madgwick', {}).get('end_standing_deg'))} | {_f(mean.get('sensors_end_standing_deg'))} | | "
        f"{_f(mean['qf_rest_detected_fraction'])} | | |"
    )
    lines += [
        "",
        "sensors end: the attitude of the accelerometer and magnetometer themselves over the last rest "
        "(eqs. 7-9) against the reference, the floor of every filter's standing error.",
    ]
    return "\n".join(lines)


def ned_markdown(ev: dict) -> str:
    """NED acceleration error (rms of the three axes' rms, m/s^2) per method and recording, and
    whether `spectrum` finds the true vibration frequencies (y / n / - nothing to find)."""
    cols = [
        m
        for m in METHODS
        if any("ned_rms_error_mps2" in r["methods"].get(m, {}) for r in ev["recordings"].values())
    ]
    if not cols:
        return ""
    lines = [
        "NED acceleration error (m/s^2, rms over the north, east, down rms) and true vibration "
        "frequencies found (y/n); reference attitude: the error with the reference's attitude "
        "(what the accelerometer's own errors leave; a filter that levels the biased "
        "accelerometer can come out a little below it):",
        "",
        "| recording | reference attitude | " + " | ".join(LABELS[c] for c in cols) + " |",
        "|---|---:|" + "---:|" * len(cols),
    ]
    mean = {c: [] for c in cols}
    floor = []
    for name, r in ev["recordings"].items():
        fl = r.get("ned_floor_rms_error_mps2")
        if fl is not None:
            floor.append(float(np.sqrt(np.mean(np.square(fl)))))
        cells = [f"{floor[-1]:.3f}" if fl is not None else "-"]
        for c in cols:
            m = r["methods"].get(c, {})
            e = m.get("ned_rms_error_mps2")
            if e is None:
                cells.append("-")
                continue
            tot = float(np.sqrt(np.mean(np.square(e))))
            mean[c].append(tot)
            f = {True: "y", False: "n", None: "-"}[m.get("vibration_found")]
            cells.append(f"{tot:.3f} {f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append(
        (f"| **mean** | {np.mean(floor):.3f} | " if floor else "| **mean** | - | ")
        + " | ".join(f"**{np.mean(mean[c]):.3f}**" if mean[c] else "-" for c in cols)
        + " |"
    )
    return "\n".join(lines)


def write_outputs(ev: dict, out_dir) -> tuple:
    os.makedirs(out_dir, exist_ok=True)
    jp = os.path.join(out_dir, "evaluation.json")
    mp = os.path.join(out_dir, "evaluation.md")
    with open(jp, "w") as fh:
        json.dump(ev, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    with open(mp, "w") as fh:
        fh.write(markdown(ev) + "\n")
        nm = ned_markdown(ev)
        if nm:
            fh.write("\n" + nm + "\n")
        if ev.get("sweep"):
            fh.write("\n" + ev["sweep"]["markdown"] + "\n")
    return jp, mp
