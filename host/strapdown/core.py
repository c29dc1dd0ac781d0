"""The one binding of the portable core (firmware/lib/strapdown): batch replay of the onboard
fusion (sd_replay.h), the quaternion filter (sd_qf.h) and BMP180 compensation, through ctypes.

The core is compiled into the package when it is built (host/setup.py): the library
strapdown/_strapdown_core.{so,dylib,dll} sits beside this file, so the host replays exactly
the code the UNO runs (docs/architecture.md §1, §4) with no compiler and no checkout at run
time. For core development, STRAPDOWN_CORE_SRC=DIR builds DIR/*.cpp with the system C++
compiler instead (cached in $XDG_CACHE_HOME/strapdown, rebuilt when a source is newer).
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading

import numpy as np

from .errors import UserError

_HERE = os.path.dirname(os.path.abspath(__file__))
_CHECKOUT_CORE = os.path.abspath(os.path.join(_HERE, "..", "..", "firmware", "lib", "strapdown"))
LIB_NAME = "_strapdown_core"  # host/setup.py LIB_NAME
_LOCK = threading.Lock()
_LIB = None
_LIB_PATH = None


class CoreError(UserError):
    """The core library could not be found, built or loaded, or a core call failed."""


def _lib_filename() -> str:
    return LIB_NAME + {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


def packaged_library() -> str:
    """Path of the library built into the package (it may be missing in a broken install)."""
    return os.path.join(_HERE, _lib_filename())


def core_source_dir() -> str:
    """The core sources a developer build uses: STRAPDOWN_CORE_SRC, else the checkout's."""
    env = os.environ.get("STRAPDOWN_CORE_SRC")
    return os.path.abspath(env) if env else _CHECKOUT_CORE


def _sources(src_dir):
    return sorted(glob.glob(os.path.join(src_dir, "*.cpp"))), sorted(glob.glob(os.path.join(src_dir, "*.h")))


def _newest_source(src_dir) -> float:
    cpp, hdr = _sources(src_dir)
    return max((os.path.getmtime(p) for p in cpp + hdr), default=0.0)


def _developer_build(src: str, build: bool) -> str:
    """STRAPDOWN_CORE_SRC: compile src/*.cpp with the system C++ compiler (cached by path)."""
    cpp, _ = _sources(src)
    if not cpp or not os.path.exists(os.path.join(src, "sd_replay.h")):
        raise CoreError(
            f"core sources not found in {src} (STRAPDOWN_CORE_SRC must name firmware/lib/strapdown of a checkout)"
        )
    tag = hashlib.sha1(src.encode()).hexdigest()[:8]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    out_dir = os.path.join(base, "strapdown")
    lib = os.path.join(out_dir, f"{LIB_NAME}-{tag}{os.path.splitext(_lib_filename())[1]}")
    if os.path.exists(lib) and os.path.getmtime(lib) >= _newest_source(src):
        return lib
    if not build:
        raise CoreError(f"core library {lib} is missing or out of date")
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if not cxx:
        raise CoreError("no C++ compiler found (install g++) to build the core from STRAPDOWN_CORE_SRC")
    os.makedirs(out_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".core-", suffix=".so", dir=out_dir)
    os.close(fd)
    cmd = [cxx, "-O2", "-shared", "-fPIC", "-std=c++11", "-fno-exceptions", "-ffp-contract=off", "-I", src]
    try:
        proc = subprocess.run([*cmd, "-o", tmp, *cpp], capture_output=True, text=True)
    except OSError as exc:
        os.unlink(tmp)
        raise CoreError(f"cannot run the C++ compiler {cxx}: {exc}") from exc
    if proc.returncode != 0:
        os.unlink(tmp)
        lines = proc.stderr.strip().splitlines() or ["(no output)"]
        err = next((ln for ln in lines if "error" in ln), lines[0])
        raise CoreError(f"building the core library failed: {err}")
    os.replace(tmp, lib)  # atomic: parallel processes never see a half file
    return lib


def library_path(build: bool = True) -> str:
    """Path of the core library: the packaged one, or a developer build (STRAPDOWN_CORE_SRC).

    In an editable install of a checkout the packaged library is checked against the core
    sources beside it: a stale one is an error, never silently older code."""
    if os.environ.get("STRAPDOWN_CORE_SRC"):
        return _developer_build(core_source_dir(), build)
    lib = packaged_library()
    if not os.path.exists(lib):
        raise CoreError(
            f"the core library {lib} is missing: the package was installed without its compiled "
            "core (reinstall it from a wheel, or `pip install` the sdist with a C++ compiler)"
        )
    if os.path.isdir(_CHECKOUT_CORE) and os.path.getmtime(lib) < _newest_source(_CHECKOUT_CORE):
        raise CoreError(
            f"the core library {lib} is older than the sources in {_CHECKOUT_CORE}: rebuild it with "
            "`make setup` (or `python setup.py build_ext --inplace` in host/)"
        )
    return lib


# read_sector(ctx, lba, buf512) -> 1 on success (sd_card_check, sd_replay.h)
CARD_READ_FN = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_uint32, ctypes.POINTER(ctypes.c_uint8)
)


def _or_null(ndp):
    """An ndpointer argument type that also takes None (a null pointer: an optional output)."""

    class _OrNull(ndp):
        @classmethod
        def from_param(cls, obj):
            return None if obj is None else ndp.from_param(obj)

    return _OrNull


def _signatures() -> dict:
    i16p = np.ctypeslib.ndpointer(dtype=np.int16, flags="C_CONTIGUOUS")
    u8p = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
    u16p = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
    i32p = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
    f64p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    c_int, c_size, c_u8, c_u16, c_i16 = (
        ctypes.c_int,
        ctypes.c_size_t,
        ctypes.c_uint8,
        ctypes.c_uint16,
        ctypes.c_int16,
    )
    blob = ctypes.c_char_p
    signatures = {  # name: (argtypes, restype), as declared in sd_replay.h and sd_qf.h
        "sd_replay_fixed": ([blob, c_size, c_size, i16p, i16p, i16p, u8p, i16p, i16p, i16p], c_int),
        "sd_replay_ref": ([blob, c_size, c_size, i16p, i16p, i16p, u8p, f64p, f64p, f64p], c_int),
        "sd_settings_blob_size": ([], c_int),
        "sd_settings_default_blob": ([ctypes.c_char_p, c_size], c_int),
        "sd_settings_recommended_blob": ([ctypes.c_char_p, c_size], c_int),
        "sd_bmp180_batch": ([u16p, c_u8, c_size, i32p, i32p, i16p, i32p], c_int),
        "sd_qf_batch": (
            [
                c_int,
                blob,
                c_size,
                c_u16,
                c_u8,
                c_u8,
                c_u8,
                c_u8,
                c_i16,
                c_size,
                i16p,
                i16p,
                i16p,
                u8p,
                i16p,
                f64p,
                u8p,
                _or_null(f64p),
            ],
            c_int,
        ),
        "sd_qf_default_blob": ([ctypes.c_char_p, c_size], c_int),
        "sd_qf_state_size": ([], c_int),
        "sd_scale_gyro_lsb_per_dps_x10": ([c_int], c_int),
        "sd_scale_accel_lsb_per_g": ([c_int], c_int),
        "sd_scale_mag_lsb_per_gauss": ([c_int, c_int], c_int),
        "sd_card_check": ([CARD_READ_FN, ctypes.c_void_p], c_int),
    }
    return signatures


_SIGNATURES = _signatures()
BOUND_FUNCTIONS = tuple(_SIGNATURES)  # checked against the headers' extern "C" API by a test


def _bind(lib):
    for name, (argtypes, restype) in _SIGNATURES.items():
        try:
            fn = getattr(lib, name)
        except AttributeError as exc:
            raise CoreError(f"the core library does not export {name}: {exc}") from exc
        fn.argtypes, fn.restype = argtypes, restype
    return lib


def _load():
    global _LIB, _LIB_PATH
    with _LOCK:
        path = library_path()
        if _LIB is not None and _LIB_PATH == path:
            return _LIB
        try:
            lib = ctypes.CDLL(path)
        except OSError as exc:
            raise CoreError(f"cannot load the core library {path}: {exc}") from exc
        _LIB, _LIB_PATH = _bind(lib), path
        return _LIB


def available() -> tuple:
    """(True, '') when the core library loads, else (False, reason)."""
    try:
        _load()
        return True, ""
    except UserError as exc:
        return False, str(exc)


def settings_blob_size() -> int:
    return int(_load().sd_settings_blob_size())


def _settings_blob(fn_name: str) -> bytes:
    lib = _load()
    n = lib.sd_settings_blob_size()
    buf = ctypes.create_string_buffer(n)
    got = getattr(lib, fn_name)(buf, n)
    if got != n:
        raise CoreError(f"{fn_name} returned {got}, expected {n}")
    return buf.raw


def default_settings_blob() -> bytes:
    """The core's default (paper) fusion settings, packed as in the log header."""
    return _settings_blob("sd_settings_default_blob")


def recommended_settings_blob() -> bytes:
    """The fusion settings of the firmware's `preset recommended` (sd_params.cpp), packed."""
    return _settings_blob("sd_settings_recommended_blob")


def _scale(value: int, what: str) -> int:
    if value <= 0:
        raise CoreError(f"no {what} in the core's scale table (sd_sensor.h)")
    return value


def gyro_lsb_per_dps(gyro_range: int) -> float:
    """MPU-6050 gyro LSB per deg/s for FS_SEL 0..3 (131 .. 16.4), the core's sd_sensor table."""
    x10 = _load().sd_scale_gyro_lsb_per_dps_x10(int(gyro_range))
    return _scale(x10, f"gyro range code {gyro_range}") / 10.0


def accel_lsb_per_g(accel_range: int) -> float:
    """MPU-6050 accelerometer LSB per g for AFS_SEL 0..3 (16384 .. 2048), sd_sensor table."""
    return float(
        _scale(_load().sd_scale_accel_lsb_per_g(int(accel_range)), f"accel range code {accel_range}")
    )


def mag_lsb_per_gauss(mag_kind: int, mag_gain: int) -> float:
    """Magnetometer LSB per gauss by sd_mag_kind_t and gain code (HMC5883L 1370 .. 230,
    QMC5883L 12000 / 3000), sd_sensor table."""
    value = _load().sd_scale_mag_lsb_per_gauss(int(mag_kind), int(mag_gain))
    return float(_scale(value, f"magnetometer kind {mag_kind} gain {mag_gain}"))


def card_check(read_sector) -> int:
    """The firmware's own card check (sd_fat32_mount + sd_fat32_suits) on a card read by
    read_sector(lba) -> 512 bytes (shorter = read error). Returns 0 when the logger accepts
    the card, else a negative sd_fat32_status_t (sd_fat32.h). Nothing is written."""
    lib = _load()

    def rd(ctx, lba, buf):
        data = read_sector(int(lba))
        if len(data) != 512:
            return 0
        ctypes.memmove(buf, data, 512)
        return 1

    return int(lib.sd_card_check(CARD_READ_FN(rd), None))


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
    """Accepts a strapdown.log.Log or a mapping with accel, gyro, mag (n x 3 raw LSB),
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


# ---- quaternion filter (sd_qf.h) ------------------------------------------------------


def qf_state_size() -> int:
    """sizeof(sd_qf_t) on this platform (the AVR figure is in docs/budgets.md)."""
    return int(_load().sd_qf_state_size())


def qf_default_blob() -> bytes:
    """The core's default quaternion-filter settings blob (sd_qf_settings_pack)."""
    lib = _load()
    buf = ctypes.create_string_buffer(64)
    n = lib.sd_qf_default_blob(buf, len(buf))
    if not 0 < n <= len(buf):
        raise CoreError(f"sd_qf_default_blob returned {n}")
    return buf.raw[:n]


def qf_batch(raw: dict, fixed: bool = True, blob: bytes = None, gyro_bias: bool = False) -> tuple:
    """Run the core's quaternion filter (sd_qf_batch) from a fresh start over raw LSB arrays:
    raw has accel_lsb, gyro_lsb, mag_lsb (n x 3), mag_fresh (n), rate_hz and optionally
    gyro_range, accel_range, mag_kind, mag_gain, declination_bam16. fixed: fixed point
    (bit-exact with the UNO), else the double reference. Returns (quat (n x 4) float,
    status (n) uint8, quat_q14 (n x 4) int16, zero for the reference); with gyro_bias also
    the filter's gyro-bias estimate after each sample (n x 3, deg/s, body axes)."""
    lib = _load()
    blob = qf_default_blob() if blob is None else bytes(blob)
    acc = np.ascontiguousarray(raw["accel_lsb"], dtype=np.int16)
    gyr = np.ascontiguousarray(raw["gyro_lsb"], dtype=np.int16)
    mag = np.ascontiguousarray(raw["mag_lsb"], dtype=np.int16)
    fresh = np.ascontiguousarray(raw["mag_fresh"], dtype=np.uint8)
    n = len(gyr)
    for name, a in (("accel_lsb", acc), ("gyro_lsb", gyr), ("mag_lsb", mag)):
        if a.shape != (n, 3):
            raise CoreError(f"{name} must be an n x 3 array, got shape {a.shape}")
    if fresh.shape != (n,):
        raise CoreError(f"mag_fresh must have {n} entries, got shape {fresh.shape}")
    q14 = np.zeros((n, 4), dtype=np.int16)
    qd = np.zeros((n, 4), dtype=np.float64)
    st = np.zeros(n, dtype=np.uint8)
    bias = np.zeros((n, 3), dtype=np.float64) if gyro_bias else None
    rc = lib.sd_qf_batch(
        1 if fixed else 0, blob, len(blob), int(raw["rate_hz"]), int(raw.get("gyro_range", 0)),
        int(raw.get("accel_range", 0)), int(raw.get("mag_kind", 1)), int(raw.get("mag_gain", 1)),
        int(raw.get("declination_bam16", 0)), n, acc, gyr, mag, fresh, q14, qd, st, bias,
    )  # fmt: skip
    if rc != 0:
        raise CoreError(f"sd_qf_batch rejected its input (error {rc}: bad settings blob?)")
    q = q14.astype(np.float64) / 16384.0 if fixed else qd
    return (q, st, q14, bias) if gyro_bias else (q, st, q14)
