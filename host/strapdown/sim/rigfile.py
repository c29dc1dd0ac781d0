"""The virtual rig's input file `.rigin` (docs/architecture.md §3).

64-byte header: magic b"SDRIGIN1", uint32 version = 1, uint32 row_rate_hz, uint32 n_rows,
zero padding; then n_rows rows of 11 little-endian float32:
gyro_dps[3], accel_g[3], mag_gauss[3], temp_c, pressure_pa, in the sensors' own axes
(chip frames), errors applied except quantization and range saturation.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from ..errors import UserError

MAGIC = b"SDRIGIN1"
VERSION = 1
HEADER_SIZE = 64
N_COLUMNS = 11
COLUMNS = (
    "gyro_x_dps",
    "gyro_y_dps",
    "gyro_z_dps",
    "accel_x_g",
    "accel_y_g",
    "accel_z_g",
    "mag_x_gauss",
    "mag_y_gauss",
    "mag_z_gauss",
    "temp_c",
    "pressure_pa",
)
_HEAD = struct.Struct("<8sIII")


class RigFileError(UserError):
    """A .rigin file that cannot be read or written as specified."""


def pack_rows(gyro_dps, accel_g, mag_gauss, temp_c, pressure_pa) -> np.ndarray:
    """Stack the columns into the (n, 11) float32 row array."""
    cols = [
        np.asarray(gyro_dps, float).reshape(-1, 3),
        np.asarray(accel_g, float).reshape(-1, 3),
        np.asarray(mag_gauss, float).reshape(-1, 3),
        np.asarray(temp_c, float).reshape(-1, 1),
        np.asarray(pressure_pa, float).reshape(-1, 1),
    ]
    n = {len(c) for c in cols}
    if len(n) != 1:
        raise RigFileError(f"rigin columns have different lengths: {sorted(n)}")
    return np.hstack(cols).astype("<f4")


def write_rigin(path, rows, row_rate_hz: int = 1000) -> str:
    """Write rows (n, 11) to `path`; refuses non-finite values (the rig would misread them)."""
    rows = np.asarray(rows)
    if rows.ndim != 2 or rows.shape[1] != N_COLUMNS:
        raise RigFileError(f"rigin rows must have shape (n, {N_COLUMNS}), got {rows.shape}")
    if len(rows) == 0:
        raise RigFileError("rigin needs at least one row")
    if not (isinstance(row_rate_hz, (int, np.integer)) and 0 < row_rate_hz < 2**32):
        raise RigFileError(f"row_rate_hz must be a positive integer, got {row_rate_hz!r}")
    rows32 = rows.astype("<f4")
    if not np.all(np.isfinite(rows32)):
        bad = np.argwhere(~np.isfinite(rows32))[0]
        raise RigFileError(f"rigin row {bad[0]} column {COLUMNS[bad[1]]} is not finite")
    header = _HEAD.pack(MAGIC, VERSION, int(row_rate_hz), len(rows32)).ljust(HEADER_SIZE, b"\0")
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(header)
        fh.write(rows32.tobytes())
    os.replace(tmp, path)
    return str(path)


def read_rigin(path):
    """Returns (row_rate_hz, rows float32 (n, 11)); RigFileError on a bad file."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(HEADER_SIZE)
            body = fh.read()
    except OSError as exc:
        raise RigFileError(f"cannot read {path}: {exc.strerror}") from None
    if len(head) < HEADER_SIZE:
        raise RigFileError(f"{path}: too short for a .rigin header ({len(head)} bytes)")
    magic, version, rate, n = _HEAD.unpack_from(head)
    if magic != MAGIC:
        raise RigFileError(f"{path}: not a .rigin file (magic {magic!r})")
    if version != VERSION:
        raise RigFileError(f"{path}: unsupported .rigin version {version} (this reader: {VERSION})")
    if rate == 0:
        raise RigFileError(f"{path}: row rate is 0")
    need = n * N_COLUMNS * 4
    if len(body) != need:
        raise RigFileError(f"{path}: header says {n} rows ({need} bytes) but {len(body)} bytes follow")
    rows = np.frombuffer(body, dtype="<f4").reshape(n, N_COLUMNS)
    return int(rate), rows
