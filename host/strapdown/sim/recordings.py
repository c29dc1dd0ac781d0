"""Public IMU recordings with a reference orientation, converted to rig input (docs/scenarios.md
"Recorded data").

Owns: reading two public formats, the frame alignment between a recording's reference and
its IMU, and the conversion into the rig's `.rigin` (chip axes, 1 kHz rows) plus a
`truth.npz` and a `recording.json` (the firmware settings the recording needs).

Formats read:
  * RepoIMU (Szczesna et al. 2016, repackaged as `Pendulum_*.csv`): `;`-separated, Vicon
    orientation w x y z, IMU acceleration (m/s^2), gyroscope (rad/s), magnetometer
    (normalised, ~1 = Earth's field), one row per Vicon sample (~90 Hz); the IMU rows repeat
    when no new IMU sample arrived.
  * miguelrasteiro/IMU_dataset (Rasteiro et al. 2015, MATLAB 5 `.mat`, MIT licence):
    `SENSgyro` (deg/s), `SENSacc` (g), `SENSmag` (uT), `MATLABtime` (s, irregular, ~2.6 ms
    with radio drop-outs), `ABBquaternion` (robot tool orientation at the IMU instants,
    from the 15 Hz robot stream).

Conversion (`convert`):
  * time: only the longest stretch without drop-outs (gaps > MAX_GAP_S) and non-finite
    values is kept; repeated IMU rows are dropped (a sample is placed at the first time it
    appears); rows at 1 kHz by linear interpolation of gyro, accelerometer and
    magnetometer between the recorded samples (the rig's parts then sample the rows at
    their own instants: the MPU-6050 at the firmware's rate, the HMC5883L at 75 Hz).
  * axes: the recording's IMU axes become the chip axes of the rig rows as they are (both
    the MPU-6050 and the HMC5883L part see them; the firmware maps chip -> body with
    diag(1, -1, -1)); the body frame of the truth is therefore M^T (IMU axes), M the GY-87
    mount. A magnetometer mounted with other axes is mapped onto the IMU axes by the signed
    permutation that fits the reference best (below).
  * units: deg/s, g (RepoIMU m/s^2 / 9.80665), gauss (uT / 100; RepoIMU's normalised field
    times NOMINAL_FIELD_GAUSS). The magnetometer's hard-iron offset (a property of the
    recording's own magnetometer, not of an HMC5883L) is removed in the rows; the gyro bias
    stays in the rows, and `recording.json` gives the bias of the first rest (the paper's
    §3.1 static calibration) for the firmware's `set gyro_bias_*`.
  * frames (as in the evaluations of VQF, Laidig & Seel 2023, and its data set papers): the
    reference gives R_ref(t) (reference body -> reference world). Estimated once per
    recording from the data, independent of any filter:
      1. time offset of the reference: |omega_ref| vs |gyro| (search +-0.5 s);
      2. R_S, IMU axes -> reference body: least squares (Kabsch) of omega_ref = R_S gyro over
         the moving samples (omega_ref from the reference quaternion's finite differences);
      3. vertical of the reference world: the mean over the recording of R_ref R_S f (the
         specific force averages to +g up);
      4. magnetic north of the reference world and the magnetometer's hard iron: linear least
         squares m_imu = (R_ref R_S)^T m_world + b (the orientation is known); the
         horizontal part of m_world is north.
    The truth is then q(t) = q_NW * q_ref(t) * q_S * q_M (body -> NED, NED from the estimated
    vertical and magnetic north, declination 0). The residuals of steps 2-4 are written to
    recording.json as the alignment's quality.
"""

from __future__ import annotations

import glob
import itertools
import json
import os
import warnings
from typing import Dict, List, Optional

import numpy as np

try:  # the `recordings` extra: IMU_dataset .mat files
    import scipy.io as sio
except ImportError:
    sio = None

from .. import core
from ..errors import UserError
from ..quat import qconj, qmul, qnormalize, qrot, quat_to_dcm, quat_to_euler_deg
from . import rigfile
from .scenarios import ROW_RATE_HZ, Scenario
from .sensors import MOUNT_GY87

G0_MPS2 = 9.80665
NOMINAL_FIELD_GAUSS = 0.5  # RepoIMU's normalised magnetometer (1 = local field) in gauss
MAX_GAP_S = 0.05  # a longer interval between samples is a drop-out
REST_GYRO_DPS = 1.5  # rest: |gyro - median| below this ...
REST_MIN_S = 1.0  # ... for at least this long (first rest -> gyro bias)
GYRO_RANGES_DPS = (250, 500, 1000, 2000)
ACCEL_RANGES_G = (2, 4, 8, 16)
MAX_RATE_FIT = 0.35  # alignment refused when the gyro fits the reference rate worse
RANGE_MARGIN = 1.1  # the chosen range exceeds the recording's peak by 10 %
TEMP_C, PRESSURE_PA = 25.0, 101325.0
SOURCES = {
    "repoimu": {
        "title": "RepoIMU pendulum recordings (Szczesna et al. 2016, ICCVG, LNCS 9972, "
        "doi:10.1007/978-3-319-46418-3_45), repackaged in "
        "github.com/anonymous-sup-material/ring_supplementary_material data/repoIMU_dataset",
        "licence": "no licence stated by the repackaging repository: usable for evaluation, "
        "not redistributed here",
    },
    "imu_dataset": {
        "title": "miguelrasteiro/IMU_dataset (Rasteiro et al. 2015, ICCE-TW): MPU-6050 + "
        "RM3100 on an ABB industrial robot, robot reference",
        "licence": "MIT (c) 2015 Miguel Rasteiro",
    },
}


class RecordingError(UserError):
    """A recording that cannot be read or aligned."""


# ---------------------------------------------------------------------------
# readers: every reader returns the same dict


def _rec(name, source, t, gyro_dps, accel_g, mag_gauss, ref_t, ref_q, notes) -> dict:
    return {
        "name": name,
        "source": source,
        "t_s": np.asarray(t, float),
        "gyro_dps": np.asarray(gyro_dps, float),
        "accel_g": np.asarray(accel_g, float),
        "mag_gauss": np.asarray(mag_gauss, float),
        "ref_t_s": np.asarray(ref_t, float),
        "ref_quat": qnormalize(np.asarray(ref_q, float)),
        "notes": list(notes),
    }


def read_repoimu_csv(path) -> dict:
    """One RepoIMU `Pendulum_*.csv` (two header lines, `;`-separated)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = np.genfromtxt(path, delimiter=";", skip_header=2)
    except (OSError, ValueError) as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from None
    if d.ndim != 2 or d.shape[1] < 14:
        raise RecordingError(f"{path}: expected 14 columns (time, Vicon w x y z, acc, gyro, mag)")
    name = os.path.splitext(os.path.basename(path))[0]
    t, q = d[:, 0], d[:, 1:5]
    imu = d[:, 5:14]
    # IMU rows repeat between IMU samples: keep each sample at the first time it appears
    new = np.r_[True, np.any(np.diff(imu, axis=0) != 0, axis=1)]
    return _rec(
        name,
        "repoimu",
        t[new],
        np.degrees(imu[new, 3:6]),
        imu[new, 0:3] / G0_MPS2,
        imu[new, 6:9] * NOMINAL_FIELD_GAUSS,
        t,
        q,
        [f"{int((~new).sum())} repeated IMU rows dropped"],
    )


def read_imu_dataset_mat(path, name: Optional[str] = None) -> dict:
    """One `MPU6050RM3100.mat` (or another sensor's .mat with SENSgyro/acc/mag) of IMU_dataset."""
    if sio is None:
        raise RecordingError(
            'reading IMU_dataset .mat files needs scipy (pip install -e "host[recordings]")'
        ) from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = sio.loadmat(
                path,
                squeeze_me=True,
                variable_names=(
                    "MATLABtime",
                    "SENSgyro",
                    "SENSacc",
                    "SENSmag",
                    "ABBquaternion",
                    "ABBtime",
                    "TokenPosition",
                ),
            )
    except (OSError, ValueError, NotImplementedError) as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from None
    for k in ("MATLABtime", "SENSgyro", "SENSacc", "SENSmag", "ABBquaternion", "ABBtime", "TokenPosition"):
        if k not in m:
            raise RecordingError(f"{path}: no {k} (not an IMU_dataset recording)")
    t = np.asarray(m["MATLABtime"], float)
    if name is None:
        parts = os.path.normpath(path).split(os.sep)
        name = "_".join(p for p in parts[-3:-1] if p != "DataSets")
    # ABBquaternion is the robot stream interpolated per IMU sample index; the robot's own
    # samples are at the IMU indices TokenPosition (1-based), its clock ABBtime
    q_all = np.asarray(m["ABBquaternion"], float).T
    knot = np.asarray(m["TokenPosition"], int).ravel() - 1
    ref_t = np.asarray(m["ABBtime"], float).ravel()
    nk = min(len(knot), len(ref_t))
    knot, ref_t = knot[:nk], ref_t[:nk]
    ok = (knot >= 0) & (knot < len(q_all))
    return _rec(
        name,
        "imu_dataset",
        t,
        np.asarray(m["SENSgyro"], float).T,
        np.asarray(m["SENSacc"], float).T,
        np.asarray(m["SENSmag"], float).T / 100.0,
        ref_t[ok],
        q_all[knot[ok]],
        [f"reference: the {int(ok.sum())} robot samples (TokenPosition, ABBtime)"],
    )


# ---------------------------------------------------------------------------
# clean-up: one contiguous stretch


def _longest_clean(rec: dict) -> dict:
    t = rec["t_s"]
    ok = (
        np.all(np.isfinite(rec["gyro_dps"]), 1)
        & np.all(np.isfinite(rec["accel_g"]), 1)
        & np.all(np.isfinite(rec["mag_gauss"]), 1)
        & np.isfinite(t)
        & (np.linalg.norm(rec["mag_gauss"], axis=1) > 0)
        & (np.linalg.norm(rec["accel_g"], axis=1) > 0)
    )
    idx = np.flatnonzero(ok)
    if len(idx) < 10:
        raise RecordingError(f"{rec['name']}: fewer than 10 valid samples")
    tt = t[idx]
    brk = np.flatnonzero((np.diff(tt) > MAX_GAP_S) | (np.diff(tt) <= 0) | (np.diff(idx) > 1))
    starts = np.r_[0, brk + 1]
    stops = np.r_[brk + 1, len(idx)]
    dur = tt[stops - 1] - tt[starts]
    k = int(np.argmax(dur))
    sel = idx[starts[k] : stops[k]]
    out = dict(rec)
    for key in ("t_s", "gyro_dps", "accel_g", "mag_gauss"):
        out[key] = rec[key][sel]
    rq_ok = np.all(np.isfinite(rec["ref_quat"]), 1) & np.isfinite(rec["ref_t_s"])
    rt, rq = rec["ref_t_s"][rq_ok], rec["ref_quat"][rq_ok]
    order = np.r_[True, np.diff(rt) > 0]
    out["ref_t_s"], out["ref_quat"] = rt[order], rq[order]
    out["notes"] = rec["notes"] + [
        f"kept samples {sel[0]}..{sel[-1]} of {len(t)} "
        f"({tt[stops[k] - 1] - tt[starts[k]]:.2f} s, the longest stretch "
        f"without drop-outs > {MAX_GAP_S * 1e3:.0f} ms)"
    ]
    return out


# ---------------------------------------------------------------------------
# quaternion helpers on arrays


def _qcont(q):
    q = np.array(q, float)
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def _qinterp(t_src, q_src, t):
    q = _qcont(q_src)
    return qnormalize(np.stack([np.interp(t, t_src, q[:, i]) for i in range(4)], -1))


def _dcm_to_quat(r):
    """Rotation matrix -> quaternion (w >= 0)."""
    r = np.asarray(r, float)
    tr = np.trace(r)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = qnormalize(np.array(q))
    return q if q[0] >= 0 else -q


def _ref_rate_dps(t, q):
    """Body angular rate of the reference (reference body axes) at the interval midpoints."""
    q = _qcont(q)
    dq = qmul(qconj(q[:-1]), q[1:])
    ang = 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), dq[:, 0])
    s = np.linalg.norm(dq[:, 1:], axis=1)
    axis = dq[:, 1:] / np.where(s > 0, s, 1)[:, None]
    dt = np.diff(t)
    return 0.5 * (t[:-1] + t[1:]), np.degrees(axis * (ang / dt)[:, None])


def _kabsch(a, b):
    """Rotation R minimising sum |R a_i - b_i|^2."""
    h = a.T @ b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1, 1, d]) @ u.T


def _signed_perms():
    out = []
    for p in itertools.permutations(range(3)):
        for s in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            for i in range(3):
                m[i, p[i]] = s[i]
            out.append(m)
    return out


# ---------------------------------------------------------------------------
# alignment


def align(rec: dict) -> dict:
    """Time offset, IMU -> reference-body rotation, reference world -> NED and the
    magnetometer's axes and hard iron (module docstring). The reference quaternion's
    convention (reference body -> world, or its conjugate) is the one whose rates fit the
    gyro better; `rec['ref_quat']` is replaced by the body -> world form. Returns a dict of
    arrays and figures."""
    fits = []
    for conj in (False, True):
        r = dict(rec, ref_quat=qconj(rec["ref_quat"]) if conj else rec["ref_quat"])
        try:
            fits.append((_align(r), conj, r))
        except RecordingError as exc:
            err = exc
    if not fits:
        raise err
    al, conj, r = min(fits, key=lambda f: f[0]["rate_fit_rms_dps"])
    rec["ref_quat"] = r["ref_quat"]
    al["reference_conjugated"] = conj
    return al


def _align(rec: dict) -> dict:
    t, gyro, acc = rec["t_s"], rec["gyro_dps"], rec["accel_g"]
    rt, rq = rec["ref_t_s"], rec["ref_quat"]
    # reference rate from samples that changed (a held reference repeats)
    chg = np.r_[True, np.any(np.diff(rq, axis=0) != 0, axis=1)]
    rt_c, rq_c = rt[chg], rq[chg]
    tm, w_ref = _ref_rate_dps(rt_c, rq_c)
    # smooth the reference rate over ~0.1 s (robot: 15 Hz, the finite differences are noisy)
    k = max(1, int(round(0.1 / max(np.median(np.diff(tm)), 1e-3))))
    if k > 1:
        k |= 1  # odd: centred, no delay
        ker = np.ones(k) / k
        w_ref = np.stack([np.convolve(w_ref[:, i], ker, mode="same") for i in range(3)], -1)
    wn_ref = np.linalg.norm(w_ref, axis=1)
    gn = np.linalg.norm(gyro - np.median(gyro, axis=0), axis=1)
    # 1. time offset: reference time = IMU time + dt_ref
    lo, hi = max(t[0], tm[0]), min(t[-1], tm[-1])
    grid = np.arange(lo + 0.6, hi - 0.6, 0.01)
    if len(grid) < 50:
        raise RecordingError(f"{rec['name']}: reference and IMU overlap too little")
    g_grid = np.interp(grid, t, gn)
    offs = np.arange(-0.5, 0.5001, 0.005)
    cost = [np.mean((np.interp(grid + o, tm, wn_ref) - g_grid) ** 2) for o in offs]
    dt_ref = float(offs[int(np.argmin(cost))])
    # 2. R_S from the moving samples (gyro bias: median, small against the motion)
    w_at = np.stack([np.interp(grid + dt_ref, tm, w_ref[:, i]) for i in range(3)], -1)
    g_at = np.stack([np.interp(grid, t, gyro[:, i]) for i in range(3)], -1) - np.median(gyro, axis=0)
    mv = np.linalg.norm(w_at, axis=1) > 10.0
    if mv.sum() < 20:
        raise RecordingError(
            f"{rec['name']}: too little rotation (> 10 deg/s) to align the IMU to the reference"
        )
    r_s = _kabsch(g_at[mv], w_at[mv])
    rate_resid = float(np.sqrt(np.mean(np.sum((g_at[mv] @ r_s.T - w_at[mv]) ** 2, 1))))
    rate_rms = float(np.sqrt(np.mean(np.sum(w_at[mv] ** 2, 1))))
    if rate_resid > MAX_RATE_FIT * rate_rms:
        raise RecordingError(
            f"{rec['name']}: the gyro does not fit the reference's rate (residual "
            f"{rate_resid:.0f} of {rate_rms:.0f} deg/s rms; saturated gyro or a reference "
            f"that does not follow the IMU)"
        )
    # IMU -> reference world at the IMU samples
    q_ref_t = _qinterp(rt, rq, t + dt_ref)
    inside = (t + dt_ref >= rt[0]) & (t + dt_ref <= rt[-1])
    q_s = _dcm_to_quat(r_s)
    q_wi = qmul(q_ref_t, q_s)
    # 3. vertical: mean specific force in the reference world points up
    f_w = qrot(q_wi[inside], acc[inside])
    up = f_w.mean(0)
    up_norm = float(np.linalg.norm(up))
    up = up / up_norm
    tilt_spread = float(
        np.degrees(
            np.sqrt(
                np.mean(
                    np.arccos(np.clip((f_w / np.linalg.norm(f_w, axis=1, keepdims=True)) @ up, -1, 1)) ** 2
                )
            )
        )
    )
    # 4. magnetometer axes, hard iron and the world field (linear least squares)
    mag = rec["mag_gauss"][inside]
    r_wi = _dcm_batch(q_wi[inside])  # (n, 3, 3) imu -> world
    best = None
    for p in _signed_perms():
        if np.linalg.det(p) < 0:
            continue
        m_i = mag @ p.T  # candidate magnetometer -> IMU axes
        # m_i = R^T m_w + b  ->  [R^T  I] [m_w; b]
        a = np.concatenate([np.transpose(r_wi, (0, 2, 1)), np.broadcast_to(np.eye(3), r_wi.shape)], 2)
        a2 = a.reshape(-1, 6)
        sol, *_ = np.linalg.lstsq(a2, m_i.reshape(-1), rcond=None)
        res = float(np.sqrt(np.mean((a2 @ sol - m_i.reshape(-1)) ** 2)))
        if best is None or res < best[0]:
            best = (res, p, sol)
    mag_resid, p_mag, sol = best
    m_w, hard_iron = sol[:3], sol[3:]
    north = m_w - np.dot(m_w, up) * up
    down = -up
    north /= np.linalg.norm(north)
    east = np.cross(down, north)
    r_nw = np.stack([north, east, down])  # world -> NED (rows)
    q_nw = _dcm_to_quat(r_nw)
    m_ned = r_nw @ m_w
    dip = float(np.degrees(np.arctan2(m_ned[2], np.hypot(m_ned[0], m_ned[1]))))
    return {
        "dt_ref_s": dt_ref,
        "r_s": r_s,
        "q_s": q_s,
        "q_nw": q_nw,
        "mag_axes": p_mag,
        "hard_iron_gauss": hard_iron,
        "field_ned_gauss": m_ned,
        "dip_deg": dip,
        "rate_fit_rms_dps": rate_resid,
        "rate_rms_dps": rate_rms,
        "mean_specific_force_g": up_norm,
        "tilt_spread_deg": tilt_spread,
        "mag_fit_rms_gauss": mag_resid,
        "field_gauss": float(np.linalg.norm(m_w)),
    }


def _dcm_batch(q):
    return quat_to_dcm(q)


# ---------------------------------------------------------------------------
# conversion


def _first_rest_bias(t, gyro):
    """Gyro bias (deg/s) of the first stretch of at least REST_MIN_S at rest, or None."""
    med = np.median(gyro[: max(10, len(gyro) // 20)], axis=0)
    still = np.linalg.norm(gyro - med, axis=1) < REST_GYRO_DPS
    n = len(t)
    i = 0
    while i < n:
        if still[i]:
            j = i
            while j < n and still[j]:
                j += 1
            if t[j - 1] - t[i] >= REST_MIN_S:
                return gyro[i:j].mean(0), (float(t[i]), float(t[j - 1]))
            i = j
        else:
            i += 1
    return None, None


def _range_for(peak, ranges):
    for r in ranges:
        if peak * RANGE_MARGIN <= r:
            return r
    return ranges[-1]


def convert(rec: dict, row_rate_hz: int = ROW_RATE_HZ) -> Scenario:
    """A recording (a reader's dict) -> Scenario: rig rows in chip axes (= the recording's
    IMU axes), truth at every row (body -> NED), meta with the alignment, the firmware
    settings the recording needs (`meta['recording']['commands']`) and the source."""
    rec = _longest_clean(rec)
    al = align(rec)
    t = rec["t_s"]
    rt = rec["ref_t_s"] - al["dt_ref_s"]  # reference time on the IMU clock
    t0 = max(t[0], rt[0])
    t1 = min(t[-1], rt[-1])
    n = int(np.floor((t1 - t0) * row_rate_hz))
    if n < row_rate_hz:
        raise RecordingError(f"{rec['name']}: less than 1 s of overlap between IMU and reference")
    ts = t0 + np.arange(n) / float(row_rate_hz)
    lin = lambda v: np.stack([np.interp(ts, t, v[:, i]) for i in range(v.shape[1])], -1)
    gyro = lin(rec["gyro_dps"])
    acc = lin(rec["accel_g"])
    mag = lin(rec["mag_gauss"] @ al["mag_axes"].T) - al["hard_iron_gauss"]
    rows = rigfile.pack_rows(gyro, acc, mag, np.full(n, TEMP_C), np.full(n, PRESSURE_PA))
    # truth: q_nb = q_nw * q_ref * q_s * q_m   (q_m: body -> chip, chip = M body)
    # chip = M body  ->  v_imu = M v_body  ->  v_ned = R_nw R_ref R_s M v_body
    q_m = _dcm_to_quat(MOUNT_GY87)
    q_ref = _qinterp(rt, rec["ref_quat"], ts)
    q = qnormalize(qmul(qmul(qmul(al["q_nw"], q_ref), al["q_s"]), q_m))
    q = _qcont(q)
    # body rate from the truth (finite differences of the truth quaternion at the row rate)
    tm, w = _ref_rate_dps(ts, q)
    rate = np.stack([np.interp(ts, tm, w[:, i]) for i in range(3)], -1)
    m_body = qrot(qconj(q), np.broadcast_to(al["field_ned_gauss"], (n, 3)))
    f_body = acc @ MOUNT_GY87  # measured specific force, body axes
    grav = np.array([0.0, 0.0, G0_MPS2])
    acc_ned = qrot(q, f_body * G0_MPS2) + grav  # a = C f + g (the recording's accelerometer)
    bias, rest = _first_rest_bias(t, rec["gyro_dps"])
    g_peak = float(np.abs(rec["gyro_dps"]).max())
    a_peak = float(np.abs(rec["accel_g"]).max())
    g_range = _range_for(g_peak, GYRO_RANGES_DPS)
    a_range = _range_for(a_peak, ACCEL_RANGES_G)
    cmds = [f"set gyro_range_dps {g_range}", f"set accel_range_g {a_range}"]
    lsb_dps = core.gyro_lsb_per_dps(GYRO_RANGES_DPS.index(g_range))
    bias_body = None
    if bias is not None:
        bias_body = MOUNT_GY87.T @ bias  # chip -> body (the firmware's axes)
        cmds += [f"set gyro_bias_{ax} {int(round(v * lsb_dps))}" for ax, v in zip("xyz", bias_body)]
    src = SOURCES[rec["source"]]
    meta = {
        "generator": "strapdown.sim.recordings",
        "scenario": rec["name"],
        "seed": 0,
        "seconds": n / float(row_rate_hz),
        "row_rate_hz": row_rate_hz,
        "n_rows": n,
        "description": f"recorded: {src['title']}",
        "time_axis": "row k and truth sample k are at t_s = k / row_rate_hz; rig time 0 = row 0",
        "frames": {
            "world": "NED (magnetic north, estimated)",
            "body": "x forward, y right, z down",
            "quat": "body->NED, w x y z",
            "euler": "ZYX: roll, pitch, heading (deg)",
            "rigin": "chip axes = the recording's IMU axes; chip = mount @ body",
        },
        "mount_body_to_chip": MOUNT_GY87.tolist(),
        "mount_body_to_mag_chip": MOUNT_GY87.tolist(),
        "environment": {"declination_deg": 0.0, "temperature_c": TEMP_C},
        "field_ned_gauss": al["field_ned_gauss"].tolist(),
        "true_errors_body": {
            "gyro_bias_dps": (bias_body if bias_body is not None else np.zeros(3)).tolist(),
            "accel_bias_g": [0.0, 0.0, 0.0],
            "mag_hard_iron_gauss": [0.0, 0.0, 0.0],
        },
        "disturbances": [],
        "taps": [],
        "peak_rate_dps": g_peak,
        "peak_specific_force_g": a_peak,
        "recording": {
            "source": rec["source"],
            "source_title": src["title"],
            "licence": src["licence"],
            "t0_in_recording_s": float(t0),
            "notes": rec["notes"],
            "gyro_range_dps": g_range,
            "accel_range_g": a_range,
            "first_rest_s": rest,
            "first_rest_gyro_bias_body_dps": None if bias_body is None else bias_body.tolist(),
            "commands": cmds,
            "alignment": {
                "reference_time_offset_s": al["dt_ref_s"],
                "reference_conjugated": al["reference_conjugated"],
                "imu_to_reference_body_quat": al["q_s"].tolist(),
                "reference_world_to_ned_quat": al["q_nw"].tolist(),
                "magnetometer_to_imu_axes": al["mag_axes"].tolist(),
                "mag_hard_iron_removed_gauss": al["hard_iron_gauss"].tolist(),
                "field_gauss": al["field_gauss"],
                "dip_deg": al["dip_deg"],
                "rate_fit_rms_dps": al["rate_fit_rms_dps"],
                "rate_rms_dps": al["rate_rms_dps"],
                "mean_specific_force_g": al["mean_specific_force_g"],
                "mag_fit_rms_gauss": al["mag_fit_rms_gauss"],
            },
        },
    }
    zeros = np.zeros((n, 3))
    return Scenario(
        rec["name"],
        0,
        row_rate_hz,
        ts - t0,
        q,
        quat_to_euler_deg(q),
        rate,
        acc_ned,
        f_body,
        m_body,
        zeros,
        np.full(n, TEMP_C),
        np.full(n, PRESSURE_PA),
        np.zeros(n),
        rows,
        meta,
    )


def write_recording(sc: Scenario, out_dir) -> str:
    """DIR/scenario.rigin, DIR/truth.npz, DIR/recording.json."""
    sc.write(out_dir)
    with open(os.path.join(out_dir, "recording.json"), "w") as fh:
        json.dump(sc.meta, fh, indent=1)
    return str(out_dir)


EXCERPT_FORMAT = "strapdown-recording-excerpt-1"


def save_excerpt(rec: dict, path, t0_s: Optional[float] = None, t1_s: Optional[float] = None) -> str:
    """A recording's clean stretch (or [t0_s, t1_s] of it) as a small .npz in the readers'
    units (float32 sensor samples at their own instants, the reference samples), readable
    by `read_excerpt_npz` and convertible like the source (the test data of tests/data)."""
    rec = _longest_clean(rec)
    t = rec["t_s"]
    a = t[0] if t0_s is None else t0_s
    b = t[-1] if t1_s is None else t1_s
    m = (t >= a) & (t <= b)
    mr = (rec["ref_t_s"] >= a - 0.5) & (rec["ref_t_s"] <= b + 0.5)
    meta = {
        "format": EXCERPT_FORMAT,
        "name": rec["name"],
        "source": rec["source"],
        "notes": rec["notes"] + [f"excerpt {a:.3f}..{b:.3f} s of the recording"],
    }
    with open(path, "wb") as fh:
        np.savez_compressed(
            fh,
            t_s=t[m],
            gyro_dps=rec["gyro_dps"][m].astype("<f4"),
            accel_g=rec["accel_g"][m].astype("<f4"),
            mag_gauss=rec["mag_gauss"][m].astype("<f4"),
            ref_t_s=rec["ref_t_s"][mr],
            ref_quat=rec["ref_quat"][mr],
            meta_json=np.array(json.dumps(meta)),
        )
    return str(path)


def read_excerpt_npz(path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        meta = json.loads(str(d["meta_json"]))
    except (OSError, ValueError, KeyError) as exc:
        raise RecordingError(f"cannot read recording excerpt {path}: {exc}") from None
    if meta.get("format") != EXCERPT_FORMAT:
        raise RecordingError(f"{path}: not a recording excerpt (format {meta.get('format')!r})")
    return _rec(
        meta["name"],
        meta["source"],
        d["t_s"],
        d["gyro_dps"],
        d["accel_g"],
        d["mag_gauss"],
        d["ref_t_s"],
        d["ref_quat"],
        meta.get("notes", []),
    )


def find_sources(kind: str, src_dir) -> List[str]:
    """The recording files of a source folder."""
    if kind == "repoimu":
        return sorted(glob.glob(os.path.join(src_dir, "**", "Pendulum_*.csv"), recursive=True))
    if kind == "imu_dataset":
        # one sensor (the MPU-6050 + RM3100, the GY-87's accelerometer/gyro), the per-path files
        return sorted(
            glob.glob(os.path.join(src_dir, "**", "Sequencia*", "MPU6050RM3100.mat"), recursive=True)
        )
    if kind == "excerpt":
        return sorted(glob.glob(os.path.join(src_dir, "**", "*.npz"), recursive=True))
    raise RecordingError(f"unknown recording format {kind!r} (known: {', '.join(FORMATS)})")


FORMATS = ("repoimu", "imu_dataset", "excerpt")


def read(kind: str, path) -> dict:
    if kind == "repoimu":
        return read_repoimu_csv(path)
    if kind == "imu_dataset":
        return read_imu_dataset_mat(path)
    return read_excerpt_npz(path)


def convert_folder(kind: str, src_dir, out_dir, log=print) -> Dict[str, dict]:
    """Convert every recording of a source folder into OUT_DIR/<name>/; returns name -> summary."""
    paths = find_sources(kind, src_dir)
    if not paths:
        raise RecordingError(f"no {kind} recordings under {src_dir}")
    out = {}
    for p in paths:
        try:
            sc = convert(read(kind, p))
        except RecordingError as exc:
            log(f"skipped {p}: {exc}")
            continue
        d = write_recording(sc, os.path.join(out_dir, sc.name))
        a = sc.meta["recording"]["alignment"]
        out[sc.name] = {
            "dir": d,
            "seconds": sc.seconds,
            "peak_rate_dps": sc.meta["peak_rate_dps"],
            "peak_specific_force_g": sc.meta["peak_specific_force_g"],
            **a,
        }
        log(
            f"{sc.name}: {sc.seconds:.1f} s, peak {sc.meta['peak_rate_dps']:.0f} deg/s "
            f"{sc.meta['peak_specific_force_g']:.2f} g, rate fit {a['rate_fit_rms_dps']:.1f} of "
            f"{a['rate_rms_dps']:.0f} deg/s rms, ref offset {a['reference_time_offset_s'] * 1e3:+.0f} ms, "
            f"mean |f| {a['mean_specific_force_g']:.3f} g, field {a['field_gauss']:.3f} G dip {a['dip_deg']:.0f} deg, "
            f"mag fit {a['mag_fit_rms_gauss'] * 1e3:.1f} mG"
        )
    return out
