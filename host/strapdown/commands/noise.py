"""strapdown noise LOG: Allan deviation of the rest segment and the Kalman R and Q it implies.

Gyro: angle random walk N (deg/sqrt(s), the -1/2 slope at tau = 1 s) and bias instability
(min of the curve / 0.664, IEEE Std 952). Accelerometer: velocity random walk. The Kalman
filter's process noise for the angle state per second is Q_angle = N^2 (deg^2/s), for the
bias state Q_bias ~ B^2 / tau_B; the measurement noise R is the variance of the
accelerometer angles (after the moving mean the filter sees) over the rest segment.
"""

from __future__ import annotations

import os

import numpy as np

from .. import analysis, methods
from ..errors import UserError
from ..plots import pyplot, save_figure
from ._common import filter_params, open_log, rate_hz, write_json

NAME = "noise"
HELP = "Allan deviation of the rest segment; the Kalman R and Q it implies"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file with a rest segment (board still)")
    p.add_argument("--start-s", type=float, help="rest segment start (default: detected)")
    p.add_argument("--stop-s", type=float, help="rest segment end (default: detected)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--png", metavar="FILE", help="also write the Allan deviation plot")


def noise_report(log, start_s=None, stop_s=None):
    rate = rate_hz(log)
    d = log.calibrated()
    n = len(d["gyro_dps"])
    if start_s is not None or stop_s is not None:
        a = int((start_s or 0) * rate)
        b = int(stop_s * rate) if stop_s is not None else n
        seg = (max(a, 0), min(b, n))
    else:
        seg = analysis.find_rest_segment(d["gyro_dps"], d["accel_mps2"], rate, min_seconds=2.0)
        if seg is None:
            raise UserError(
                "no rest segment of at least 2 s found (keep the board still, or give " "--start-s/--stop-s)"
            )
    a, b = seg
    if b - a < 16:
        raise UserError("rest segment too short for an Allan deviation")
    g = d["gyro_dps"][a:b]
    acc = d["accel_mps2"][a:b]
    taus, ad_g = analysis.allan_deviation(g, rate)
    _, ad_a = analysis.allan_deviation(acc, rate)
    out = {
        "rest_segment_s": [a / rate, b / rate],
        "samples": int(b - a),
        "taus_s": taus,
        "gyro_adev_dps": ad_g,
        "accel_adev_mps2": ad_a,
        "axes": {},
    }
    q_angle, q_bias = [], []
    for i, ax in enumerate("xyz"):
        pg = analysis.allan_noise_params(taus, ad_g[:, i])
        pa = analysis.allan_noise_params(taus, ad_a[:, i])
        out["axes"][ax] = {
            "gyro_arw_deg_per_sqrt_s": pg["random_walk"],
            "gyro_arw_deg_per_sqrt_h": pg["random_walk"] * 60.0,
            "gyro_bias_instability_dps": pg["bias_instability"],
            "gyro_bias_instability_deg_per_h": pg["bias_instability"] * 3600.0,
            "gyro_bias_instability_tau_s": pg["bias_instability_tau_s"],
            "gyro_std_dps": float(g[:, i].std()),
            "accel_vrw_mps_per_sqrt_s": pa["random_walk"],
            "accel_bias_instability_mps2": pa["bias_instability"],
            "accel_std_mps2": float(acc[:, i].std()),
        }
        q_angle.append(pg["random_walk"] ** 2)
        q_bias.append(pg["bias_instability"] ** 2 / max(pg["bias_instability_tau_s"], 1e-3))
    taps = filter_params(log).get("movmean_taps", 10)
    ang = methods.accel_angles_deg(methods.moving_mean(acc, taps))
    ang_raw = methods.accel_angles_deg(acc)
    r = float(np.mean(ang.var(axis=0)))
    out["kalman"] = {
        "R_deg2": r,
        "R_deg2_without_movmean": float(np.mean(ang_raw.var(axis=0))),
        "Q_angle_deg2_per_s": float(np.mean(q_angle)),
        "Q_bias_dps2_per_s": float(np.mean(q_bias)),
        "settings": {
            "kf_r_udeg2": int(round(r * 1e6)),
            "kf_q_angle_udeg2_per_s": int(round(np.mean(q_angle) * 1e6)),
            "kf_q_bias_udps2_per_s": int(round(np.mean(q_bias) * 1e6)),
        },
        "paper": {"R_deg2": 0.03, "Q_angle_deg2_per_s": 0.001},
    }
    return out


def plot_allan(rep, path):
    plt = pyplot()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    t = rep["taus_s"]
    for i, (ax, c) in enumerate(zip("xyz", ("tab:red", "tab:cyan", "tab:blue"))):
        axs[0].loglog(t, rep["gyro_adev_dps"][:, i], color=c, label=f"gyro {ax}")
        axs[1].loglog(t, rep["accel_adev_mps2"][:, i], color=c, label=f"accel {ax}")
    axs[0].set_ylabel("Allan deviation (deg/s)")
    axs[1].set_ylabel("Allan deviation (m/s$^2$)")
    for a in axs:
        a.set_xlabel("averaging time tau (s)")
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.suptitle("Allan deviation of the rest segment")
    save_figure(fig, path, dpi=110)


def run(args) -> int:
    log = open_log(args.log)
    rep = noise_report(log, args.start_s, args.stop_s)
    if args.png:
        plot_allan(rep, args.png)
    if args.json:
        write_json(
            {k: v for k, v in rep.items() if k not in ("taus_s", "gyro_adev_dps", "accel_adev_mps2")}
            | {
                "allan": {
                    "taus_s": rep["taus_s"],
                    "gyro_dps": rep["gyro_adev_dps"],
                    "accel_mps2": rep["accel_adev_mps2"],
                }
            }
        )
        return 0
    s = rep["rest_segment_s"]
    print(f"rest segment  {s[0]:.2f} .. {s[1]:.2f} s ({rep['samples']} samples)")
    print("axis  gyro ARW       gyro bias instab.     gyro std   accel VRW        accel std")
    for ax, v in rep["axes"].items():
        print(
            f"{ax}     {v['gyro_arw_deg_per_sqrt_h']:7.3f} deg/rt-h  {v['gyro_bias_instability_deg_per_h']:8.2f} deg/h"
            f" @{v['gyro_bias_instability_tau_s']:6.1f} s  {v['gyro_std_dps']:.4f} dps"
            f"  {v['accel_vrw_mps_per_sqrt_s']:.5f} m/s/rt-s  {v['accel_std_mps2']:.4f} m/s2"
        )
    k = rep["kalman"]
    print(
        f"Kalman R      {k['R_deg2']:.4g} deg^2 (accel angles after the moving mean; "
        f"{k['R_deg2_without_movmean']:.4g} without; paper 0.03)"
    )
    print(
        f"Kalman Q      angle {k['Q_angle_deg2_per_s']:.4g} deg^2/s (x dt per step; paper 0.001),"
        f" bias {k['Q_bias_dps2_per_s']:.3g} (deg/s)^2/s"
    )
    print("settings      " + " ".join(f"{a}={b}" for a, b in k["settings"].items()))
    if args.png:
        print(f"figure        {os.path.abspath(args.png)}")
    return 0
