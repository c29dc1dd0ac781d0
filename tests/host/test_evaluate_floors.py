"""The two floors `strapdown evaluate` prints beside the methods (docs/quaternion-filter.md
"Evaluation on recorded data"): the sensors' own attitude over the last rest against the
reference (the floor of every filter's standing error) and the NED acceleration error with the
reference's attitude (the floor of the vibration quantity). Both must follow the reference: a
reference turned by a known angle moves the first by that angle, and the second is what the
accelerometer's own errors leave (error-free sensors: only quantisation)."""

import numpy as np
import pytest

from strapdown import evaluate as E
from strapdown import methods as M
from strapdown.sim import make_scenario


@pytest.fixture(scope="module")
def static_raw(tmp_path_factory):
    d = tmp_path_factory.mktemp("static") / "static"
    make_scenario("static", seconds=8.0, seed=3, errors="none").write(str(d))
    sc = E.load_recording(str(d))
    return E.host_raw(sc, E.recording_commands(sc.meta))


def _rest(raw):
    t = raw["t_s"]
    rest = E.rest_mask(
        t,
        raw["truth_rate_dps"],
        raw["accel_lsb"].astype(float) / raw["lsb_per_g"],
        raw["gyro_lsb"].astype(float) / raw["lsb_per_dps"],
    )
    return rest


def test_sensors_end_floor_follows_the_reference(static_raw):
    raw = dict(static_raw)
    rest = _rest(raw)
    assert rest.mean() > 0.8  # a static scenario is at rest
    # the standing error is taken over the last rest after the last motion: one moving sample
    moved = rest.copy()
    moved[: len(rest) // 4] = False
    after = moved & (np.arange(len(rest)) > len(rest) // 4)
    exact = E.sensors_end_standing_deg(raw, moved, after)
    assert exact < 0.3, exact  # error-free sensors agree with the reference
    turn = M.euler_to_quat(np.array([[0.0, 0.0, 5.0]]))[0]  # the reference turned by 5 deg of heading
    raw["truth_quat"] = M.quat_mul(turn[None], np.asarray(raw["truth_quat"], float))
    turned = E.sensors_end_standing_deg(raw, moved, after)
    assert abs(turned - 5.0) < 0.5, turned


def test_sensors_end_floor_is_nan_without_a_final_rest(static_raw):
    rest = _rest(static_raw)
    assert np.isnan(E.sensors_end_standing_deg(static_raw, rest, np.zeros(len(rest), bool)))


def test_ned_floor_is_the_accelerometers_own_error(static_raw):
    r = E.evaluate_raw(static_raw)
    floor = np.sqrt(np.mean(np.square(r["ned_floor_rms_error_mps2"])))
    # error-free sensors at rest: only quantisation (1 LSB = 0.6 mm/s^2 at +-2 g) remains
    assert floor < 0.01, floor
    qf = np.sqrt(np.mean(np.square(r["methods"]["qf_onboard"]["ned_rms_error_mps2"])))
    assert qf >= floor - 1e-3, (qf, floor)
    md = E.ned_markdown({"recordings": {"static": r}})
    assert "reference attitude" in md and f"{floor:.3f}" in md
