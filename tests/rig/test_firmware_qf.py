"""The quaternion filter ON BOARD: the qf image (`make firmware-qf`: serial streaming
+ CF + KF + QF) on the virtual rig, on three scenarios with ground truth (docs/quaternion-filter.md
"On the UNO (virtual rig)").

Per scenario: lossless 250 Hz logging, the logged quaternion is non-zero and unit-norm, the host
replays it (and CF/KF) bit-exactly and `strapdown verify` passes, and its total orientation RMSE
against the rig's truth stays under the bound measured here, compared with VQF / Madgwick run in
float on the same logged raw data (strapdown_tools.qf_eval). The firmware gets the static calibration
of the scenario's true turn-on errors over serial before `start` (as the logger's calibration
would give it). simavr is cycle-exact, so the figures are deterministic.

Stack: the qf image leaves 179 B never touched (floor here 128 B, goal 256 B):
test_stack_headroom asserts the floor and reports the figure (docs/quaternion-filter.md).
"""

import subprocess
import sys

import numpy as np
import pytest
from test_firmware_helpers import RIG_BIN, ROOT, TAIL_RECORDS_MAX

from strapdown import core

QF_ELF = ROOT / "build" / "firmware-qf" / "strapdown.elf"
RATE_HZ = 250
SKIP_S = 5.0  # start-up excluded from the RMSE (as qf_eval)
# scenario -> (simulated seconds, RMSE bound in deg). Bounds = 1.5 x the on-board RMSE measured
# on 17 Dec 2026 (seed 0; docs/quaternion-filter.md): slow 0.722, fast 0.713, mag-disturbance 0.650.
SCENARIOS = {"slow-rotation": (12.0, 1.08), "fast-rotation": (10.0, 1.07), "mag-disturbance": (20.0, 0.98)}
STACK_FREE_MIN_B = 128  # this test's floor; the budget's goal is 256 B (docs/budgets.md)
Q14_NORM_TOL = 4.0 / 16384  # |q| within a few LSB of 1 (Q14 rounding of each component)


@pytest.fixture(scope="module")
def qf_image():
    """Builds build/firmware-qf/strapdown.elf with `make firmware-qf`: (make exit status, output)."""
    if not RIG_BIN.is_file():
        pytest.skip(f"{RIG_BIN} missing: run `make rig`")
    try:
        p = subprocess.run(
            ["make", "--no-print-directory", "-C", str(ROOT), "firmware-qf"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            timeout=600,
        )
    except FileNotFoundError:
        pytest.skip("make not installed")
    text = p.stdout.decode(errors="replace")
    # over the flash limit the ELF is still linked (the size check comes after): the rig can
    # run it, test_image_fits_the_uno reports the overflow
    if p.returncode != 0 and not ("ERROR: flash over" in text or "ERROR: static RAM over" in text):
        pytest.fail("make firmware-qf failed:\n" + text[-3000:])
    assert QF_ELF.is_file(), text
    return p.returncode, text


def qf_run(out, name):
    """One on-board run of scenario `name`: (SimResult, log, truth, qf_eval figures, seconds)."""
    from strapdown_tools import qf_eval

    seconds = SCENARIOS[name][0]
    res, log, tr, ev, replies = qf_eval.onboard_run(
        name, seconds, out / name, firmware=QF_ELF, rig=RIG_BIN, seed=0, skip_s=SKIP_S, timeout_s=300
    )
    assert res.rig_report.get("crashed") is False, res.rig_report
    # every calibration `set` and the `start` answered ok (docs/commands.md)
    assert len(replies) == len(qf_eval.calibration_commands(res.scenario.meta)) + 1, replies
    assert all(r.startswith("ok ") for r in replies) and replies[-1] == "ok start", replies
    return res, log, tr, ev, seconds


@pytest.fixture(scope="module")
def qf_runs(qf_image, tmp_path_factory):
    """The three rig runs, two at a time (each rig is one process; <= 2 cores in use)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        # longest first: one worker takes mag-disturbance (20 s), the other slow + fast (22 s)
        order = sorted(SCENARIOS, key=lambda n: -SCENARIOS[n][0])
        futs = {n: pool.submit(qf_run, tmp_path_factory.mktemp("qf"), n) for n in order}
        return {n: f.result() for n, f in futs.items()}


@pytest.fixture(params=list(SCENARIOS))
def onboard(request, qf_runs):
    return qf_runs[request.param] + (request.param,)


def test_image_fits_the_uno(qf_image):
    rc, text = qf_image
    assert rc == 0, text[-2000:]  # flash <= 32,256 B, static RAM <= 1,700 B (firmware.mk)


def test_image_has_the_filter(qf_image):
    syms = subprocess.run(["avr-nm", "-C", str(QF_ELF)], capture_output=True, text=True).stdout
    # the filter's steps are linked (LTO may inline sd_qf_update itself); no stubs
    assert "qf_gyro_step" in syms and "qf_acc_step" in syms and "__wrap_" not in syms


def test_lossless_and_counts_every_sample(onboard):
    res, log, _, _, seconds, name = onboard
    assert res.rig_report["crashed"] is False
    integ = log.integrity
    assert integ.bad_blocks == [] and integ.sequence_gaps == [] and integ.sample_gaps == []
    assert integ.lost_samples == 0 and integ.fifo_overflows == 0
    si = log.sample_index
    assert si[0] == 0 and np.all(np.diff(si) == 1)
    t0 = log.header.start_mcu_time_us / 1e6
    assert 0.3 < t0 < 1.0  # `start` after the calibration commands
    expected = RATE_HZ * (seconds - t0)
    assert expected - TAIL_RECORDS_MAX <= len(si) <= expected + 1, (len(si), expected)
    assert res.rig_report["mpu"]["measured_rate_hz"] == pytest.approx(RATE_HZ, rel=1e-6)


def test_calibration_reached_the_core(onboard):
    """The `set` commands are in the header the run logged (the replay uses them)."""
    res, log, _, _, _, name = onboard
    st = log.header.settings
    meta = res.scenario.meta
    gb = np.round(np.asarray(meta["true_errors_body"]["gyro_bias_dps"]) * log.header.lsb_per_dps)
    np.testing.assert_array_equal(st["gyro_bias_lsb"], gb)
    assert st["soft_iron"] and bytes(st["qf"])[0] == 1  # qf settings blob: enabled (qf_eval.BLOB_FIELDS)


def test_quaternion_is_nonzero_and_unit(onboard):
    _, log, _, _, _, name = onboard
    q = log.records["quat"].astype(np.int64)
    assert np.all(np.any(q != 0, axis=1)), "zero quaternion logged (filter off or not initialised)"
    norm = np.sqrt(np.sum(q.astype(float) ** 2, axis=1)) / 16384.0
    assert np.max(np.abs(norm - 1.0)) < Q14_NORM_TOL, np.max(np.abs(norm - 1.0))
    assert np.all(q[:, 0] >= 0)  # sign convention w >= 0
    assert len(np.unique(q, axis=0)) > len(q) // 10  # it moves with the board


def test_host_replay_is_bit_exact_and_verify_passes(onboard):
    _, log, _, ev, _, name = onboard
    fixed = core.replay_fixed(log)
    np.testing.assert_array_equal(fixed["quat_q14"], log.records["quat"])
    np.testing.assert_array_equal(fixed["cf_bam16"], log.records["cf"])
    np.testing.assert_array_equal(fixed["kf_bam16"], log.records["kf"])
    # qf_eval's sd_qf_batch on the calibrated logged raw data sees what the firmware's qf saw
    assert ev["qf_replay_equal"] == 1
    p = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "verify", str(onboard[0].log_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr


def test_accuracy_against_truth_and_other_filters(onboard, record_property):
    _, log, _, ev, _, name = onboard
    for k, v in ev.items():
        record_property(f"{name}:{k}", round(float(v), 4))
    print(name, {k: round(float(v), 3) for k, v in ev.items()})
    bound = SCENARIOS[name][1]
    assert ev["qf_onboard"] < bound, ev
    assert ev["qf_onboard_vs_ref"] < 0.1, ev  # fixed point vs its double reference
    # same logged raw data in float: within 1.25x of VQF and of Madgwick (measured 0.20-1.09x);
    # with passing ferrous objects the heading-only correction rejects what they follow
    if name == "mag-disturbance":
        assert ev["qf_onboard"] < 0.5 * min(ev["vqf"], ev["madgwick"]), ev
    else:
        assert ev["qf_onboard"] <= 1.25 * ev["vqf"], ev
        assert ev["qf_onboard"] <= 1.25 * ev["madgwick"], ev
    # and below the paper's per-axis filters as logged on board
    assert ev["qf_onboard"] < min(ev["onboard_cf"], ev["onboard_kf"]), ev


def test_stack_headroom(onboard, record_property):
    res, _, _, _, _, name = onboard
    rep = res.rig_report
    assert rep["stack_paint_found"] is True
    free = rep["stack_free_min_bytes"]
    record_property("stack_free_min_bytes", free)
    # the paint never reached: the stack did not run into .bss (a crash would show above)
    assert free > 0, rep
    # the floor of this image; the 256 B goal is a figure of make bench and docs/budgets.md
    assert free >= STACK_FREE_MIN_B, (
        f"qf image: only {free} B of stack never touched (< {STACK_FREE_MIN_B} B floor): the qf's "
        "call chain on the fusion path, see docs/quaternion-filter.md 'On the UNO (virtual rig)'"
    )
