"""Real recorded motion through the qf image on the virtual rig: the four IMU_dataset excerpts
of tests/data/recordings (robot, up to 449 deg/s and 2 g; docs/quaternion-filter.md
"Evaluation on recorded data") converted to rig input, the settings of each recording sent
before `start`, then strapdown.evaluate on the log.

Per recording: lossless logging, the host replays the logged quaternion bit for bit, the fixed
point stays near its double reference, VQF on the logged raw data is as accurate as on the
host (the conversion and the truth alignment hold on the rig), and the on-board qf's total
RMSE stays under the bound. The bounds are the figures of the current filter plus 25 %
(measured 17 Dec 2026: 8.01, 7.56, 7.38, 4.99 deg); the goal is <= 1.25 x VQF
(5.52, 7.10, 5.90, 2.60 deg), which the filter does not meet yet (docs/quaternion-filter.md).
"""
import os

import pytest

from test_firmware_helpers import RIG_BIN, ROOT
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

EXCERPTS = ROOT / "tests" / "data" / "recordings"
QF_BOUND_DEG = {"V1000_Sequencia3": 10.0, "V1000_Sequencia4": 9.5, "V_300_Sequencia1": 9.2,
                "eV50p_Sequencia2": 6.3}
VQF_BOUND_DEG = {"V1000_Sequencia3": 6.9, "V1000_Sequencia4": 8.9, "V_300_Sequencia1": 7.4,
                 "eV50p_Sequencia2": 3.3}
FIXED_VS_REF_MAX_DEG = 0.3         # measured 0.18 / 0.12 / 0.02 / 0.02 deg rms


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
        futs = {os.path.basename(d): pool.submit(E.evaluate_recording, d, True, str(out / os.path.basename(d)),
                                                 str(QF_ELF), str(RIG_BIN)) for d in dirs}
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
    assert r["methods"]["qf_onboard"]["rmse_deg"] < QF_BOUND_DEG[name], (name, r["methods"]["qf_onboard"])
