"""strapdown spectrum LOG: Welch PSD of the orientation angles and NED accelerations
with the dominant frequencies (what a flow-induced-vibration study wants).

Angles are the onboard Kalman filter's (logged); NED accelerations are the calibrated
specific force rotated with those angles (eq. 11-12), gravity removed."""

from __future__ import annotations

import numpy as np

from .. import analysis, methods
from ..errors import UserError
from ..plots import pyplot, save_figure
from ._common import fitted_rate_hz, open_log, write_json

NAME = "spectrum"
HELP = "power spectral density of angles and NED accelerations, dominant frequencies"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file")
    p.add_argument("--nperseg", type=int, help="Welch segment length in samples (default: n/4, power of 2)")
    p.add_argument("--peaks", type=int, default=3, help="dominant frequencies per channel (default 3)")
    p.add_argument("--fmin", type=float, default=0.05, help="ignore peaks below this frequency (Hz)")
    p.add_argument("--angles", choices=("kf", "cf"), default="kf", help="which logged angles (default kf)")
    p.add_argument("--png", metavar="FILE", help="also write the PSD figure")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def spectrum_report(log, nperseg=None, peaks=3, fmin=0.05, angles="kf"):
    rate = fitted_rate_hz(log)
    segs = log.segments()
    if not segs:
        raise UserError("log has no samples")
    a, b = max(segs, key=lambda s: s[1] - s[0])  # PSD needs uniform sampling: longest segment
    if b - a < 16:
        raise UserError("longest gap-free segment is shorter than 16 samples")
    ang = np.asarray(log.kf_deg if angles == "kf" else log.cf_deg, dtype=float)[a:b]
    ang = np.column_stack([ang[:, 0], ang[:, 1], np.unwrap(ang[:, 2] * np.pi / 180) * 180 / np.pi])
    d = log.calibrated()
    ned = methods.accel_to_ned(d["accel_mps2"][a:b], euler_deg=ang)
    chans = {
        "roll_deg": ang[:, 0],
        "pitch_deg": ang[:, 1],
        "heading_deg": ang[:, 2],
        "accel_north_mps2": ned[:, 0],
        "accel_east_mps2": ned[:, 1],
        "accel_down_mps2": ned[:, 2],
    }
    out = {"rate_hz": rate, "segment": [int(a), int(b)], "channels": {}}
    f = None
    for k, x in chans.items():
        f, p = analysis.welch_psd(x, rate, nperseg=nperseg)
        out["channels"][k] = {
            "psd": p,
            "rms": float(np.std(x)),
            "peaks": [
                {"freq_hz": fr, "psd": pw} for fr, pw in analysis.dominant_frequencies(f, p, peaks, fmin)
            ],
        }
    out["freqs_hz"] = f
    return out


def plot_spectrum(rep, path):
    plt = pyplot()
    fig, axs = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    f = rep["freqs_hz"]
    for k, c in zip(("roll_deg", "pitch_deg", "heading_deg"), ("tab:red", "tab:cyan", "tab:blue")):
        axs[0].semilogy(f[1:], rep["channels"][k]["psd"][1:], color=c, label=k.replace("_deg", ""))
    for k, c in zip(
        ("accel_north_mps2", "accel_east_mps2", "accel_down_mps2"), ("tab:red", "tab:cyan", "tab:blue")
    ):
        axs[1].semilogy(f[1:], rep["channels"][k]["psd"][1:], color=c, label=k.replace("_mps2", ""))
    axs[0].set_ylabel("PSD (deg$^2$/Hz)")
    axs[1].set_ylabel("PSD ((m/s$^2$)$^2$/Hz)")
    axs[1].set_xlabel("frequency (Hz)")
    for a in axs:
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.suptitle("Welch PSD of orientation and NED acceleration")
    save_figure(fig, path, dpi=110)


def run(args) -> int:
    log = open_log(args.log)
    rep = spectrum_report(log, args.nperseg, args.peaks, args.fmin, args.angles)
    if args.png:
        plot_spectrum(rep, args.png)
    if args.json:
        write_json(
            {
                "rate_hz": rep["rate_hz"],
                "segment": rep["segment"],
                "channels": {k: {"rms": v["rms"], "peaks": v["peaks"]} for k, v in rep["channels"].items()},
            }
        )
        return 0
    print(
        f"spectrum: {rep['segment'][1] - rep['segment'][0]} samples at {rep['rate_hz']:.3f} Hz, "
        f"resolution {rep['freqs_hz'][1]:.4f} Hz"
    )
    for k, v in rep["channels"].items():
        pk = ", ".join(f"{p['freq_hz']:.3f} Hz" for p in v["peaks"]) or "none"
        print(f"{k:<18} rms {v['rms']:10.4f}   dominant: {pk}")
    if args.png:
        print(f"figure: {args.png}")
    return 0
