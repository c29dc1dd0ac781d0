"""`.rigin` and `truth.npz` round trips, clear errors, truth alignment to log records."""

import json
import struct

import numpy as np
import pytest

from strapdown import sim
from strapdown.errors import UserError


def test_rigin_round_trip(tmp_path):
    sc = sim.make_scenario("paper", seconds=3, seed=2)
    p = tmp_path / "s.rigin"
    sc.write_rigin(p)
    raw = p.read_bytes()
    assert raw[:8] == b"SDRIGIN1"
    assert struct.unpack_from("<III", raw, 8) == (1, 1000, 3000)
    assert raw[20:64] == bytes(44)
    assert len(raw) == 64 + 3000 * 11 * 4
    rate, rows = sim.read_rigin(p)
    assert rate == 1000 and rows.dtype == np.dtype("<f4")
    assert rows.tobytes() == sc.rows.tobytes()


def test_write_rigin_refuses_bad_rows(tmp_path):
    with pytest.raises(sim.RigFileError, match="shape"):
        sim.write_rigin(tmp_path / "a.rigin", np.zeros((4, 10)))
    rows = np.zeros((4, 11))
    rows[2, 10] = np.nan
    with pytest.raises(sim.RigFileError, match="row 2 column pressure_pa"):
        sim.write_rigin(tmp_path / "a.rigin", rows)
    with pytest.raises(sim.RigFileError, match="at least one row"):
        sim.write_rigin(tmp_path / "a.rigin", np.zeros((0, 11)))
    with pytest.raises(sim.RigFileError, match="row_rate_hz"):
        sim.write_rigin(tmp_path / "a.rigin", np.zeros((1, 11)), row_rate_hz=0)
    assert not (tmp_path / "a.rigin").exists()


@pytest.mark.parametrize(
    "damage,msg",
    [
        (lambda b: b"XXXXXXXX" + b[8:], "not a .rigin"),
        (lambda b: b[:8] + struct.pack("<I", 2) + b[12:], "version 2"),
        (lambda b: b[:-4], "rows"),
        (lambda b: b[:30], "too short"),
    ],
)
def test_read_rigin_errors(tmp_path, damage, msg):
    p = tmp_path / "s.rigin"
    sim.write_rigin(p, np.ones((10, 11)))
    p.write_bytes(damage(p.read_bytes()))
    with pytest.raises(sim.RigFileError, match=msg):
        sim.read_rigin(p)
    with pytest.raises(UserError):
        sim.read_rigin(tmp_path / "missing.rigin")


def test_truth_round_trip(tmp_path):
    sc = sim.make_scenario("riser", seconds=2, seed=4)
    rigin, truth = sc.write(tmp_path)
    assert rigin.endswith("scenario.rigin") and truth.endswith("truth.npz")
    with np.load(truth) as z:
        for k in (
            "t_s",
            "quat_wxyz",
            "euler_deg",
            "rate_dps",
            "accel_ned_mps2",
            "specific_force_g",
            "mag_gauss",
            "meta_json",
        ):
            assert k in z.files
        meta = json.loads(str(z["meta_json"]))
    assert meta["scenario"] == "riser" and meta["seed"] == 4
    assert "gyro_bias_dps" in meta["true_errors_body"]
    tr = sim.read_truth(truth)
    assert np.array_equal(tr.quat_wxyz, sc.quat_wxyz)
    assert tr.meta["n_rows"] == 2000 and tr.rate_hz == 1000
    assert tr["t_s"][1] == pytest.approx(0.001)


def test_read_truth_rejects_other_files(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(UserError, match="not a Strapdown truth"):
        sim.read_truth(p)
    (tmp_path / "y.npz").write_bytes(b"garbage")
    with pytest.raises(UserError, match="cannot read"):
        sim.read_truth(tmp_path / "y.npz")


def _fake_log(sc, t_first, period, n, ppm=0.0):
    idx = np.arange(n)
    t = t_first + idx * period * (1 + ppm * 1e-6)
    g = np.stack([np.interp(t, sc.t_s, sc.rate_dps[:, i]) for i in range(3)], -1)
    return {"sample_index": idx, "gyro_dps": g @ np.diag([1, -1, -1]), "sample_rate_hz": 1 / period}


def test_truth_at_estimates_the_offset_from_gyro():
    sc = sim.make_scenario("random", seconds=20, seed=1, errors="none")
    log = _fake_log(sc, 0.7234, 0.004, 3000)
    tr = sim.truth_at(log, sc)
    assert tr["alignment"]["t_first_s"] == pytest.approx(0.7234, abs=2e-4)
    assert "estimated" in tr["alignment"]["method"]
    assert tr["quat_wxyz"].shape == (3000, 4) and tr["euler_deg"].shape == (3000, 3)
    expect = sim.interpolate(sc, 0.7234 + np.arange(3000) * 0.004)
    assert np.nanmax(np.abs(tr["rate_dps"] - expect["rate_dps"])) < 0.2


def test_truth_at_uses_the_rig_report_and_explicit_values(tmp_path):
    sc = sim.make_scenario("paper", seconds=10, seed=1, errors="none")
    log = _fake_log(sc, 0.5, 0.004, 1000)
    rep = {"mpu": {"first_sample_s": 0.5, "sample_period_s": 0.004}}
    p = tmp_path / "rig-report.json"
    p.write_text(json.dumps(rep))
    tr = sim.truth_at(log, sc, report=str(p))
    assert tr["alignment"]["t_first_s"] == 0.5 and "rig report" in tr["alignment"]["method"]
    tr2 = sim.truth_at(log, sc, t_first_s=0.25, period_s=0.004)
    assert tr2["t_s"][0] == 0.25
    # beyond the truth: NaN, never a silently held value
    tr3 = sim.truth_at({"sample_index": np.array([0, 10**6])}, sc, t_first_s=0.0, period_s=0.004)
    assert np.isnan(tr3["euler_deg"][1]).all() and not np.isnan(tr3["euler_deg"][0]).any()


def test_truth_at_without_rate_or_gyro_is_a_clear_error():
    sc = sim.make_scenario("static", seconds=1, errors="none")
    with pytest.raises(UserError, match="sample rate"):
        sim.truth_at({"sample_index": np.arange(3)}, sc)
    with pytest.raises(UserError, match="first-sample time"):
        sim.truth_at({"sample_index": np.arange(3), "sample_rate_hz": 250}, sc)


def test_interpolated_quaternion_matches_the_truth_at_row_times():
    sc = sim.make_scenario("fast-rotation", seconds=5, seed=2, errors="none")
    r = sim.interpolate(sc, sc.t_s[::7])
    assert np.allclose(np.abs(np.sum(r["quat_wxyz"] * sc.quat_wxyz[::7], axis=1)), 1.0, atol=1e-12)


def test_truth_at_prefers_the_mcu_clock_and_cross_checks_with_gyro():
    sc = sim.make_scenario("random", seconds=15, seed=2, errors="none")
    log = _fake_log(sc, 1.1, 0.004, 2500)
    log["mcu_time_us"] = (1.1 - 0.0008 + np.arange(2500) * 0.004) * 1e6  # micros() starts late
    tr = sim.truth_at(log, sc, report={"mpu": {"fifo_first_sample_s": 9.0, "sample_period_s": 0.004}})
    a = tr["alignment"]
    assert a["t_first_s"] == pytest.approx(1.1, abs=5e-5) and "MCU clock, refined" in a["method"]
    assert a["mcu_clock_t_first_s"] == pytest.approx(1.0992, abs=1e-9)
    # at rest there is nothing to match: the MCU clock is used as it is
    st = sim.make_scenario("static", seconds=5, errors="none")
    lg = {
        "sample_index": np.arange(100),
        "gyro_dps": np.zeros((100, 3)),
        "sample_rate_hz": 250,
        "mcu_time_us": 2e6 + np.arange(100) * 4000.0,
    }
    assert sim.truth_at(lg, st)["alignment"]["t_first_s"] == pytest.approx(2.0)


def test_truth_at_snaps_the_mcu_clock_to_the_rig_sample_grid():
    st = sim.make_scenario("static", seconds=5, errors="none")
    rep = {"mpu": {"first_sample_s": 0.126375, "sample_period_s": 0.004, "fifo_first_sample_s": 4.0}}
    t0 = 0.126375 + 300 * 0.004
    lg = {
        "sample_index": np.arange(10, 200),
        "gyro_dps": np.zeros((190, 3)),
        "sample_rate_hz": 250,
        "mcu_time_us": (t0 - 0.0009 + np.arange(10, 200) * 0.004) * 1e6,
    }
    a = sim.truth_at(lg, st, report=rep)["alignment"]
    assert a["t_first_s"] == pytest.approx(t0, abs=1e-12) and "snapped" in a["method"]


def test_truth_at_trusts_the_data_when_timestamps_are_off_by_a_sample():
    sc = sim.make_scenario("random", seconds=15, seed=2, errors="none")
    t0 = 0.126375 + 100 * 0.004
    log = _fake_log(sc, t0, 0.004, 2500)
    log["mcu_time_us"] = (t0 + 0.004 - 0.0008 + np.arange(2500) * 0.004) * 1e6  # one sample late
    rep = {"mpu": {"first_sample_s": 0.126375, "sample_period_s": 0.004}}
    a = sim.truth_at(log, sc, report=rep)["alignment"]
    assert a["t_first_s"] == pytest.approx(t0, abs=1e-12)
    assert "disagree with the data by +4.000 ms" in a["warning"]
    log["mcu_time_us"] -= 4000.0  # consistent again
    a = sim.truth_at(log, sc, report=rep)["alignment"]
    assert a["t_first_s"] == pytest.approx(t0, abs=1e-12) and "warning" not in a
