"""strapdown calibrate: known offsets recovered from synthetic rest / rotation logs."""

import json

import hostlog_util as u
import numpy as np

from strapdown import cli


def test_static_recovers_gyro_bias_and_accel_offsets(tmp_path, capsys):
    path, _ = u.rest_log(
        str(tmp_path),
        seconds=40,
        gyro_bias_lsb=(120, -45, 30),
        accel_offset_lsb=(300, -200, 150),
        move_after_s=25,
    )
    out = tmp_path / "calib.json"
    assert cli.main(["calibrate", path, "--static", "-o", str(out)]) == 0
    c = json.loads(out.read_text())
    np.testing.assert_allclose(c["gyro_bias_lsb"], [120, -45, 30], atol=1.5)
    np.testing.assert_allclose(c["accel_offset_lsb"], [300, -200, 150], atol=3)
    assert c["static"]["gravity_axis"] == "z" and c["static"]["gravity_sign"] == -1
    assert c["static"]["rest_segment_s"][1] <= 25.1
    assert "shorter than the paper's 60 s" in capsys.readouterr().out


def test_static_without_rest_is_a_clear_error(tmp_path, capsys):
    path, _ = u.rest_log(str(tmp_path), seconds=12, move_after_s=1)
    assert cli.main(["calibrate", path, "--static", "-o", str(tmp_path / "c.json")]) == 1
    assert "no rest segment" in capsys.readouterr().err


def test_mag_recovers_hard_and_soft_iron(tmp_path):
    soft = np.array([[1.15, 0.04, 0.0], [0.04, 0.92, 0.0], [0.0, 0.0, 1.0]])
    path, _ = u.mag_rotation_log(str(tmp_path), hard_iron_lsb=(80, -120, 45), soft=soft)
    out = tmp_path / "calib.json"
    assert cli.main(["calibrate", path, "--mag", "-o", str(out)]) == 0
    c = json.loads(out.read_text())
    np.testing.assert_allclose(c["mag"]["ellipsoid_center_lsb"], [80, -120, 45], atol=3)
    assert c["mag"]["fit_residual_rel_rms"] < 0.01
    w = np.array(c["mag_soft_iron_q14"]).reshape(3, 3) / 16384
    # the correction makes the distorted field spherical: w @ soft is a scaled rotation
    m = w @ soft
    sv = np.linalg.svd(m, compute_uv=False)
    assert sv.max() / sv.min() < 1.02
    assert (tmp_path / "calib-mag-fit.png").exists()


def test_mag_hard_iron_only(tmp_path):
    path, _ = u.mag_rotation_log(str(tmp_path), hard_iron_lsb=(-60, 33, 140))
    out = tmp_path / "calib.json"
    assert cli.main(["calibrate", path, "--mag", "--no-soft-iron", "-o", str(out)]) == 0
    c = json.loads(out.read_text())
    np.testing.assert_allclose(c["mag_hard_iron_lsb"], [-60, 33, 140], atol=6)  # eq. 10 on sampled extremes
    assert "mag_soft_iron_q14" not in c
