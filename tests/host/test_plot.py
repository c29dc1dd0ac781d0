"""strapdown plot: the paper's figures as readable PNG files."""

import os

import hostlog_util as u
import pytest

from strapdown import cli


@pytest.fixture(scope="module")
def motion(tmp_path_factory):
    d = tmp_path_factory.mktemp("plot")
    path, truth, _, _ = u.motion_log(str(d), seconds=10)
    return path, truth


def test_plot_writes_the_papers_figures(motion, tmp_path, capsys):
    path, truth = motion
    out = tmp_path / "figs"
    assert cli.main(["plot", path, "-o", str(out), "--truth", truth]) == 0
    names = sorted(os.listdir(out))
    for f in (
        "fig03_mag_hard_iron.png",
        "fig04_raw_time_histories.png",
        "fig05_gyro_moving_mean.png",
        "fig06_euler_methods.png",
        "fig08_cf_kf_quat.png",
        "fig09_pitch_zoom.png",
        "fig10_sensors_vs_treated.png",
        "fig11_accel_ned.png",
        "fig12_error_vs_truth.png",
    ):
        assert f in names
        with open(out / f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
        assert os.path.getsize(out / f) > 10000


def test_plot_without_truth_and_bad_output(motion, tmp_path, capsys):
    path, _ = motion
    assert cli.main(["plot", path, "-o", str(tmp_path / "f")]) == 0
    assert not (tmp_path / "f" / "fig12_error_vs_truth.png").exists()
    (tmp_path / "file").write_text("x")
    assert cli.main(["plot", path, "-o", str(tmp_path / "file")]) == 1
    assert "not a directory" in capsys.readouterr().err
