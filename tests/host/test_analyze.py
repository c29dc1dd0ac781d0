"""strapdown analyze / plot: the §4 comparison against ground truth for a known motion."""

import json

import hostlog_util as u
import pytest

from strapdown import cli


@pytest.fixture(scope="module")
def motion(tmp_path_factory):
    d = tmp_path_factory.mktemp("analyze")
    path, truth, _, _ = u.motion_log(str(d), seconds=20)
    return path, truth


def test_rmse_small_for_filters_and_large_for_gyro_integration(motion, capsys, tmp_path):
    path, truth = motion
    md = tmp_path / "r.md"
    assert cli.main(["analyze", path, "--truth", truth, "--json", "-o", str(md)]) == 0
    rep = json.loads(capsys.readouterr().out)
    r = rep["rmse"]
    for k in ("cf", "kf", "onboard_cf", "onboard_kf", "accel_mag"):
        assert max(r[k]["roll"], r[k]["pitch"], r[k]["heading"]) < 1.0, (k, r[k])
        assert r[k]["total_rms"] < 1.0
    assert r["gyro_integration"]["total_rms"] > r["kf"]["total_rms"]
    # float recomputation and onboard fixed point agree
    assert abs(r["cf"]["roll"] - r["onboard_cf"]["roll"]) < 0.05
    assert rep["truth_alignment"]["method"]
    text = md.read_text()
    assert "| Kalman filter (eqs. 22-33) |" in text


def test_sweep_and_presets(motion, capsys):
    path, truth = motion
    assert (
        cli.main(
            ["analyze", path, "--truth", truth, "--preset", "paper", "--sweep", "--no-external", "--json"]
        )
        == 0
    )
    rep = json.loads(capsys.readouterr().out)
    assert rep["params"]["alpha"] == 0.95
    alphas = [r["alpha"] for r in rep["sweep"] if r["filter"] == "cf"]
    assert 0.95 in alphas and len([r for r in rep["sweep"] if r["filter"] == "kf"]) >= 3


def test_analyze_without_truth_and_errors(motion, capsys, tmp_path):
    path, _ = motion
    assert cli.main(["analyze", path, "--no-external"]) == 0
    assert "final angles" in capsys.readouterr().out
    assert cli.main(["analyze", path, "--sweep"]) == 1
    assert cli.main(["analyze", path, "--truth", str(tmp_path / "none.npz")]) == 1
    assert "no such truth" in capsys.readouterr().err
