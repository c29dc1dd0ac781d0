"""Accuracy of the onboard quaternion filter against ground truth, VQF and
Madgwick on the same quantised raw data (strapdown.compare), and the fixed-point
filter against its double reference. Deterministic: scenarios are seeded."""

import numpy as np
import pytest

from strapdown import compare as qf_eval
from strapdown import core
from strapdown.core import CoreError

pytest.importorskip("vqf")
pytest.importorskip("ahrs")

SCENARIOS = ("slow-rotation", "fast-rotation", "mag-disturbance")


@pytest.fixture(scope="module")
def results():
    from strapdown.sim import make_scenario

    out = {}
    for name in SCENARIOS:
        sc = make_scenario(name, seed=0, mount="identity")
        for matrix in (True, False):
            out[(name, matrix)] = qf_eval.evaluate(qf_eval.make_raw(sc, calibrate_matrix=matrix))
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_filter_dominated_accuracy_near_madgwick_and_matches_vqf(results, name):
    # accel/gyro scale and misalignment calibrated: the error is the filter's own. The 2 s
    # inclination low-pass (for strong linear acceleration) costs a little here: below
    # Madgwick on fast-rotation and mag-disturbance, 1.11x on slow-rotation (0.153 vs 0.138
    # deg, seed 0; docs/quaternion-filter.md)
    r = results[(name, True)]
    assert r["qf_fixed"] <= 1.25 * r["vqf"], r
    assert r["qf_fixed"] < (1.15 if name == "slow-rotation" else 1.0) * r["madgwick"], r
    assert r["qf_fixed"] < 0.5, r


@pytest.mark.parametrize("name", SCENARIOS)
def test_datasheet_errors_offset_calibration_within_vqf(results, name):
    # only offsets calibrated (the logger's static calibration): sensor errors dominate
    r = results[(name, False)]
    assert r["qf_fixed"] <= 1.25 * r["vqf"], r
    assert r["qf_fixed"] < 1.0, r


@pytest.mark.parametrize("name", SCENARIOS)
def test_fixed_point_within_tenth_degree_of_reference(results, name):
    for matrix in (True, False):
        assert results[(name, matrix)]["qf_fixed_vs_ref"] < 0.1


def test_magnetic_disturbance_is_rejected_where_others_fail(results):
    r = results[("mag-disturbance", True)]
    assert r["qf_fixed"] < 0.25 * min(r["vqf"], r["madgwick"], r["paper_cf"], r["paper_kf"]), r


def test_bad_input_is_an_error_not_a_crash():
    raw = {
        "rate_hz": 250,
        "gyro_lsb": np.zeros((3, 3)),
        "accel_lsb": np.zeros((3, 3)),
        "mag_lsb": np.zeros((3, 3)),
        "mag_fresh": np.zeros(3),
    }
    with pytest.raises(core.CoreError, match="rejected"):
        qf_eval.run_qf(raw, True, blob=b"\x01" * 5)
    q = qf_eval.run_qf(raw, True)  # all-zero sensors: no NaN, a defined quaternion
    assert np.all(np.isfinite(q))
    raw["rate_hz"] = 5  # unsupported rate: flagged, zero output
    q, st, _ = qf_eval.run_qf(raw, True, with_status=True)
    assert np.all(q == 0) and np.all(st & 128)


def test_scales_come_from_the_core_table():
    # sd_sensor's one table through the replay library's export (no Python copy)
    assert qf_eval.gyro_lsb_per_dps(0) == 131.0 and qf_eval.gyro_lsb_per_dps(3) == 16.4
    assert qf_eval.accel_lsb_per_g(0) == 16384.0 and qf_eval.accel_lsb_per_g(3) == 2048.0
    assert [qf_eval.mag_lsb_per_gauss(g) for g in (0, 1, 7)] == [1370.0, 1090.0, 230.0]
    assert qf_eval.mag_lsb_per_gauss(1, mag_kind=2) == 3000.0  # QMC5883L 8 G
    for bad in (
        lambda: qf_eval.gyro_lsb_per_dps(4),
        lambda: qf_eval.mag_lsb_per_gauss(8),
        lambda: qf_eval.accel_lsb_per_g(-1),
    ):
        with pytest.raises(CoreError, match="scale table"):
            bad()
