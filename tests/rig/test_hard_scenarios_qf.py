"""The harder strapdown.sim scenarios (docs/scenarios.md "Harder scenarios") through the qf image
on the virtual rig, evaluated like the recordings (strapdown.evaluate): translation (1-3 Hz, up to
2.5 g), a magnet that approaches and stays, machine vibration with 4-12 g shocks, and motion
without rest (90 s of long-motion).

Per scenario: lossless logging and bit-exact replay, VQF on the logged data within its measured
accuracy (the truth holds), the on-board qf within 1.25 x VQF on the same logged samples (the
goal) and under its regression bound (measured + 10 %, docs/quaternion-filter.md), and, where
the scenario ends at rest, a standing error after the motion below 3 deg (the goal) and its
regression bound, and rest detected again after the motion.
"""

import pytest
from test_firmware_helpers import RIG_BIN
from test_firmware_qf import QF_ELF, qf_image  # noqa: F401 (fixture)

# name -> (seconds, qf RMSE bound, VQF RMSE bound, qf standing-error bound or None) in deg;
# measured on the rig (17 Dec 2026, current firmware) qf / VQF / qf standing: translation
# 0.856 / 0.843 / 0.851, magnet 0.652 / 2.123 / 0.694, shocks 0.891 / 0.957 / 0.884,
# long-motion (90 s) 0.957 / 0.825 / -; bounds = measured + 10 %
HARD = {
    "translation": (50.0, 0.94, 0.93, 0.94),
    "magnet": (60.0, 0.72, 2.34, 0.76),
    "shocks": (40.0, 0.98, 1.06, 0.97),
    "long-motion": (90.0, 1.05, 0.91, None),
}
# fixed point vs its double reference: the goal (0.1 deg rms) where the reference converges;
# long-motion: the two decide the edges of its field disturbances differently on a few
# readings and hold different headings through them (measured 0.324 deg; + 10 %)
FIXED_VS_REF_MAX_DEG = {
    "translation": 0.1,
    "magnet": 0.1,
    "shocks": 0.1,
    "long-motion": 0.36,
}
SENSORS_END_MAX_DEG = 1.0  # the sensors' own attitude at the final rest (measured 0.66-0.82)
QF_VS_VQF_MAX = 1.25  # the goal: total RMSE <= 1.25 x VQF on the same samples
STANDING_MAX_DEG = 3.0  # the goal: no standing error above 3 deg after the motion
REST_AFTER_MOTION_MIN = 0.5  # measured 0.65-0.77 of the rest after the motion


@pytest.fixture(scope="module")
def hard(qf_image, tmp_path_factory):  # noqa: F811
    pytest.importorskip("vqf")
    pytest.importorskip("ahrs")
    from concurrent.futures import ThreadPoolExecutor

    from strapdown import evaluate as E
    from strapdown.sim import make_scenario

    data = tmp_path_factory.mktemp("hard")
    out = tmp_path_factory.mktemp("rig")
    for name, (secs, *_) in HARD.items():
        make_scenario(name, seconds=secs, seed=0).write(str(data / name))
    with ThreadPoolExecutor(max_workers=2) as pool:
        futs = {
            n: pool.submit(
                E.evaluate_recording,
                str(data / n),
                True,
                str(out / n),
                str(QF_ELF),
                str(RIG_BIN),
            )
            for n in sorted(HARD, key=lambda n: -HARD[n][0])
        }
        return {n: f.result() for n, f in futs.items()}


@pytest.fixture(params=sorted(HARD))
def run(request, hard):
    return request.param, hard[request.param]


def test_lossless_and_bit_exact(run):
    name, r = run
    assert r["lost_samples"] == 0 and r["qf_replay_equal"] == 1, (name, r)


def test_fixed_point_near_its_reference(run):
    name, r = run
    assert r["qf_onboard_vs_ref_rmse_deg"] < FIXED_VS_REF_MAX_DEG[name], (
        name,
        r["qf_onboard_vs_ref_rmse_deg"],
    )


def test_vqf_confirms_the_truth(run):
    name, r = run
    bound = HARD[name][2]
    assert r["methods"]["vqf"]["rmse_deg"] < bound, (name, r["methods"]["vqf"])


def test_onboard_qf_rmse_bound(run):
    name, r = run
    bound = HARD[name][1]
    qf = r["methods"]["qf_onboard"]["rmse_deg"]
    assert qf < bound, (name, r["methods"]["qf_onboard"])
    assert qf <= QF_VS_VQF_MAX * r["methods"]["vqf"]["rmse_deg"], (
        name,
        qf,
        r["methods"]["vqf"],
    )


def test_standing_error_and_rest_after_the_motion(run):
    name, r = run
    bound = HARD[name][3]
    if bound is None:
        assert r["rest_true_fraction"] < 0.02, r["rest_true_fraction"]  # long-motion: no rest at all
        return
    end = r["methods"]["qf_onboard"]["end_standing_deg"]
    assert end < min(bound, STANDING_MAX_DEG), (name, r["methods"]["qf_onboard"])
    # the floor: the simulated sensors at rest agree with the truth (their datasheet errors)
    assert r["sensors_end_standing_deg"] < SENSORS_END_MAX_DEG, (
        name,
        r["sensors_end_standing_deg"],
    )
    assert r["qf_rest_detected_after_motion"] > REST_AFTER_MOTION_MIN, (
        name,
        r["qf_rest_detected_after_motion"],
    )


# Bias re-acquired after motion: `translation` while the board warms by 0.2 C/s (10 C over
# the run), so the gyro bias moves by tempco x 10 C = 0.2 deg/s per axis during the motion,
# where the filter does not learn it; after the motion the filter must detect rest and
# learn the new bias. The logged quaternion is replayed bit for bit by the core, which also
# gives the filter's bias estimate after every sample (strapdown.core.qf_batch).
WARM_C_PER_S = 0.2
BIAS_STALE_MIN_DPS = 0.1  # at the end of the motion the estimate is this far off (measured 0.15-0.17)
BIAS_END_MAX_DPS = 0.03  # at the end of the final rest it is within this (measured 0.017-0.019)
# measured: qf RMSE 1.39 deg, standing error 1.88 deg; VQF 1.42 / 1.91 (its bias estimate in
# motion does no better here)


@pytest.fixture(scope="module")
def warming(qf_image, tmp_path_factory):  # noqa: F811
    from strapdown import evaluate as E
    from strapdown import sim
    from strapdown.log import read_log
    from strapdown.sim import make_scenario

    d = tmp_path_factory.mktemp("warm")
    sc = make_scenario(
        "translation", seconds=50.0, seed=0, environment={"temperature_slope_c_per_s": WARM_C_PER_S}
    )
    sc.write(str(d / "warm"))
    r = E.evaluate_recording(str(d / "warm"), True, str(d / "out"), str(QF_ELF), str(RIG_BIN))
    out = d / "out"
    log = read_log(str(out / "log.bin"))
    tr = sim.truth_at(log, str(out / "truth.npz"), str(out / "rig-report.json"))
    return sc.meta, r, log, tr


def test_bias_reacquired_after_motion_while_warming(warming):
    import numpy as np

    from strapdown import compare as Q
    from strapdown import core

    meta, r, log, tr = warming
    raw = Q.raw_from_log(log, tr["quat_wxyz"])
    raw["truth_rate_dps"] = tr["rate_dps"]
    _, st, q14, bias = core.qf_batch(raw, True, raw.get("qf_blob"), gyro_bias=True)
    np.testing.assert_array_equal(q14, log.records["quat"])  # the on-board filter's estimate
    chip = meta["true_errors_chip"]
    m = np.asarray(meta["mount_body_to_chip"], float)  # body -> chip; vectors back with m.T
    tempco_body = m.T @ np.asarray(chip["gyro_tempco_dps_per_c"], float)
    # the firmware was given the turn-on bias (at temp_ref): what is left is the temperature part
    true_left = (np.asarray(tr["temp_c"], float) - chip["temp_ref_c"])[:, None] * tempco_body[None, :]
    # (+ the bias instability, a Gauss-Markov walk of ~0.02 deg/s: its final value at the end)
    true_left[-1] += m.T @ np.asarray(meta["gyro_bias_drift_dps_final"], float)
    rest = _true_rest(raw)
    last_move = np.flatnonzero(~rest)[-1]
    stale = np.abs(bias[last_move] - true_left[last_move])
    assert stale.max() > BIAS_STALE_MIN_DPS, stale  # the motion left the estimate behind
    end = np.abs(bias[-1] - true_left[-1])
    assert end.max() < BIAS_END_MAX_DPS, (end, bias[-1], true_left[-1])
    after = np.arange(len(rest)) > last_move
    assert ((st[after] & 4) != 0).mean() > REST_AFTER_MOTION_MIN  # SD_QF_ST_REST
    qf = r["methods"]["qf_onboard"]
    assert qf["end_standing_deg"] < STANDING_MAX_DEG, qf
    assert qf["rmse_deg"] <= QF_VS_VQF_MAX * r["methods"]["vqf"]["rmse_deg"], (qf, r["methods"]["vqf"])


def _true_rest(raw):
    from strapdown import evaluate as E

    return E.rest_mask(
        raw["t_s"],
        raw["truth_rate_dps"],
        raw["accel_lsb"].astype(float) / raw["lsb_per_g"],
        raw["gyro_lsb"].astype(float) / raw["lsb_per_dps"],
    )
