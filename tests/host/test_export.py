"""strapdown export: CSV with the paper's columns, NPZ round trip, HDF5 clear error."""

import csv

import hostlog_util as u
import numpy as np
import pytest

from strapdown import cli, read_log


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    return u.motion_log(str(tmp_path_factory.mktemp("export")), seconds=4)[0]


def test_csv_has_paper_columns_and_values(log_path, tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert cli.main(["export", log_path, "-o", str(out)]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    for c in ("time_s", "ax_mps2", "gz_dps", "mz_gauss", "cf_roll_deg", "kf_heading_deg"):
        assert c in head
    assert len(rows) == 1 + 1000
    log = read_log(log_path)
    vals = np.array(rows[1:], float)
    np.testing.assert_allclose(vals[:, head.index("gx_dps")], log.gyro_dps[:, 0], atol=1e-4)
    np.testing.assert_allclose(vals[:, head.index("kf_pitch_deg")], log.kf_deg[:, 1], atol=1e-4)
    np.testing.assert_allclose(vals[:, head.index("time_s")], log.time_s, atol=1e-6)


def test_npz_round_trip(log_path, tmp_path):
    out = tmp_path / "x.npz"
    assert cli.main(["export", log_path, "-o", str(out)]) == 0
    z = np.load(out)
    log = read_log(log_path)
    assert np.array_equal(z["raw_accel"], log.records["accel"])
    assert np.array_equal(z["raw_cf"], log.records["cf"])
    assert bytes(z["settings_blob"]) == log.header.settings_blob


def test_hdf5_needs_h5py(log_path, tmp_path, capsys):
    try:
        import h5py  # noqa: F401
    except ImportError:
        assert cli.main(["export", log_path, "-o", str(tmp_path / "x.h5")]) == 1
        assert "h5py" in capsys.readouterr().err
    else:
        assert cli.main(["export", log_path, "-o", str(tmp_path / "x.h5")]) == 0


def test_export_into_missing_directory_is_a_clear_error(log_path, tmp_path, capsys):
    assert cli.main(["export", log_path, "-o", str(tmp_path / "no" / "x.csv")]) == 1
    assert "does not exist" in capsys.readouterr().err
