"""strapdown calibrate LOG --static | --mag: calibration values from a log.

--static  gyro bias and accelerometer offsets from a rest segment (paper §3.1: board on a
          level surface for 60 s). The longest quiet segment is detected; gravity is
          taken on the axis with the largest mean reading (its sign kept), so the board
          may lie on any face.
--mag     magnetometer hard iron, eq. 10 ((max + min) / 2 per axis), and a soft-iron
          ellipsoid fit (centre, symmetric correction matrix) from a log in which the
          board was turned through all orientations (paper §3.1); writes a fit-quality
          figure next to the calibration file.
All values are raw sensor LSB (what the firmware subtracts, sd_fusion_settings_t).
--send PORT sets them on the board and saves them to EEPROM in one `strapdown device`
connection (the port open resets an UNO: the connection waits for the boot banner and stops an
autostarted run first; --no-reset for a board without auto-reset).
"""

from __future__ import annotations

import json
import os

import numpy as np

from .. import analysis
from ..errors import UserError
from ..plots import save_figure
from ..serial_link import device_settings  # noqa: F401 (demo, scripts)
from ..serial_link import send_calibration as send
from ._common import open_log, rate_hz, scales

NAME = "calibrate"
HELP = "gyro bias / accel offsets (--static) or hard+soft iron (--mag) from a log"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--static", action="store_true", help="rest segment: gyro bias, accel offsets")
    g.add_argument("--mag", action="store_true", help="rotation log: hard iron (eq. 10), soft iron fit")
    p.add_argument(
        "-o",
        "--output",
        default="calib.json",
        metavar="FILE",
        help="calibration file to write (default calib.json)",
    )
    p.add_argument(
        "--min-rest-s",
        type=float,
        default=10.0,
        help="shortest acceptable rest segment in seconds (default 10; the paper uses 60)",
    )
    p.add_argument("--no-soft-iron", action="store_true", help="hard iron only (the paper's choice)")
    p.add_argument(
        "--send", metavar="PORT", help="set the values on the board over this serial port and save them"
    )
    p.add_argument(
        "--no-reset",
        action="store_true",
        help="with --send: the board does not reset when the port opens (auto-reset disabled)",
    )


def static_from_log(log, min_rest_s=10.0):
    rate = rate_hz(log)
    lpg, lpd, _ = scales(log)
    rec = log.records
    acc = np.asarray(rec["accel"], dtype=float)
    gyr = np.asarray(rec["gyro"], dtype=float)
    seg = analysis.find_rest_segment(gyr / lpd, acc / lpg, rate, min_seconds=min_rest_s)
    if seg is None:
        raise UserError(
            f"no rest segment of at least {min_rest_s:g} s in the log (keep the board "
            "still on a level surface; the paper uses 60 s)"
        )
    a, b = seg
    # drop a margin at both ends (the board was just put down / is about to move)
    m = min(int(rate), (b - a) // 10)
    a, b = a + m, b - m
    mean = acc[a:b].mean(axis=0)
    axis = int(np.argmax(np.abs(mean)))
    sign = 1 if mean[axis] > 0 else -1
    res = analysis.static_calibration(gyr[a:b], acc[a:b], lpg, down_axis=axis, down_sign=sign)
    res.update(rest_segment_s=[a / rate, b / rate], gravity_axis="xyz"[axis], gravity_sign=sign)
    if (b - a) < 60 * rate:
        res["note"] = f"rest segment {(b - a) / rate:.1f} s, shorter than the paper's 60 s"
    return res


def mag_from_log(log, soft_iron=True):
    rec = log.records
    fresh = np.asarray(log.mag_fresh, dtype=bool)
    m = np.asarray(rec["mag"], dtype=float)[fresh] if fresh.any() else np.asarray(rec["mag"], dtype=float)
    ok = np.all(np.abs(m) < 4095, axis=1)  # HMC5883L overflow reads -4096
    m = m[ok]
    if len(m) < 20:
        raise UserError("fewer than 20 valid magnetometer readings in the log")
    span = m.max(axis=0) - m.min(axis=0)
    hi = analysis.hard_iron(m)
    res = {
        "mag_hard_iron_lsb": [int(round(v)) for v in hi],
        "readings": int(len(m)),
        "span_lsb": span.tolist(),
    }
    r = np.linalg.norm(m - hi, axis=1)
    res["hard_iron_radius_rel_std"] = float(r.std() / r.mean())
    if soft_iron:
        try:
            fit = analysis.ellipsoid_fit(m)
        except ValueError as exc:
            raise UserError(f"soft-iron fit failed: {exc}; use --no-soft-iron") from exc
        w = fit["soft_iron"]
        res.update(
            mag_soft_iron_q14=[int(round(v * 16384)) for v in w.ravel()],
            ellipsoid_center_lsb=fit["center"].tolist(),
            ellipsoid_radius_lsb=fit["radius"],
            ellipsoid_axis_ratio=fit["axis_ratio"],
            fit_residual_rel_rms=fit["residual_rel_rms"],
        )
        res["_fit"] = fit
    res["_points"] = m
    return res


def plot_mag_fit(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = res["_points"]
    hi = np.asarray(res["mag_hard_iron_lsb"], dtype=float)
    fit = res.get("_fit")
    corr_h = m - hi
    corr_s = (m - fit["center"]) @ fit["soft_iron"].T if fit else None
    fig, axs = plt.subplots(1, 4, figsize=(16, 4.2))
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        ax = axs[k]
        ax.plot(m[:, i], m[:, j], ".", ms=2, color="0.6", label="raw")
        ax.plot(corr_h[:, i], corr_h[:, j], ".", ms=2, color="tab:red", label="hard iron (eq. 10)")
        if corr_s is not None:
            ax.plot(corr_s[:, i], corr_s[:, j], ".", ms=2, color="tab:blue", label="hard + soft iron")
        ax.set_xlabel(f"m{'xyz'[i]} (LSB)")
        ax.set_ylabel(f"m{'xyz'[j]} (LSB)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8, markerscale=4)
    rh = np.linalg.norm(corr_h, axis=1)
    axs[3].hist(rh / rh.mean(), bins=60, alpha=0.6, color="tab:red", label="hard iron")
    if corr_s is not None:
        rs = np.linalg.norm(corr_s, axis=1)
        axs[3].hist(rs / rs.mean(), bins=60, alpha=0.6, color="tab:blue", label="hard + soft iron")
    axs[3].set_xlabel("|m| / mean |m| (1 = sphere)")
    axs[3].legend(fontsize=8)
    q = f"residual {res.get('fit_residual_rel_rms', float('nan')) * 100:.2f} % rms" if fit else ""
    fig.suptitle(f"Magnetometer calibration fit quality {q}")
    save_figure(fig, path)


def run(args) -> int:
    log = open_log(args.log)
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise UserError(f"{args.output}: directory {out_dir} does not exist")
    calib = {}
    if os.path.exists(args.output):
        try:
            with open(args.output) as fh:
                calib = json.load(fh)  # keep the other half of an earlier run
        except ValueError:
            calib = {}
    if args.static:
        r = static_from_log(log, args.min_rest_s)
        calib["gyro_bias_lsb"] = [int(round(v)) for v in r["gyro_bias_lsb"]]
        calib["accel_offset_lsb"] = [int(round(v)) for v in r["accel_offset_lsb"]]
        calib["static"] = {k: v for k, v in r.items()}
        print(
            f"rest segment   {r['rest_segment_s'][0]:.1f} .. {r['rest_segment_s'][1]:.1f} s "
            f"({r['samples']} samples), gravity on {'-' if r['gravity_sign'] < 0 else '+'}{r['gravity_axis']}"
        )
        print(f"gyro bias      {calib['gyro_bias_lsb']} LSB  (std {np.round(r['gyro_std_lsb'], 1).tolist()})")
        print(
            f"accel offsets  {calib['accel_offset_lsb']} LSB  (std {np.round(r['accel_std_lsb'], 1).tolist()})"
        )
        if "note" in r:
            print(f"note           {r['note']}")
    else:
        r = mag_from_log(log, soft_iron=not args.no_soft_iron)
        calib["mag_hard_iron_lsb"] = r["mag_hard_iron_lsb"]
        if "mag_soft_iron_q14" in r:
            calib["mag_soft_iron_q14"] = r["mag_soft_iron_q14"]
        else:
            calib.pop("mag_soft_iron_q14", None)
        fig = os.path.splitext(args.output)[0] + "-mag-fit.png"
        plot_mag_fit(r, fig)
        calib["mag"] = {k: v for k, v in r.items() if not k.startswith("_")}
        print(f"hard iron      {r['mag_hard_iron_lsb']} LSB (eq. 10) from {r['readings']} readings")
        if "mag_soft_iron_q14" in r:
            print(
                f"soft iron      {r['mag_soft_iron_q14']} (q14, row-major), ellipsoid centre "
                f"{np.round(r['ellipsoid_center_lsb'], 1).tolist()}, axis ratio {r['ellipsoid_axis_ratio']:.3f},"
                f" residual {r['fit_residual_rel_rms'] * 100:.2f} % rms"
            )
        print(f"figure         {fig}")
    with open(args.output, "w") as fh:
        json.dump(calib, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        fh.write("\n")
    print(f"calibration    -> {args.output}")
    if args.send:
        vals = {
            k: calib[k]
            for k in (
                ("gyro_bias_lsb", "accel_offset_lsb")
                if args.static
                else ("mag_hard_iron_lsb", "mag_soft_iron_q14")
            )
            if k in calib
        }
        sent = send(vals, args.send, reset=not args.no_reset)
        print(f"sent           {', '.join(sent)} to {args.send}")
    return 0
