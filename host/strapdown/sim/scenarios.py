"""Built-in motion scenarios and `make_scenario` (docs/scenarios.md).

A Scenario holds the 1 kHz ground truth (body frame, NED world) and the rig rows (chip
frames, sensor errors applied). Everything is a pure function of (name, seconds, seed,
options): the same call gives the same bytes.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np

from . import rigfile, truth
from .sensors import MOUNTS, Environment, SensorErrors, _rng_streams, apply_errors, realize
from .trajectory import (
    Delayed,
    Sines,
    SmoothStep,
    Sum,
    Trajectory,
    Translation,
    WindowedTranslation,
    euler_to_quat,
    qnormalize,
    qrot,
    qrot_inv,
    quat_to_euler_deg,
)

GENERATOR_VERSION = 1
MAX_SEQUENCE_DPS = 200.0  # time-compressed sequences stay inside the +-250 deg/s range
ROW_RATE_HZ = 1000
X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
D2R = np.pi / 180.0


@dataclass
class Scenario:
    name: str
    seed: int
    row_rate_hz: int
    t_s: np.ndarray  # (n,) scenario time of each row / truth sample
    quat_wxyz: np.ndarray  # (n, 4) body->NED
    euler_deg: np.ndarray  # (n, 3) roll, pitch, heading (ZYX)
    rate_dps: np.ndarray  # (n, 3) body angular rate
    accel_ned_mps2: np.ndarray  # (n, 3) acceleration of the board in NED (incl. taps)
    specific_force_g: np.ndarray  # (n, 3) body, f = C^T (a - g) / g0
    mag_gauss: np.ndarray  # (n, 3) body, true Earth field
    mag_disturbance_gauss: np.ndarray  # (n, 3) body, added disturbance (0 unless asked)
    temp_c: np.ndarray  # (n,) true air/board temperature
    pressure_pa: np.ndarray  # (n,) true static pressure
    altitude_m: np.ndarray  # (n,) altitude (site + heave)
    rows: np.ndarray  # (n, 11) float32 rig rows (chip frames, errors applied)
    meta: dict = field(default_factory=dict)

    @property
    def seconds(self) -> float:
        return len(self.t_s) / self.row_rate_hz

    def truth_arrays(self) -> Dict[str, np.ndarray]:
        return {
            "t_s": self.t_s,
            "quat_wxyz": self.quat_wxyz,
            "euler_deg": self.euler_deg,
            "rate_dps": self.rate_dps,
            "accel_ned_mps2": self.accel_ned_mps2,
            "specific_force_g": self.specific_force_g,
            "mag_gauss": self.mag_gauss,
            "mag_disturbance_gauss": self.mag_disturbance_gauss,
            "temp_c": self.temp_c,
            "pressure_pa": self.pressure_pa,
            "altitude_m": self.altitude_m,
        }

    def sensor_rows(self) -> Dict[str, np.ndarray]:
        """The rig rows split into named columns (chip frames)."""
        r = self.rows.astype(float)
        return {
            "gyro_dps": r[:, 0:3],
            "accel_g": r[:, 3:6],
            "mag_gauss": r[:, 6:9],
            "temp_c": r[:, 9],
            "pressure_pa": r[:, 10],
        }

    def imu_samples(
        self,
        rate_hz: float = 250.0,
        mag_rate_hz: float = 75.0,
        t0_s: float = 0.0,
        gyro_lsb_per_dps: float = 131.0,
        accel_lsb_per_g: float = 16384.0,
        mag_lsb_per_gauss: float = 1090.0,
        body: bool = True,
    ) -> Dict[str, np.ndarray]:
        """Host-side approximation of what the firmware would log (for filter development
        without the rig; the rig is the reference): rows sampled at rate_hz from t0_s
        (linear interpolation, as the rig's parts do), rounded to LSB and saturated at
        int16 (MPU-6050) / 12 bit with -4096 on overflow (HMC5883L), magnetometer held
        between its own samples at mag_rate_hz, axes mapped chip -> body when `body`."""
        t = t0_s + np.arange(int(np.floor((self.seconds - t0_s) * rate_hz))) / rate_hz
        r = self.rows.astype(float)
        tt = self.t_s

        def at(cols, times):
            return np.stack([np.interp(times, tt, r[:, c]) for c in cols], axis=-1)

        mpu_m = np.asarray(self.meta.get("mount_body_to_chip", np.eye(3)))
        mag_m = np.asarray(self.meta.get("mount_body_to_mag_chip", mpu_m))
        gyro = np.clip(np.round(at((0, 1, 2), t) * gyro_lsb_per_dps), -32768, 32767)
        accel = np.clip(np.round(at((3, 4, 5), t) * accel_lsb_per_g), -32768, 32767)
        n_mag = int(np.floor((t[-1] - t0_s) * mag_rate_hz)) + 1 if len(t) else 0
        tm = t0_s + np.arange(n_mag) / mag_rate_hz
        mag = np.round(at((6, 7, 8), tm) * mag_lsb_per_gauss)
        mag = np.where((mag < -2048) | (mag > 2047), -4096, mag)
        k = np.clip(np.searchsorted(tm, t, side="right") - 1, 0, max(0, n_mag - 1))
        fresh = np.zeros(len(t), bool)
        if len(t):
            fresh[np.r_[0, np.flatnonzero(np.diff(k)) + 1]] = True
        mag_held = mag[k] if n_mag else np.zeros((len(t), 3))
        if body:
            gyro, accel = gyro @ mpu_m, accel @ mpu_m  # chip = M body  ->  body = M^T chip
            ovf = np.any(mag_held == -4096, axis=1)
            mag_held = np.where(ovf[:, None], -4096, mag_held @ mag_m)
        return {
            "t_s": t,
            "gyro_lsb": gyro.astype(np.int16),
            "accel_lsb": accel.astype(np.int16),
            "mag_lsb": mag_held.astype(np.int16),
            "mag_fresh": fresh,
            "gyro_dps": gyro / gyro_lsb_per_dps,
            "accel_g": accel / accel_lsb_per_g,
            "mag_gauss": mag_held / mag_lsb_per_gauss,
        }

    def write_rigin(self, path) -> str:
        return rigfile.write_rigin(path, self.rows, self.row_rate_hz)

    def write_truth(self, path) -> str:
        return truth.write_truth(path, self)

    def write(self, out_dir) -> tuple:
        """DIR/scenario.rigin and DIR/truth.npz."""
        os.makedirs(out_dir, exist_ok=True)
        return (
            self.write_rigin(os.path.join(out_dir, "scenario.rigin")),
            self.write_truth(os.path.join(out_dir, "truth.npz")),
        )


# ---------------------------------------------------------------------------
# built-in definitions: each returns a dict with trajectory, disturbances, taps


@dataclass
class _Spec:
    name: str
    default_seconds: float
    description: str
    build: Callable
    timed_sequence: bool = False  # --seconds rescales the sequence (else: just the length)
    peak_dps: float = 0.0  # peak body rate of a sequence at its default length


def _random_sines(rng, n, f_lo, f_hi):
    return (rng.uniform(0.5, 1.0, n), rng.uniform(f_lo, f_hi, n), rng.uniform(0, 2 * np.pi, n))


def _random_quat(rng):
    q = rng.normal(size=4)
    return qnormalize(q)


def _smooth_random(rng, seconds, f_lo, f_hi, amp_deg, peak_dps, q0=None):
    """Random smooth rotation: q0 * Rz(psi) * Ry(theta) * Rx(phi), each a faded sum of four
    sinusoids; amplitudes then scaled so the peak body rate is `peak_dps`."""
    chain_parts = []
    for axis, amp in ((Z, amp_deg[2]), (Y, amp_deg[1]), (X, amp_deg[0])):
        a, f, p = _random_sines(rng, 4, f_lo, f_hi)
        a = a / f  # equal rate share per component: big slow swings
        a = a / a.sum() * amp * D2R
        chain_parts.append((axis, a, f, p))
    fade = min(2.0, seconds / 6)
    q0 = _random_quat(rng) if q0 is None else q0

    def make(scale):
        chain = []
        for axis, a, f, p in chain_parts:
            chain.append((axis, Sines(list(a * scale), list(f), list(p), fade_s=fade, t_end=seconds)))
        return Trajectory(q0=q0, chain=chain)

    traj = make(1.0)
    t = np.arange(0, seconds, 0.005)
    for _ in range(4):  # rates are ~linear in the amplitudes
        _, w, *_ = traj.evaluate(t)
        peak = np.degrees(np.abs(w).max()) if len(t) else 0.0
        if peak <= 0:
            break
        s = peak_dps / peak
        if abs(s - 1) < 0.02:
            break
        chain_parts = [(ax, a * s, f, p) for ax, a, f, p in chain_parts]
        traj = make(1.0)
    return traj


def _b_static(seconds, k, rng, opts):
    q0 = euler_to_quat(
        opts.get("roll_deg", 0.0) * D2R, opts.get("pitch_deg", 0.0) * D2R, opts.get("heading_deg", 0.0) * D2R
    )
    return {"trajectory": Trajectory(q0=q0)}


def _b_magcal(seconds, k, rng, opts):
    q0 = euler_to_quat(0.0, 0.0, opts.get("heading_deg", 0.0) * D2R)
    chain = [
        (Z, SmoothStep(2 * k, 10 * k, 2 * np.pi)),
        (X, SmoothStep(14 * k, 10 * k, 2 * np.pi)),
        (Y, SmoothStep(26 * k, 10 * k, 2 * np.pi)),
    ]
    return {"trajectory": Trajectory(q0=q0, chain=chain)}


def _b_paper(seconds, k, rng, opts):
    q0 = euler_to_quat(0.0, 0.0, opts.get("heading_deg", 20.0) * D2R)
    chain = []
    t = 4.0
    for axis, amp in ((X, 45.0), (Y, 45.0), (Z, 90.0)):
        a = amp * D2R
        steps = [
            SmoothStep(t * k, 2.5 * k, a),
            SmoothStep((t + 3.5) * k, 4 * k, -2 * a),
            SmoothStep((t + 8.5) * k, 2.5 * k, a),
        ]
        chain.append((axis, Sum(steps)))
        t += 12.0
    return {"trajectory": Trajectory(q0=q0, chain=chain)}


def _b_riser(seconds, k, rng, opts):
    q0 = euler_to_quat(0.0, 0.0, rng.uniform(0, 2 * np.pi))
    jit = lambda f: f * rng.uniform(0.9, 1.1)
    ph = lambda: rng.uniform(0, 2 * np.pi)
    chain = [
        (Z, Sines([1.5 * D2R, 0.4 * D2R], [jit(0.5), jit(1.7)], [ph(), ph()])),
        (Y, Sines([2.0 * D2R, 0.5 * D2R], [jit(1.3), jit(2.0)], [ph(), ph()])),
        (X, Sines([3.0 * D2R, 0.6 * D2R], [jit(0.8), jit(1.9)], [ph(), ph()])),
    ]
    heave = float(opts.get("heave_m", 0.3))
    f_heave = float(opts["heave_hz"]) if "heave_hz" in opts else jit(0.5)
    trans = Translation(
        [
            (2, heave, f_heave, ph()),
            (2, heave / 12, jit(1.5), ph()),
            (1, 0.08, jit(0.8), ph()),
            (0, 0.03, jit(1.6), ph()),
        ]
    )
    return {"trajectory": Trajectory(q0=q0, chain=chain, translation=trans)}


def _b_random(seconds, k, rng, opts):
    return {
        "trajectory": _smooth_random(
            rng, seconds, 0.05, 0.5, (60, 40, 150), float(opts.get("peak_dps", 120.0))
        )
    }


def _b_slow(seconds, k, rng, opts):
    return {
        "trajectory": _smooth_random(
            rng, seconds, 0.01, 0.06, (40, 30, 120), float(opts.get("peak_dps", 15.0))
        )
    }


def _b_fast(seconds, k, rng, opts):
    return {
        "trajectory": _smooth_random(
            rng, seconds, 0.3, 1.5, (70, 50, 180), float(opts.get("peak_dps", 200.0))
        )
    }


def _default_disturbances(rng, seconds):
    out = []
    for frac, dur in ((0.25, 5.0), (0.6, 8.0)):
        d = rng.normal(size=3)
        d = d / np.linalg.norm(d) * rng.uniform(0.15, 0.4)
        out.append(
            {"t_s": frac * seconds, "duration_s": min(dur, seconds / 5), "field_ned_gauss": d.tolist()}
        )
    return out


def _b_magdist(seconds, k, rng, opts):
    traj = _smooth_random(rng, seconds, 0.03, 0.15, (30, 20, 120), float(opts.get("peak_dps", 30.0)))
    return {"trajectory": traj, "disturbances": _default_disturbances(rng, seconds)}


def _default_taps(rng, seconds, n=None):
    n = int(max(1, seconds // 2)) if n is None else int(n)
    times = np.sort(rng.uniform(1.0, max(1.5, seconds - 1.0), n))
    out = []
    for t in times:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out.append(
            {
                "t_s": float(t),
                "duration_s": 0.008,
                "peak_g": float(rng.uniform(3.0, 8.0)),
                "axis_body": axis.tolist(),
            }
        )
    return out


def _b_taps(seconds, k, rng, opts):
    traj = _smooth_random(rng, seconds, 0.03, 0.2, (20, 15, 60), float(opts.get("peak_dps", 20.0)))
    return {"trajectory": traj, "taps": _default_taps(rng, seconds)}


# ---------------------------------------------------------------------------
# harder scenarios, modelled on recorded motion (docs/scenarios.md "Harder scenarios")

REST_BEFORE_S, REST_AFTER_S = 8.0, 8.0  # rest around the motion: bias and rest re-acquisition


def _windowed_rotation(rng, t0, t1, f_lo, f_hi, amp_deg, peak_dps):
    """_smooth_random over [t0, t1] only (rest outside)."""
    traj = _smooth_random(rng, t1 - t0, f_lo, f_hi, amp_deg, peak_dps)
    return Trajectory(q0=traj.q0, chain=[(ax, Delayed(p, t0)) for ax, p in traj.chain])


def _scaled_translation(rng, t0, t1, f_lo, f_hi, peak_g, n_terms=2, edge_s=1.0):
    """Random 3-axis sinusoidal translation on [t0, t1] whose peak |acceleration| is peak_g."""
    terms = []
    for axis in range(3):
        for _ in range(n_terms):
            f = rng.uniform(f_lo, f_hi)
            terms.append((axis, rng.uniform(0.5, 1.0) / (2 * np.pi * f) ** 2, f, rng.uniform(0, 2 * np.pi)))
    tr = WindowedTranslation(terms, t_start=t0, t_end=t1, edge_s=edge_s)
    t = np.arange(t0, t1, 0.002)
    peak = np.linalg.norm(tr(t)[2], axis=1).max()
    s = peak_g * 9.80665 / peak if peak > 0 else 0.0
    return WindowedTranslation(
        [(a, amp * s, f, p) for a, amp, f, p in terms], t_start=t0, t_end=t1, edge_s=edge_s
    )


def _b_translation(seconds, k, rng, opts):
    t0, t1 = REST_BEFORE_S, max(REST_BEFORE_S + 4.0, seconds - REST_AFTER_S)
    traj = _windowed_rotation(rng, t0, t1, 0.05, 0.3, (30, 20, 60), float(opts.get("peak_dps", 40.0)))
    traj.translation = _scaled_translation(rng, t0, t1, 1.0, 3.0, float(opts.get("peak_accel_g", 2.5)))
    return {"trajectory": traj}


def _dipole_field_fn(rng, t_in, t_stay, t_out, r_min_m, gauss_at_min):
    """A small magnet (point dipole, fixed direction) that approaches the sensor from 1 m
    to r_min_m over [t_in, t_stay], stays there drifting by +-1 cm, and leaves after t_out:
    B = mu0/4pi (3 (m.r) r / r^5 - m / r^3), evaluated at the sensor's position (the field
    is inhomogeneous: the board's own sway moves it through the gradient)."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    mdir = rng.normal(size=3)
    mdir /= np.linalg.norm(mdir)
    m_am2 = gauss_at_min * 1e-4 * r_min_m**3 / 1e-7 / 2.0  # on-axis field 2 m / r^3
    f_drift = rng.uniform(0.02, 0.05, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)

    def dist(t):
        r = np.full_like(t, 1.0)
        a = (t > t_in) & (t < t_stay)
        u = (t[a] - t_in) / (t_stay - t_in)
        r[a] = 1.0 + (r_min_m - 1.0) * 0.5 * (1 - np.cos(np.pi * u))
        r[(t >= t_stay) & (t <= t_out)] = r_min_m
        b = (t > t_out) & (t < t_out + (t_stay - t_in))
        u = (t[b] - t_out) / (t_stay - t_in)
        r[b] = r_min_m + (1.0 - r_min_m) * 0.5 * (1 - np.cos(np.pi * u))
        return r

    def field(t, pos):
        r_m = dist(t)
        near = r_m < 1.0
        drift = 0.01 * np.sin(2 * np.pi * f_drift[None, :] * t[:, None] + ph[None, :])
        p_mag = d[None, :] * r_m[:, None] + drift * near[:, None]
        r = pos - p_mag
        rn = np.linalg.norm(r, axis=1, keepdims=True)
        mr = (r @ mdir)[:, None]
        b_t = 1e-7 * m_am2 * (3 * mr * r / rn**5 - mdir[None, :] / rn**3)
        b_g = b_t * 1e4
        return np.where(near[:, None], b_g, 0.0)

    return field


def _b_magnet(seconds, k, rng, opts):
    t0, t1 = 5.0, max(9.0, seconds - REST_AFTER_S)
    traj = _windowed_rotation(rng, t0, t1, 0.03, 0.15, (30, 20, 120), float(opts.get("peak_dps", 30.0)))
    sway = Translation(
        [
            (0, 0.02, rng.uniform(0.3, 0.6), rng.uniform(0, 6.3)),
            (1, 0.02, rng.uniform(0.3, 0.6), rng.uniform(0, 6.3)),
            (2, 0.01, rng.uniform(0.3, 0.6), rng.uniform(0, 6.3)),
        ]
    )
    traj.translation = sway
    a = seconds / 60.0
    field = _dipole_field_fn(rng, 15.0 * a, 22.0 * a, 45.0 * a, 0.15, float(opts.get("magnet_gauss", 0.4)))
    return {"trajectory": traj, "mag_field_fn": field}


def _b_shocks(seconds, k, rng, opts):
    t0, t1 = 4.0, max(8.0, seconds - 6.0)
    traj = _windowed_rotation(rng, t0, t1, 0.05, 0.3, (25, 20, 60), float(opts.get("peak_dps", 40.0)))
    # machine vibration: 25-60 Hz at 0.5-1.5 g per axis (sub-millimetre), rotational 0.05-0.1 deg at 20-40 Hz
    vib = WindowedTranslation(
        [
            (ax, rng.uniform(0.5, 1.5) * 9.80665 / (2 * np.pi * f) ** 2, f, rng.uniform(0, 6.3))
            for ax, f in zip(range(3), rng.uniform(25.0, 60.0, 3))
        ],
        t_start=t0,
        t_end=t1,
        edge_s=0.5,
    )
    traj.translation = vib
    for ax in (X, Y, Z):
        f = rng.uniform(20.0, 40.0)
        traj.chain.append(
            (
                ax,
                Delayed(
                    Sines(
                        [rng.uniform(0.05, 0.1) * D2R], [f], [rng.uniform(0, 6.3)], fade_s=0.5, t_end=t1 - t0
                    ),
                    t0,
                ),
            )
        )
    n = int(max(1, (t1 - t0) // 3))
    taps = []
    for t in np.sort(rng.uniform(t0 + 1.0, t1 - 1.0, n)):
        axis = rng.normal(size=3)
        taps.append(
            {
                "t_s": float(t),
                "duration_s": float(rng.uniform(0.01, 0.03)),
                "peak_g": float(rng.uniform(4.0, 12.0)),
                "axis_body": (axis / np.linalg.norm(axis)).tolist(),
            }
        )
    return {"trajectory": traj, "taps": taps}


def _b_long(seconds, k, rng, opts):
    traj = _smooth_random(rng, seconds, 0.05, 0.5, (60, 40, 150), float(opts.get("peak_dps", 150.0)))
    traj.translation = _scaled_translation(
        rng, 0.0, seconds, 0.5, 2.0, float(opts.get("peak_accel_g", 1.0)), edge_s=2.0
    )
    dist = []
    for frac in (0.2, 0.5, 0.8):
        d = rng.normal(size=3)
        dist.append(
            {
                "t_s": frac * seconds,
                "duration_s": min(20.0, seconds / 10),
                "field_ned_gauss": (d / np.linalg.norm(d) * rng.uniform(0.15, 0.4)).tolist(),
            }
        )
    return {"trajectory": traj, "disturbances": dist}


# the riser family (docs/scenarios.md): heave amplitude x frequency, peak heave acceleration <= 1 g
RISER_HEAVE_M = (0.05, 0.15, 0.5)
RISER_HEAVE_HZ = (0.2, 0.5, 1.0, 2.0)


def riser_family():
    """[(name, options)] of the riser family: every heave in RISER_HEAVE_M at every frequency
    in RISER_HEAVE_HZ whose peak heave acceleration A (2 pi f)^2 stays within 1 g."""
    out = []
    for a in RISER_HEAVE_M:
        for f in RISER_HEAVE_HZ:
            if a * (2 * np.pi * f) ** 2 <= 9.80665:
                out.append((f"riser-{a:g}m-{f:g}hz", {"heave_m": a, "heave_hz": f}))
    return out


SCENARIOS: Dict[str, _Spec] = {
    s.name: s
    for s in [
        _Spec("static", 60.0, "60 s at rest, level (paper §3.1 calibration)", _b_static),
        _Spec(
            "mag-cal", 40.0, "360 deg about z, then x, then y, with rests (paper §3.1)", _b_magcal, True, 72.0
        ),
        _Spec(
            "paper",
            40.0,
            "the paper's §4 run: roll, pitch, yaw, each +A then -A then back",
            _b_paper,
            True,
            90.0,
        ),
        _Spec("riser", 60.0, "riser FIV: 1.5-3 deg oscillations 0.5-2 Hz with 0.3 m heave", _b_riser),
        _Spec("random", 60.0, "random smooth rotations from a random start (peak 120 deg/s)", _b_random),
        _Spec("slow-rotation", 60.0, "slow random rotations (peak 15 deg/s)", _b_slow),
        _Spec("fast-rotation", 30.0, "fast random rotations (peak 200 deg/s, under +-250)", _b_fast),
        _Spec("mag-disturbance", 60.0, "slow rotations while ferrous objects pass (0.15-0.4 G)", _b_magdist),
        _Spec("taps", 30.0, "gentle motion with 3-8 g taps of 8 ms (accel saturation at +-2 g)", _b_taps),
        _Spec(
            "translation",
            50.0,
            "8 s rest, 1-3 Hz translation up to 2.5 g with 40 deg/s rotations, 8 s rest",
            _b_translation,
        ),
        _Spec(
            "magnet",
            60.0,
            "slow rotations; a magnet approaches to 15 cm (0.4 G), stays 23 s, leaves",
            _b_magnet,
        ),
        _Spec(
            "shocks",
            40.0,
            "25-60 Hz machine vibration 0.5-1.5 g, 4-12 g shocks every 3 s, rest around",
            _b_shocks,
        ),
        _Spec(
            "long-motion",
            300.0,
            "5 min of motion without rest: 150 deg/s, 1 g translation, 3 field disturbances",
            _b_long,
        ),
    ]
}


def scenario_names() -> List[str]:
    return list(SCENARIOS)


def _bump(t, t0, dur):
    """Smooth 0 -> 1 -> 0 bump on [t0, t0 + dur] (sin^2)."""
    u = (np.asarray(t) - t0) / dur
    return np.where((u > 0) & (u < 1), np.sin(np.pi * np.clip(u, 0, 1)) ** 2, 0.0)


def _mount_matrix(mount, sensor: str) -> np.ndarray:
    """Body -> chip matrix for 'mpu' or 'mag' from a name, a 3x3 matrix or a dict of those."""
    if isinstance(mount, dict):
        bad = set(mount) - {"mpu", "mag"}
        if bad:
            raise ValueError(f"mount dict keys are 'mpu' and 'mag', got {', '.join(sorted(bad))}")
        mount = mount.get(sensor, "gy87")
    if isinstance(mount, str):
        if mount not in MOUNTS:
            raise ValueError(f"unknown mount {mount!r}; choose one of {', '.join(MOUNTS)}")
        return MOUNTS[mount]
    m = np.asarray(mount, dtype=float).reshape(3, 3)
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-9) or np.linalg.det(m) < 0:
        raise ValueError("a mount matrix must be a proper rotation (orthonormal, det +1)")
    return m


def make_scenario(
    name: str,
    seconds: Optional[float] = None,
    seed: int = 0,
    *,
    errors="datasheet",
    environment=None,
    mount="gy87",
    row_rate_hz: int = ROW_RATE_HZ,
    **opts,
) -> Scenario:
    """Generate scenario `name` (see SCENARIOS). Options:
    errors: 'datasheet' (default), 'none', a dict of SensorErrors fields or a SensorErrors;
    environment: Environment or dict of its fields; mount: 'gy87', 'identity' or a 3x3
    body->chip rotation for both sensors, or {'mpu': ..., 'mag': ...}; mag_disturbance=True/list adds disturbances;
    taps=N/list adds accel taps; heading_deg, roll_deg, pitch_deg (static, paper, mag-cal),
    peak_dps (random family), heave_m (riser)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of: {', '.join(SCENARIOS)}")
    spec = SCENARIOS[name]
    seconds = spec.default_seconds if seconds is None else float(seconds)
    if not np.isfinite(seconds) or seconds <= 0:
        raise ValueError(f"seconds must be positive, got {seconds!r}")
    if seconds * row_rate_hz > 50_000_000:
        raise ValueError(f"{seconds} s at {row_rate_hz} Hz is too long (limit 50e6 rows)")
    if int(seed) < 0:
        raise ValueError("seed must be >= 0")
    seed = int(seed)
    errs = SensorErrors.from_spec(errors)
    if isinstance(environment, Environment):
        env = environment
    else:
        env_fields = set(Environment.__dataclass_fields__)
        bad_env = set(environment or {}) - env_fields
        if bad_env:
            raise ValueError(
                f"unknown environment field(s): {', '.join(sorted(bad_env))} "
                f"(known: {', '.join(sorted(env_fields))})"
            )
        env = Environment(**(environment or {}))
    mount_m, mount_mag = _mount_matrix(mount, "mpu"), _mount_matrix(mount, "mag")
    known = {
        "heading_deg",
        "roll_deg",
        "pitch_deg",
        "peak_dps",
        "heave_m",
        "heave_hz",
        "peak_accel_g",
        "magnet_gauss",
        "mag_disturbance",
        "taps",
    }
    bad = set(opts) - known
    if bad:
        raise ValueError(f"unknown scenario option(s): {', '.join(sorted(bad))}")

    streams = _rng_streams(seed)
    k = 1.0
    if spec.timed_sequence:
        # compress/stretch the sequence to the length, but never beyond MAX_SEQUENCE_DPS
        # (the +-250 deg/s range): shorter runs are then cut before the sequence ends
        k = max(seconds / spec.default_seconds, spec.peak_dps / MAX_SEQUENCE_DPS)
    built = spec.build(seconds, k, streams["scenario"], opts)
    traj: Trajectory = built["trajectory"]
    dist = list(built.get("disturbances", []))
    taps = list(built.get("taps", []))
    md = opts.get("mag_disturbance")
    if md is not None and not isinstance(md, (bool, list, tuple)):
        raise ValueError(
            "mag_disturbance must be True/False or a list of " "{t_s, duration_s, field_ned_gauss}"
        )
    tp = opts.get("taps")
    if tp is not None and (
        isinstance(tp, bool)
        or not isinstance(tp, (int, np.integer, list, tuple))
        or (isinstance(tp, (int, np.integer)) and tp < 0)
    ):
        raise ValueError("taps must be a count >= 0 or a list of {t_s, duration_s, peak_g, axis_body}")
    for d in md if isinstance(md, (list, tuple)) else []:
        if not {"t_s", "duration_s", "field_ned_gauss"} <= set(d) or float(d["duration_s"]) <= 0:
            raise ValueError(f"bad mag_disturbance entry {d!r}: needs t_s, duration_s > 0, field_ned_gauss")
    for d in tp if isinstance(tp, (list, tuple)) else []:
        if not {"t_s", "duration_s", "peak_g", "axis_body"} <= set(d) or float(d["duration_s"]) <= 0:
            raise ValueError(f"bad taps entry {d!r}: needs t_s, duration_s > 0, peak_g, axis_body")
    if md is True:
        dist += _default_disturbances(streams["scenario"], seconds)
    elif isinstance(md, (list, tuple)):
        dist += [dict(d) for d in md]
    if isinstance(tp, (int, np.integer)) and tp > 0:
        taps += _default_taps(streams["scenario"], seconds, tp)
    elif isinstance(tp, (list, tuple)):
        taps += [dict(d) for d in tp]

    n = int(round(seconds * row_rate_hz))
    t = np.arange(n) / float(row_rate_hz)
    q, w, pos, vel, acc = traj.evaluate(t)
    g0 = env.gravity_mps2
    for tap in taps:
        prof = np.where(
            (t >= tap["t_s"]) & (t < tap["t_s"] + tap["duration_s"]),
            np.sin(np.pi * (t - tap["t_s"]) / tap["duration_s"]),
            0.0,
        )
        acc = acc + qrot(q, np.outer(prof * tap["peak_g"] * g0, np.asarray(tap["axis_body"], float)))
    f_body = qrot_inv(q, acc - env.gravity_ned_mps2()) / g0
    m_ned = env.field_ned_gauss()
    m_body = qrot_inv(q, np.broadcast_to(m_ned, (n, 3)))
    d_ned = np.zeros((n, 3))
    for d in dist:
        d_ned += np.outer(_bump(t, d["t_s"], d["duration_s"]), np.asarray(d["field_ned_gauss"], float))
    if built.get("mag_field_fn") is not None:  # an inhomogeneous source (e.g. a magnet)
        d_ned += built["mag_field_fn"](t, pos)
    d_body = qrot_inv(q, d_ned)
    alt = env.site_altitude_m - pos[:, 2]
    temp = env.temperature(t)
    pres = env.pressure_pa(alt)
    rate_dps = np.degrees(w)

    # chip frames, then the error model (paper eqs. 1, 3, 6)
    real = realize(errs, streams["params"], env.temperature_c)
    gyro_s, accel_s, mag_s, temp_s, pres_s, gdrift, adrift = apply_errors(
        errs,
        real,
        streams,
        1.0 / row_rate_hz,
        rate_dps @ mount_m.T,
        f_body @ mount_m.T,
        (m_body + d_body) @ mount_mag.T,
        temp,
        pres,
    )
    rows = rigfile.pack_rows(gyro_s, accel_s, mag_s, temp_s, pres_s)

    meta = {
        "generator": "strapdown.sim",
        "generator_version": GENERATOR_VERSION,
        "scenario": name,
        "description": spec.description,
        "seed": seed,
        "seconds": seconds,
        "row_rate_hz": row_rate_hz,
        "n_rows": n,
        "time_axis": "row k and truth sample k are at t_s = k / row_rate_hz; rig time 0 = row 0",
        "frames": {
            "world": "NED",
            "body": "x forward, y right, z down",
            "quat": "body->NED, w x y z",
            "euler": "ZYX: roll, pitch, heading (deg)",
            "rigin": "chip axes: chip = mount @ body",
        },
        "mount_body_to_chip": mount_m.tolist(),
        "mount_body_to_mag_chip": mount_mag.tolist(),
        "environment": asdict(env),
        "field_ned_gauss": m_ned.tolist(),
        "errors": errs.to_dict(),
        "true_errors_chip": real.to_dict(),
        "true_errors_body": {
            "gyro_bias_dps": (mount_m.T @ real.gyro_bias_dps).tolist(),
            "accel_bias_g": (mount_m.T @ real.accel_bias_g).tolist(),
            "mag_hard_iron_gauss": (mount_mag.T @ real.mag_hard_iron_gauss).tolist(),
        },
        "gyro_bias_drift_dps_final": gdrift[-1].tolist() if n else [0, 0, 0],
        "disturbances": [
            {k2: (np.asarray(v).tolist() if not np.isscalar(v) else v) for k2, v in d.items()} for d in dist
        ],
        "taps": taps,
        "time_scale": k,
        "options": {k2: v for k2, v in opts.items() if k2 not in ("mag_disturbance", "taps")},
        "peak_rate_dps": float(np.abs(rate_dps).max()) if n else 0.0,
        "peak_specific_force_g": float(np.abs(f_body).max()) if n else 0.0,
        "peak_disturbance_gauss": float(np.linalg.norm(d_ned, axis=1).max()) if n else 0.0,
    }
    # ranges the firmware needs beyond the paper's +-250 deg/s, +-2 g (docs/commands.md), for
    # the scenarios built to exceed them; the taps scenario keeps the paper's range on purpose
    if name in ("translation", "shocks", "long-motion"):
        peak_f = float(np.linalg.norm(f_body - 0.0, axis=1).max()) if n else 0.0
        peak_f_axis = float(np.abs(f_body).max()) if n else 0.0
        rng_g = next((r for r in (2, 4, 8, 16) if peak_f_axis * 1.1 <= r), 16)
        if name == "shocks":
            rng_g = 2 if peak_f_axis * 1.1 <= 2 else 4  # shocks beyond +-4 g saturate, as on a real board
        meta["firmware_settings"] = [f"set accel_range_g {rng_g}"] if rng_g != 2 else []
        meta["peak_specific_force_norm_g"] = peak_f
    return Scenario(
        name,
        seed,
        row_rate_hz,
        t,
        q,
        quat_to_euler_deg(q),
        rate_dps,
        acc,
        f_body,
        m_body,
        d_body,
        temp,
        pres,
        alt,
        rows,
        meta,
    )
