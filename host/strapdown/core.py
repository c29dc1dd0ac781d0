"""ctypes binding of the portable core's batch replay (firmware/lib/strapdown/sd_replay.h).

The shared library is compiled from the core's own sources (firmware/lib/strapdown/*.cpp)
with the system C++ compiler, so the host replays exactly the code the UNO runs
(docs/architecture.md §1, §4). It is built into build/host/ of the repository checkout
(or $XDG_CACHE_HOME/strapdown when the package is used outside a checkout; set
STRAPDOWN_CORE_SRC to the core's directory then) and rebuilt whenever a core source is
newer than the library.
"""
from __future__ import annotations

import ctypes
import glob
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading

import numpy as np

from .errors import UserError

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.abspath(os.path.join(_HERE, "..", ".."))
_LOCK = threading.Lock()
_LIB = None
_LIB_PATH = None


class CoreError(UserError):
    """The core library could not be built or loaded, or a replay call failed."""


def core_source_dir() -> str:
    env = os.environ.get("STRAPDOWN_CORE_SRC")
    if env:
        return os.path.abspath(env)
    return os.path.join(_REPO, "firmware", "lib", "strapdown")


def _build_dir() -> str:
    if os.path.isdir(os.path.join(_REPO, "firmware", "lib", "strapdown")) and \
            os.access(_REPO, os.W_OK):
        return os.path.join(_REPO, "build", "host")
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "strapdown")


def _sources(src_dir):
    cpp = sorted(glob.glob(os.path.join(src_dir, "*.cpp")))
    hdr = sorted(glob.glob(os.path.join(src_dir, "*.h")))
    return cpp, hdr


def library_path(build: bool = True) -> str:
    """Path of the compiled core library, (re)building it when a source is newer."""
    src = core_source_dir()
    cpp, hdr = _sources(src)
    if not cpp or not os.path.exists(os.path.join(src, "sd_replay.h")):
        raise CoreError(f"core sources not found in {src} (set STRAPDOWN_CORE_SRC to "
                        "firmware/lib/strapdown of a Strapdown checkout)")
    tag = hashlib.sha1(src.encode()).hexdigest()[:8]
    out_dir = _build_dir()
    lib = os.path.join(out_dir, f"libstrapdown_core-{tag}.so")
    newest = max(os.path.getmtime(p) for p in cpp + hdr)
    if os.path.exists(lib) and os.path.getmtime(lib) >= newest:
        return lib
    if not build:
        raise CoreError(f"core library {lib} is missing or out of date")
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if not cxx:
        raise CoreError("no C++ compiler found (install g++) to build the core replay library")
    os.makedirs(out_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".core-", suffix=".so", dir=out_dir)
    os.close(fd)
    cmd = [cxx, "-O2", "-shared", "-fPIC", "-std=gnu++11", "-I", src, "-o", tmp] + cpp
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        os.unlink(tmp)
        raise CoreError(f"cannot run the C++ compiler {cxx}: {exc}") from exc
    if proc.returncode != 0:
        os.unlink(tmp)
        first = (proc.stderr.strip().splitlines() or ["(no output)"])
        err = next((ln for ln in first if "error" in ln), first[0])
        raise CoreError(f"building the core replay library failed: {err}")
    os.replace(tmp, lib)          # atomic: parallel test processes never see a half file
    return lib


def _load():
    global _LIB, _LIB_PATH
    with _LOCK:
        path = library_path()
        if _LIB is not None and _LIB_PATH == path:
            return _LIB
        lib = ctypes.CDLL(path)
        i16p = np.ctypeslib.ndpointer(dtype=np.int16, flags="C_CONTIGUOUS")
        u8p = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
        f64p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        blob = ctypes.c_char_p
        lib.sd_replay_fixed.argtypes = [blob, ctypes.c_size_t, ctypes.c_size_t, i16p, i16p, i16p,
                                        u8p, i16p, i16p, i16p]
        lib.sd_replay_fixed.restype = ctypes.c_int
        lib.sd_replay_ref.argtypes = [blob, ctypes.c_size_t, ctypes.c_size_t, i16p, i16p, i16p,
                                      u8p, f64p, f64p, f64p]
        lib.sd_replay_ref.restype = ctypes.c_int
        lib.sd_settings_blob_size.argtypes = []
        lib.sd_settings_blob_size.restype = ctypes.c_int
        lib.sd_settings_default_blob.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
        lib.sd_settings_default_blob.restype = ctypes.c_int
        u16p = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
        i32p = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
        lib.sd_bmp180_batch.argtypes = [u16p, ctypes.c_uint8, ctypes.c_size_t, i32p, i32p, i16p, i32p]
        lib.sd_bmp180_batch.restype = ctypes.c_int
        _LIB, _LIB_PATH = lib, path
        return lib


def available() -> tuple:
    """(True, '') when the core library builds and loads, else (False, reason)."""
    try:
        _load()
        return True, ""
    except UserError as exc:
        return False, str(exc)
    except OSError as exc:
        return False, f"cannot load the core library: {exc}"


def settings_blob_size() -> int:
    return int(_load().sd_settings_blob_size())


def default_settings_blob() -> bytes:
    """The core's default (paper) fusion settings, packed as in the log header."""
    lib = _load()
    n = lib.sd_settings_blob_size()
    buf = ctypes.create_string_buffer(n)
    got = lib.sd_settings_default_blob(buf, n)
    if got != n:
        raise CoreError(f"sd_settings_default_blob returned {got}, expected {n}")
    return buf.raw


def bmp180_compensate(calib_words, oss: int, ut, up) -> tuple:
    """BMP180 datasheet §3.5 integer compensation, the core's sd_bmp180_compensate (the
    firmware's code): calib_words = the 11 header words AC1..MD as stored, ut/up raw
    readings (up already >> (8 - oss)). Returns (temp_c10 int16, pressure_pa int32) arrays."""
    lib = _load()
    w = np.ascontiguousarray(np.asarray(calib_words, dtype=np.int64) & 0xFFFF, dtype=np.uint16)
    if w.shape != (11,):
        raise CoreError(f"BMP180 calibration must be 11 words, got shape {w.shape}")
    ut = np.ascontiguousarray(ut, dtype=np.int32).reshape(-1)
    up = np.ascontiguousarray(up, dtype=np.int32).reshape(-1)
    if ut.shape != up.shape:
        raise CoreError("ut and up must have the same length")
    t = np.zeros(len(ut), np.int16)
    p = np.zeros(len(ut), np.int32)
    if lib.sd_bmp180_batch(w, int(oss) & 3, len(ut), ut, up, t, p) != 0:
        raise CoreError("sd_bmp180_batch rejected its input")
    return t, p


def _inputs(log_or_arrays, settings_blob=None, start=None, stop=None):
    """Accepts a strapdown.logfile.Log or a mapping with accel, gyro, mag (n x 3 raw LSB),
    mag_fresh (n) and settings_blob. Returns contiguous arrays + blob."""
    if hasattr(log_or_arrays, "records"):
        log = log_or_arrays
        rec = log.records
        acc, gyr, mag = rec["accel"], rec["gyro"], rec["mag"]
        fresh = log.mag_fresh
        blob = settings_blob if settings_blob is not None else log.header.settings_blob
    else:
        d = log_or_arrays
        acc, gyr, mag = d["accel"], d["gyro"], d["mag"]
        fresh = d.get("mag_fresh")
        if fresh is None:
            fresh = np.ones(len(acc), np.uint8)
        blob = settings_blob if settings_blob is not None else d.get("settings_blob")
        if blob is None:
            blob = default_settings_blob()
    sl = slice(start, stop)
    acc = np.ascontiguousarray(np.asarray(acc)[sl], dtype=np.int16)
    gyr = np.ascontiguousarray(np.asarray(gyr)[sl], dtype=np.int16)
    mag = np.ascontiguousarray(np.asarray(mag)[sl], dtype=np.int16)
    fresh = np.ascontiguousarray(np.asarray(fresh)[sl], dtype=np.uint8)
    n = len(acc)
    for name, a in (("accel", acc), ("gyro", gyr), ("mag", mag)):
        if a.shape != (n, 3):
            raise CoreError(f"{name} must be an n x 3 array, got shape {a.shape}")
    if fresh.shape != (n,):
        raise CoreError(f"mag_fresh must have {n} entries, got shape {fresh.shape}")
    blob = bytes(blob)
    return acc, gyr, mag, fresh, blob


def replay_fixed(log_or_arrays, settings_blob=None, start=None, stop=None) -> dict:
    """Run the core's fixed-point fusion (bit-exact with the firmware) from a fresh
    sd_fusion_init over samples [start:stop]. Returns {'cf_bam16', 'kf_bam16' (n x 3),
    'quat_q14' (n x 4)} as int16 arrays."""
    lib = _load()
    acc, gyr, mag, fresh, blob = _inputs(log_or_arrays, settings_blob, start, stop)
    n = len(acc)
    cf = np.zeros((n, 3), np.int16)
    kf = np.zeros((n, 3), np.int16)
    qt = np.zeros((n, 4), np.int16)
    rc = lib.sd_replay_fixed(blob, len(blob), n, acc, gyr, mag, fresh, cf, kf, qt)
    if rc != 0:
        raise CoreError(f"core replay rejected the input (error {rc}: bad settings blob?)")
    return {"cf_bam16": cf, "kf_bam16": kf, "quat_q14": qt}


def replay_ref(log_or_arrays, settings_blob=None, start=None, stop=None) -> dict:
    """The core's double-precision reference of the same fusion. Returns {'cf_deg',
    'kf_deg' (n x 3), 'quat' (n x 4)} as float64."""
    lib = _load()
    acc, gyr, mag, fresh, blob = _inputs(log_or_arrays, settings_blob, start, stop)
    n = len(acc)
    cf = np.zeros((n, 3))
    kf = np.zeros((n, 3))
    qt = np.zeros((n, 4))
    rc = lib.sd_replay_ref(blob, len(blob), n, acc, gyr, mag, fresh, cf, kf, qt)
    if rc != 0:
        raise CoreError(f"core reference replay rejected the input (error {rc})")
    return {"cf_deg": cf, "kf_deg": kf, "quat": qt}


def bam16_to_deg(x):
    """int16 binary angle (32768 = 180 deg) to degrees (docs/architecture.md §1)."""
    return np.asarray(x, dtype=np.float64) * (180.0 / 32768.0)
