"""The harder scenarios of strapdown.sim (docs/scenarios.md "Harder scenarios") are what their
descriptions say: the linear accelerations, the magnet's field, the vibration and shocks, the
absence of rest; and the riser family spans its heave amplitudes and frequencies."""

import numpy as np
import pytest

from strapdown import sim
from strapdown.sim.scenarios import RISER_HEAVE_HZ, RISER_HEAVE_M, riser_family

G = 9.80665


def _still(sc, t0, t1):
    m = (sc.t_s >= t0) & (sc.t_s < t1)
    return np.abs(sc.rate_dps[m]).max() < 1e-6 and np.abs(sc.accel_ned_mps2[m]).max() < 1e-6


def test_translation_has_tens_of_seconds_of_1_to_3_g_with_rest_around():
    sc = sim.make_scenario("translation", seed=0, errors="none")
    a = np.linalg.norm(sc.accel_ned_mps2, axis=1) / G
    assert 2.3 < a.max() < 2.7
    assert (a > 1.0).sum() / sc.row_rate_hz > 20.0  # seconds above 1 g (measured 23.8)
    moving = sc.t_s[a > 0.2]
    assert moving[-1] - moving[0] > 30.0  # tens of seconds of strong motion
    assert _still(sc, 0.0, 8.0) and _still(sc, 42.0, 50.0)
    assert sc.meta["firmware_settings"] == ["set accel_range_g 4"]


def test_magnet_approaches_stays_inhomogeneous_and_leaves():
    sc = sim.make_scenario("magnet", seed=0, errors="none")
    d = np.linalg.norm(sc.mag_disturbance_gauss, axis=1)
    earth = np.linalg.norm(sc.meta["field_ned_gauss"])
    assert d[sc.t_s < 15].max() == 0 and d[sc.t_s > 53].max() == 0
    near = d > earth
    assert near.sum() / sc.row_rate_hz > 15.0  # the magnet's field exceeds Earth's for > 15 s
    stay = (sc.t_s > 23) & (sc.t_s < 44)
    assert d[stay].std() > 0.02  # varies while it stays (gradient, drift)
    rise = np.flatnonzero(d > 0.01)
    assert (
        sc.t_s[rise[0]] > 15 and sc.t_s[np.flatnonzero(d > earth)[0]] - sc.t_s[rise[0]] > 2.0
    )  # slow approach


def test_shocks_and_vibration():
    sc = sim.make_scenario("shocks", seed=0, errors="none")
    f = np.linalg.norm(sc.specific_force_g, axis=1)
    assert f.max() > 4.0  # shocks beyond the +-4 g range
    m = (sc.t_s > 10) & (sc.t_s < 30)
    x = sc.accel_ned_mps2[m, 0] - sc.accel_ned_mps2[m, 0].mean()
    spec = np.abs(np.fft.rfft(x))
    fr = np.fft.rfftfreq(len(x), 1.0 / sc.row_rate_hz)
    assert 25.0 <= fr[np.argmax(spec)] <= 60.0  # the machine vibration dominates
    assert _still(sc, 0.0, 4.0)


def test_long_motion_never_rests():
    sc = sim.make_scenario("long-motion", seconds=120, seed=0, errors="none")
    r = np.linalg.norm(sc.rate_dps, axis=1)
    win = sc.row_rate_hz
    slow = [r[i : i + win].max() < 2.0 for i in range(win, len(r) - win, win)]
    assert not any(slow)
    assert sc.meta["peak_rate_dps"] > 100 and sc.meta["peak_disturbance_gauss"] > 0.1


def test_riser_family_spans_heave_and_frequency():
    fam = riser_family()
    assert {o["heave_m"] for _, o in fam} == set(RISER_HEAVE_M)
    assert {o["heave_hz"] for _, o in fam} == set(RISER_HEAVE_HZ)
    for name, opts in fam:
        assert opts["heave_m"] * (2 * np.pi * opts["heave_hz"]) ** 2 <= G
        sc = sim.make_scenario("riser", seconds=20, seed=0, errors="none", **opts)
        z = sc.altitude_m - sc.altitude_m.mean()
        assert abs(np.abs(z).max() - opts["heave_m"]) < 0.2 * opts["heave_m"] + 0.05, name
    with pytest.raises(ValueError):
        sim.make_scenario("riser", heave_hz=1.0, nonsense=1)
