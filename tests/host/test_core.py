"""strapdown.core: the core library built into the package, and its one binding."""

import importlib.util
import json
import os
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

from strapdown import core
from strapdown.log import format as lf

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_default_blob_matches_the_paper():
    blob = core.default_settings_blob()
    assert len(blob) == core.settings_blob_size() == lf.SETTINGS_SIZE
    s = lf.decode_settings(blob)
    assert s["cf_alpha"] == pytest.approx(0.95, abs=1e-4)
    assert s["kf_r_deg2"] == pytest.approx(0.03) and s["movmean_taps"] == 10 and s["sample_rate_hz"] == 250


def test_fixed_replay_is_deterministic_and_close_to_reference():
    rng = np.random.default_rng(0)
    n = 2000
    d = {
        "accel": (rng.normal(0, 40, (n, 3)) + [0, 0, -16384]).astype(np.int16),
        "gyro": rng.normal(0, 7, (n, 3)).astype(np.int16),
        "mag": (rng.normal(0, 2, (n, 3)) + [250, 0, -190]).astype(np.int16),
        "mag_fresh": np.ones(n, np.uint8),
    }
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
    assert core.library_path() == lib1 and os.path.getmtime(lib1) == m1  # up to date: no rebuild
    os.utime(lib1, (m1 - 100, m1 - 100))  # a source is now newer than the library
    os.utime(src / "sd_cf.cpp", (m1, m1))
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(core.CoreError, match="compiler"):
        core.library_path()
    # (the failed attempt shows it rebuilds when a source is newer; a second real compile
    # would only cost test time)
    assert os.path.exists(lib1)  # the old library was not clobbered
    os.remove(lib1)


def test_missing_sources_give_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("STRAPDOWN_CORE_SRC", str(tmp_path))
    with pytest.raises(core.CoreError, match="core sources not found"):
        core.library_path()


def _setup_module():
    """host/setup.py as a module (its setup() call is guarded by __name__ == '__main__')."""
    spec = importlib.util.spec_from_file_location("strapdown_setup", ROOT / "host" / "setup.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_library_exports_every_function_the_binding_uses():
    """MSVC exports only what setup.py lists (the headers' extern "C" functions)."""
    setup = _setup_module()
    exported = set(setup.c_api_names(setup.core_dir()))
    assert set(core.BOUND_FUNCTIONS) <= exported, set(core.BOUND_FUNCTIONS) - exported
    assert setup.LIB_NAME == core.LIB_NAME


def test_the_packaged_library_is_used_without_a_compiler(monkeypatch):
    monkeypatch.delenv("STRAPDOWN_CORE_SRC", raising=False)
    monkeypatch.setenv("PATH", "/nonexistent")
    assert core.library_path() == core.packaged_library()
    assert core.packaged_library().startswith(os.path.dirname(core.__file__))


def test_a_stale_packaged_library_is_an_error(tmp_path, monkeypatch):
    monkeypatch.delenv("STRAPDOWN_CORE_SRC", raising=False)
    src = tmp_path / "core"
    src.mkdir()
    (src / "sd_cf.cpp").write_text("// newer than the library\n")
    t = os.path.getmtime(core.packaged_library()) + 100
    os.utime(src / "sd_cf.cpp", (t, t))
    monkeypatch.setattr(core, "_CHECKOUT_CORE", str(src))
    with pytest.raises(core.CoreError, match="older than the sources"):
        core.library_path()


def test_the_core_is_strict_cxx11():
    """No GNU extension outside the guarded AVR / __GNUC__ paths (the wheel is built by
    MSVC on Windows): g++ -std=c++11 -pedantic-errors accepts every core source."""
    cpp = sorted(str(p) for p in (ROOT / "firmware" / "lib" / "strapdown").glob("*.cpp"))
    r = subprocess.run(
        ["g++", "-std=c++11", "-pedantic-errors", "-Wvla", "-fsyntax-only", *cpp],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr[-2000:]


def test_qf_batch_is_deterministic_and_checks_shapes():
    n = 500
    raw = {
        "rate_hz": 250,
        "accel_lsb": np.tile([0, 0, -16384], (n, 1)),
        "gyro_lsb": np.zeros((n, 3)),
        "mag_lsb": np.tile([250, 0, -190], (n, 1)),
        "mag_fresh": np.ones(n),
    }
    q1, st1, q14 = core.qf_batch(raw)
    q2, st2, _ = core.qf_batch(raw)
    assert np.array_equal(q1, q2) and np.array_equal(st1, st2) and q14.dtype == np.int16
    assert abs(np.linalg.norm(q1[-1]) - 1) < 0.01
    qr, _, _ = core.qf_batch(raw, fixed=False)
    assert np.max(np.abs(qr[-1] - q1[-1])) < 0.01
    assert len(core.qf_default_blob()) == 32 and core.qf_state_size() > 0
    with pytest.raises(core.CoreError, match="n x 3"):
        core.qf_batch(dict(raw, gyro_lsb=np.zeros((n, 2))))


def test_qf_batch_gives_the_bias_it_learns_at_rest():
    # still board, a 0.3 deg/s gyro offset on every axis (below rest_th): the filter detects rest
    # and learns it, fixed point and double reference alike; the estimate is per sample, deg/s
    n = 250 * 12
    lsb_per_dps = core.gyro_lsb_per_dps(0)
    raw = {
        "rate_hz": 250,
        "accel_lsb": np.tile([0, 0, -16384], (n, 1)),
        "gyro_lsb": np.tile(np.round(np.array([0.3, -0.3, 0.3]) * lsb_per_dps), (n, 1)),
        "mag_lsb": np.tile([250, 0, -190], (n, 1)),
        "mag_fresh": np.ones(n),
    }
    _, st, q14, bias = core.qf_batch(raw, gyro_bias=True)
    assert bias.shape == (n, 3) and np.all(bias[0] == 0)
    np.testing.assert_array_equal(q14, core.qf_batch(raw)[2])  # the same run
    assert (st[-1] & 4) != 0  # SD_QF_ST_REST
    np.testing.assert_allclose(bias[-1], [0.3, -0.3, 0.3], atol=0.01)
    _, _, _, bias_ref = core.qf_batch(raw, fixed=False, gyro_bias=True)
    np.testing.assert_allclose(bias_ref[-1], bias[-1], atol=0.005)


def test_the_wheel_smoke_expectations_are_current():
    """tests/data/golden_v1.replay.json (what every platform's wheel must reproduce) is what
    this core computes; regenerate with `python .ci/wheel_smoke.py --write ...`."""
    spec = importlib.util.spec_from_file_location("wheel_smoke", ROOT / ".ci" / "wheel_smoke.py")
    smoke = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(smoke)
    got = smoke.observe(str(ROOT / "tests" / "data" / "golden_v1.bin"))
    got.pop("core_library")
    expected = json.loads((ROOT / "tests" / "data" / "golden_v1.replay.json").read_text())
    assert got == expected
    assert expected["checks"]["blocks"] and expected["checks"]["replay"] is False  # a test vector
    assert any(p is not None for p in expected["baro_pa"])
