"""Numerical analysis used by the host commands: rest detection, calibration fits
(paper §3.1, eq. 10, soft-iron ellipsoid), Allan deviation, Welch PSD, RMSE, and the
vibration check (NED acceleration against the truth). numpy only."""

from __future__ import annotations

import numpy as np

from .methods import wrap_deg


# ---- rest segment ---------------------------------------------------------------------------
def find_rest_segment(
    gyro_dps, accel, rate_hz, min_seconds=5.0, window_s=1.0, gyro_std_dps=None, accel_std=None
):
    """Longest run of windows in which the gyro and accelerometer are quiet.
    Thresholds default to 4x the quietest window's standard deviation (at least
    0.05 deg/s and 0.2 % of |a|). Returns (start, stop) sample slice or None."""
    g = np.asarray(gyro_dps, dtype=float)
    a = np.asarray(accel, dtype=float)
    w = max(int(round(window_s * rate_hz)), 4)
    nwin = len(g) // w
    if nwin < 1:
        return None
    gs = g[: nwin * w].reshape(nwin, w, 3)
    as_ = a[: nwin * w].reshape(nwin, w, 3)
    g_std = gs.std(axis=1).max(axis=1)
    g_mean_rate = np.abs(gs.mean(axis=1) - np.median(gs.mean(axis=1), axis=0)).max(axis=1)
    a_std = as_.std(axis=1).max(axis=1)
    a_norm = np.median(np.linalg.norm(a, axis=1)) if len(a) else 1.0
    # relative to the quietest windows, but never above what a board at rest can show
    # (MPU-6050 §6.1/6.2 noise is ~0.05 deg/s and ~4 mg rms: 1 deg/s and 5 % of |a| are far above)
    gt = gyro_std_dps if gyro_std_dps is not None else min(max(4 * np.percentile(g_std, 5), 0.05), 1.0)
    at = (
        accel_std
        if accel_std is not None
        else min(max(4 * np.percentile(a_std, 5), 0.002 * a_norm), 0.05 * a_norm)
    )
    quiet = (g_std <= gt) & (a_std <= at) & (g_mean_rate <= max(3 * gt, 0.5))
    best, cur_start, best_len = None, None, 0
    for i, q in enumerate(np.append(quiet, False)):
        if q and cur_start is None:
            cur_start = i
        elif not q and cur_start is not None:
            if i - cur_start > best_len:
                best_len, best = i - cur_start, (cur_start, i)
            cur_start = None
    if best is None or best_len * w < min_seconds * rate_hz:
        return None
    return best[0] * w, best[1] * w


def static_calibration(gyro_lsb, accel_lsb, lsb_per_g, down_axis=2, down_sign=-1):
    """Paper §3.1: at rest on a level surface the gyro reads its bias and the
    accelerometer reads gravity plus its offset. Returns gyro bias (LSB), accel offsets
    (LSB, what remains after removing +-1 g on the vertical axis) and the spread.
    In FRD body axes a level rest reads (0, 0, -1 g): down_axis 2, down_sign -1."""
    g = np.asarray(gyro_lsb, dtype=float)
    a = np.asarray(accel_lsb, dtype=float)
    gyro_bias = g.mean(axis=0)
    expect = np.zeros(3)
    expect[down_axis] = down_sign * lsb_per_g
    accel_offset = a.mean(axis=0) - expect
    return {
        "gyro_bias_lsb": gyro_bias.tolist(),
        "accel_offset_lsb": accel_offset.tolist(),
        "gyro_std_lsb": g.std(axis=0).tolist(),
        "accel_std_lsb": a.std(axis=0).tolist(),
        "samples": int(len(g)),
    }


def hard_iron(mag):
    """eq. 10: M_h = (max(M) + min(M)) / 2 per axis."""
    m = np.asarray(mag, dtype=float)
    return (m.max(axis=0) + m.min(axis=0)) / 2


def ellipsoid_fit(mag):
    """Least-squares fit of a general ellipsoid (x - c)^T A (x - c) = 1 to magnetometer
    points. Returns dict with center c (hard iron), the soft-iron matrix W (symmetric,
    W (m - c) lies on a sphere of radius `radius`), the radius and the residual RMS of
    |W (m - c)| relative to the radius. Raises ValueError when the points do not
    determine an ellipsoid (too few, or nearly planar)."""
    m = np.asarray(mag, dtype=float)
    if len(m) < 10:
        raise ValueError("need at least 10 magnetometer samples for an ellipsoid fit")
    x, y, z = m.T
    # a x^2 + b y^2 + c z^2 + 2d xy + 2e xz + 2f yz + 2g x + 2h y + 2i z = 1
    d = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z])
    scale = np.abs(m).max() or 1.0
    ds = d / np.array([scale**2] * 6 + [scale] * 3)
    v, *_ = np.linalg.lstsq(ds, np.ones(len(m)), rcond=None)
    v = v / np.array([scale**2] * 6 + [scale] * 3)
    a_m = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
    b = v[6:9]
    try:
        center = -np.linalg.solve(a_m, b)
    except np.linalg.LinAlgError as exc:
        raise ValueError("magnetometer points do not determine an ellipsoid") from exc
    k = 1 + center @ a_m @ center
    a_n = a_m / k
    evals, evecs = np.linalg.eigh(a_n)
    if np.any(evals <= 0):
        raise ValueError(
            "ellipsoid fit is not positive definite (rotate the board through " "all orientations)"
        )
    radii = 1 / np.sqrt(evals)
    r_mean = float(np.cbrt(np.prod(radii)))
    w = evecs @ np.diag(np.sqrt(evals) * r_mean) @ evecs.T
    corr = (m - center) @ w.T
    norms = np.linalg.norm(corr, axis=1)
    return {
        "center": center,
        "soft_iron": w,
        "radius": r_mean,
        "radii": radii,
        "residual_rel_rms": float(np.sqrt(np.mean((norms / r_mean - 1) ** 2))),
        "axis_ratio": float(radii.max() / radii.min()),
    }


# ---- Allan deviation -----------------------------------------------------------------------
def allan_deviation(x, rate_hz, n_taus=40):
    """Overlapping Allan deviation of a rate signal x (1-D or (n, k)).
    Returns (taus_s, adev) with adev shaped (len(taus),) or (len(taus), k)."""
    x = np.asarray(x, dtype=float)
    one = x.ndim == 1
    if one:
        x = x[:, None]
    n = len(x)
    if n < 8:
        raise ValueError("need at least 8 samples for an Allan deviation")
    t0 = 1.0 / rate_hz
    ms = np.unique(np.logspace(0, np.log10(max((n - 1) // 3, 1)), n_taus).astype(int))
    theta = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)]) * t0
    adev = np.empty((len(ms), x.shape[1]))
    for i, m in enumerate(ms):
        tau = m * t0
        d = theta[2 * m :] - 2 * theta[m:-m] + theta[: -2 * m]
        adev[i] = np.sqrt(np.sum(d * d, axis=0) / (2 * tau * tau * (n - 2 * m + 1)))
    taus = ms * t0
    return taus, adev[:, 0] if one else adev


def allan_noise_params(taus, adev):
    """From one axis' Allan curve: random walk coefficient N (value of the -1/2 slope
    line at tau = 1 s, units of x * sqrt(s)), bias instability B = min(adev) / 0.664,
    and the tau of that minimum (IEEE Std 952 Annex C)."""
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float)
    logt, loga = np.log10(taus), np.log10(adev)
    slope = np.gradient(loga, logt)
    i = int(np.argmin(np.abs(slope + 0.5)[: max(len(taus) // 2, 1)]))
    n_rw = 10 ** (loga[i] + 0.5 * logt[i])
    j = int(np.argmin(adev))
    return {
        "random_walk": float(n_rw),
        "bias_instability": float(adev[j] / 0.664),
        "bias_instability_tau_s": float(taus[j]),
        "slope_at_fit": float(slope[i]),
    }


# ---- spectrum ------------------------------------------------------------------------------
def welch_psd(x, rate_hz, nperseg=None, overlap=0.5):
    """One-sided Welch PSD with a Hann window and mean removal per segment (numpy only).
    x: (n,) or (n, k). Returns (freqs_hz, psd) with psd in units^2/Hz."""
    x = np.asarray(x, dtype=float)
    one = x.ndim == 1
    if one:
        x = x[:, None]
    n = len(x)
    if n < 16:
        raise ValueError("need at least 16 samples for a PSD")
    if nperseg is None:
        nperseg = int(min(n, 2 ** int(np.floor(np.log2(max(n // 4, 16))))))
    nperseg = min(nperseg, n)
    step = max(int(nperseg * (1 - overlap)), 1)
    win = np.hanning(nperseg)
    u = (win * win).sum()
    starts = range(0, n - nperseg + 1, step)
    acc = np.zeros((nperseg // 2 + 1, x.shape[1]))
    k = 0
    for s in starts:
        seg = x[s : s + nperseg]
        seg = (seg - seg.mean(axis=0)) * win[:, None]
        acc += np.abs(np.fft.rfft(seg, axis=0)) ** 2
        k += 1
    psd = acc / (k * u * rate_hz)
    psd[1 : -1 if nperseg % 2 == 0 else None] *= 2
    f = np.fft.rfftfreq(nperseg, 1.0 / rate_hz)
    return f, psd[:, 0] if one else psd


def dominant_frequencies(f, psd, count=3, fmin=None):
    """Local maxima of the PSD, strongest first: [(freq_hz, psd), ...]. Peaks are
    refined by a parabolic fit in log power between neighbouring bins."""
    f = np.asarray(f, dtype=float)
    p = np.asarray(psd, dtype=float)
    lo = 1 if fmin is None else max(int(np.searchsorted(f, fmin)), 1)
    idx = [i for i in range(max(lo, 1), len(p) - 1) if p[i] >= p[i - 1] and p[i] > p[i + 1]]
    idx.sort(key=lambda i: -p[i])
    out = []
    df = f[1] - f[0] if len(f) > 1 else 0
    for i in idx[:count]:
        a, b, c = np.log(np.maximum(p[i - 1 : i + 2], 1e-300))
        den = a - 2 * b + c
        delta = 0.5 * (a - c) / den if den != 0 else 0.0
        out.append((float(f[i] + delta * df), float(p[i])))
    return out


# ---- errors --------------------------------------------------------------------------------
def rmse_deg(est_deg, true_deg, wrap=True):
    """Root-mean-square error per column, angle differences wrapped to +-180 deg."""
    d = np.asarray(est_deg, dtype=float) - np.asarray(true_deg, dtype=float)
    if wrap:
        d = wrap_deg(d)
    ok = np.all(np.isfinite(d), axis=1) if d.ndim == 2 else np.isfinite(d)
    d = d[ok]
    if len(d) == 0:
        return np.full(d.shape[1:] if d.ndim == 2 else (), np.nan)
    return np.sqrt(np.mean(d * d, axis=0))


# ---- the vibration quantity: NED acceleration against the truth ------------------------------
VIB_PEAKS = 3  # dominant frequencies compared per NED axis (as `spectrum`)
VIB_FMIN_HZ = 0.05  # `spectrum`'s default lower limit
VIB_MIN_RMS_MPS2 = 0.01  # an axis whose true acceleration is below this has no vibration to find
VIB_REL_POWER = 0.1  # true peaks weaker than this fraction of the axis' strongest are not required
VIB_TOL_REL = 0.05  # an estimated peak within 5 % (at least 2 PSD bins) finds a true one


def vibration_check(ned_est_mps2, ned_true_mps2, rate_hz, nperseg=None, peaks=VIB_PEAKS, fmin=VIB_FMIN_HZ):
    """The vibration quantity of one orientation method: its NED acceleration (eq. 11 with the
    method's attitude) against the true NED acceleration. Per axis (north, east, down): the rms
    error, the true dominant frequencies (Welch PSD, as `spectrum` finds them, peaks of at least
    VIB_REL_POWER of the strongest on axes with at least VIB_MIN_RMS_MPS2 rms), the estimate's
    dominant frequencies and whether each true one is among them (within VIB_TOL_REL, at least
    two bins) with the estimate's strongest peak one of the true ones. Returns {'rms_error_mps2': [n, e, d], 'axes': [...], 'found': bool (all axes)}."""
    est = np.asarray(ned_est_mps2, dtype=float)
    tru = np.asarray(ned_true_mps2, dtype=float)
    ok = np.all(np.isfinite(est), axis=1) & np.all(np.isfinite(tru), axis=1)
    est, tru = est[ok], tru[ok]
    err = est - tru
    out = {"rms_error_mps2": np.sqrt(np.mean(err * err, axis=0)).tolist(), "axes": [], "found": True}
    if len(est) < 16:
        out["found"] = None
        return out
    for i, axis in enumerate(("north", "east", "down")):
        f, p_t = welch_psd(tru[:, i], rate_hz, nperseg=nperseg)
        _, p_e = welch_psd(est[:, i], rate_hz, nperseg=nperseg)
        true_rms = float(np.std(tru[:, i]))
        tp = dominant_frequencies(f, p_t, peaks, fmin)
        if true_rms < VIB_MIN_RMS_MPS2 or not tp:
            out["axes"].append(
                {"axis": axis, "true_rms_mps2": true_rms, "true_hz": [], "est_hz": [], "found": None}
            )
            continue
        tp = [(fr, pw) for fr, pw in tp if pw >= VIB_REL_POWER * tp[0][1]]
        ep = dominant_frequencies(f, p_e, peaks, fmin)
        df = f[1] - f[0]

        def near(x, y, df=df):
            return abs(x - y) <= max(VIB_TOL_REL * y, 2 * df)

        hit = [any(near(fe, ft) for fe, _ in ep) for ft, _ in tp]
        # and no spurious peak dominates: the estimate's strongest is one of the true ones
        found = bool(all(hit) and ep and any(near(ep[0][0], ft) for ft, _ in tp))
        out["axes"].append(
            {
                "axis": axis,
                "true_rms_mps2": true_rms,
                "true_hz": [fr for fr, _ in tp],
                "est_hz": [fr for fr, _ in ep],
                "found": found,
            }
        )
        out["found"] = bool(out["found"] and found)
    return out
