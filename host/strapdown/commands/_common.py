"""Helpers shared by the command modules (not a command itself: the name starts with _)."""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys

import numpy as np

from ..errors import UserError
from ..log import read_log



def open_log(path):
    """read_log with a one-line error for a missing path, a directory or a non-log file;
    '-' reads standard input, named pipes and devices are read as streams."""
    if path != "-" and not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if path != "-" and os.path.isdir(path):
        raise UserError(f"{path}: is a directory, expected a Strapdown log file")
    try:
        return read_log(path)
    except UserError:
        raise
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read log: {exc}") from exc


def warn_if_not_clean(log, command: str, stream=None) -> bool:
    """One line on stderr when the log is not clean (export, analyze, plot, ...).
    Returns True when it warned."""
    line = log.integrity.warning_line()
    if line:
        print(f"strapdown {command}: warning: {getattr(log, 'path', 'log')}: {line}", file=stream or sys.stderr)
    return bool(line)


def positive_seconds(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def check_output(path: str, inputs=(), directory: bool = False) -> str:
    """Refuses, with one line, an output path that cannot be written: a directory where a
    file is wanted (or a file where a directory is), a missing parent folder, or the
    path of an input (it would be overwritten)."""
    if not path:
        raise UserError("empty output path")
    if directory:
        if os.path.exists(path) and not os.path.isdir(path):
            raise UserError(f"{path}: exists and is not a directory")
        parent = os.path.dirname(os.path.abspath(path))
    else:
        if os.path.isdir(path):
            raise UserError(f"{path}: is a directory, expected an output file name")
        parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise UserError(f"{path}: directory {parent} does not exist")
    for src in inputs:
        if src and src != "-" and os.path.exists(src) and os.path.exists(path):
            try:
                same = os.path.samefile(src, path)
            except OSError:
                same = False
            if same:
                raise UserError(f"{path}: is the input {src}; refusing to overwrite it")
    return path


@contextlib.contextmanager
def writing(path: str):
    """Turns an OSError while writing an output (full disk, permissions) into one line."""
    try:
        yield
    except OSError as exc:
        raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from exc


def hget(header, name, default=None):
    """Header attribute or dict key."""
    if isinstance(header, dict):
        return header.get(name, default)
    return getattr(header, name, default)


def settings_of(log) -> dict:
    """The header's settings when the header is trusted for them, else {}."""
    if hasattr(log, "known") and not log.known("settings"):
        return {}
    s = hget(log.header, "settings", None) or {}
    return dict(s)


def rate_hz(log) -> float:
    """The nominal rate of a trusted header, else the rate the block timestamps show."""
    r = log.nominal_rate_hz if hasattr(log, "nominal_rate_hz") else hget(log.header, "sample_rate_hz", None)
    if not r and hasattr(log, "clock"):
        r = log.clock["rate_hz"]
    return float(r or 250)


def fitted_rate_hz(log) -> float:
    """Sensor rate from the time axis (sample index / fitted sensor clock) when usable."""
    t = np.asarray(getattr(log, "time_s", []), dtype=float)
    idx = np.asarray(getattr(log, "sample_index", []), dtype=float)
    if len(t) > 10 and t[-1] > t[0] and idx[-1] > idx[0]:
        return float((idx[-1] - idx[0]) / (t[-1] - t[0]))
    return rate_hz(log)


def scales(log):
    """(lsb_per_g, lsb_per_dps, lsb_per_gauss) of a trusted header; refused (one line)
    when the header is missing, damaged or contradicts itself (strapdown.log.Log)."""
    return (log._scale("accelerometer scale"), log._scale("gyro scale"), log._scale("magnetometer scale"))


def calibrated(log, use_calibration=True, records=None):
    """Log.calibrated(): the one path to physical units (see strapdown.log.reader)."""
    return log.calibrated(use_calibration=use_calibration, records=records)


def declination_deg(log) -> float:
    return float(settings_of(log).get("declination_bam16", 0)) * 180.0 / 32768.0


def filter_params(log) -> dict:
    """The CF/KF constants stored in the log, in the units of strapdown.methods."""
    s = settings_of(log)
    p = {}
    if "cf_alpha_q16" in s:
        p["alpha"] = s["cf_alpha_q16"] / 65536.0
    if "kf_r_udeg2" in s:
        p["r_deg2"] = s["kf_r_udeg2"] * 1e-6
    if "kf_q_angle_udeg2_per_s" in s:
        p["q_angle_per_s"] = s["kf_q_angle_udeg2_per_s"] * 1e-6
    if "kf_q_bias_udps2_per_s" in s:
        p["q_bias_per_s"] = s["kf_q_bias_udps2_per_s"] * 1e-6
    if "movmean_taps" in s:
        p["movmean_taps"] = int(s["movmean_taps"])
    return p


def progress(iterable=None, total=None, desc=None, unit="it"):
    """tqdm progress bar on a TTY, silent otherwise."""
    from tqdm import tqdm
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=not sys.stderr.isatty(),
                leave=False)


def truth_for_log(log, truth_path, rig_report=None):
    """Ground truth (strapdown.sim's truth.npz) resampled at every record of `log`, with
    strapdown.sim.truth_at: record i is at scenario time t_first + i * period, taken from
    the rig report (rig-report.json next to the truth file, or `rig_report`) when it
    states them, else period = 1 / header rate and t_first estimated by matching |gyro|
    to the true |rate| (docs/scenarios.md). Returns the truth_at dict (euler_deg,
    quat_wxyz, accel_ned_mps2, ..., 'alignment')."""
    from .. import sim
    if not os.path.exists(truth_path):
        raise UserError(f"{truth_path}: no such truth file")
    tr = sim.read_truth(truth_path)
    if rig_report is None:
        cand = os.path.join(os.path.dirname(os.path.abspath(truth_path)), "rig-report.json")
        rig_report = cand if os.path.exists(cand) else None
    return sim.truth_at(log, tr, rig_report)


def write_json(obj, fh=None):
    import json
    (fh or sys.stdout).write(json.dumps(obj, indent=1, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (bytes, bytearray)):
        return o.hex()
    return str(o)
