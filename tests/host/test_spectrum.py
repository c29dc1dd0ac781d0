"""strapdown spectrum: a known oscillation frequency is found in angles and NED accelerations."""

import json

import hostlog_util as u
import pytest

from strapdown import cli


def test_spectrum_finds_known_frequency(tmp_path, capsys):
    path, *_ = u.motion_log(str(tmp_path), seconds=40, amp_deg=(8.0, 0.5, 0.5), freq_hz=(1.5, 0.1, 0.1))
    assert cli.main(["spectrum", path, "--json", "--png", str(tmp_path / "psd.png")]) == 0
    rep = json.loads(capsys.readouterr().out)
    roll = rep["channels"]["roll_deg"]["peaks"][0]["freq_hz"]
    assert roll == pytest.approx(1.5, abs=0.05)
    assert (tmp_path / "psd.png").exists()
    assert cli.main(["spectrum", path]) == 0
    assert "dominant" in capsys.readouterr().out
