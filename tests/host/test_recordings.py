"""Recorded data (strapdown.sim.recordings, strapdown.evaluate): the frame alignment recovers
known frames from a synthetic recording, the shipped IMU_dataset excerpts (tests/data/recordings)
convert and align, VQF on them stays within its measured accuracy (a broken conversion or
alignment shows as tens of degrees), and bad input is a clear error."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from strapdown.quat import qconj, qmul, quat_angle_deg
from strapdown.sim import make_scenario
from strapdown.sim import recordings as R
from strapdown.sim.trajectory import euler_to_quat

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
EXCERPTS = os.path.join(ROOT, "tests", "data", "recordings")
# VQF's total RMSE (deg) on the host-sampled excerpts, measured 17 Dec 2026: 6.05, 8.99, 5.87,
# 2.56; the bound is that plus 25 %: conversion or alignment faults give tens of degrees
VQF_BOUND_DEG = {
    "V1000_Sequencia3": 7.6,
    "V1000_Sequencia4": 11.3,
    "V_300_Sequencia1": 7.4,
    "eV50p_Sequencia2": 3.2,
}
MAX_EXCERPTS_BYTES = 2_000_000


def _synthetic(dt_ref_s=0.12, hard_iron=(0.2, -0.1, 0.3)):
    """A recording made from a simulated scenario: IMU axes = chip = M body, a known
    IMU -> reference-body rotation, reference world -> NED rotation, reference clock offset
    and magnetometer hard iron; the IMU at ~100 Hz with jitter, the reference at 15 Hz."""
    sc = make_scenario("random", seconds=40, seed=3, errors="none", mount="identity")
    m = np.diag([1.0, -1.0, -1.0])
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.008, 0.012, 4000))
    t = t[t < sc.seconds - 0.5]
    at = lambda v: np.stack([np.interp(t, sc.t_s, v[:, i]) for i in range(v.shape[1])], -1)
    gyro, f, mag = at(sc.rate_dps) @ m, at(sc.specific_force_g) @ m, at(sc.mag_gauss) @ m
    q_s = euler_to_quat(0.3, -0.7, 2.0)  # IMU -> reference body
    q_wn = euler_to_quat(0.05, -0.04, 1.1)  # NED -> reference world
    q_m = np.array([0.0, 1.0, 0.0, 0.0])  # diag(1, -1, -1): 180 deg about x
    tr = np.arange(0.0, sc.seconds, 1 / 15.0)
    from strapdown.sim.truth import interpolate

    q_nb = interpolate(sc, tr)["quat_wxyz"]
    ok = np.all(np.isfinite(q_nb), 1)
    q_ref = qmul(qmul(qmul(q_wn, q_nb[ok]), q_m), qconj(q_s))  # ref body -> ref world
    rec = R._rec(
        "synthetic", "imu_dataset", t, gyro, f, mag + np.asarray(hard_iron), tr[ok] + dt_ref_s, q_ref, []
    )
    return sc, rec


@pytest.mark.parametrize("conjugate", (False, True))
def test_alignment_recovers_known_frames_offset_and_hard_iron(conjugate):
    sc, rec = _synthetic()
    if conjugate:  # the other quaternion convention
        rec["ref_quat"] = qconj(rec["ref_quat"])
    out = R.convert(rec)
    a = out.meta["recording"]["alignment"]
    assert a["reference_conjugated"] is conjugate
    assert abs(a["reference_time_offset_s"] - 0.12) <= 0.01, a
    assert np.allclose(a["mag_hard_iron_removed_gauss"], (0.2, -0.1, 0.3), atol=0.01), a
    assert abs(a["mean_specific_force_g"] - 1.0) < 0.01, a
    assert a["rate_fit_rms_dps"] < 0.2 * a["rate_rms_dps"], a
    t_true = out.t_s + out.meta["recording"]["t0_in_recording_s"]
    from strapdown.sim.truth import interpolate

    q_true = interpolate(sc, t_true)["quat_wxyz"]
    ok = np.all(np.isfinite(q_true), 1)
    # the converter's NED points to magnetic north: the scenario's truth has the site's declination
    dec = np.radians(sc.meta["environment"]["declination_deg"])
    q_true = qmul(np.array([np.cos(-dec / 2), 0.0, 0.0, np.sin(-dec / 2)]), q_true)
    err = quat_angle_deg(out.quat_wxyz[ok], q_true[ok])
    assert np.sqrt(np.mean(err**2)) < 0.5, np.sqrt(np.mean(err**2))


def test_a_reference_that_does_not_follow_the_imu_is_refused():
    _, rec = _synthetic()
    rng = np.random.default_rng(5)
    rec["ref_quat"] = rng.permutation(rec["ref_quat"])  # scrambled reference
    with pytest.raises(R.RecordingError, match="does not fit"):
        R.convert(rec)


def test_excerpts_are_small_and_attributed():
    files = sorted(f for f in os.listdir(EXCERPTS) if f.endswith(".npz"))
    assert len(files) == 4
    assert sum(os.path.getsize(os.path.join(EXCERPTS, f)) for f in files) < MAX_EXCERPTS_BYTES
    text = open(os.path.join(EXCERPTS, "README.md")).read()
    assert "MIT License" in text and "Copyright (c) 2015 Miguel Rasteiro" in text


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    res = R.convert_folder("excerpt", EXCERPTS, str(out), log=lambda s: None)
    return out, res


def test_excerpts_convert_with_a_good_alignment(converted):
    out, res = converted
    assert set(res) == set(VQF_BOUND_DEG)
    for name, a in res.items():
        assert a["rate_fit_rms_dps"] < 0.2 * a["rate_rms_dps"], (name, a)
        assert abs(a["mean_specific_force_g"] - 1.0) < 0.02, (name, a)
        assert 0.3 < a["field_gauss"] < 0.6 and 45 < a["dip_deg"] < 60, (name, a)  # Leiria: ~0.44 G, ~54 deg
        meta = json.load(open(os.path.join(out, name, "recording.json")))
        assert meta["recording"]["licence"].startswith("MIT")
        assert meta["recording"]["commands"][0].startswith("set gyro_range_dps")


def test_vqf_on_the_host_sampled_excerpts_within_its_measured_accuracy(converted):
    pytest.importorskip("vqf")
    from strapdown import evaluate as E

    out, _ = converted
    for d in E.find_recordings(str(out)):
        r = E.evaluate_recording(d, rig=False)
        assert r["methods"]["vqf"]["rmse_deg"] < VQF_BOUND_DEG[r["name"]], (r["name"], r["methods"]["vqf"])
        # the on-board filter's replay and its double reference agree (same raw data)
        assert abs(r["methods"]["qf_onboard"]["rmse_deg"] - r["methods"]["qf_ref"]["rmse_deg"]) < 0.5


def test_rest_mask_needs_reference_and_sensors_still():
    from strapdown.evaluate import rest_mask

    t = np.arange(0, 4, 0.004)
    rate = np.zeros((len(t), 3))
    acc = np.tile([0.0, 0.0, 1.0], (len(t), 1))
    assert rest_mask(t, rate, acc).mean() > 0.95
    acc2 = acc.copy()
    acc2[:, 0] = 0.3 * np.sin(2 * np.pi * 1.0 * t)  # a straight move: no rotation
    assert rest_mask(t, rate, acc2).mean() < 0.2
    rate2 = rate.copy()
    rate2[:, 2] = 10.0
    assert not rest_mask(t, rate2, acc).any()


def test_bad_inputs_are_clear_errors(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(R.RecordingError):
        R.read_excerpt_npz(str(bad))
    with pytest.raises(R.RecordingError, match="unknown recording format"):
        R.find_sources("broad", str(tmp_path))
    csv = tmp_path / "Pendulum_bad.csv"
    csv.write_text("a;b\n1;2\n3;4\n")
    with pytest.raises(R.RecordingError):
        R.read_repoimu_csv(str(csv))
    exe = [sys.executable, "-m", "strapdown.cli"]
    p = subprocess.run(exe + ["evaluate", str(tmp_path), "--no-rig"], capture_output=True, text=True)
    assert p.returncode != 0 and "no recordings" in p.stderr, p.stderr
    p = subprocess.run(
        exe + ["evaluate", str(tmp_path / "out"), "--convert", "excerpt:" + str(tmp_path / "none")],
        capture_output=True,
        text=True,
    )
    assert p.returncode != 0 and "no such directory" in p.stderr, p.stderr
    p = subprocess.run(
        exe + ["evaluate", str(tmp_path), "--no-rig", "--sweep"], capture_output=True, text=True
    )
    assert p.returncode != 0 and "needs the rig" in p.stderr, p.stderr


def test_evaluate_command_without_the_rig_writes_the_tables(converted, tmp_path):
    pytest.importorskip("vqf")
    out, _ = converted
    exe = [sys.executable, "-m", "strapdown.cli"]
    p = subprocess.run(
        exe + ["evaluate", str(out), "--no-rig", "--limit", "1", "-o", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert p.returncode == 0, p.stderr
    assert "| **mean of 1** |" in p.stdout
    ev = json.load(open(tmp_path / "evaluation.json"))
    assert ev["mode"] == "host" and len(ev["recordings"]) == 1
    r = next(iter(ev["recordings"].values()))
    assert set(r["methods"]) >= {"qf_onboard", "qf_ref", "vqf", "madgwick", "cf_onboard", "kf_onboard"}
