"""Evaluation of the onboard quaternion filter (firmware/lib/strapdown/sd_qf.cpp).

Runs, on the same quantised raw data of a `strapdown.sim` scenario with ground truth:
  * the qf in fixed point (bit-exact with the UNO) and its double reference, through the
    core's binding (strapdown.core.qf_batch, entry `sd_qf_batch`),
  * VQF (online `vqf.VQF`, Laidig & Seel 2023) and Madgwick (`ahrs.filters.Madgwick`),
  * the paper's complementary and Kalman filters (host float versions, strapdown.methods),
and prints total orientation RMSE (angle of q_est^-1 q_true) per method.

    python -m strapdown_tools.qf_eval [--scenarios random,slow-rotation,...] [--seconds S] [--seed N]
    python -m strapdown_tools.qf_eval --onboard DIR     # the qf image on the virtual rig (make firmware-qf rig)

The raw data are what the firmware would hand to sd_qf_update: MPU-6050 at 250 Hz
(+-250 deg/s, +-2 g), HMC5883L at 75 Hz held between readings (gain 1090 LSB/G, 12-bit),
quantised and saturated, after the static calibration the logger applies (accelerometer
offset, magnetometer hard/soft iron, gyro turn-on bias; see `make_raw`). The gyro bias
drift (temperature, Gauss-Markov) is left in.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import strapdown
from strapdown import sim
from strapdown.compare import (
    calibration_commands,
    evaluate,
    evaluate_log,
    scenario_raw,
    write_command_schedule,
)

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.abspath(os.path.join(_HERE, "..", ".."))
ONBOARD_COLUMNS = (
    "qf_onboard",
    "qf_ref",
    "qf_onboard_vs_ref",
    "vqf",
    "madgwick",
    "paper_cf",
    "paper_kf",
    "onboard_cf",
    "onboard_kf",
)


def table_onboard(results: dict) -> str:
    lines = [
        "| scenario | " + " | ".join(ONBOARD_COLUMNS) + " | qf/vqf | qf/madgwick |",
        "|---" * (len(ONBOARD_COLUMNS) + 3) + "|",
    ]
    for name, r in results.items():
        rv = r["qf_onboard"] / r["vqf"] if r.get("vqf") else float("nan")
        rm = r["qf_onboard"] / r["madgwick"] if r.get("madgwick") else float("nan")
        lines.append(
            f"| {name} | "
            + " | ".join(f"{r.get(c, float('nan')):.3f}" for c in ONBOARD_COLUMNS)
            + f" | {rv:.2f} | {rm:.2f} |"
        )
    return "\n".join(lines)


ONBOARD_SCENARIOS = {"slow-rotation": 12.0, "fast-rotation": 10.0, "mag-disturbance": 20.0}


def onboard_run(
    name: str,
    seconds: float,
    out_dir,
    firmware=None,
    rig=None,
    seed: int = 0,
    skip_s: float = 5.0,
    timeout_s: float = 300,
):
    """Runs scenario `name` with the qf image (build/firmware-qf/strapdown.elf, `make firmware-qf`)
    on the virtual rig: the scenario's static calibration and declination are sent as `set`
    commands, then `start`; returns (SimResult, log, truth at the records, evaluate_log dict,
    replies to the commands)."""
    out_dir = str(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    sc = sim.make_scenario(name, seconds=seconds, seed=seed)
    cmds = calibration_commands(sc.meta) + ["start"]
    uart = write_command_schedule(os.path.join(out_dir, "uart-in.txt"), cmds)
    firmware = firmware or os.path.join(_REPO, "build", "firmware-qf", "strapdown.elf")
    rig = rig or os.path.join(_REPO, "build", "rig", "strapdown-rig")
    res = sim.run(
        sc,
        seed=seed,
        out_dir=out_dir,
        firmware=str(firmware),
        rig=str(rig),
        build=False,
        progress=False,
        uart_in=uart,
        timeout_s=timeout_s,
    )
    with open(res.serial_path, "rb") as fh:
        data = fh.read()
    replies = []
    for line in data.split(b"\n"):
        for tag in (b"ok ", b"err "):
            i = line.rfind(tag)
            if i >= 0:
                replies.append(line[i:].decode("ascii", "replace"))
                break
    if not res.log_path:
        raise RuntimeError(f"no log from the rig run in {out_dir} (see report.txt)")
    log = strapdown.read_log(res.log_path)
    tr = sim.truth_at(log, res.truth_path, res.rig_report)
    return res, log, tr, evaluate_log(log, tr["quat_wxyz"], skip_s=skip_s), replies[: len(cmds)]


DEFAULT_SCENARIOS = ("random", "slow-rotation", "fast-rotation", "mag-disturbance", "taps")
COLUMNS = ("qf_fixed", "qf_ref", "qf_fixed_vs_ref", "vqf", "madgwick", "paper_cf", "paper_kf")


def table(results: dict) -> str:
    lines = ["| scenario | " + " | ".join(COLUMNS) + " | qf/vqf |", "|---" * (len(COLUMNS) + 2) + "|"]
    for name, r in results.items():
        ratio = r["qf_fixed"] / r["vqf"] if r.get("vqf") else float("nan")
        lines.append(
            f"| {name} | "
            + " | ".join(f"{r.get(c, float('nan')):.3f}" for c in COLUMNS)
            + f" | {ratio:.2f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m strapdown_tools.qf_eval", description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", default=",".join(DEFAULT_SCENARIOS))
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", type=float, default=5.0, help="start-up seconds excluded from RMSE")
    ap.add_argument("--uncalibrated-gyro", action="store_true", help="leave the gyro turn-on bias in")
    ap.add_argument(
        "--calibrate-matrix",
        action="store_true",
        help="also remove accel/gyro scale and misalignment (6-position calibration)",
    )
    ap.add_argument("--seeds", type=int, default=1, help="pool the RMSE over this many seeds")
    ap.add_argument(
        "--onboard",
        metavar="DIR",
        default=None,
        help="run the qf image (make firmware-qf) on the virtual rig on slow-rotation, "
        "fast-rotation and mag-disturbance (rig outputs in DIR) and print the "
        "RMSE table of the logged on-board outputs",
    )
    a = ap.parse_args(argv)
    if a.onboard:
        results = {}
        for name, secs in ONBOARD_SCENARIOS.items():
            res, log, tr, ev, _ = onboard_run(
                name, a.seconds or secs, os.path.join(a.onboard, name), seed=a.seed, skip_s=a.skip
            )
            ev["stack_free_min_bytes"] = res.rig_report.get("stack_free_min_bytes")
            ev["lost_samples"] = log.integrity.lost_samples
            results[name] = ev
            print(
                f"{name}: {len(log.records)} records, lost {ev['lost_samples']}, stack never touched "
                f"{ev['stack_free_min_bytes']} B, replay bit-exact {ev['qf_replay_equal']}; truth alignment: "
                f"{tr['alignment'].get('method')} {tr['alignment'].get('warning', '')}"
            )
        print(
            "on-board (virtual rig) total orientation RMSE in deg, first %.0f s excluded, seed %d"
            % (a.skip, a.seed)
        )
        print(table_onboard(results))
        return 0
    results = {}
    for name in a.scenarios.split(","):
        per = []
        for seed in range(a.seed, a.seed + a.seeds):
            raw = scenario_raw(
                name,
                seconds=a.seconds,
                seed=seed,
                calibrate_gyro=not a.uncalibrated_gyro,
                calibrate_matrix=a.calibrate_matrix,
            )
            per.append(evaluate(raw, a.skip))
        results[name] = {k: float(np.sqrt(np.mean([p[k] ** 2 for p in per]))) for k in per[0]}
    print(
        "total orientation RMSE in deg (angle of q_est^-1 q_true), first %.0f s excluded, seeds %d..%d%s%s"
        % (
            a.skip,
            a.seed,
            a.seed + a.seeds - 1,
            ", accel/gyro matrix calibrated" if a.calibrate_matrix else "",
            ", gyro turn-on bias NOT calibrated" if a.uncalibrated_gyro else "",
        )
    )
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
