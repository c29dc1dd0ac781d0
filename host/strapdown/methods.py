"""The paper's orientation methods (COBEM2021-1513 §2-§3) in float numpy, plus wrappers
for independent open-source filters when installed (VQF, Madgwick/Mahony from `ahrs`,
xio Fusion from `imufusion`).

Frames (same as docs/filters.md and strapdown.sim's truth): body frame x forward,
y right, z down (FRD); earth frame NED; Euler angles ZYX (heading psi, pitch theta,
roll phi) in degrees; quaternions w, x, y, z rotating body vectors into NED.
Inputs are calibrated physical values: `accel` is the specific force measured by the
accelerometer in body axes (any unit; at rest level it is (0, 0, -g)), `gyro_dps`
body rates in deg/s, `mag` the magnetic field in body axes (any unit).

These are the host's float recomputation used by `analyze`; the onboard fixed-point
filters and their double references live in the core and are reached through
strapdown.core (never re-typed here).
"""

from __future__ import annotations

import numpy as np

from . import quat as _q

D2R = np.pi / 180.0
R2D = 180.0 / np.pi
G_MPS2 = 9.80665


def wrap_deg(a):
    """Wrap angles to [-180, 180)."""
    return (np.asarray(a, dtype=float) + 180.0) % 360.0 - 180.0


def moving_mean(x, taps: int):
    """Causal moving mean over `taps` samples along axis 0 (paper §3.1: 10 taps at 250 Hz).
    The first taps-1 outputs average the samples available so far."""
    x = np.asarray(x, dtype=float)
    if taps <= 1 or len(x) == 0:
        return x.copy()
    c = np.cumsum(x, axis=0)
    out = np.empty_like(c)
    out[:taps] = c[:taps] / np.arange(1, taps + 1).reshape((-1,) + (1,) * (x.ndim - 1))
    out[taps:] = (c[taps:] - c[:-taps]) / taps
    return out


# ---- accelerometer / magnetometer angles (eqs. 4-9) -------------------------------------
def accel_angles_deg(accel):
    """Roll and pitch from the specific force (eqs. 4-5 / the measurement terms of
    eqs. 19-20): pitch = atan2(f_x, sqrt(f_y^2 + f_z^2)), roll = atan2(-f_y, -f_z).
    The roll form uses -f_z instead of the paper's sqrt(f_x^2 + f_z^2): it is the exact
    ZYX roll and keeps the full +-180 deg range. Returns (n, 2): roll, pitch."""
    f = np.atleast_2d(np.asarray(accel, dtype=float))
    pitch = np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    roll = np.arctan2(-f[:, 1], -f[:, 2])
    return np.stack([roll, pitch], axis=1) * R2D


def mag_heading_deg(mag, roll_deg, pitch_deg, declination_deg=0.0):
    """Tilt-compensated heading (eqs. 7-9) plus declination (psi_nb = psi_m + alpha_m)."""
    m = np.atleast_2d(np.asarray(mag, dtype=float))
    phi = np.asarray(roll_deg, dtype=float) * D2R
    th = np.asarray(pitch_deg, dtype=float) * D2R
    xh = (
        m[:, 0] * np.cos(th) + m[:, 1] * np.sin(phi) * np.sin(th) + m[:, 2] * np.cos(phi) * np.sin(th)
    )  # eq. 7
    yh = -m[:, 1] * np.cos(phi) + m[:, 2] * np.sin(phi)  # eq. 8
    return wrap_deg(np.arctan2(yh, xh) * R2D + declination_deg)  # eq. 9


def accel_mag_euler_deg(accel, mag, declination_deg=0.0):
    """Sensors-only Euler angles (n, 3): roll, pitch from the accelerometer, heading from
    the magnetometer (the paper's 'sensors only' curve, Figs. 6 and 10)."""
    rp = accel_angles_deg(accel)
    hd = mag_heading_deg(mag, rp[:, 0], rp[:, 1], declination_deg)
    return np.column_stack([rp, hd])


# ---- gyro integration (eq. 2) --------------------------------------------------------------
def gyro_integration_deg(gyro_dps, dt_s, init_deg):
    """Dead reckoning phi_k = phi_{k-1} + omega dt per axis (eq. 2), started at the
    accel/mag initial angles (§3.1.1). Body rates are taken as Euler rates, as in the paper."""
    g = np.asarray(gyro_dps, dtype=float)
    out = np.asarray(init_deg, dtype=float)[None, :] + np.cumsum(g, axis=0) * dt_s
    out[:, 2] = wrap_deg(out[:, 2])
    return out


# ---- quaternions (eqs. 13-18) ----------------------------------------------------------------
def quat_mul(p, q):
    """Hamilton product of (..., 4) arrays, w x y z (strapdown.quat)."""
    return _q.qmul(p, q)


def quat_conj(q):
    return _q.qconj(q)


def quat_from_axis_angle(axis, angle_rad):
    """eq. 14: q = cos(a/2) + v sin(a/2)."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle_rad, dtype=float)
    return np.concatenate([np.cos(angle / 2)[..., None], axis * np.sin(angle / 2)[..., None]], axis=-1)


def euler_to_quat(euler_deg):
    """ZYX Euler (roll, pitch, heading) in deg -> body-to-NED quaternion (n, 4)."""
    e = np.atleast_2d(np.asarray(euler_deg, dtype=float)) * D2R / 2
    cr, sr = np.cos(e[:, 0]), np.sin(e[:, 0])
    cp, sp = np.cos(e[:, 1]), np.sin(e[:, 1])
    cy, sy = np.cos(e[:, 2]), np.sin(e[:, 2])
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=1,
    )


def quat_to_euler_deg(q):
    """Body-to-NED quaternion (n, 4) -> ZYX Euler (roll, pitch, heading) in deg."""
    return _q.quat_to_euler_deg(np.atleast_2d(q))


def quat_to_rotmat(q):
    """(n, 4) -> (n, 3, 3) body-to-NED rotation matrices (eq. 12)."""
    return _q.quat_to_dcm(np.atleast_2d(q))


def rotmat_to_quat(r):
    """(n, 3, 3) rotation matrices -> (n, 4) quaternions (w >= 0)."""
    r = np.asarray(r, dtype=float)
    n = r.shape[0]
    q = np.empty((n, 4))
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    # Shepperd's method, choosing the largest of the four candidates per sample.
    cand = np.stack([tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    for i in range(4):
        s = k == i
        if not np.any(s):
            continue
        m = r[s]
        if i == 0:
            t = np.sqrt(1 + tr[s]) * 2
            q[s] = np.stack(
                [
                    t / 4,
                    (m[:, 2, 1] - m[:, 1, 2]) / t,
                    (m[:, 0, 2] - m[:, 2, 0]) / t,
                    (m[:, 1, 0] - m[:, 0, 1]) / t,
                ],
                1,
            )
        elif i == 1:
            t = np.sqrt(1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2]) * 2
            q[s] = np.stack(
                [
                    (m[:, 2, 1] - m[:, 1, 2]) / t,
                    t / 4,
                    (m[:, 0, 1] + m[:, 1, 0]) / t,
                    (m[:, 0, 2] + m[:, 2, 0]) / t,
                ],
                1,
            )
        elif i == 2:
            t = np.sqrt(1 + m[:, 1, 1] - m[:, 0, 0] - m[:, 2, 2]) * 2
            q[s] = np.stack(
                [
                    (m[:, 0, 2] - m[:, 2, 0]) / t,
                    (m[:, 0, 1] + m[:, 1, 0]) / t,
                    t / 4,
                    (m[:, 1, 2] + m[:, 2, 1]) / t,
                ],
                1,
            )
        else:
            t = np.sqrt(1 + m[:, 2, 2] - m[:, 0, 0] - m[:, 1, 1]) * 2
            q[s] = np.stack(
                [
                    (m[:, 1, 0] - m[:, 0, 1]) / t,
                    (m[:, 0, 2] + m[:, 2, 0]) / t,
                    (m[:, 1, 2] + m[:, 2, 1]) / t,
                    t / 4,
                ],
                1,
            )
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q


def quat_integration(gyro_dps, dt_s, q0):
    """Rate-only quaternion integration (eqs. 13-18): q(t+dt) = q(t) q(dt), where q(dt)
    is the rotation by |w| dt about w/|w| (eq. 17). Returns (n, 4) body-to-NED.
    Sequential product, computed in a python-free loop over chunks is not possible, so
    this loops in numpy over samples (fine for logs of up to a few 10^5 samples)."""
    w = np.asarray(gyro_dps, dtype=float) * D2R
    n = len(w)
    ang = np.linalg.norm(w, axis=1) * dt_s
    axis = np.divide(
        w,
        np.linalg.norm(w, axis=1, keepdims=True),
        out=np.zeros_like(w),
        where=np.linalg.norm(w, axis=1, keepdims=True) > 0,
    )
    dq = quat_from_axis_angle(axis, ang)
    out = np.empty((n, 4))
    q = np.asarray(q0, dtype=float).reshape(4)
    q = q / np.linalg.norm(q)
    # plain loop over samples with scalar math (about 1 us per sample)
    qw, qx, qy, qz = q
    for i in range(n):
        dw, dx, dy, dz = dq[i]
        qw, qx, qy, qz = (
            qw * dw - qx * dx - qy * dy - qz * dz,
            qw * dx + qx * dw + qy * dz - qz * dy,
            qw * dy - qx * dz + qy * dw + qz * dx,
            qw * dz + qx * dy - qy * dx + qz * dw,
        )
        out[i] = (qw, qx, qy, qz)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def quat_angle_deg(q_est, q_true):
    """Total orientation error: rotation angle between the two attitudes, degrees."""
    return _q.quat_angle_deg(q_est, q_true)


def euler_rates_dps(gyro_dps, euler_deg):
    """ZYX Euler angle rates from body rates (the exact kinematics that eq. 2 approximates
    by phi' = p, theta' = q, psi' = r): phi' = p + (q sin phi + r cos phi) tan theta,
    theta' = q cos phi - r sin phi, psi' = (q sin phi + r cos phi) / cos theta."""
    p, q, r = gyro_dps
    phi = euler_deg[0] * D2R
    th = euler_deg[1] * D2R
    sf, cf = np.sin(phi), np.cos(phi)
    ct = max(np.cos(th), 1e-3)
    a = q * sf + r * cf
    return np.array([p + a * np.sin(th) / ct, q * cf - r * sf, a / ct])


# ---- complementary filter (eqs. 19-21) -------------------------------------------------------
def complementary(gyro_dps, meas_deg, dt_s, alpha=0.95, init_deg=None, kinematic=False):
    """theta_k = alpha (theta_{k-1} + omega dt) + (1 - alpha) theta_meas per axis
    (eqs. 19-21); `meas_deg` (n, 3) are the accel/mag angles. The heading difference is
    wrapped so the blend works across +-180 deg. `kinematic`: predict with the exact Euler
    rates (euler_rates_dps) instead of eq. 2's body rates (an extension, not the paper)."""
    g = np.asarray(gyro_dps, dtype=float)
    z = np.asarray(meas_deg, dtype=float)
    n = len(g)
    out = np.empty((n, 3))
    x = (z[0] if init_deg is None else np.asarray(init_deg, dtype=float)).copy()
    a = float(alpha)
    for i in range(n):
        pred = x + (euler_rates_dps(g[i], x) if kinematic else g[i]) * dt_s
        d = z[i] - pred
        d[2] = (d[2] + 180.0) % 360.0 - 180.0
        x = pred + (1 - a) * d
        x[2] = (x[2] + 180.0) % 360.0 - 180.0
        out[i] = x
    return out


# ---- Kalman filter (eqs. 22-33) --------------------------------------------------------------
def kalman(
    gyro_dps,
    meas_deg,
    dt_s,
    r_deg2=0.03,
    q_angle_per_s=0.001,
    q_bias_per_s=0.003,
    init_deg=None,
    kinematic=False,
):
    """Per-axis two-state Kalman filter x = [angle, gyro bias] (eq. 24) with
    F = [[1, -dt], [0, 1]] (eq. 25), B = [dt, 0] (eq. 26), H = [1, 0] (eq. 27),
    Q = diag(q_angle, q_bias) * dt (the paper's 0.001 dt), R (the paper's 0.03).
    Prediction eqs. 28-29, update eqs. 30-33. Heading innovation wrapped at +-180 deg."""
    g = np.asarray(gyro_dps, dtype=float)
    z = np.asarray(meas_deg, dtype=float)
    n = len(g)
    ang = (z[0] if init_deg is None else np.asarray(init_deg, dtype=float)).astype(float).copy()
    bias = np.zeros(3)
    p00, p01, p10, p11 = (np.zeros(3) for _ in range(4))
    qa = q_angle_per_s * dt_s
    qb = q_bias_per_s * dt_s
    out = np.empty((n, 3))
    for i in range(n):
        w = g[i] - bias
        ang = ang + (euler_rates_dps(w, ang) if kinematic else w) * dt_s  # eq. 28
        p00 = p00 + dt_s * (dt_s * p11 - p01 - p10) + qa  # eq. 29
        p01 = p01 - dt_s * p11
        p10 = p10 - dt_s * p11
        p11 = p11 + qb
        y = z[i] - ang  # eq. 31
        y[2] = (y[2] + 180.0) % 360.0 - 180.0
        s = p00 + r_deg2
        k0 = p00 / s  # eq. 33
        k1 = p10 / s
        ang = ang + k0 * y  # eq. 30
        bias = bias + k1 * y
        p00n = p00 - k0 * p00  # eq. 32
        p01n = p01 - k0 * p01
        p10 = p10 - k1 * p00
        p11 = p11 - k1 * p01
        p00, p01 = p00n, p01n
        ang[2] = (ang[2] + 180.0) % 360.0 - 180.0
        out[i] = ang
    return out


# ---- rotation to NED (eqs. 11-12) --------------------------------------------------------------
def euler_to_rotmat(euler_deg):
    """eq. 12: body-to-NED rotation matrix from ZYX Euler angles (n, 3) in deg."""
    e = np.atleast_2d(np.asarray(euler_deg, dtype=float)) * D2R
    cf, sf = np.cos(e[:, 0]), np.sin(e[:, 0])
    ct, st = np.cos(e[:, 1]), np.sin(e[:, 1])
    cp, sp = np.cos(e[:, 2]), np.sin(e[:, 2])
    return np.stack(
        [
            np.stack([ct * cp, -cf * sp + sf * st * cp, sf * sp + cf * st * cp], -1),
            np.stack([ct * sp, cf * cp + sf * st * sp, -sf * cp + cf * st * sp], -1),
            np.stack([-st, sf * ct, cf * ct], -1),
        ],
        axis=1,
    )


def accel_to_ned(accel_mps2, euler_deg=None, quat=None):
    """eq. 11: a^e = R a^b - G with a^b the specific force and G = (0, 0, -g) in NED
    (gravity removed: zero when the body only rotates). Pass Euler angles or quaternions."""
    r = quat_to_rotmat(quat) if quat is not None else euler_to_rotmat(euler_deg)
    a = np.einsum("nij,nj->ni", r, np.asarray(accel_mps2, dtype=float))
    a[:, 2] += G_MPS2
    return a


# ---- the whole §4 comparison --------------------------------------------------------------------
PAPER = dict(alpha=0.95, r_deg2=0.03, q_angle_per_s=0.001, q_bias_per_s=0.003, movmean_taps=10)


def paper_methods(
    accel_mps2,
    gyro_dps,
    mag,
    dt_s,
    declination_deg=0.0,
    alpha=0.95,
    r_deg2=0.03,
    q_angle_per_s=0.001,
    q_bias_per_s=0.003,
    movmean_taps=10,
    only=None,
    kinematic=False,
):
    """Runs the paper's methods over calibrated data; returns {name: euler_deg (n, 3)} and
    'quat_integration' also as quaternion under 'quat_integration_q'. The moving mean
    (§3.1) is applied to all sensor data before the filters, like the firmware.
    `only`: optional set of method names to compute. `kinematic`: the CF predicts with the
    exact Euler kinematics (euler_rates_dps) instead of eq. 2 (docs/tuning.md)."""
    want = lambda k: only is None or k in only
    acc = moving_mean(accel_mps2, movmean_taps)
    gyr = moving_mean(gyro_dps, movmean_taps)
    mg = moving_mean(mag, movmean_taps)
    meas = accel_mag_euler_deg(acc, mg, declination_deg)
    out = {}
    if want("accel_mag"):
        out["accel_mag"] = accel_mag_euler_deg(accel_mps2, mag, declination_deg)
    if want("gyro_integration"):
        out["gyro_integration"] = gyro_integration_deg(gyr, dt_s, meas[0])
    if want("quat_integration"):
        q = quat_integration(gyr, dt_s, euler_to_quat(meas[:1])[0])
        out["quat_integration"] = quat_to_euler_deg(q)
        out["quat_integration_q"] = q
    if want("cf"):
        out["cf"] = complementary(gyr, meas, dt_s, alpha, kinematic=kinematic)
    if want("kf"):
        out["kf"] = kalman(gyr, meas, dt_s, r_deg2, q_angle_per_s, q_bias_per_s)
    return out


# ---- optional independent filters --------------------------------------------------------------
def _align_world_to_ned(q_lib, accel, mag, declination_deg=0.0):
    """The libraries use their own earth frames (ENU, NWU, NED...). Find the constant
    rotation from the library's earth frame to NED from the data itself: the mean of the
    specific force rotated into the library's earth frame points up, the horizontal part
    of the mean rotated field points to magnetic north. Returns body-to-NED quaternions."""
    r = quat_to_rotmat(q_lib)
    f_w = np.einsum("nij,nj->i", r, np.asarray(accel, dtype=float))
    m_w = np.einsum("nij,nj->i", r, np.asarray(mag, dtype=float))
    down = -f_w / np.linalg.norm(f_w)
    north = m_w - down * np.dot(m_w, down)
    if np.linalg.norm(north) < 1e-12:
        north = np.cross(down, [0.0, 0.0, 1.0]) if abs(down[2]) < 0.9 else np.array([1.0, 0, 0])
    north /= np.linalg.norm(north)
    east = np.cross(down, north)
    t = np.stack([north, east, down])  # rows: NED axes in the library frame
    dec = declination_deg * D2R
    rz = np.array([[np.cos(dec), -np.sin(dec), 0], [np.sin(dec), np.cos(dec), 0], [0, 0, 1]])
    r_ned = np.einsum("ij,jk,nkl->nil", rz, t, r)
    return rotmat_to_quat(r_ned)


def external_methods(accel_mps2, gyro_dps, mag, dt_s, declination_deg=0.0):
    """VQF, Madgwick, Mahony and xio Fusion when their packages are installed.
    Returns ({name: quat (n, 4) body-to-NED}, {name: reason skipped})."""
    acc = np.ascontiguousarray(accel_mps2, dtype=float)
    gyr = np.ascontiguousarray(np.asarray(gyro_dps, dtype=float) * D2R)
    mg = np.ascontiguousarray(mag, dtype=float)
    res, skipped = {}, {}
    try:
        import vqf

        r = vqf.offlineVQF(gyr, acc, mg, float(dt_s))
        res["vqf"] = _align_world_to_ned(r["quat9D"], acc, mg, declination_deg)
    except ImportError:
        skipped["vqf"] = "package vqf not installed"
    except Exception as exc:  # noqa: BLE001 - an external filter failing must not stop analyze
        skipped["vqf"] = f"failed: {exc}"
    try:
        import ahrs

        # ahrs' Madgwick MARG model takes the accelerometer as the gravity direction
        # (down, -f), its Mahony as the specific force (+f); checked in tests/host/test_methods.py
        for name, cls, sgn in (
            ("madgwick", ahrs.filters.Madgwick, -1.0),
            ("mahony", ahrs.filters.Mahony, 1.0),
        ):
            try:
                f = cls(gyr=gyr, acc=sgn * acc, mag=mg, frequency=1.0 / dt_s)
                res[name] = _align_world_to_ned(f.Q, acc, mg, declination_deg)
            except Exception as exc:  # noqa: BLE001
                skipped[name] = f"failed: {exc}"
    except ImportError:
        skipped["madgwick"] = skipped["mahony"] = "package ahrs not installed"
    try:
        import imufusion

        a = imufusion.Ahrs()
        s = imufusion.AhrsSettings()
        s.convention = imufusion.CONVENTION_NED
        s.gain = 0.5
        s.gyroscope_range = 2000.0
        s.acceleration_rejection = 10.0
        s.magnetic_rejection = 10.0
        s.rejection_timeout = int(5 / dt_s)
        s.sample_rate = 1.0 / dt_s
        a.set_settings(s)
        g_dps = np.asarray(gyro_dps, dtype=float)
        acc_g = acc / G_MPS2
        q = np.empty((len(acc), 4))
        for i in range(len(acc)):
            a.update(g_dps[i], acc_g[i], mg[i])
            q[i] = a.get_quaternion()
        res["fusion"] = _align_world_to_ned(q, acc, mg, declination_deg)
    except ImportError:
        skipped["fusion"] = "package imufusion not installed"
    except Exception as exc:  # noqa: BLE001
        skipped["fusion"] = f"failed: {exc}"
    return res, skipped
