"""strapdown noise: Allan deviation of a rest log with known white noise."""

import json

import hostlog_util as u
import numpy as np
import pytest

from strapdown import cli


def test_noise_reports_known_arw_and_kalman_constants(tmp_path, capsys):
    path, arrays = u.rest_log(str(tmp_path), seconds=120)
    assert cli.main(["noise", path, "--json", "--png", str(tmp_path / "allan.png")]) == 0
    rep = json.loads(capsys.readouterr().out)
    sigma_dps = 7 / 131.0  # white noise of the fixture, per sample
    arw = sigma_dps / np.sqrt(250)  # deg / sqrt(s)
    for ax in "xyz":
        assert rep["axes"][ax]["gyro_arw_deg_per_sqrt_s"] == pytest.approx(arw, rel=0.15)
        assert rep["axes"][ax]["gyro_std_dps"] == pytest.approx(sigma_dps, rel=0.05)
    k = rep["kalman"]
    assert k["Q_angle_deg2_per_s"] == pytest.approx(arw**2, rel=0.3)
    assert 0 < k["R_deg2"] < k["R_deg2_without_movmean"]
    assert (tmp_path / "allan.png").exists()


def test_noise_text_output(tmp_path, capsys):
    path, _ = u.rest_log(str(tmp_path), seconds=20)
    assert cli.main(["noise", path]) == 0
    out = capsys.readouterr().out
    assert "Kalman R" in out and "deg/rt-h" in out
