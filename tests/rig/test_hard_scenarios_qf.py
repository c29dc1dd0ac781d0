"""The harder strapdown.sim scenarios (docs/scenarios.md "Harder scenarios") through the qf image
on the virtual rig, evaluated like the recordings (strapdown.evaluate): translation (1-3 Hz, up to
2.5 g), a magnet that approaches and stays, machine vibration with 4-12 g shocks, and motion
without rest (90 s of long-motion).

Per scenario: lossless logging and bit-exact replay, VQF on the logged data within its measured
accuracy (the truth holds), the on-board qf within 1.25 x VQF on the same logged samples (the
goal) and under its regression bound (measured + 10 %, docs/quaternion-filter.md), and, where
the scenario ends at rest, a standing error after the motion below 3 deg (the goal) and its
regression bound, and rest detected again after the motion.
"""

import pytest
from test_firmware_helpers import RIG_BIN
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

# name -> (seconds, qf RMSE bound, VQF RMSE bound, qf standing-error bound or None) in deg;
# measured on the rig (17 Dec 2026, current firmware) qf / VQF / qf standing: translation
# 0.868 / 0.842 / 0.840, magnet 0.617 / 2.123 / 0.650, shocks 0.978 / 0.957 / 0.886,
# long-motion (90 s) 0.940 / 0.825 / -; bounds = measured + 10 %
HARD = {
    "translation": (50.0, 0.96, 0.93, 0.93),
    "magnet": (60.0, 0.68, 2.34, 0.72),
    "shocks": (40.0, 1.08, 1.06, 0.98),
    "long-motion": (90.0, 1.04, 0.91, None),
}
# fixed point vs its double reference: the goal (0.1 deg rms) where the reference converges;
# long-motion: the two decide the edges of its field disturbances differently on a few
# readings and hold different headings through them (measured 0.321 deg; + 10 %)
FIXED_VS_REF_MAX_DEG = {
    "translation": 0.1,
    "magnet": 0.1,
    "shocks": 0.1,
    "long-motion": 0.36,
}
SENSORS_END_MAX_DEG = 1.0  # the sensors' own attitude at the final rest (measured 0.66-0.82)
QF_VS_VQF_MAX = 1.25  # the goal: total RMSE <= 1.25 x VQF on the same samples
STANDING_MAX_DEG = 3.0  # the goal: no standing error above 3 deg after the motion
REST_AFTER_MOTION_MIN = 0.5  # measured 0.65-0.77 of the rest after the motion


@pytest.fixture(scope="module")
def hard(qf_image, tmp_path_factory):  # noqa: F811
    pytest.importorskip("vqf")
    pytest.importorskip("ahrs")
    from concurrent.futures import ThreadPoolExecutor

    from strapdown import evaluate as E
    from strapdown.sim import make_scenario

    data = tmp_path_factory.mktemp("hard")
    out = tmp_path_factory.mktemp("rig")
    for name, (secs, *_) in HARD.items():
        make_scenario(name, seconds=secs, seed=0).write(str(data / name))
    with ThreadPoolExecutor(max_workers=2) as pool:
        futs = {
            n: pool.submit(
                E.evaluate_recording,
                str(data / n),
                True,
                str(out / n),
                str(QF_ELF),
                str(RIG_BIN),
            )
            for n in sorted(HARD, key=lambda n: -HARD[n][0])
        }
        return {n: f.result() for n, f in futs.items()}


@pytest.fixture(params=sorted(HARD))
def run(request, hard):
    return request.param, hard[request.param]


def test_lossless_and_bit_exact(run):
    name, r = run
    assert r["lost_samples"] == 0 and r["qf_replay_equal"] == 1, (name, r)


def test_fixed_point_near_its_reference(run):
    name, r = run
    assert r["qf_onboard_vs_ref_rmse_deg"] < FIXED_VS_REF_MAX_DEG[name], (
        name,
        r["qf_onboard_vs_ref_rmse_deg"],
    )


def test_vqf_confirms_the_truth(run):
    name, r = run
    bound = HARD[name][2]
    assert r["methods"]["vqf"]["rmse_deg"] < bound, (name, r["methods"]["vqf"])


def test_onboard_qf_rmse_bound(run):
    name, r = run
    bound = HARD[name][1]
    qf = r["methods"]["qf_onboard"]["rmse_deg"]
    assert qf < bound, (name, r["methods"]["qf_onboard"])
    assert qf <= QF_VS_VQF_MAX * r["methods"]["vqf"]["rmse_deg"], (
        name,
        qf,
        r["methods"]["vqf"],
    )


def test_standing_error_and_rest_after_the_motion(run):
    name, r = run
    bound = HARD[name][3]
    if bound is None:
        assert r["rest_true_fraction"] < 0.02, r["rest_true_fraction"]  # long-motion: no rest at all
        return
    end = r["methods"]["qf_onboard"]["end_standing_deg"]
    assert end < min(bound, STANDING_MAX_DEG), (name, r["methods"]["qf_onboard"])
    # the floor: the simulated sensors at rest agree with the truth (their datasheet errors)
    assert r["sensors_end_standing_deg"] < SENSORS_END_MAX_DEG, (
        name,
        r["sensors_end_standing_deg"],
    )
    assert r["qf_rest_detected_after_motion"] > REST_AFTER_MOTION_MIN, (
        name,
        r["qf_rest_detected_after_motion"],
    )
