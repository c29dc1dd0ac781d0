"""Allan deviation, PSD, calibration fits (strapdown.analysis) on synthetic data."""

import numpy as np
import pytest

from strapdown import analysis


def test_allan_white_noise_slope_and_arw():
    rate = 250.0
    sigma = 0.05  # deg/s per sample
    x = np.random.default_rng(0).normal(0, sigma, (250 * 600, 1))
    taus, ad = analysis.allan_deviation(x, rate)
    ad = ad[:, 0]
    sel = (taus > 0.05) & (taus < 20)
    slope = np.polyfit(np.log10(taus[sel]), np.log10(ad[sel]), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.05)
    n_true = sigma / np.sqrt(rate)  # random walk coefficient, deg/sqrt(s)
    p = analysis.allan_noise_params(taus, ad)
    assert p["random_walk"] == pytest.approx(n_true, rel=0.1)


def test_psd_finds_known_frequency_and_parseval():
    rate = 250.0
    t = np.arange(int(rate * 80)) / rate
    x = 2.0 * np.sin(2 * np.pi * 3.7 * t) + np.random.default_rng(1).normal(0, 0.3, len(t))
    f, p = analysis.welch_psd(x, rate)
    peaks = analysis.dominant_frequencies(f, p, 1)
    assert peaks[0][0] == pytest.approx(3.7, abs=0.05)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.1)


def test_hard_iron_and_ellipsoid_fit_recover_distortion():
    rng = np.random.default_rng(2)
    u = rng.normal(size=(3000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    soft = np.array([[1.2, 0.05, 0.0], [0.05, 0.9, 0.02], [0.0, 0.02, 1.05]])
    c = np.array([120.0, -80.0, 40.0])
    m = (u * 300) @ soft.T + c + rng.normal(0, 1.0, u.shape)
    fit = analysis.ellipsoid_fit(m)
    np.testing.assert_allclose(fit["center"], c, atol=2.0)
    corr = (m - fit["center"]) @ fit["soft_iron"].T
    r = np.linalg.norm(corr, axis=1)
    assert r.std() / r.mean() < 0.01
    assert fit["residual_rel_rms"] < 0.01
    # eq. 10 is exact for the centre of a sphere sampled all around
    sph = u * 300 + c
    np.testing.assert_allclose(analysis.hard_iron(sph), c, atol=3.0)


def test_ellipsoid_fit_rejects_degenerate_points():
    with pytest.raises(ValueError):
        analysis.ellipsoid_fit(np.zeros((5, 3)))


def test_rest_segment_and_static_calibration():
    rate = 250
    rng = np.random.default_rng(3)
    n = rate * 80
    gyr = rng.normal(0, 0.05, (n, 3)) + [1.5, -0.7, 0.3]
    acc = rng.normal(0, 0.002, (n, 3)) + [0.02, -0.01, -1.0]
    move = slice(rate * 65, n)
    gyr[move] += 30 * np.sin(np.arange(n - rate * 65) / 40.0)[:, None]
    acc[move] += 0.3 * np.sin(np.arange(n - rate * 65) / 30.0)[:, None]
    seg = analysis.find_rest_segment(gyr, acc, rate, min_seconds=30)
    assert seg is not None and seg[0] <= rate and rate * 63 <= seg[1] <= rate * 65
    lsb_dps, lsb_g = 131.0, 16384.0
    cal = analysis.static_calibration(gyr[seg[0] : seg[1]] * lsb_dps, acc[seg[0] : seg[1]] * lsb_g, lsb_g)
    np.testing.assert_allclose(cal["gyro_bias_lsb"], np.array([1.5, -0.7, 0.3]) * lsb_dps, atol=1.0)
    np.testing.assert_allclose(cal["accel_offset_lsb"], np.array([0.02, -0.01, 0.0]) * lsb_g, atol=2.0)


def test_rmse_wraps_heading():
    est = np.array([[179.0, 0, 179.0], [-179.0, 0, -179.0]])
    tru = np.array([[-179.0, 0, -179.0], [179.0, 0, 179.0]])
    np.testing.assert_allclose(analysis.rmse_deg(est, tru), [2.0, 0.0, 2.0])
