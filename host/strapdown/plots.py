"""The paper's figures (COBEM2021-1513 Figs. 3-11) for one log, as PNG (matplotlib Agg).

plot_all(log, out_dir, truth_path=None) -> list of written files. Colours follow the
paper (x red, y cyan, z blue)."""

from __future__ import annotations

import os

import numpy as np

from . import analysis, analyze, methods

AX_COLORS = ("tab:red", "c", "tab:blue")
NAMES_RPY = ("roll", "pitch", "heading")


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend. Imported on first use, not at the top:
    matplotlib costs ~0.4 s to import, which every `strapdown` call would pay, and the
    backend must be chosen before pyplot is imported."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stride(n, limit=20000):
    return max(1, n // limit)


def save_figure(fig, path, dpi=100):
    """Lays out, writes and closes a figure (every command's PNG goes through here)."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)


def _save(fig, path, files):
    save_figure(fig, path)
    files.append(path)


def _unwrap_deg(x):
    return np.unwrap(np.asarray(x, float) * np.pi / 180) * 180 / np.pi


def plot_all(log, out_dir, truth_path=None, rep=None):
    """Writes fig03..fig11 (and fig12 with truth) into out_dir; returns the paths.
    `rep` may be a precomputed strapdown.analyze.compute() result."""
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    if rep is None:
        rep = analyze.compute(log, truth_path, external=False)
    a, b = rep["segment"]
    t = rep["time_s"] - rep["time_s"][0]
    n = len(t)
    st = _stride(n)
    d = log.calibrated()
    acc, gyr, mag = (d[k][a:b] for k in ("accel_mps2", "gyro_dps", "mag_gauss"))
    taps = int(rep["params"].get("movmean_taps", 10))
    files = []
    E = rep["euler"]
    truth = rep.get("truth_euler")

    # Fig. 3: magnetometer before / after hard-iron compensation (eq. 10)
    fresh = np.asarray(log.mag_fresh, bool)[a:b]
    pick = fresh if fresh.any() else slice(None)
    before = log.calibrated(use_calibration=False)["mag_gauss"][a:b][pick]
    ok = np.all(np.isfinite(before), axis=1)
    before = before[ok]
    hi_lsb = np.asarray(analyze.settings_of(log).get("mag_hard_iron_lsb", [0, 0, 0]), float)
    if np.any(hi_lsb):
        # the logged hard iron (and soft iron when flagged) applied by Log.calibrated()
        after = log.calibrated()["mag_gauss"][a:b][pick][ok]
        src = "logged calibration"
    else:
        after = before - (analysis.hard_iron(before) if len(before) else np.zeros(3))
        src = "eq. 10 on this log"
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    for ax, m, title in ((axs[0], before, "a) before"), (axs[1], after, f"b) after hard iron ({src})")):
        for (i, j), c in zip(((0, 1), (0, 2), (1, 2)), AX_COLORS):
            ax.plot(
                m[:: _stride(len(m), 5000), i],
                m[:: _stride(len(m), 5000), j],
                ".",
                ms=2,
                color=c,
                label=f"{'xyz'[i]}{'xyz'[j]}",
            )
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("field (gauss)")
        ax.set_ylabel("field (gauss)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(markerscale=5)
    fig.suptitle("Fig. 3 - Magnetic field before and after hard-iron compensation")
    _save(fig, os.path.join(out_dir, "fig03_mag_hard_iron.png"), files)

    # Fig. 4: time histories of the IMU data
    fig, axs = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for ax, x, unit in (
        (axs[0], acc, "accel (m/s$^2$)"),
        (axs[1], gyr, "rate (deg/s)"),
        (axs[2], mag, "mag (gauss)"),
    ):
        for i, c in enumerate(AX_COLORS):
            ax.plot(t[::st], x[::st, i], color=c, lw=0.7, label="xyz"[i])
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 4 - Time history of the IMU data (calibrated)")
    _save(fig, os.path.join(out_dir, "fig04_raw_time_histories.png"), files)

    # Fig. 5: gyro without / with moving mean
    mm = methods.moving_mean(gyr, taps)
    fig, axs = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for i, ax in enumerate(axs):
        ax.plot(t[::st], gyr[::st, i], color="tab:blue", lw=0.6, label="without moving mean")
        ax.plot(t[::st], mm[::st, i], color="k", lw=0.9, label=f"moving mean ({taps} taps)")
        ax.set_ylabel(f"rate {'xyz'[i]} (deg/s)")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 5 - Rate gyro output without and with moving mean")
    _save(fig, os.path.join(out_dir, "fig05_gyro_moving_mean.png"), files)

    def angle_fig(keys, styles, title, fname, zoom_pitch=False):
        fig, axs = plt.subplots(3, 1, figsize=(11, 8.5), sharex=True)
        for i, ax in enumerate(axs):
            if truth is not None:
                y = _unwrap_deg(truth[:, i]) if i == 2 else truth[:, i]
                ax.plot(t[::st], y[::st], color="0.5", lw=2.5, alpha=0.5, label="ground truth")
            for k, (c, ls) in zip(keys, styles):
                if k not in E:
                    continue
                y = _unwrap_deg(E[k][:, i]) if i == 2 else E[k][:, i]
                ax.plot(t[::st], y[::st], color=c, ls=ls, lw=0.9, label=analyze.LABELS.get(k, k))
            ax.set_ylabel(f"{NAMES_RPY[i]} (deg)")
            ax.grid(alpha=0.3)
        axs[0].legend(loc="upper right", fontsize=8)
        axs[-1].set_xlabel("time (s)")
        fig.suptitle(title)
        _save(fig, os.path.join(out_dir, fname), files)

    angle_fig(
        ("accel_mag", "gyro_integration", "cf"),
        (("tab:red", "-"), ("tab:green", "-"), ("k", "-")),
        "Fig. 6 - Roll, pitch, heading from accel/mag, gyro integration and complementary filter",
        "fig06_euler_methods.png",
    )
    angle_fig(
        ("cf", "kf", "quat_integration", "onboard_cf", "onboard_kf"),
        (("tab:red", "-"), ("tab:blue", "-"), ("tab:green", "-"), ("tab:orange", ":"), ("tab:purple", ":")),
        "Fig. 8 - Sensor fusion (CF, KF) and quaternion integration (float; dotted: onboard)",
        "fig08_cf_kf_quat.png",
    )

    # Fig. 9: zoom on pitch
    fig, ax = plt.subplots(figsize=(11, 4.5))
    mid = n // 2
    w = slice(max(mid - int(2 * rep["rate_hz"]), 0), min(mid + int(2 * rep["rate_hz"]), n))
    if truth is not None:
        ax.plot(t[w], truth[w, 1], color="0.5", lw=2.5, alpha=0.5, label="ground truth")
    for k, c in (
        ("cf", "tab:red"),
        ("kf", "tab:blue"),
        ("quat_integration", "tab:green"),
        ("onboard_kf", "tab:purple"),
    ):
        if k in E:
            ax.plot(t[w], E[k][w, 1], color=c, lw=1, label=analyze.LABELS.get(k, k))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("pitch (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 9 - Zoom on the pitch angle")
    _save(fig, os.path.join(out_dir, "fig09_pitch_zoom.png"), files)

    # Fig. 10: sensors only (no moving mean) vs treated (moving mean + KF)
    fig, axs = plt.subplots(3, 1, figsize=(11, 8.5), sharex=True)
    for i, ax in enumerate(axs):
        y0 = E["accel_mag"][:, i]
        y1 = E["kf"][:, i]
        if i == 2:
            y0, y1 = _unwrap_deg(y0), _unwrap_deg(y1)
        ax.plot(t[::st], y0[::st], color="tab:red", lw=0.6, label="sensors only")
        ax.plot(t[::st], y1[::st], color="k", lw=1.0, label="treated (moving mean + KF)")
        ax.set_ylabel(f"{NAMES_RPY[i]} (deg)")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 10 - Sensors only vs treated signal")
    _save(fig, os.path.join(out_dir, "fig10_sensors_vs_treated.png"), files)

    # Fig. 11: accelerations in sensor and NED frames (KF angles, eqs. 11-12)
    ned = methods.accel_to_ned(acc, euler_deg=E["kf"])
    fig, axs = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for i, c in enumerate(AX_COLORS):
        axs[0].plot(t[::st], acc[::st, i], color=c, lw=0.7, label="xyz"[i])
        axs[1].plot(t[::st], ned[::st, i], color=c, lw=0.7, label="NED"[i])
    axs[0].set_ylabel("sensor frame (m/s$^2$)")
    axs[1].set_ylabel("NED frame, gravity removed (m/s$^2$)")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 11 - Acceleration in sensor and NED frames")
    _save(fig, os.path.join(out_dir, "fig11_accel_ned.png"), files)

    if truth is not None:
        fig, axs = plt.subplots(3, 1, figsize=(11, 8.5), sharex=True)
        for k, c in (
            ("cf", "tab:red"),
            ("kf", "tab:blue"),
            ("onboard_cf", "tab:orange"),
            ("onboard_kf", "tab:purple"),
            ("vqf", "tab:green"),
        ):
            if k not in E:
                continue
            err = methods.wrap_deg(E[k] - truth)
            for i, ax in enumerate(axs):
                ax.plot(t[::st], err[::st, i], color=c, lw=0.7, label=analyze.LABELS.get(k, k))
        for i, ax in enumerate(axs):
            ax.set_ylabel(f"{NAMES_RPY[i]} error (deg)")
            ax.grid(alpha=0.3)
        axs[0].legend(loc="upper right", fontsize=8)
        axs[-1].set_xlabel("time (s)")
        fig.suptitle("Orientation error against ground truth")
        _save(fig, os.path.join(out_dir, "fig12_error_vs_truth.png"), files)
    return files
