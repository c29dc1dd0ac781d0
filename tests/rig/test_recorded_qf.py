"""Real recorded motion through the qf image on the virtual rig: the four IMU_dataset excerpts
of tests/data/recordings (robot, up to 449 deg/s and 2 g; docs/quaternion-filter.md
"Evaluation on recorded data") converted to rig input, the settings of each recording sent
before `start`, then strapdown.evaluate on the log.

Per recording: lossless logging, the host replays the logged quaternion bit for bit, the fixed
point stays near its double reference, VQF on the logged raw data is as accurate as on the
host (the conversion and the truth alignment hold on the rig), and the on-board qf's total
RMSE stays under its regression bound: the rig figures plus 10 % (measured 17 Dec 2026: qf
5.43, 5.79, 5.07, 3.96 deg; VQF 5.99, 6.94, 5.91, 2.59). The goal, <= 1.25 x VQF, is met and
asserted on V1000_Sequencia3 (0.91 x), V1000_Sequencia4 (0.83 x) and V_300_Sequencia1
(0.86 x). Not met: eV50p_Sequencia2 (1.53 x; slow linear moves in the disturbed field near the
robot); docs/quaternion-filter.md.
"""

import os

import pytest
from test_firmware_helpers import RIG_BIN, ROOT
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

EXCERPTS = ROOT / "tests" / "data" / "recordings"
QF_BOUND_DEG = {
    "V1000_Sequencia3": 6.0,
    "V1000_Sequencia4": 6.4,
    "V_300_Sequencia1": 5.6,
    "eV50p_Sequencia2": 4.4,
}
# the goal (1.25 x VQF) where the current firmware meets it
QF_VS_VQF_MAX = {
    "V1000_Sequencia3": 1.25,
    "V1000_Sequencia4": 1.25,
    "V_300_Sequencia1": 1.25,
}
VQF_BOUND_DEG = {
    "V1000_Sequencia3": 6.6,
    "V1000_Sequencia4": 7.7,
    "V_300_Sequencia1": 6.6,
    "eV50p_Sequencia2": 2.9,
}
# the goal: fixed point within 0.1 deg rms of its double reference (measured 0.008 / 0.013 /
# 0.051 / 0.009 deg; V_300_Sequencia1: the two decide a magnetometer disturbance differently
# on a few readings)
FIXED_VS_REF_MAX_DEG = 0.1


@pytest.fixture(scope="module")
def recorded(qf_image, tmp_path_factory):  # noqa: F811
    pytest.importorskip("vqf")
    pytest.importorskip("ahrs")
    from concurrent.futures import ThreadPoolExecutor

    from strapdown import evaluate as E
    from strapdown.sim import recordings as R

    data = tmp_path_factory.mktemp("recordings")
    R.convert_folder("excerpt", str(EXCERPTS), str(data), log=lambda s: None)
    out = tmp_path_factory.mktemp("rig")
    dirs = E.find_recordings(str(data))
    with ThreadPoolExecutor(max_workers=2) as pool:
        futs = {
            os.path.basename(d): pool.submit(
                E.evaluate_recording,
                d,
                True,
                str(out / os.path.basename(d)),
                str(QF_ELF),
                str(RIG_BIN),
            )
            for d in dirs
        }
        return {n: f.result() for n, f in futs.items()}


@pytest.fixture(params=sorted(QF_BOUND_DEG))
def rec(request, recorded):
    return request.param, recorded[request.param]


def test_all_excerpts_ran(recorded):
    assert set(recorded) == set(QF_BOUND_DEG)


def test_lossless_and_replayed_bit_exactly(rec):
    name, r = rec
    assert r["mode"] == "rig"
    assert r["lost_samples"] == 0, r
    assert r["records"] >= 0.95 * 250 * r["seconds"], r
    assert r["qf_replay_equal"] == 1, name
    assert r["qf_onboard_vs_ref_rmse_deg"] < FIXED_VS_REF_MAX_DEG, (
        name,
        r["qf_onboard_vs_ref_rmse_deg"],
    )


def test_vqf_on_the_logged_data_confirms_the_truth(rec):
    name, r = rec
    assert r["methods"]["vqf"]["rmse_deg"] < VQF_BOUND_DEG[name], (
        name,
        r["methods"]["vqf"],
    )


def test_onboard_qf_rmse_bound(rec):
    name, r = rec
    qf = r["methods"]["qf_onboard"]["rmse_deg"]
    assert qf < QF_BOUND_DEG[name], (name, r["methods"]["qf_onboard"])
    if name in QF_VS_VQF_MAX:
        assert qf <= QF_VS_VQF_MAX[name] * r["methods"]["vqf"]["rmse_deg"], (
            name,
            qf,
            r["methods"]["vqf"],
        )
