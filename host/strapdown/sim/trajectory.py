"""Orientation and position trajectories with analytic body rates.

Frames (docs/architecture.md, docs/scenarios.md): world = NED, body x forward, y right,
z down; attitude = unit quaternion body->NED (w, x, y, z), i.e. v_ned = q v_body q*
(paper eq. 16); Euler angles ZYX (heading psi, pitch theta, roll phi), so that
q = Rz(psi) Ry(theta) Rx(phi) and the DCM is the paper's eq. 12.

A trajectory is a constant start attitude q0 followed by a chain of rotations about
fixed axes, each with a smooth angle profile alpha_i(t) whose derivative is analytic:

    q(t) = q0 * R(n_1, alpha_1(t)) * ... * R(n_k, alpha_k(t))

and the body rate follows exactly from the chain (no numerical differentiation):

    omega_body = sum_i alpha_i'(t) * G_i^-1 n_i G_i,   G_i = R(n_{i+1}) ... R(n_k)

A sequence of body-axis moves (paper §4: roll, pitch, yaw one after the other) is the
special case where only one alpha_i changes at a time; a ZYX Euler trajectory is the
chain (z, psi), (y, theta), (x, phi). The chain has no singularity (pitch through 90 deg
is fine), only the Euler read-out of the truth does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Sequence, Tuple

import numpy as np

from ..quat import (  # noqa: F401 (re-exported)
    axis_angle_quat,
    qconj,
    qmul,
    qnormalize,
    qrot,
    qrot_inv,
    quat_angle_deg,
    quat_to_dcm,
    quat_to_euler_deg,
)

# ---------------------------------------------------------------------------
# quaternion helpers: strapdown.quat, plus Euler -> quaternion for trajectories


def euler_to_quat(roll_rad, pitch_rad, heading_rad) -> np.ndarray:
    """ZYX Euler -> body->NED quaternion, q = Rz(heading) Ry(pitch) Rx(roll)."""
    return qmul(
        qmul(axis_angle_quat((0, 0, 1), heading_rad), axis_angle_quat((0, 1, 0), pitch_rad)),
        axis_angle_quat((1, 0, 0), roll_rad),
    )


def integrate_gyro(q0: np.ndarray, rate_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
    """Reference strapdown integration of body rates sampled every dt_s.

    Rotation vector per step with the two-sample coning correction (Bortz; Savage 1998):
    phi = (w_k + w_{k+1}) dt / 2 + (w_k x w_{k+1}) dt^2 / 12, then q_{k+1} = q_k exp(phi/2)
    (paper eq. 17 composition q(t+dt) = q(t) q(dt)). Used by tests to close the loop on
    the analytic rates; not a filter.
    """
    w = np.asarray(rate_rad_s, dtype=float)
    phi = 0.5 * (w[:-1] + w[1:]) * dt_s + np.cross(w[:-1], w[1:]) * dt_s * dt_s / 12.0
    ang = np.linalg.norm(phi, axis=-1)
    axis = np.where(ang[:, None] > 0, phi / np.where(ang > 0, ang, 1.0)[:, None], [1.0, 0.0, 0.0])
    dq = np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * axis], axis=-1)
    out = np.empty((len(w), 4))
    qw, qx, qy, qz = (float(c) for c in qnormalize(np.asarray(q0, dtype=float)))
    out[0] = (qw, qx, qy, qz)
    for k, (bw, bx, by, bz) in enumerate(dq.tolist(), start=1):  # plain floats: fast loop
        qw, qx, qy, qz = (
            qw * bw - qx * bx - qy * by - qz * bz,
            qw * bx + qx * bw + qy * bz - qz * by,
            qw * by - qx * bz + qy * bw + qz * bx,
            qw * bz + qx * by - qy * bx + qz * bw,
        )
        out[k] = (qw, qx, qy, qz)
    return qnormalize(out)


# ---------------------------------------------------------------------------
# angle profiles: callables t -> (angle, rate) with an analytic rate


class Profile:
    def __call__(self, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def __add__(self, other: Profile) -> Profile:
        return Sum([self, other])


@dataclass
class Const(Profile):
    value: float = 0.0

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.full_like(t, self.value), np.zeros_like(t)


@dataclass
class Ramp(Profile):
    """Constant rate: value0 + rate * t (e.g. a slowly wandering heading)."""

    value0: float = 0.0
    rate: float = 0.0

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return self.value0 + self.rate * t, np.full_like(t, self.rate)


@dataclass
class SmoothStep(Profile):
    """Move by `delta` between t0 and t0+duration with a raised-cosine rate
    (zero rate and zero angular acceleration at both ends)."""

    t0: float
    duration: float
    delta: float

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        u = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        inside = (t > self.t0) & (t < self.t0 + self.duration)
        angle = self.delta * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
        rate = np.where(inside, self.delta / self.duration * (1 - np.cos(2 * np.pi * u)), 0.0)
        return angle, rate


@dataclass
class Sines(Profile):
    """offset + sum A_i sin(2 pi f_i t + p_i), optionally faded in/out over `fade_s`
    (smooth window so the motion starts and ends at rest)."""

    amps: Sequence[float]
    freqs_hz: Sequence[float]
    phases: Sequence[float]
    offset: float = 0.0
    fade_s: float = 0.0
    t_end: float = 0.0

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        a = np.zeros_like(t)
        r = np.zeros_like(t)
        for amp, f, p in zip(self.amps, self.freqs_hz, self.phases):
            w = 2 * np.pi * f
            a = a + amp * np.sin(w * t + p)
            r = r + amp * w * np.cos(w * t + p)
        if self.fade_s > 0:
            g, gd = _fade(t, self.fade_s, self.t_end)
            a, r = a * g, r * g + a * gd
        return self.offset + a, r


def _fade(t, fade_s, t_end):
    """Window 0 -> 1 over [0, fade_s] and 1 -> 0 over [t_end - fade_s, t_end] (C1)."""

    def rise(x):
        u = np.clip(x / fade_s, 0.0, 1.0)
        inside = (x > 0) & (x < fade_s)
        return (u - np.sin(2 * np.pi * u) / (2 * np.pi)), np.where(
            inside, (1 - np.cos(2 * np.pi * u)) / fade_s, 0.0
        )

    g1, d1 = rise(t)
    if t_end > 0:
        g2, d2 = rise(t_end - t)
        return g1 * g2, d1 * g2 - g1 * d2
    return g1, d1


@dataclass
class Delayed(Profile):
    """profile(t - t0): a faded Sines then moves only on [t0, t0 + its t_end]."""

    profile: Profile
    t0: float = 0.0

    def __call__(self, t):
        return self.profile(np.asarray(t, dtype=float) - self.t0)


@dataclass
class Sum(Profile):
    parts: List[Profile]

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        a = np.zeros_like(t)
        r = np.zeros_like(t)
        for p in self.parts:
            pa, pr = p(t)
            a, r = a + pa, r + pr
        return a, r


# ---------------------------------------------------------------------------
# translation (NED position, for heave and surge): t -> (pos, vel, acc) each (n, 3)


@dataclass
class Translation:
    """Sum of sinusoids per NED axis: pos_i = sum A sin(2 pi f t + p) (metres)."""

    terms: List[Tuple[int, float, float, float]] = field(default_factory=list)  # (axis, A_m, f_hz, phase)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        pos = np.zeros(t.shape + (3,))
        vel = np.zeros_like(pos)
        acc = np.zeros_like(pos)
        for axis, amp, f, p in self.terms:
            w = 2 * np.pi * f
            pos[..., axis] += amp * np.sin(w * t + p)
            vel[..., axis] += amp * w * np.cos(w * t + p)
            acc[..., axis] += -amp * w * w * np.sin(w * t + p)
        return pos, vel, acc


def _window(t, t0, t1, edge_s):
    """Raised-cosine window (value, first and second derivative): 0 before t0, rises over
    edge_s, 1, falls over edge_s to 0 at t1."""
    w = np.zeros_like(t)
    d1 = np.zeros_like(t)
    d2 = np.zeros_like(t)
    k = np.pi / edge_s
    up = (t > t0) & (t < t0 + edge_s)
    u = (t - t0) * k
    w[up], d1[up], d2[up] = 0.5 * (1 - np.cos(u[up])), 0.5 * k * np.sin(u[up]), 0.5 * k * k * np.cos(u[up])
    flat = (t >= t0 + edge_s) & (t <= t1 - edge_s)
    w[flat] = 1.0
    dn = (t > t1 - edge_s) & (t < t1)
    u = (t1 - t) * k
    w[dn], d1[dn], d2[dn] = 0.5 * (1 - np.cos(u[dn])), -0.5 * k * np.sin(u[dn]), 0.5 * k * k * np.cos(u[dn])
    return w, d1, d2


@dataclass
class WindowedTranslation(Translation):
    """A Translation active only on [t_start, t_end] with raised-cosine edges of edge_s:
    pos = w s, vel = w' s + w s', acc = w'' s + 2 w' s' + w s'' (analytic)."""

    t_start: float = 0.0
    t_end: float = 0.0
    edge_s: float = 1.0

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        p, v, a = Translation.__call__(self, t)
        w, d1, d2 = _window(t, self.t_start, self.t_end, self.edge_s)
        w, d1, d2 = w[..., None], d1[..., None], d2[..., None]
        return w * p, d1 * p + w * v, d2 * p + 2 * d1 * v + w * a


@dataclass
class TranslationSum:
    """Several translations added."""

    parts: List[Translation] = field(default_factory=list)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        pos = np.zeros(t.shape + (3,))
        vel, acc = np.zeros_like(pos), np.zeros_like(pos)
        for part in self.parts:
            p, v, a = part(t)
            pos, vel, acc = pos + p, vel + v, acc + a
        return pos, vel, acc


@dataclass
class Trajectory:
    """q(t) = q0 * prod_i R(axis_i, profile_i(t)); position(t) in NED."""

    q0: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    chain: List[Tuple[Sequence[float], Profile]] = field(default_factory=list)
    translation: Translation = field(default_factory=Translation)

    def evaluate(self, t: np.ndarray):
        """Returns quat_wxyz (n,4), rate_body_rad_s (n,3), pos/vel/acc NED (n,3)."""
        t = np.asarray(t, dtype=float)
        g = np.zeros(t.shape + (4,))
        g[..., 0] = 1.0
        omega = np.zeros(t.shape + (3,))
        for axis, prof in reversed(self.chain):
            n = np.asarray(axis, dtype=float)
            n = n / np.linalg.norm(n)
            angle, rate = prof(t)
            omega += rate[..., None] * qrot_inv(g, np.broadcast_to(n, omega.shape))
            g = qmul(axis_angle_quat(n, angle), g)
        q = qnormalize(qmul(np.broadcast_to(qnormalize(self.q0), g.shape), g))
        pos, vel, acc = self.translation(t)
        return q, omega, pos, vel, acc
