"""strapdown.core: building and binding the core's replay library."""
import os
import shutil

import numpy as np
import pytest

from strapdown import core
from strapdown.log import format as lf

pytestmark = pytest.mark.skipif(not core.available()[0], reason=f"core library: {core.available()[1]}")


def test_default_blob_matches_the_paper():
    blob = core.default_settings_blob()
    assert len(blob) == core.settings_blob_size() == lf.SETTINGS_SIZE
    s = lf.decode_settings(blob)
    assert s["cf_alpha"] == pytest.approx(0.95, abs=1e-4)
    assert s["kf_r_deg2"] == pytest.approx(0.03) and s["movmean_taps"] == 10 and s["sample_rate_hz"] == 250


def test_fixed_replay_is_deterministic_and_close_to_reference():
    rng = np.random.default_rng(0)
    n = 2000
    d = {"accel": (rng.normal(0, 40, (n, 3)) + [0, 0, -16384]).astype(np.int16),
         "gyro": rng.normal(0, 7, (n, 3)).astype(np.int16),
         "mag": (rng.normal(0, 2, (n, 3)) + [250, 0, -190]).astype(np.int16),
         "mag_fresh": np.ones(n, np.uint8)}
    a = core.replay_fixed(d)
    b = core.replay_fixed(d)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    r = core.replay_ref(d)
    assert np.max(np.abs(core.bam16_to_deg(a["cf_bam16"]) - r["cf_deg"])) < 0.1
    # segment replay starts from a fresh filter state
    c = core.replay_fixed(d, start=1000)
    assert c["cf_bam16"].shape == (1000, 3)


def test_bad_input_shapes_raise_a_clear_error():
    with pytest.raises(core.CoreError, match="n x 3"):
        core.replay_fixed({"accel": np.zeros((5, 2)), "gyro": np.zeros((5, 3)), "mag": np.zeros((5, 3))})


def test_rebuilds_when_sources_are_newer_and_reports_missing_compiler(tmp_path, monkeypatch):
    src = tmp_path / "core"
    shutil.copytree(core.core_source_dir(), src)
    monkeypatch.setenv("STRAPDOWN_CORE_SRC", str(src))
    lib1 = core.library_path()
    m1 = os.path.getmtime(lib1)
    assert core.library_path() == lib1 and os.path.getmtime(lib1) == m1      # up to date: no rebuild
    os.utime(lib1, (m1 - 100, m1 - 100))              # a source is now newer than the library
    os.utime(src / "sd_cf.cpp", (m1, m1))
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(core.CoreError, match="compiler"):
        core.library_path()
    # (the failed attempt shows it rebuilds when a source is newer; a second real compile
    # would only cost test time)
    assert os.path.exists(lib1)                        # the old library was not clobbered
    os.remove(lib1)


def test_missing_sources_give_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("STRAPDOWN_CORE_SRC", str(tmp_path))
    with pytest.raises(core.CoreError, match="core sources not found"):
        core.library_path()
