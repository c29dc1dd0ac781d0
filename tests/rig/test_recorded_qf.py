"""Real recorded motion through the qf image on the virtual rig: the four IMU_dataset excerpts
of tests/data/recordings (robot, up to 449 deg/s and 2 g; docs/quaternion-filter.md
"Evaluation on recorded data") converted to rig input, the settings of each recording sent
before `start`, then strapdown.evaluate on the log.

Per recording: lossless logging, the host replays the logged quaternion bit for bit, the fixed
point stays near its double reference, VQF on the logged raw data is as accurate as on the
host (the conversion and the truth alignment hold on the rig), and the on-board qf's total
RMSE stays under its regression bound: the rig figures plus 10 % (measured 17 Dec 2026 on the
current firmware, which configures the magnetometer again at every `start` and has other
cycle counts than the one the filter was tuned on: qf 4.13, 11.34, 7.29, 3.59 deg; VQF 6.00,
6.97, 5.92, 2.59). The goal, <= 1.25 x VQF, is met and asserted on V1000_Sequencia3 (0.69 x)
and V_300_Sequencia1 (1.23 x). Not met: V1000_Sequencia4 (1.63 x; 1.22 x on the firmware
the filter was tuned on, same filter) and eV50p_Sequencia2 (1.39 x; slow linear moves in the
disturbed field near the robot); docs/quaternion-filter.md.
"""

import os

import pytest
from test_firmware_helpers import RIG_BIN, ROOT
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

EXCERPTS = ROOT / "tests" / "data" / "recordings"
QF_BOUND_DEG = {
    "V1000_Sequencia3": 4.6,
    "V1000_Sequencia4": 12.5,
    "V_300_Sequencia1": 8.1,
    "eV50p_Sequencia2": 4.0,
}
# the goal (1.25 x VQF) where the current firmware meets it (V_300_Sequencia1 at 1.232 x)
QF_VS_VQF_MAX = {"V1000_Sequencia3": 1.25, "V_300_Sequencia1": 1.25}
VQF_BOUND_DEG = {
    "V1000_Sequencia3": 6.6,
    "V1000_Sequencia4": 7.7,
    "V_300_Sequencia1": 6.6,
    "eV50p_Sequencia2": 2.9,
}
# measured 0.013 / 0.011 / 0.236 / 0.008 deg rms. V_300_Sequencia1: the fixed point and its
# double reference decide a magnetometer disturbance differently on a few readings
# (docs/quaternion-filter.md: the largest of the 24 public recordings); + 25 %
FIXED_VS_REF_MAX_DEG = 0.3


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
                E.evaluate_recording, d, True, str(out / os.path.basename(d)), str(QF_ELF), str(RIG_BIN)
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
    assert r["qf_onboard_vs_ref_rmse_deg"] < FIXED_VS_REF_MAX_DEG, (name, r["qf_onboard_vs_ref_rmse_deg"])


def test_vqf_on_the_logged_data_confirms_the_truth(rec):
    name, r = rec
    assert r["methods"]["vqf"]["rmse_deg"] < VQF_BOUND_DEG[name], (name, r["methods"]["vqf"])


def test_onboard_qf_rmse_bound(rec):
    name, r = rec
    qf = r["methods"]["qf_onboard"]["rmse_deg"]
    assert qf < QF_BOUND_DEG[name], (name, r["methods"]["qf_onboard"])
    if name in QF_VS_VQF_MAX:
        assert qf <= QF_VS_VQF_MAX[name] * r["methods"]["vqf"]["rmse_deg"], (name, qf, r["methods"]["vqf"])
