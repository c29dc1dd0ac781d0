"""The vibration quantity (analysis.vibration_check, `analyze --truth`): NED acceleration error
per axis and whether the true vibration frequencies are found, on synthetic signals with known
answers and on a log with ground truth."""

import json

import hostlog_util as u
import numpy as np
import pytest

from strapdown import analysis, cli, core

RATE = 250.0
T = np.arange(0, 60, 1 / RATE)


def _true_ned():
    n = 0.3 * np.sin(2 * np.pi * 0.5 * T) + 0.1 * np.sin(2 * np.pi * 1.7 * T)
    e = 0.2 * np.sin(2 * np.pi * 0.8 * T)
    d = np.zeros_like(T)  # no vertical vibration
    return np.column_stack([n, e, d])


def test_a_close_estimate_finds_the_true_frequencies():
    tru = _true_ned()
    est = tru + np.random.default_rng(0).normal(0, 0.02, tru.shape)
    v = analysis.vibration_check(est, tru, RATE)
    assert v["found"] is True
    assert np.allclose(v["rms_error_mps2"], 0.02, atol=0.003)
    ax = {a["axis"]: a for a in v["axes"]}
    assert ax["down"]["found"] is None  # nothing to find on a still axis
    assert any(abs(f - 0.5) < 0.05 for f in ax["north"]["true_hz"])
    assert any(abs(f - 1.7) < 0.1 for f in ax["north"]["true_hz"])


def test_leaked_gravity_with_a_spurious_dominant_peak_is_not_found():
    tru = _true_ned()
    est = tru.copy()
    est[:, 0] += 2.0 * np.sin(2 * np.pi * 0.11 * T)  # a tilt error oscillating at 0.11 Hz leaks g
    v = analysis.vibration_check(est, tru, RATE)
    assert v["found"] is False
    assert v["rms_error_mps2"][0] > 1.3


def test_a_missing_true_peak_is_not_found():
    tru = _true_ned()
    est = tru.copy()
    est[:, 1] = 0.0
    assert analysis.vibration_check(est, tru, RATE)["found"] is False


@pytest.mark.skipif(not core.available()[0], reason="core library unavailable")
def test_analyze_truth_reports_the_ned_error_per_method(tmp_path, capsys):
    path, truth, _, _ = u.motion_log(str(tmp_path), seconds=20)
    assert cli.main(["analyze", path, "--truth", truth, "--json", "--no-external"]) == 0
    rep = json.loads(capsys.readouterr().out)
    vib = rep["vibration"]
    for k in ("kf", "cf", "onboard_kf", "onboard_cf", "gyro_integration", "truth_attitude"):
        assert len(vib[k]["rms_error_mps2"]) == 3 and vib[k]["found"] in (True, False, None), k
    # the true attitude is the floor; the drifting gyro integration leaks gravity
    assert max(vib["truth_attitude"]["rms_error_mps2"]) < max(vib["gyro_integration"]["rms_error_mps2"])
    assert cli.main(["analyze", path, "--truth", truth, "--no-external"]) == 0
    assert "NED acceleration error rms" in capsys.readouterr().out
