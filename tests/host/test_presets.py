"""`preset paper` / `preset recommended`: the host reads the firmware's preset constants from the
core (sd_params.cpp through sd_settings_recommended_blob); analyze and evaluate use those."""

import numpy as np

from strapdown import analyze as A
from strapdown import core
from strapdown import evaluate as E
from strapdown.log import format as lf

FILTER_FIELDS = ("cf_alpha_q16", "kf_r_udeg2", "kf_q_angle_udeg2_per_s")


def test_recommended_differs_from_paper_only_in_the_cf_and_kf_constants():
    paper = lf.decode_settings(core.default_settings_blob())
    rec = lf.decode_settings(core.recommended_settings_blob())
    assert set(paper) == set(rec)
    changed = {k for k in paper if paper[k] != rec[k]}
    derived = {"cf_alpha", "kf_r_deg2", "kf_q_angle_deg2_per_s"}  # decode_settings' float views
    assert changed - derived == set(FILTER_FIELDS), changed
    # the riser sweep's values (docs/tuning.md): alpha 0.998, R 1 deg^2, Q_angle 0.0003 dt
    assert E.preset_constants(True) == (0.998, 1.0, 0.0003)
    assert E.preset_constants(False) == (0.95, 0.03, 0.001)


def test_analyze_and_evaluate_use_the_firmware_preset():
    alpha, r, q = E.preset_constants(True)
    p = A.params_for(None, "recommended")
    assert (p["alpha"], p["r_deg2"], p["q_angle_per_s"]) == (alpha, r, q)
    assert not p.get("kinematic")  # eq. 2 prediction, as on board
    assert E.recommended_filter_settings() == {
        k: lf.decode_settings(core.recommended_settings_blob())[k] for k in FILTER_FIELDS
    }
    # the sweep measures both presets and marks them
    assert alpha in E.SWEEP_ALPHA and (r, q) in E.SWEEP_KF
    sw = {
        "runs": ["a"],
        "cf": {a: [1.0] for a in E.SWEEP_ALPHA},
        "kf": {k: [1.0] for k in E.SWEEP_KF},
    }
    md = E.sweep_markdown(sw, "t")
    assert "| CF | alpha 0.998 (recommended) |" in md
    assert "| CF | alpha 0.95 (paper) |" in md
    assert "| KF | R 1.0, Q 0.0003 dt (recommended) |" in md
    assert "| KF | R 0.03, Q 0.001 dt (paper) |" in md


def test_paper_filters_replay_with_the_recommended_constants_differs_from_the_paper():
    # host-sampled raw data: a tilt held while the accelerometer sees a lateral push
    n, rate = 1500, 250
    t = np.arange(n) / rate
    acc = np.zeros((n, 3), np.int16)
    acc[:, 2] = 16384
    acc[:, 0] = (3000 * np.sin(2 * np.pi * 1.0 * t)).astype(np.int16)
    raw = {
        "gyro_range": 0,
        "accel_range": 0,
        "mag_gain": 0,
        "mag_kind": 0,
        "rate_hz": rate,
        "declination_bam16": 0,
        "accel_lsb": acc,
        "gyro_lsb": np.zeros((n, 3), np.int16),
        "mag_lsb": np.tile(np.array([300, 0, -500], np.int16), (n, 1)),
        "mag_fresh": np.ones(n, np.uint8),
    }
    cf_p, kf_p = E.paper_filters(raw, None, recommended=False)
    cf_r, kf_r = E.paper_filters(raw, None, recommended=True)
    # the 2 s accelerometer time constant follows the push far less than the paper's 76 ms
    half = n // 2
    assert np.std(cf_r[half:, 1]) < 0.2 * np.std(cf_p[half:, 1])
    assert np.std(kf_r[half:, 1]) < 0.5 * np.std(kf_p[half:, 1])
