"""The paper's float methods (strapdown.methods) against known motions."""

import numpy as np
import pytest

from strapdown import analysis, methods

G = methods.G_MPS2


def body_vectors(euler_deg, v_ned):
    """v in body axes for body-to-NED orientation euler (n, 3)."""
    r = methods.euler_to_rotmat(euler_deg)
    return np.einsum("nji,j->ni", r, np.asarray(v_ned, float))


def test_euler_quat_roundtrip_and_rotmat_consistency():
    rng = np.random.default_rng(1)
    e = np.column_stack([rng.uniform(-170, 170, 200), rng.uniform(-80, 80, 200), rng.uniform(-179, 179, 200)])
    q = methods.euler_to_quat(e)
    np.testing.assert_allclose(methods.quat_to_euler_deg(q), e, atol=1e-9)
    np.testing.assert_allclose(methods.quat_to_rotmat(q), methods.euler_to_rotmat(e), atol=1e-12)
    q2 = methods.rotmat_to_quat(methods.euler_to_rotmat(e))
    np.testing.assert_allclose(np.abs(np.sum(q * q2, axis=1)), 1.0, atol=1e-12)


def test_accel_mag_angles_recover_static_attitude():
    e = np.array([[10.0, -20.0, 35.0], [-60.0, 40.0, -150.0], [0, 0, 90.0]])
    f = body_vectors(e, [0, 0, -G])  # specific force at rest
    m = body_vectors(e, [0.18, 0.0, -0.14])  # field: north and up (southern hemisphere)
    got = methods.accel_mag_euler_deg(f, m)
    np.testing.assert_allclose(got, e, atol=1e-9)
    got = methods.accel_mag_euler_deg(f, m, declination_deg=-19.5)
    np.testing.assert_allclose(methods.wrap_deg(got[:, 2] - e[:, 2]), -19.5, atol=1e-9)


def test_moving_mean():
    x = np.arange(20, dtype=float)[:, None]
    mm = methods.moving_mean(x, 10)
    assert mm[0, 0] == 0 and mm[9, 0] == pytest.approx(4.5) and mm[19, 0] == pytest.approx(14.5)


def _motion(n=5000, dt=0.004):
    t = np.arange(n) * dt
    e = np.column_stack(
        [25 * np.sin(2 * np.pi * 0.2 * t), 15 * np.sin(2 * np.pi * 0.13 * t + 0.5), methods.wrap_deg(40 * t)]
    )
    return t, e


def _rates_from_euler(e, dt):
    """Body rates (deg/s) from ZYX Euler angle history (exact kinematics)."""
    q = methods.euler_to_quat(e)
    dq = methods.quat_mul(methods.quat_conj(q[:-1]), q[1:])
    dq *= np.sign(dq[:, :1])
    ang = 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), dq[:, 0])
    ax = dq[:, 1:] / np.maximum(np.linalg.norm(dq[:, 1:], axis=1, keepdims=True), 1e-15)
    w = ax * (ang / dt)[:, None] * methods.R2D
    return np.vstack([w, w[-1:]])


def test_quaternion_integration_follows_exact_rates():
    dt = 0.004
    t, e = _motion(2500, dt)
    w = _rates_from_euler(e, dt)
    # rate w[i] turns q[i] into q[i+1]; the integrator output i is after applying w[i]
    q = methods.quat_integration(w[:-1], dt, methods.euler_to_quat(e[:1])[0])
    err = methods.quat_angle_deg(q, methods.euler_to_quat(e[1:]))
    assert err.max() < 1e-6


def test_cf_and_kf_track_a_known_motion_with_noise():
    dt = 0.004
    t, e = _motion(7500, dt)
    rng = np.random.default_rng(3)
    w = _rates_from_euler(e, dt) + rng.normal(0, 0.1, (len(t), 3)) + [0.5, -0.3, 0.2]  # noise + bias
    f = body_vectors(e, [0, 0, -G]) + rng.normal(0, 0.04, (len(t), 3))
    m = body_vectors(e, [0.18, 0.0, -0.14]) + rng.normal(0, 0.002, (len(t), 3))
    out = methods.paper_methods(f, w, m, dt, alpha=0.98, movmean_taps=1)
    skip = slice(500, None)
    for k in ("cf", "kf"):
        r = analysis.rmse_deg(out[k][skip], e[skip])
        assert np.all(r < 2.5), (k, r)
    # gyro integration drifts with the bias; the filters do not
    drift = analysis.rmse_deg(out["gyro_integration"][skip], e[skip])
    assert drift.max() > 5
    r_am = analysis.rmse_deg(out["accel_mag"][skip], e[skip])
    assert np.all(r_am < 2.0)


def test_filters_reduce_measurement_noise_at_rest():
    dt = 0.004
    n = 5000
    rng = np.random.default_rng(4)
    e = np.tile([5.0, -3.0, 30.0], (n, 1))
    w = rng.normal(0, 0.1, (n, 3))
    f = body_vectors(e, [0, 0, -G]) + rng.normal(0, 0.1, (n, 3))
    m = body_vectors(e, [0.18, 0.0, -0.14]) + rng.normal(0, 0.003, (n, 3))
    out = methods.paper_methods(f, w, m, dt, movmean_taps=10)
    s_am = out["accel_mag"][1000:].std(axis=0)
    for k in ("cf", "kf"):
        s = out[k][1000:].std(axis=0)
        assert np.all(s < 0.5 * s_am), (k, s, s_am)


def test_accel_to_ned_removes_gravity_when_only_rotating():
    _, e = _motion(500)
    f = body_vectors(e, [0, 0, -G])
    a = methods.accel_to_ned(f, euler_deg=e)
    np.testing.assert_allclose(a, 0, atol=1e-9)
    a2 = methods.accel_to_ned(f, quat=methods.euler_to_quat(e))
    np.testing.assert_allclose(a2, 0, atol=1e-9)


def test_external_methods_align_to_ned():
    dt = 0.004
    t, e = _motion(3000, dt)
    w = _rates_from_euler(e, dt)
    f = body_vectors(e, [0, 0, -G])
    m = body_vectors(e, [0.18, 0.0, -0.14])
    res, skipped = methods.external_methods(f, w, m, dt)
    assert res or skipped
    q_true = methods.euler_to_quat(e)
    for k, q in res.items():
        err = methods.quat_angle_deg(q[1000:], q_true[1000:])
        assert np.sqrt(np.mean(err**2)) < 5.0, k
