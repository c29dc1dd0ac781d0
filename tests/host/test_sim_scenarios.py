"""Scenario generation checked against its own ground truth (docs/scenarios.md)."""

import json

import numpy as np
import pytest

from strapdown import sim
from strapdown.sim.sensors import MOUNT_GY87, _gauss_markov
from strapdown.sim.trajectory import (
    euler_to_quat,
    integrate_gyro,
    qrot,
    qrot_inv,
    quat_angle_deg,
    quat_to_dcm,
    quat_to_euler_deg,
)


def body_rows(sc):
    """Rig rows (chip axes) back in the body frame: chip = M body, M orthogonal."""
    r = sc.sensor_rows()
    return {k: (v @ MOUNT_GY87 if v.ndim == 2 else v) for k, v in r.items()}


def wrap180(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


# ---------------------------------------------------------------- frames / quaternions


def test_euler_quaternion_dcm_consistent_with_paper_eq12():
    rng = np.random.default_rng(5)
    r, p, h = rng.uniform(-np.pi, np.pi, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-np.pi, np.pi, 200)
    q = euler_to_quat(r, p, h)
    e = quat_to_euler_deg(q)
    assert np.allclose(e, np.degrees(np.stack([r, p, h], -1)), atol=1e-9)
    c = quat_to_dcm(q)
    # paper eq. 12, row by row
    cr, sr, cp, sp, ch, sh = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(h), np.sin(h)
    eq12 = np.stack(
        [
            np.stack([cp * ch, -cr * sh + sr * sp * ch, sr * sh + cr * sp * ch], -1),
            np.stack([cp * sh, cr * ch + sr * sp * sh, -sr * ch + cr * sp * sh], -1),
            np.stack([-sp, sr * cp, cr * cp], -1),
        ],
        -2,
    )
    assert np.allclose(c, eq12, atol=1e-12)
    v = rng.normal(size=(200, 3))
    assert np.allclose(qrot(q, v), np.einsum("nij,nj->ni", c, v), atol=1e-12)
    assert np.allclose(qrot_inv(q, qrot(q, v)), v, atol=1e-12)


# ---------------------------------------------------------------- rates close the loop


@pytest.mark.parametrize("name", sim.scenario_names())
def test_noise_free_gyro_integrates_back_to_truth(name):
    sc = sim.make_scenario(name, seed=11, errors="none")
    w = body_rows(sc)["gyro_dps"]  # what the rig reads (float32 rows)
    q = integrate_gyro(sc.quat_wxyz[0], np.radians(w), 1.0 / sc.row_rate_hz)
    err = quat_angle_deg(q, sc.quat_wxyz)
    assert err.max() < 0.01, f"{name}: {err.max():.5f} deg"


@pytest.mark.parametrize("name", ["paper", "mag-cal"])
def test_sequences_move_one_body_axis_at_a_time(name):
    sc = sim.make_scenario(name, seed=0, errors="none")
    w = np.abs(sc.rate_dps)
    moving = w.max(axis=1) > 1e-6
    assert moving.any()
    # during a move only one axis turns (paper §4: roll, pitch, yaw in turn)
    second = np.sort(w[moving], axis=1)[:, -2]
    assert second.max() < 1e-9


def test_paper_run_shape():
    sc = sim.make_scenario("paper", errors="none")
    e = sc.euler_deg
    assert 30 <= sc.seconds <= 40
    assert e[:, 0].max() == pytest.approx(45, abs=0.01) and e[:, 0].min() == pytest.approx(-45, abs=0.01)
    assert e[:, 1].max() == pytest.approx(45, abs=0.01) and e[:, 1].min() == pytest.approx(-45, abs=0.01)
    dh = wrap180(e[:, 2] - e[0, 2])
    assert dh.max() == pytest.approx(90, abs=0.01) and dh.min() == pytest.approx(-90, abs=0.01)
    assert np.allclose(sc.quat_wxyz[-1], sc.quat_wxyz[0], atol=1e-9)  # ends where it began


def test_mag_cal_turns_360_about_each_axis():
    sc = sim.make_scenario("mag-cal", errors="none")
    turned = np.degrees(np.sum(np.radians(sc.rate_dps), axis=0) / sc.row_rate_hz)
    assert np.allclose(turned, [360, 360, 360], atol=0.05)


# ---------------------------------------------------------------- specific force, field


@pytest.mark.parametrize("pose", [(0, 0, 0), (20, -10, 50), (-70, 30, -120), (179, 5, 10)])
def test_static_specific_force_is_minus_gravity_rotated(pose):
    r, p, h = pose
    sc = sim.make_scenario("static", seconds=1, errors="none", roll_deg=r, pitch_deg=p, heading_deg=h)
    f = body_rows(sc)["accel_g"]
    g_body = qrot_inv(sc.quat_wxyz, np.array([0.0, 0.0, 1.0]))
    assert np.allclose(f, -g_body, atol=1e-6)
    assert np.allclose(sc.specific_force_g, -g_body, atol=1e-12)
    assert np.allclose(sc.accel_ned_mps2, 0.0)
    # accelerometer roll/pitch (paper eqs. 4-5, in this z-down body frame)
    pitch = np.degrees(np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2])))
    roll = np.degrees(np.arctan2(-f[:, 1], -f[:, 2]))
    assert np.allclose(pitch, p, atol=1e-4)
    assert np.allclose(wrap180(roll - r), 0, atol=1e-4)
    # chip axes: board level -> +1 g on the MPU's Z (z up out of the chip)
    if pose == (0, 0, 0):
        assert np.allclose(sc.sensor_rows()["accel_g"][0], [0, 0, 1], atol=1e-6)


def test_magnetometer_heading_is_truth_heading_plus_declination():
    env = sim.Environment()
    rng = np.random.default_rng(2)
    for _ in range(12):
        r, p, h = rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-180, 180)
        sc = sim.make_scenario("static", seconds=0.01, errors="none", roll_deg=r, pitch_deg=p, heading_deg=h)
        m = body_rows(sc)["mag_gauss"][0]
        # tilt compensation (paper eqs. 7-9 for x fwd, y right, z down): level the vector
        cr, sr, cp, sp = (
            np.cos(np.radians(r)),
            np.sin(np.radians(r)),
            np.cos(np.radians(p)),
            np.sin(np.radians(p)),
        )
        xh = m[0] * cp + m[1] * sr * sp + m[2] * cr * sp
        yh = m[1] * cr - m[2] * sr
        psi_m = np.degrees(np.arctan2(-yh, xh))  # magnetic heading (eq. 9)
        assert wrap180(psi_m + env.declination_deg - h) == pytest.approx(0, abs=1e-3)  # psi = psi_m + D
    # field strength and inclination
    sc = sim.make_scenario("static", seconds=0.01, errors="none")
    m = sc.mag_gauss[0]
    assert np.linalg.norm(m) == pytest.approx(env.field_total_gauss, rel=1e-9)
    assert np.degrees(np.arcsin(m[2] / np.linalg.norm(m))) == pytest.approx(env.inclination_deg)


def test_environment_is_configurable_and_recorded():
    env = {"declination_deg": 5.0, "inclination_deg": 60.0, "field_total_gauss": 0.5}
    sc = sim.make_scenario("static", seconds=0.1, errors="none", environment=env, heading_deg=0)
    n = sc.mag_gauss[0]
    assert np.linalg.norm(n) == pytest.approx(0.5)
    assert np.degrees(np.arctan2(n[1], n[0])) == pytest.approx(5.0)
    assert sc.meta["environment"]["inclination_deg"] == 60.0


def test_riser_heave_changes_pressure_and_specific_force():
    sc = sim.make_scenario("riser", seconds=20, seed=3, errors="none")
    assert 0.5 <= np.ptp(sc.altitude_m) <= 0.9  # 0.3 m heave + harmonic
    assert np.ptp(sc.pressure_pa) == pytest.approx(np.ptp(sc.altitude_m) * 12.0, rel=0.1)  # ~12 Pa/m
    spec = np.fft.rfft(sc.rate_dps - sc.rate_dps.mean(0), axis=0)
    f = np.fft.rfftfreq(len(sc.rate_dps), 1 / sc.row_rate_hz)
    peak = f[np.argmax(np.abs(spec).sum(axis=1))]
    assert 0.4 <= peak <= 2.2
    assert np.abs(sc.euler_deg[:, :2]).max() < 6


def test_rates_stay_inside_the_default_gyro_range():
    for name in sim.scenario_names():
        sc = sim.make_scenario(name, seed=4, errors="none")
        assert sc.meta["peak_rate_dps"] < 250, name


def test_taps_saturate_accel_and_mag_disturbance_is_separate():
    sc = sim.make_scenario("taps", seed=1, errors="none")
    assert np.abs(sc.specific_force_g).max() > 2.5  # beyond +-2 g
    sc = sim.make_scenario("mag-disturbance", seed=1, errors="none")
    d = np.linalg.norm(sc.mag_disturbance_gauss, axis=1)
    assert d.max() > 0.1 and d[0] == 0.0
    rows = body_rows(sc)["mag_gauss"]
    assert np.allclose(rows, sc.mag_gauss + sc.mag_disturbance_gauss, atol=1e-6)
    assert len(sc.meta["disturbances"]) == 2


# ---------------------------------------------------------------- seeds, options


def test_same_seed_same_bytes_and_longer_run_keeps_the_prefix():
    a = sim.make_scenario("random", seconds=5, seed=7)
    b = sim.make_scenario("random", seconds=5, seed=7)
    assert a.rows.tobytes() == b.rows.tobytes()
    c = sim.make_scenario("random", seconds=5, seed=8)
    assert a.rows.tobytes() != c.rows.tobytes()
    s1 = sim.make_scenario("static", seconds=5, seed=7)
    s2 = sim.make_scenario("static", seconds=10, seed=7)
    assert s1.meta["true_errors_chip"] == s2.meta["true_errors_chip"]
    assert np.array_equal(s1.rows[:, 0:3], s2.rows[:5000, 0:3])


def test_bad_arguments_are_clear():
    with pytest.raises(ValueError, match="unknown scenario"):
        sim.make_scenario("nope")
    with pytest.raises(ValueError, match="positive"):
        sim.make_scenario("static", seconds=-1)
    with pytest.raises(ValueError, match="unknown scenario option"):
        sim.make_scenario("static", seconds=1, colour="red")
    with pytest.raises(ValueError, match="unknown error-model parameter"):
        sim.make_scenario("static", seconds=1, errors={"gyro_nois": 1})
    with pytest.raises(ValueError, match="seed"):
        sim.make_scenario("static", seconds=1, seed=-3)
    with pytest.raises(ValueError, match="unknown environment field"):
        sim.make_scenario("static", seconds=1, environment={"declination": 3})
    with pytest.raises(ValueError, match="taps must be"):
        sim.make_scenario("static", seconds=1, taps="many")
    with pytest.raises(ValueError, match="bad mag_disturbance entry"):
        sim.make_scenario("static", seconds=1, mag_disturbance=[{"t_s": 0.5}])


def test_explicit_disturbance_and_taps_lists():
    sc = sim.make_scenario(
        "static",
        seconds=2,
        errors="none",
        mag_disturbance=[{"t_s": 0.5, "duration_s": 1.0, "field_ned_gauss": [0.3, 0, 0]}],
        taps=[{"t_s": 1.0, "duration_s": 0.01, "peak_g": 4.0, "axis_body": [1, 0, 0]}],
    )
    d = sc.mag_disturbance_gauss
    assert np.allclose(d[1000], [0.3, 0, 0], atol=1e-9) and np.allclose(d[400], 0)  # sin^2 bump peak
    assert sc.specific_force_g[1005, 0] == pytest.approx(4.0, rel=1e-3)


# ---------------------------------------------------------------- error statistics


def test_error_models_have_the_stated_statistics():
    e = sim.SensorErrors(
        gyro_bias_dps=[0.5, -1.0, 2.0],
        gyro_bias_instability_dps=0.0,
        gyro_scale_sigma=0.0,
        gyro_cross_axis_sigma=0.0,
        accel_bias_g=[0.01, -0.02, 0.03],
        accel_bias_instability_g=0.0,
        accel_scale_sigma=0.0,
        accel_cross_axis_sigma=0.0,
        mag_hard_iron_gauss=[0.1, -0.05, 0.02],
        mag_soft_iron=np.eye(3).tolist(),
        gyro_bias_tempco_dps_per_c=0.0,
    )
    sc = sim.make_scenario("static", seconds=60, seed=1, errors=e)
    r = sc.sensor_rows()
    ideal = sim.make_scenario("static", seconds=60, seed=1, errors="none").sensor_rows()
    g = r["gyro_dps"] - ideal["gyro_dps"]
    a = r["accel_g"] - ideal["accel_g"]
    m = r["mag_gauss"] - ideal["mag_gauss"]
    assert np.allclose(g.mean(0), [0.5, -1.0, 2.0], atol=0.002)
    assert np.allclose(g.std(0), 0.005 * np.sqrt(100), rtol=0.03)  # 0.05 deg/s RMS (DLPFCFG=2)
    assert np.allclose(a.mean(0), [0.01, -0.02, 0.03], atol=1e-4)
    assert np.allclose(a.std(0), 400e-6 * np.sqrt(100), rtol=0.03)  # 4 mg RMS
    assert np.allclose(m.mean(0), [0.1, -0.05, 0.02], atol=1e-4)
    assert np.allclose(m.std(0), 0.002, rtol=0.03)  # HMC5883L 2 mG
    assert np.std(r["pressure_pa"] - ideal["pressure_pa"]) == pytest.approx(3.0, rel=0.03)
    # band-limited white noise: datasheet density at 10 Hz, nearly white at the 250 Hz log rate
    f = np.fft.rfftfreq(len(g), 1e-3)
    psd = np.abs(np.fft.rfft(g - g.mean(0), axis=0)) ** 2 * 2 / (len(g) * 1000.0)
    dens = np.sqrt(psd[(f > 5) & (f < 15)].mean())
    assert dens == pytest.approx(0.005, rel=0.1)  # deg/s/rtHz at 10 Hz
    g4 = g[::4, 0]
    assert abs(np.corrcoef(g4[:-1], g4[1:])[0, 1]) < 0.25
    # smooth between rows: the rig's linear interpolation keeps >= 90 % of the RMS
    mid = 0.5 * (g[:-1] + g[1:])
    assert np.all(mid.std(0) > 0.9 * g.std(0))
    # the truth file records the true biases
    assert sc.meta["true_errors_chip"]["gyro_bias_dps"] == [0.5, -1.0, 2.0]


def test_gauss_markov_bias_instability_statistics():
    x = _gauss_markov(np.random.default_rng(3), 400_000, 0.001, 0.02, 2.0)
    assert np.allclose(x.std(0), 0.02, rtol=0.1)
    lag = 2000  # one time constant
    rho = np.mean([np.corrcoef(x[:-lag, i], x[lag:, i])[0, 1] for i in range(3)])
    assert rho == pytest.approx(np.exp(-1), abs=0.08)


def test_scale_misalignment_and_soft_iron_are_applied_as_matrices():
    e = sim.SensorErrors.from_spec(
        {"base": "none", "gyro_scale_sigma": 0.02, "gyro_cross_axis_sigma": 0.01, "mag_soft_iron_sigma": 0.05}
    )
    sc = sim.make_scenario("mag-cal", seed=2, errors=e)
    real = sc.meta["true_errors_chip"]
    gm = np.array(real["gyro_matrix"])
    true_chip = sc.rate_dps @ MOUNT_GY87.T
    assert np.allclose(sc.sensor_rows()["gyro_dps"], true_chip @ gm.T, atol=1e-3)
    assert not np.allclose(gm, np.eye(3))
    sm = np.array(real["mag_matrix"])
    assert np.allclose(sm, sm.T)  # soft iron symmetric


def test_hard_iron_recovered_by_paper_eq10_on_mag_cal():
    e = sim.SensorErrors.from_spec(
        {"base": "none", "mag_hard_iron_gauss": [0.12, -0.07, 0.2], "mag_noise_gauss": 0.002}
    )
    sc = sim.make_scenario("mag-cal", seed=5, errors=e)
    m = sc.sensor_rows()["mag_gauss"]
    centre = (m.max(0) + m.min(0)) / 2  # eq. 10
    assert np.allclose(centre, [0.12, -0.07, 0.2], atol=0.006)


def test_temperature_drift_of_gyro_bias():
    e = sim.SensorErrors.from_spec({"base": "none", "gyro_bias_tempco_dps_per_c": 0.03})
    sc = sim.make_scenario("static", seconds=10, errors=e, environment={"temperature_slope_c_per_s": 1.0})
    g = sc.sensor_rows()["gyro_dps"]
    assert np.allclose(np.abs(g[-1] - g[0]), 0.03 * 10, rtol=0.01)
    assert sc.temp_c[-1] - sc.temp_c[0] == pytest.approx(10, rel=0.01)


def test_meta_is_json_and_complete():
    sc = sim.make_scenario("paper", seconds=8, seed=9)
    meta = json.loads(json.dumps(sc.meta))
    for k in (
        "scenario",
        "seed",
        "field_ned_gauss",
        "errors",
        "true_errors_chip",
        "true_errors_body",
        "mount_body_to_chip",
        "environment",
        "time_axis",
        "row_rate_hz",
    ):
        assert k in meta
    assert meta["scenario"] == "paper" and meta["seed"] == 9


def test_mounts_per_sensor_and_validation():
    rz = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # mag chip turned 90 deg about z
    sc = sim.make_scenario(
        "static", seconds=0.01, errors="none", heading_deg=30, mount={"mpu": "identity", "mag": rz}
    )
    r = sc.sensor_rows()
    assert np.allclose(r["accel_g"][0], sc.specific_force_g[0], atol=1e-6)
    assert np.allclose(r["mag_gauss"][0], np.array(rz) @ sc.mag_gauss[0], atol=1e-6)
    assert sc.meta["mount_body_to_mag_chip"] == rz
    with pytest.raises(ValueError, match="proper rotation"):
        sim.make_scenario("static", seconds=0.01, mount=np.diag([1, 1, -1]))
    with pytest.raises(ValueError, match="unknown mount"):
        sim.make_scenario("static", seconds=0.01, mount="upside")


def test_imu_samples_approximate_the_logged_stream():
    sc = sim.make_scenario("taps", seconds=6, seed=3, errors="none")
    s = sc.imu_samples(rate_hz=250, mag_rate_hz=75)
    assert len(s["t_s"]) == 1500 and s["gyro_lsb"].dtype == np.int16
    truth = sim.interpolate(sc, s["t_s"])
    assert np.abs(s["gyro_dps"] - truth["rate_dps"]).max() <= 0.5 / 131 + 1e-3
    sat = np.abs(truth["specific_force_g"]).max(axis=1) > 2.0
    assert sat.any() and np.all(
        np.abs(s["accel_lsb"][sat].astype(np.int32)).max(axis=1) >= 32767
    )  # +-2 g saturates
    assert s["mag_fresh"].sum() == pytest.approx(75 * 6, abs=2)
    held = ~s["mag_fresh"]
    assert np.array_equal(s["mag_lsb"][1:][held[1:]], s["mag_lsb"][:-1][held[1:]])


def test_sequences_are_time_scaled_but_never_beyond_the_gyro_range():
    long = sim.make_scenario("paper", seconds=80, errors="none")
    assert long.meta["peak_rate_dps"] == pytest.approx(45.0, rel=0.01)  # twice as slow
    short = sim.make_scenario("paper", seconds=20, errors="none")
    assert short.meta["peak_rate_dps"] == pytest.approx(180.0, rel=0.01)
    cut = sim.make_scenario("paper", seconds=5, errors="none")
    assert cut.meta["peak_rate_dps"] <= 200.0 + 1e-6 and cut.seconds == 5
    assert cut.meta["time_scale"] == pytest.approx(90.0 / 200.0)
