"""`preset recommended` on the virtual rig: the qf image runs the riser family's hardest member
(5 cm heave at 2 Hz over the sway and surge) after `preset recommended`, with the scenario's
static calibration sent as `set` commands; the logged CF / KF are the firmware's own.

Checks: the log header carries the constants the host reads from the core
(evaluate.recommended_filter_settings), the host's replay with them gives the logged figures
exactly, and the riser preset's total RMSE stays under its regression bound (measured
17 Dec 2026: CF 3.34, KF 7.72 deg; the paper preset on the same member: CF 24.0, KF 17.7;
docs/tuning.md "`preset paper` against `preset recommended`"); bounds = measured + 10 %.
"""

import pytest
from test_firmware_helpers import RIG_BIN
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

MEMBER = "riser-0.05m-2hz"
CF_BOUND_DEG = 3.7
KF_BOUND_DEG = 8.5


@pytest.fixture(scope="module")
def riser_run(qf_image, tmp_path_factory):  # noqa: F811
    from strapdown import evaluate as E
    from strapdown.log import format as lf
    from strapdown.log import read_log
    from strapdown.sim import make_scenario
    from strapdown.sim.scenarios import riser_family

    opts = dict(riser_family())[MEMBER]
    rec = tmp_path_factory.mktemp("riser") / MEMBER
    make_scenario("riser", seed=0, **opts).write(str(rec))
    out = tmp_path_factory.mktemp("rig")
    mp = pytest.MonkeyPatch()
    plain = E.recording_commands
    mp.setattr(E, "recording_commands", lambda meta: ["preset recommended"] + plain(meta))
    try:
        r = E.evaluate_recording(str(rec), True, str(out), str(QF_ELF), str(RIG_BIN))
    finally:
        mp.undo()
    settings = lf.decode_settings(bytes(read_log(str(out / "log.bin")).header.settings_blob))
    return r, settings


def test_the_log_carries_the_preset_the_host_reads(riser_run):
    from strapdown import evaluate as E

    r, settings = riser_run
    assert r["commands"][0] == "preset recommended"
    assert r["lost_samples"] == 0, r
    want = E.recommended_filter_settings()
    assert {k: settings[k] for k in want} == want


def test_host_replay_with_the_preset_equals_the_logged_filters(riser_run):
    m = riser_run[0]["methods"]
    assert m["cf_onboard"]["rmse_deg"] == pytest.approx(m["cf_recommended"]["rmse_deg"], abs=1e-9)
    assert m["kf_onboard"]["rmse_deg"] == pytest.approx(m["kf_recommended"]["rmse_deg"], abs=1e-9)


def test_riser_preset_rmse_bounds(riser_run):
    m = riser_run[0]["methods"]
    assert m["cf_onboard"]["rmse_deg"] < CF_BOUND_DEG, m["cf_onboard"]
    assert m["kf_onboard"]["rmse_deg"] < KF_BOUND_DEG, m["kf_onboard"]
