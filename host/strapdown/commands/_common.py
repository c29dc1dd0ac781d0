"""Helpers shared by the command modules (not a command itself: the name starts with _)."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys

import numpy as np
from tqdm import tqdm

from ..analyze import (  # noqa: F401 (the log-derived inputs the commands share)
    declination_deg,
    filter_params,
    fitted_rate_hz,
    hget,
    rate_hz,
    settings_of,
    truth_for_log,
)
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
        print(
            f"strapdown {command}: warning: {getattr(log, 'path', 'log')}: {line}", file=stream or sys.stderr
        )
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


def scales(log):
    """(lsb_per_g, lsb_per_dps, lsb_per_gauss) of a trusted header; refused (one line)
    when the header is missing, damaged or contradicts itself (strapdown.log.Log)."""
    return (log._scale("accelerometer scale"), log._scale("gyro scale"), log._scale("magnetometer scale"))


def progress(iterable=None, total=None, desc=None, unit="it"):
    """tqdm progress bar on a TTY, silent otherwise."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=not sys.stderr.isatty(), leave=False)


def write_json(obj, fh=None):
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
