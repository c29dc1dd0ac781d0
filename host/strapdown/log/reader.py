"""Reader of Strapdown logs (SD files, card images, serial captures, pipes): `Log`, `LogHeader`.

docs/architecture.md §4 is the API contract, docs/log-format.md the byte layout and the
recovery rules (§8). The reader never raises on damage: it decodes every valid block of
this run and says exactly which blocks are bad, foreign or inconsistent, and why
(`Log.integrity`, strapdown.log.integrity). It raises `LogFormatError` only when the input
is not a Strapdown log at all or has an unknown major format version.

The input is streamed through the one block scanner (strapdown.log.scanner) in chunks:
memory is O(chunk) plus the decoded records, time linear, holes of sparse files skipped.
Which blocks belong to the run: those after the first valid header block and before the
next one, with this run's identity (1.2: run_id; 1.0/1.1: run number), forming one
consistent chain (sequence up, sample index and MCU time moving together, counters never
going back); everything else is counted, never merged.
"""

from __future__ import annotations

import dataclasses
import io
import os
import stat
import sys
import warnings
from typing import List, Optional, Tuple

import numpy as np

from .. import core
from ..errors import LogFormatError, UserError
from . import format as lf
from . import integrity as ig
from .integrity import IntegrityReport
from .scanner import CHUNK_BYTES, BlockScanner, scan_file

_U32 = np.dtype("<u4")

# Chain consistency of consecutive blocks (reader): MCU time step vs sample index step x
# the period the timestamps show (median over the run: the MPU's clock against the MCU's,
# whatever their +-2 % offset from nominal). Within a run that ratio drifts only with
# temperature (well under 0.2 % between neighbouring blocks); the firmware stamps within a
# few hundred us, a few ms after a sensor outage (docs/firmware.md). Allowed: 0.2 % of the
# step plus 1.5 sample periods (6 ms at 250 Hz, at most 10 ms): a block off by more is not of
# this recording (a stale block of an older run). A shifted sample index is caught exactly
# by the lost-sample rule below; `verify` judges the timestamps far tighter.
CHAIN_RATE_TOL = 0.002
CHAIN_TIME_TOL_PERIODS = 1.5
CHAIN_TIME_TOL_US = 10000.0
CHAIN_MAX_CHECKED_US = 1 << 30  # longer steps: the 32-bit micros() difference is ambiguous


def unwrap_u32(values) -> np.ndarray:
    """uint32 counters in file order as int64, unwrapped across 2^32 (sample index, block
    sequence): consecutive values are taken as a signed 32-bit step apart."""
    v = np.asarray(values).astype(np.int64)
    if len(v) < 2:
        return v
    d = np.diff(v)
    d = (d + 2**31) % 2**32 - 2**31
    return v[0] + np.concatenate(([0], np.cumsum(d)))


# BMP180 datasheet §3 (operating conditions): 300..1100 hPa, -40..+85 degC. A value logged
# as compensated (minor 0) outside them is no reading of the part (raw UP / UT taken as
# compensated values): NaN. From minor 1 the core's own compensation gives the values.
# The per-sample columns of `Log.columns()` (and of `strapdown export`), in file order.
PHYSICAL_COLUMNS = tuple(
    [f"{pre}{ax}_{unit}" for pre, unit in (("a", "mps2"), ("g", "dps"), ("m", "gauss")) for ax in "xyz"]
    + ["temp_c", "baro_pa"]
)
COLUMNS = (
    ("time_s", "sample_index")
    + PHYSICAL_COLUMNS
    + tuple(f"{f}_{a}_deg" for f in ("cf", "kf") for a in ("roll", "pitch", "heading"))
    + ("qw", "qx", "qy", "qz", "flags", "block_status", "valid")
)
BARO_PA_RANGE = (30000.0, 110000.0)
BARO_TEMP_C_RANGE = (-40.0, 85.0)


def _baro_range(p, t):
    out = (
        (p < BARO_PA_RANGE[0])
        | (p > BARO_PA_RANGE[1])
        | (t < BARO_TEMP_C_RANGE[0])
        | (t > BARO_TEMP_C_RANGE[1])
    )
    p[out] = np.nan
    t[out] = np.nan
    return p, t


def _s32(d):
    return (np.asarray(d, np.int64) + 2**31) % 2**32 - 2**31


@dataclasses.dataclass
class LogHeader:
    format_version: Tuple[int, int]
    firmware_version: str
    run_number: int
    reset_cause: int
    reset_cause_names: List[str]
    storage_backend: str
    start_mcu_time_us: int
    start_uptime_ms: int
    sample_rate_hz: int
    smplrt_div: int
    dlpf_cfg: int
    gyro_range_dps: int
    accel_range_g: int
    lsb_per_dps: float
    lsb_per_g: float
    mag_kind: str
    mag_gain: int
    lsb_per_gauss: float
    temp_lsb_per_c: float
    temp_offset_c: float
    mpu_whoami: int
    mag_id: bytes
    baro_present: bool
    baro_chip_id: int
    baro_oss: int
    bmp180_calib: dict
    settings: dict
    settings_blob: bytes
    crc_ok: bool = True
    offset: int = 0
    run_id: Optional[int] = None  # format 1.2: the run identity
    boot_count: Optional[int] = None  # format 1.2
    errors: List[Tuple[str, str]] = dataclasses.field(default_factory=list)  # check_header errors
    flags: List[Tuple[str, str]] = dataclasses.field(default_factory=list)  # check_header flags
    unknown: List[str] = dataclasses.field(default_factory=list)  # quantities not decodable

    @classmethod
    def from_block(cls, block: bytes, offset: int = 0, crc_ok: bool = True) -> LogHeader:
        h = np.frombuffer(bytes(block[: lf.BLOCK_SIZE]), lf.HEADER_BLOCK_DTYPE)[0]
        gr, ar, mk = int(h["gyro_range"]), int(h["accel_range"]), int(h["mag_kind"])
        blob = bytes(h["settings_blob"].tobytes())
        minor = int(h["version_minor"])
        errors, flags, unknown = [], [], set()
        for name, sev, qty, msg in lf.check_header(h):
            (errors if sev == "error" else flags).append((name, msg))
            if sev == "error":
                unknown.update(qty)
        return cls(
            format_version=(int(h["version_major"]), minor),
            firmware_version=bytes(h["firmware_version"]).split(b"\0")[0].decode("ascii", "replace"),
            run_number=int(h["run_number"]),
            reset_cause=int(h["reset_cause"]),
            reset_cause_names=[n for b, n in lf.RESET_CAUSES.items() if int(h["reset_cause"]) & b],
            storage_backend=lf.BACKENDS.get(
                int(h["storage_backend"]), f"unknown({int(h['storage_backend'])})"
            ),
            start_mcu_time_us=int(h["start_mcu_time_us"]),
            start_uptime_ms=int(h["start_uptime_ms"]),
            sample_rate_hz=int(h["sample_rate_hz"]),
            smplrt_div=int(h["smplrt_div"]),
            dlpf_cfg=int(h["dlpf_cfg"]),
            gyro_range_dps=lf.GYRO_RANGES_DPS[gr] if gr < 4 else 0,
            accel_range_g=lf.ACCEL_RANGES_G[ar] if ar < 4 else 0,
            lsb_per_dps=int(h["gyro_lsb_per_kdps"]) / 1000.0,
            lsb_per_g=float(h["accel_lsb_per_g"]),
            mag_kind=lf.MAG_KINDS.get(mk, f"unknown({mk})"),
            mag_gain=int(h["mag_gain"]),
            lsb_per_gauss=float(h["mag_lsb_per_gauss"]),
            temp_lsb_per_c=int(h["temp_lsb_per_c100"]) / 100.0,
            temp_offset_c=int(h["temp_offset_c100"]) / 100.0,
            mpu_whoami=int(h["mpu_whoami"]),
            mag_id=bytes(h["mag_id"].tobytes()),
            baro_present=bool(h["baro_present"]),
            baro_chip_id=int(h["baro_chip_id"]),
            baro_oss=int(h["baro_oss"]),
            bmp180_calib=lf.decode_bmp180_calib(h["bmp180_calib"]),
            settings=lf.decode_settings(blob),
            settings_blob=blob,
            crc_ok=crc_ok,
            offset=offset,
            run_id=int(h["run_id"]) if minor >= lf.MINOR_RUN_ID else None,
            boot_count=int(h["boot_count"]) if minor >= lf.MINOR_RUN_ID else None,
            errors=errors,
            flags=flags,
            unknown=sorted(unknown),
        )

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["mag_id"] = self.mag_id.hex()
        d["settings_blob"] = self.settings_blob.hex()
        d["settings"] = {k: (v.hex() if isinstance(v, bytes) else v) for k, v in self.settings.items()}
        return d


def _open_source(path):
    """(file object, name, seekable) for a path, '-' (stdin), a named pipe or a device.
    Raises LogFormatError with one clear line when it cannot be read."""
    if path == "-":
        return sys.stdin.buffer, "<stdin>", False
    try:
        st = os.stat(path)
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    if stat.S_ISDIR(st.st_mode):
        raise LogFormatError(f"{path}: is a directory, expected a Strapdown log file")
    try:
        fh = open(path, "rb", buffering=0)
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    return fh, path, stat.S_ISREG(st.st_mode)


class _Collector:
    """Consumes scanner events: keeps the first header, the data blocks that may be this
    run's (bounded by what can be decided on the fly), and fills the report."""

    def __init__(self, rep: IntegrityReport):
        self.rep = rep
        self.header_raw = None  # first CRC-valid header block of major 1
        self.header_off = None
        self.next_header_off = None  # a later valid header: the run ends there
        self.unknown_major = None
        self.header0_damaged = None  # offset 0 holds a header magic with a bad CRC
        self.hdr = bytearray()  # 28-byte headers of the data blocks kept
        self.rec = bytearray()  # their 480-byte record areas (become Log.records)
        self.offsets = []
        self.pre_header = 0  # kept data blocks before the first header
        self.key = None  # on-the-fly identity filter (u16 at 26) once known
        self.last_kept_end = 0
        self.foreign_since_kept = 0  # foreign blocks after the last stored data block
        self.text_budget = 1 << 16

    def event(self, e):
        rep = self.rep
        kind = e[0]
        if kind == "blocks":
            self._data_run(e[1], e[2])
        elif kind == "block":
            off, b = e[1], e[2]
            if off % lf.BLOCK_SIZE:
                rep.resynced = True
            if b[3] == 0x48:  # 'H'
                self._header(off, b)
            else:
                self._data(off, b)
        elif kind == "bad":
            off, n, reason, head = e[1], e[2], e[3], e[4]
            if off == 0 and reason == ig.REASON_CRC and head[:4] == lf.MAGIC_HEADER:
                self.header0_damaged = head
                rep.header_offset = 0
                rep.header_crc_bad = True
                rep.add_bad(0, ig.REASON_HEADER_CRC)
            else:
                rep.add_bad(off, reason)
                k = n // lf.BLOCK_SIZE
                if k > 1:  # a run of garbage slots: one entry, every slot counted
                    rep.bad_block_count += k - 1
                    rep.bad_reason_counts[reason] += k - 1
        elif kind == "erased":
            off, n = e[1], e[2]
            k = max(1, n // lf.BLOCK_SIZE)
            rep.erased_blocks_inside += k
            rep.bad_block_count += k - 1
            rep.add_bad(off, ig.REASON_ERASED)
            rep.bad_reason_counts[ig.REASON_ERASED] += k - 1
        elif kind == "erased_tail":
            rep.trailing_erased_blocks += e[2] // lf.BLOCK_SIZE
        elif kind == "torn":
            rep.torn_tail = True
            rep.torn_tail_bytes = e[2]
        elif kind == "text":
            chunk = e[2]
            rep.garbage_bytes += len(chunk)
            if len(rep.text_lines) < ig.LIST_MAX and self.text_budget > 0:
                self.text_budget -= len(chunk)
                for line in bytes(chunk).split(b"\n"):
                    line = line.strip(b"\r")
                    if line and all(32 <= c < 127 for c in line) and len(rep.text_lines) < ig.LIST_MAX:
                        rep.text_lines.append(line.decode("ascii"))

    def _header(self, off, b):
        major = b[4]
        if major != lf.VERSION_MAJOR:
            if self.unknown_major is None:
                self.unknown_major = (major, b[5])
            return
        if self.header_raw is None:
            self.header_raw, self.header_off = bytes(b), off
            # data blocks kept before it are of an earlier run
            if self.offsets:
                n = len(self.offsets)
                self.rep.foreign_blocks += n
                for o in self.offsets[: ig.LIST_MAX]:
                    self.rep.add_bad(o, ig.REASON_OTHER_RUN)
                self.hdr, self.rec = bytearray(), bytearray()
                self.offsets = []
            return
        if self.next_header_off is None:
            self.next_header_off = off
        self.rep.extra_headers += 1

    def _data(self, off, b):
        if self.next_header_off is not None:  # after a second header: another run
            self._foreign(off)
            return
        if self.header_raw is not None and self.key is None:
            hh = np.frombuffer(self.header_raw, lf.HEADER_BLOCK_DTYPE)[0]
            if int(hh["version_minor"]) >= lf.MINOR_RUN_ID:
                self.key = ("u32", int(hh["run_id"]))
            else:
                self.key = ("u16", int(hh["run_number"]) & 0xFFFF)
        if self.key is not None:
            v = (
                int.from_bytes(b[24:28], "little")
                if self.key[0] == "u32"
                else int.from_bytes(b[26:28], "little")
            )
            if v != self.key[1]:
                self._foreign(off)
                return
        self._store(b, 1)
        self.offsets.append(off)
        self.foreign_since_kept = 0

    def _store(self, b, n):
        a = np.frombuffer(b, np.uint8).reshape(n, lf.BLOCK_SIZE)
        self.hdr += a[:, : lf.BLOCK_HEADER_SIZE].tobytes()
        self.rec += a[:, lf.BLOCK_HEADER_SIZE : lf.CRC_OFFSET].tobytes()

    def _data_run(self, off, b):
        """A run of aligned data blocks: kept at once when all carry this run's identity."""
        n = len(b) // lf.BLOCK_SIZE
        if off % lf.BLOCK_SIZE:
            self.rep.resynced = True
        if self.next_header_off is None and self.header_raw is not None and self.key is None:
            self._data(off, b[: lf.BLOCK_SIZE])  # sets the key
            off, b, n = off + lf.BLOCK_SIZE, b[lf.BLOCK_SIZE :], n - 1
        if self.next_header_off is None and n:
            if self.key is None:
                match = True
            else:
                a = np.frombuffer(b, np.uint8).reshape(n, lf.BLOCK_SIZE)
                v = (
                    a[:, 24:28].copy().view("<u4").reshape(-1)
                    if self.key[0] == "u32"
                    else a[:, 26:28].copy().view("<u2").reshape(-1)
                )
                match = bool(np.all(v == self.key[1]))
            if match:
                self._store(b, n)
                self.offsets.extend(range(off, off + n * lf.BLOCK_SIZE, lf.BLOCK_SIZE))
                self.foreign_since_kept = 0
                return
        for i in range(n):
            self._data(off + i * lf.BLOCK_SIZE, b[i * lf.BLOCK_SIZE : (i + 1) * lf.BLOCK_SIZE])

    def _foreign(self, off):
        self.rep.foreign_blocks += 1
        self.foreign_since_kept += 1
        self.rep.add_bad(off, ig.REASON_OTHER_RUN)


class Log:
    """A decoded Strapdown log; see docs/architecture.md §4. Open with `strapdown.read_log(path)`."""

    def __init__(
        self,
        data=None,
        path: Optional[str] = None,
        *,
        _fh=None,
        _seekable=False,
        chunk_bytes: int = CHUNK_BYTES,
    ):
        self.path = path
        self._cache = {}
        if _fh is None:
            if isinstance(data, np.ndarray):
                data = data.reshape(-1).view(np.uint8).tobytes()
            _fh, _seekable = io.BytesIO(bytes(data)), False
        self._decode(_fh, _seekable, chunk_bytes)

    # ---- construction ---------------------------------------------------------------
    @classmethod
    def open(cls, path, chunk_bytes: int = CHUNK_BYTES) -> Log:
        path = os.fspath(path)
        fh, name, seekable = _open_source(path)
        try:
            return cls(
                path=path if path != "-" else name, _fh=fh, _seekable=seekable, chunk_bytes=chunk_bytes
            )
        except OSError as exc:
            raise LogFormatError(f"{name}: cannot read ({exc.strerror or exc})") from exc
        finally:
            if fh is not sys.stdin.buffer:
                fh.close()

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "<bytes>") -> Log:
        if len(data) == 0:
            raise LogFormatError(f"{name}: not a Strapdown log (empty)")
        return cls(bytes(data), path=name)

    # ---- decoding ---------------------------------------------------------------------
    def _decode(self, fh, seekable, chunk_bytes):
        name = self.path or "<log>"
        rep = IntegrityReport()
        col = _Collector(rep)
        sc = BlockScanner()
        for events in scan_file(fh, chunk_bytes, seekable=seekable, scanner=sc):
            for e in events:
                col.event(e)
        rep.file_size = int(sc.total)
        rep.total_blocks = (rep.file_size + lf.BLOCK_SIZE - 1) // lf.BLOCK_SIZE
        if rep.file_size == 0 and not col.offsets and col.header_raw is None:
            raise LogFormatError(f"{name}: not a Strapdown log (empty)")

        # 1. the header
        self.header = None
        self.damaged_header = None
        self._header_raw = None
        if col.header_raw is not None:
            self.header = LogHeader.from_block(col.header_raw, offset=col.header_off)
            self._header_raw = col.header_raw
            rep.header_ok = True
            rep.header_offset = col.header_off
            rep.format_version = self.header.format_version
            rep.header_errors = list(self.header.errors)
            rep.header_flags = list(self.header.flags)
            rep.unknown_quantities = list(self.header.unknown)
            rep.storage_backend = self.header.storage_backend
            if rep.header_crc_bad:  # offset 0 damaged, a later header valid: that one counts
                rep.header_crc_bad = False
        elif col.unknown_major is not None:
            raise LogFormatError(
                f"{name}: unsupported Strapdown log format version {col.unknown_major[0]}.{col.unknown_major[1]} "
                f"(this reader understands {lf.VERSION_MAJOR}.x)"
            )
        if self.header is None:
            rep.unknown_quantities = list(lf.QUANTITIES)
            if rep.header_crc_bad and col.header0_damaged:
                try:
                    self.damaged_header = LogHeader.from_block(col.header0_damaged, offset=0, crc_ok=False)
                except (ValueError, UnicodeError):
                    self.damaged_header = None
        rep.header_missing = self.header is None and not rep.header_crc_bad

        # 2. the data blocks that may be this run's
        nb = len(col.offsets)
        hdr = (
            np.frombuffer(col.hdr, np.uint8).reshape(nb, lf.BLOCK_HEADER_SIZE)
            if nb
            else np.zeros((0, lf.BLOCK_HEADER_SIZE), np.uint8)
        )
        recs = (
            np.frombuffer(col.rec, np.uint8).reshape(nb, lf.CRC_OFFSET - lf.BLOCK_HEADER_SIZE)
            if nb
            else np.zeros((0, lf.CRC_OFFSET - lf.BLOCK_HEADER_SIZE), np.uint8)
        )
        col.hdr = col.rec = None
        offs = np.asarray(col.offsets, np.int64)
        blocks = hdr.view(lf.BLOCK_HEADER_DTYPE).reshape(-1)
        field_ok = (blocks["record_count"] <= lf.RECORDS_PER_BLOCK) & (
            (blocks["block_type"] == lf.BLOCK_DATA) | (blocks["block_type"] == lf.BLOCK_END)
        )
        for o in offs[~field_ok].tolist():
            rep.add_bad(o, ig.REASON_FIELD)
        minor = self._minor_for_blocks(blocks["status"][field_ok], rep.header_crc_bad)
        rep.format_version = rep.format_version or ((lf.VERSION_MAJOR, minor) if len(blocks) else None)
        ident = hdr[:, 24:28].copy().view(_U32).reshape(-1) if nb else np.zeros(0, _U32)
        if minor >= lf.MINOR_RUN_ID:
            key_all = ident.astype(np.int64)
            kind = "run_id"
        else:
            key_all = (ident >> 16).astype(np.int64)
            kind = "run_number"
        if self.header is not None:
            my = self.header.run_id if minor >= lf.MINOR_RUN_ID else self.header.run_number & 0xFFFF
        else:
            first = np.flatnonzero(field_ok)
            my = int(key_all[first[0]]) if len(first) else None
        rep.identity = {"kind": kind, "value": my} if my is not None else None
        id_ok = field_ok & (key_all == my) if my is not None else field_ok & False
        late_foreign = field_ok & ~id_ok
        for o in offs[late_foreign].tolist():
            rep.foreign_blocks += 1
            rep.add_bad(o, ig.REASON_OTHER_RUN)

        # 3. one consistent chain (sequence, sample index, time, counters)
        cand = np.flatnonzero(id_ok)
        if len(cand) > 1:
            # sequence order (a replayed or reordered stretch keeps its samples' identity);
            # ties keep file order, so the first copy of a duplicate comes first
            useq = unwrap_u32(blocks["seq"][cand])
            back = np.flatnonzero(np.diff(useq) < 0)
            for i in back[: ig.LIST_MAX].tolist():
                rep.sequence_reorders.append((int(useq[i]), int(useq[i + 1])))
            rep.reordered_blocks = len(back)
            cand = cand[np.argsort(useq, kind="stable")]
        keep_idx, rejects = self._chain(blocks, cand, minor)
        for i, why in rejects:
            o = int(offs[i])
            if why == "duplicate":
                rep.duplicate_block_count += 1
                if len(rep.duplicate_blocks) < ig.LIST_MAX:
                    rep.duplicate_blocks.append((o // lf.BLOCK_SIZE, o, int(blocks["seq"][i])))
            elif why == "after_end":
                rep.after_end_blocks += 1
                rep.add_bad(o, ig.REASON_AFTER_END)
            else:
                rep.inconsistent_blocks += 1
                rep.add_bad(o, ig.REASON_INCONSISTENT)
        rep.other_run_blocks = rep.foreign_blocks + rep.inconsistent_blocks + rep.after_end_blocks
        if self.header is None and not len(keep_idx):
            if col.unknown_major is not None:
                raise LogFormatError(
                    f"{name}: unsupported Strapdown log format version {col.unknown_major[0]}."
                    f"{col.unknown_major[1]} (this reader understands {lf.VERSION_MAJOR}.x)"
                )
            raise LogFormatError(f"{name}: not a Strapdown log (no header block and no valid data block)")
        if len(keep_idx) == len(blocks) and np.array_equal(keep_idx, np.arange(len(blocks))):
            vb, vrec = blocks, recs  # the common case: no copy
        else:
            vb, vrec = blocks[keep_idx], recs[keep_idx]
        last_off = int(offs[keep_idx[-1]]) if len(keep_idx) else -1
        # rejected blocks after this run's last block: a stale tail (reused card)
        rep.foreign_after_last = col.foreign_since_kept + int(np.sum(late_foreign & (offs > last_off)))
        rep.stale_tail_blocks = rep.foreign_after_last + sum(
            1 for i, r in rejects if r != "duplicate" and offs[i] > last_off
        )
        rep.ends_at_block_boundary = len(keep_idx) > 0 and last_off + lf.BLOCK_SIZE == rep.file_size

        # 4. records. The firmware zeroes the slots past record_count and never logs an
        # all-zero record (accel, temp, gyro, mag, baro all exactly 0): such a record is
        # zero fill (a record count that is not the firmware's), not a sample.
        counts = vb["record_count"].astype(np.int64)
        rec_bytes = vrec
        first_idx = unwrap_u32(vb["first_sample_index"])
        first = first_idx[:, None] + np.arange(lf.RECORDS_PER_BLOCK)
        if np.all(counts == lf.RECORDS_PER_BLOCK):
            records = np.ascontiguousarray(rec_bytes).reshape(-1).view(lf.RECORD_DTYPE)
            sample_index = first.reshape(-1)
        else:
            mask = np.arange(lf.RECORDS_PER_BLOCK)[None, :] < counts[:, None]
            records = (
                np.ascontiguousarray(rec_bytes.reshape(len(vb), lf.RECORDS_PER_BLOCK, lf.RECORD_SIZE)[mask])
                .view(lf.RECORD_DTYPE)
                .reshape(-1)
            )
            sample_index = first[mask]
        if len(records):
            head = records.view(np.uint8).reshape(-1, lf.RECORD_SIZE)[:, :24].view("<u4")
            zero = ~head.any(axis=1)
            if zero.any():
                rb = np.repeat(np.arange(len(vb)), counts)
                pos = np.arange(len(records)) - np.repeat(np.cumsum(counts) - counts, counts)
                first_zero = counts.copy()
                np.minimum.at(first_zero, rb[zero], pos[zero])
                keep_rec = pos < first_zero[rb]
                rep.zero_records = int((~keep_rec).sum())
                records, sample_index, counts = records[keep_rec], sample_index[keep_rec], first_zero
        self.records = records
        self.sample_index = sample_index
        status = vb["status"].astype(np.int64)
        if minor >= lf.MINOR_RUN_ID:
            ovf_mod = status >> lf.STATUS_FIFO_COUNT_SHIFT
            d = np.diff(ovf_mod, prepend=0) % 256
            fifo = np.cumsum(d)
            status = status & lf.STATUS_FLAGS_MASK
        else:
            fifo = vb["fifo_overflows"].astype(np.int64)
        hdr_fields = [
            n for n, _ in lf.BLOCK_HEADER_FIELDS if n not in ("magic", "fifo_overflows", "run_number")
        ]
        bl = np.zeros(
            len(vb),
            np.dtype(
                [(n, lf.BLOCK_HEADER_DTYPE[n]) for n in hdr_fields]
                + [("fifo_overflows", "<i8"), ("run_number", "<u2"), ("run_id", "<u4"), ("offset", "<i8")]
            ),
        )
        for n in hdr_fields:
            bl[n] = vb[n]
        bl["status"] = status
        bl["fifo_overflows"] = fifo
        if minor >= lf.MINOR_RUN_ID:
            bl["run_id"] = ident[keep_idx]
        else:
            bl["run_number"] = ident[keep_idx] >> 16
        bl["offset"] = offs[keep_idx]
        self.blocks = bl
        self.record_block = np.repeat(np.arange(len(vb)), counts)  # block of every record
        self.block_status = status[self.record_block] if len(vb) else np.zeros(0, np.int64)

        # 5. continuity and counters
        rep.valid_blocks = len(vb)
        rep.records = len(records)
        if len(vb):
            s = unwrap_u32(bl["seq"])
            d = np.diff(s)
            for i in np.flatnonzero(d > 1).tolist()[: ig.LIST_MAX]:
                rep.sequence_gaps.append((int(s[i]), int(d[i] - 1)))
            rep.lost_samples = int(bl["lost_samples"][-1])
            rep.fifo_overflows = int(fifo[-1])
            rep.status_flags = int(np.bitwise_or.reduce(status))
            for name, bit in lf.BLOCK_STATUS_FLAGS.items():
                hit = (status & bit) != 0
                if hit.any():
                    rep.status_flag_blocks[name] = int(hit.sum())
                    rep.status_flag_samples[name] = int(counts[hit].sum())
            is_end = vb["block_type"] == lf.BLOCK_END
            rep.stopped_cleanly = bool(is_end[-1])
            rep.end_in_middle = int(is_end[:-1].sum())
            rep.first_seq = int(bl["seq"][0])
            if rep.first_seq > 0:
                rep.missing_first_blocks = rep.first_seq
                rep.missing_first_samples = int(bl["first_sample_index"][0])
            if len(vb) > 1 and np.all(np.diff(s) == 1):
                # every block's lost counter lies between the samples skipped before its
                # first record and those skipped before the next block (a block finished
                # early at a gap may count that gap already)
                gap = np.diff(first_idx) - vb["record_count"][:-1].astype(np.int64)
                g = bl["lost_samples"][0].astype(np.int64) + np.concatenate(([0], np.cumsum(gap)))
                lo = g
                hi = np.concatenate((g[1:], [np.iinfo(np.int64).max]))
                lv = bl["lost_samples"].astype(np.int64)
                rep.lost_counter_mismatch = int(np.sum((lv < lo) | (lv > hi)))
        if len(sample_index) > 1:
            d = np.diff(sample_index)
            gi = np.flatnonzero(d > 1)
            rep.sample_gap_count = len(gi)
            for i in gi[: ig.LIST_MAX].tolist():
                rep.sample_gaps.append((int(sample_index[i] + 1), int(sample_index[i + 1])))
            rep.missing_samples = int(np.sum(d[gi] - 1))
        rep.bad_blocks.sort(key=lambda t: t[1])
        self.integrity = rep

    def _minor_for_blocks(self, status, header_damaged) -> int:
        """The data-block format: the header's minor; without a trusted header 1.2 when a
        status byte uses bits 7..15 (the FIFO count of 1.2), else the damaged header's
        minor byte, else 1.1 (docs/log-format.md §8)."""
        if self.header is not None:
            return self.header.format_version[1]
        if len(status) and np.any(status > lf.STATUS_FLAGS_MASK):
            return lf.MINOR_RUN_ID
        if self.damaged_header is not None and self.damaged_header.format_version[0] == lf.VERSION_MAJOR:
            return min(self.damaged_header.format_version[1], lf.MINOR_RUN_ID)
        return lf.MINOR_BARO_RAW

    def _period_us(self, blocks, cand) -> float:
        """The sample period the block timestamps show: the median of time step / index step
        over consecutive blocks without a gap (robust to a few odd blocks); the header's
        nominal period when there are too few."""
        if len(cand) >= 3:
            ds = _s32(np.diff(blocks["seq"][cand].astype(np.int64)))
            di = _s32(np.diff(blocks["first_sample_index"][cand].astype(np.int64)))
            dt = _s32(np.diff(blocks["mcu_time_us"][cand].astype(np.int64)))
            ok = (ds == 1) & (di > 0) & (di == blocks["record_count"][cand][:-1]) & (dt > 0)
            if ok.sum() >= 2:
                return float(np.median(dt[ok] / di[ok]))
        h = self.header
        if h is not None and "rate" not in h.unknown and h.sample_rate_hz:
            return 1e6 / h.sample_rate_hz
        return 4000.0

    def _chain(self, blocks, cand, minor):
        """Indices (into blocks) of the run's consistent chain, and [(index, reason)] rejected."""
        if len(cand) == 0:
            return cand, []
        period = self._period_us(blocks, cand)
        tol0 = min(CHAIN_TIME_TOL_US, CHAIN_TIME_TOL_PERIODS * period)
        seq = blocks["seq"].astype(np.int64)
        idx = blocks["first_sample_index"].astype(np.int64)
        t = blocks["mcu_time_us"].astype(np.int64)
        cnt = blocks["record_count"].astype(np.int64)
        lost = blocks["lost_samples"].astype(np.int64)
        end = blocks["block_type"] == lf.BLOCK_END
        old_format = minor < lf.MINOR_RUN_ID

        def why_not(a, b, tref, pre_a):
            """(reason block b cannot follow block a or None, pre-counted loss carried to b).
            tref: last non-empty block; pre_a: samples a's lost counter already holds that
            the index has not shown yet (the firmware finishes a block early at a gap and may
            count the gap in that block's lost_samples)."""
            ds = int(_s32(seq[b] - seq[a]))
            if ds < 1:
                return ("duplicate" if ds == 0 else "inconsistent"), 0
            if old_format and end[a]:
                return "after_end", 0
            di = int(_s32(idx[b] - idx[a]))
            if di < cnt[a]:
                return "inconsistent", 0
            if lost[b] < lost[a]:
                return "inconsistent", 0
            # the samples skipped between two blocks are the firmware's lost-sample step
            # (counted in this block or, for a block finished early at the gap, in the one
            # before) plus at most a full block per missing block (docs/log-format.md §4).
            # Anything else is a field that is not the firmware's.
            between, dl = di - cnt[a], int(lost[b] - lost[a]) + pre_a
            pre_b = 0
            if not end[a]:
                if between > dl + (ds - 1) * lf.RECORDS_PER_BLOCK:
                    return "inconsistent", 0  # more skipped than counted lost
                if between < dl:  # counted ahead by b, finished early at a gap
                    if cnt[b] >= lf.RECORDS_PER_BLOCK:
                        return "inconsistent", 0
                    pre_b = dl - between
            if tref is not None and cnt[b] > 0:
                dit = int(_s32(idx[b] - idx[tref]))
                exp = dit * period
                if abs(exp) < CHAIN_MAX_CHECKED_US:
                    dt = int(_s32(t[b] - t[tref]))
                    if abs(dt - exp) > CHAIN_RATE_TOL * abs(exp) + tol0:
                        return "inconsistent", 0
            return None, pre_b

        def exact(a, b, pre_a):
            """True when b's sample index is the one block a implies with nothing left open:
            the next sequence number, a's records plus exactly the lost-sample step skipped,
            no loss counted ahead in b."""
            if end[a] or int(_s32(seq[b] - seq[a])) != 1:
                return False
            between = int(_s32(idx[b] - idx[a])) - cnt[a]
            return between == int(lost[b] - lost[a]) + pre_a

        def run_from(start):
            keep, rej = [cand[start]], []
            a = cand[start]
            seen = {int(seq[a])}
            trefs = [a if cnt[a] > 0 else None]
            pres = [0]
            exacts = [False]  # keep[i]'s index fixed exactly by keep[i - 1]
            rest = cand[start + 1 :].tolist()
            for j, b in enumerate(rest):
                r, pre = why_not(a, b, trefs[-1], pres[-1])
                drop_b_too = False
                if r == "inconsistent" and len(keep) >= 2:
                    # a and b contradict each other. One step back: does b follow the block
                    # before a? Then one of a, b is not the firmware's (a forged or stray
                    # field); which one, the block after b tells (the odd one does not lead
                    # to it). Without that witness a keeps its place when its index was fixed
                    # exactly by its predecessor; else neither is presented.
                    p = keep[-2]
                    r2, pre2 = why_not(p, b, trefs[-2], pres[-2])
                    if r2 is None:
                        drop_a = not exacts[-1]
                        if j + 1 < len(rest):
                            c = rest[j + 1]
                            b_leads = why_not(b, c, b if cnt[b] > 0 else trefs[-2], pre2)[0] is None
                            a_leads = why_not(a, c, trefs[-1], pres[-1])[0] is None
                            if b_leads != a_leads:
                                drop_a = b_leads
                            elif exacts[-1]:
                                drop_a = False
                            else:
                                drop_b_too = True
                        elif not exacts[-1]:
                            drop_b_too = True
                        if drop_a or drop_b_too:
                            rej.append((keep.pop(), "inconsistent"))
                            seen.discard(int(seq[a]))
                            trefs.pop()
                            pres.pop()
                            exacts.pop()
                            a = p
                            if not drop_b_too:
                                r, pre = None, pre2
                if r is None:
                    exacts.append(exact(a, b, pres[-1]) and pre == 0)
                    keep.append(b)
                    seen.add(int(seq[b]))
                    trefs.append(b if cnt[b] > 0 else trefs[-1])
                    pres.append(pre)
                    a = b
                else:
                    if r == "inconsistent" and int(seq[b]) in seen:
                        r = "duplicate"
                    rej.append((b, r))
            return keep, rej

        # fast path: every consecutive pair consistent (vectorised)
        a, b = cand[:-1], cand[1:]
        if len(cand) > 1:
            ds = _s32(seq[b] - seq[a])
            di = _s32(idx[b] - idx[a])
            dt = _s32(t[b] - t[a])
            exp = di * period
            tok = (
                (cnt[a] == 0)
                | (cnt[b] == 0)
                | (np.abs(exp) >= CHAIN_MAX_CHECKED_US)
                | (np.abs(dt - exp) <= CHAIN_RATE_TOL * np.abs(exp) + tol0)
            )
            pair_ok = (
                (ds >= 1)
                & (di >= cnt[a])
                & (lost[b] >= lost[a])
                & tok
                & (
                    end[a]
                    | (
                        (di - cnt[a] >= lost[b] - lost[a])
                        & (di - cnt[a] <= lost[b] - lost[a] + (ds - 1) * lf.RECORDS_PER_BLOCK)
                    )
                )
            )
            # (a loss counted ahead in a block finished early takes the scalar path below)
            if old_format:
                pair_ok &= ~end[a]
            if pair_ok.all():
                return cand, []
        # The anchor: the run's first block (seq 0, its index equal to its lost count, as
        # the firmware starts every run). It is kept even when later blocks disagree with
        # it: those are then another recording (a stale tail), never the other way round.
        c0 = cand[0]
        if int(seq[c0]) == 0 and int(idx[c0]) == int(lost[c0]):
            keep, rej = run_from(0)
            return np.asarray(keep, np.int64), rej
        best = None
        for start in range(min(3, len(cand))):
            keep, rej = run_from(start)
            # most samples; then fewest sequence gaps (an odd first block leaves one)
            ks = np.asarray(keep, np.int64)
            n = (int(cnt[ks].sum()) + len(ks), -int(np.sum(_s32(np.diff(seq[ks])) != 1)))
            if best is None or n > best[0]:
                skipped = [(int(i), "inconsistent") for i in cand[:start].tolist()]
                best = (n, keep, skipped + rej)
        if best is None:
            return np.zeros(0, np.int64), [(int(i), "inconsistent") for i in cand.tolist()]
        return np.asarray(best[1], np.int64), best[2]

    # ---- physical units ---------------------------------------------------------------
    _WHAT = {
        "accel": "accelerometer scale",
        "gyro": "gyro scale",
        "mag": "magnetometer scale",
        "temp": "temperature scale",
        "baro": "barometer calibration",
        "settings": "settings and calibration",
        "rate": "nominal sample rate",
    }

    def _need_header(self, what: str) -> LogHeader:
        if self.header is None:
            why = "damaged (CRC mismatch)" if self.integrity.header_crc_bad else "missing"
            raise LogFormatError(
                f"{self.path}: header block {why}, {what} unknown " "(raw integer fields are still available)"
            )
        return self.header

    def known(self, quantity: str) -> bool:
        """True when the header is trusted for `quantity` (accel, gyro, mag, temp, baro,
        settings, rate): CRC-valid and its fields for it pass docs/log-format.md §3.1."""
        return self.header is not None and quantity not in self.header.unknown

    def _require(self, quantity: str) -> LogHeader:
        what = self._WHAT[quantity]
        h = self._need_header(what)
        if quantity in h.unknown:
            errs = "; ".join(m for n, m in h.errors)
            raise LogFormatError(
                f"{self.path}: header field error, {what} unknown ({errs}); "
                "raw integer fields are still available"
            )
        return h

    def _scale(self, what: str) -> float:
        """A scale factor of the trusted header (refused when the header is missing, has a
        bad CRC, or its field contradicts its range code)."""
        qty = {v: k for k, v in self._WHAT.items()}[what]
        h = self._require(qty)
        value = {
            "accel": h.lsb_per_g,
            "gyro": h.lsb_per_dps,
            "mag": h.lsb_per_gauss,
            "temp": h.temp_lsb_per_c,
        }[qty]
        if qty == "mag" and value == 0:
            return 0.0  # no magnetometer: NaN view
        return float(value)

    def _cached(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    @property
    def accel_mps2(self) -> np.ndarray:
        k = lf.G_MPS2 / self._scale("accelerometer scale")
        return self._cached("a", lambda: self.records["accel"] * k)

    @property
    def accel_g(self) -> np.ndarray:
        k = self._scale("accelerometer scale")
        return self._cached("ag", lambda: self.records["accel"] / k)

    @property
    def gyro_dps(self) -> np.ndarray:
        k = self._scale("gyro scale")
        return self._cached("g", lambda: self.records["gyro"] / k)

    @property
    def mag_gauss(self) -> np.ndarray:
        """Magnetometer in gauss; NaN where the sensor flagged an overflow or an error."""
        k = self._scale("magnetometer scale")

        def f():
            if not k:
                return np.full((len(self.records), 3), np.nan)
            m = self.records["mag"] / k
            bad = (self.records["flags"] & (lf.REC_MAG_OVERFLOW | lf.REC_MAG_ERROR)) != 0
            m[bad] = np.nan
            return m

        return self._cached("m", f)

    @property
    def temp_c(self) -> np.ndarray:
        scale = self._scale("temperature scale")
        offset = self.header.temp_offset_c
        return self._cached("t", lambda: self.records["temp"] / scale + offset)

    def _baro(self) -> tuple:
        """(pressure Pa, temperature degC) as float arrays, held between fresh readings, NaN
        before the first reading, on error, or when a raw log cannot be compensated here."""

        def f():
            fl = self.records["flags"]
            bad = ((fl & lf.REC_BARO_VALID) == 0) | ((fl & lf.REC_BARO_ERROR) != 0)
            h = self.header
            if h is None or not self.known("baro"):  # the baro fields' meaning is unknown
                nan = np.full(len(self.records), np.nan)
                return nan, nan.copy()
            if h.format_version[1] >= lf.MINOR_BARO_RAW:
                # raw UP / UT (format minor 1): the firmware's own compensation, via the core
                p = np.full(len(self.records), np.nan)
                t = np.full(len(self.records), np.nan)
                ok = ~bad
                if ok.any():
                    try:
                        ut = self.records["baro_temp_c10"][ok].astype(np.int32) & 0xFFFF
                        words = [h.bmp180_calib[n] for n in lf.BMP180_CALIB_NAMES]  # core masks to uint16
                        tc10, pa = core.bmp180_compensate(words, h.baro_oss, ut, self.records["baro_pa"][ok])
                        p[ok], t[ok] = pa, tc10 / 10.0
                    except (UserError, OSError) as exc:  # no C++ compiler: the rest still decodes
                        warnings.warn(f"barometer left uncompensated (NaN): {exc}", stacklevel=2)
                return p, t
            p = self.records["baro_pa"].astype(np.float64)
            t = self.records["baro_temp_c10"] / 10.0
            p[bad] = np.nan
            t[bad] = np.nan
            return _baro_range(p, t)

        return self._cached("baro", f)

    @property
    def baro_pa(self) -> np.ndarray:
        """Pressure in Pa (held between fresh readings); NaN before the first reading or on error."""
        return self._baro()[0]

    @property
    def baro_temp_c(self) -> np.ndarray:
        """BMP180 temperature in degC (held between fresh readings); NaN like baro_pa."""
        return self._baro()[1]

    @property
    def cf_deg(self) -> np.ndarray:
        return self._cached("cf", lambda: self.records["cf"] * (180.0 / 32768.0))

    @property
    def kf_deg(self) -> np.ndarray:
        return self._cached("kf", lambda: self.records["kf"] * (180.0 / 32768.0))

    @property
    def quat(self) -> np.ndarray:
        return self._cached("q", lambda: self.records["quat"] / 16384.0)

    @property
    def flags(self) -> np.ndarray:
        return self.records["flags"]

    @property
    def mag_fresh(self) -> np.ndarray:
        return (self.records["flags"] & lf.REC_MAG_FRESH) != 0

    @property
    def baro_fresh(self) -> np.ndarray:
        return (self.records["flags"] & lf.REC_BARO_FRESH) != 0

    # ---- time axis --------------------------------------------------------------------
    @property
    def clock(self) -> dict:
        """Least-squares fit of the MCU timestamp (32-bit wrap unwrapped) vs sample index.

        rate_hz: fitted sensor sample rate; offset_us: MCU time at sample index 0;
        residual_rms_us / residual_max_us: jitter of the block timestamps around the fit.
        """
        return self._cached("clock", self._fit_clock)

    def _fit_clock(self) -> dict:
        bl = self.blocks[self.blocks["record_count"] > 0]
        nominal = self.nominal_rate_hz or 250.0
        if len(bl) < 2:
            t0 = float(bl["mcu_time_us"][0]) if len(bl) else 0.0
            i0 = float(bl["first_sample_index"][0]) if len(bl) else 0.0
            return {
                "rate_hz": nominal,
                "offset_us": t0 - i0 * 1e6 / nominal,
                "residual_rms_us": 0.0,
                "residual_max_us": 0.0,
                "fitted": False,
                "blocks": len(bl),
            }
        t = bl["mcu_time_us"].astype(np.int64)
        d = np.diff(t)
        d = (d + 2**31) % 2**32 - 2**31  # signed 32-bit difference: unwraps micros()
        tu = t[0] + np.concatenate(([0], np.cumsum(d))).astype(np.float64)
        x = unwrap_u32(bl["first_sample_index"]).astype(np.float64)
        xm, tm = x.mean(), tu.mean()
        sxx = np.sum((x - xm) ** 2)
        if sxx == 0:
            slope = 1e6 / nominal
        else:
            slope = float(np.sum((x - xm) * (tu - tm)) / sxx)
        if not np.isfinite(slope) or slope <= 0:
            slope = 1e6 / nominal
        offset = tm - slope * xm
        res = tu - (offset + slope * x)
        return {
            "rate_hz": 1e6 / slope,
            "offset_us": float(offset),
            "residual_rms_us": float(np.sqrt(np.mean(res**2))),
            "residual_max_us": float(np.max(np.abs(res))),
            "fitted": True,
            "blocks": len(bl),
        }

    @property
    def nominal_rate_hz(self) -> Optional[float]:
        """The header's configured rate (None when the header is not trusted for it)."""
        return float(self.header.sample_rate_hz) if self.known("rate") else None

    @property
    def sample_rate_hz(self) -> float:
        return self.clock["rate_hz"]

    @property
    def time_s(self) -> np.ndarray:
        return self._cached("time", lambda: self.sample_index / self.clock["rate_hz"])

    @property
    def mcu_time_us(self) -> np.ndarray:
        """MCU time of every record from the fit (float64 microseconds, unwrapped)."""
        c = self.clock
        return c["offset_us"] + self.sample_index * (1e6 / c["rate_hz"])

    # ---- structure --------------------------------------------------------------------
    def segments(self) -> List[Tuple[int, int]]:
        """(start, stop) record ranges whose sample indices are consecutive (no gaps)."""
        n = len(self.sample_index)
        if n == 0:
            return []
        brk = np.flatnonzero(np.diff(self.sample_index) != 1) + 1
        starts = np.concatenate(([0], brk))
        stops = np.concatenate((brk, [n]))
        return [(int(a), int(b)) for a, b in zip(starts, stops)]

    def __len__(self) -> int:
        return len(self.records)

    def __repr__(self) -> str:
        return f"<strapdown Log {self.path!r}: {self.integrity.summary()}>"

    # ---- validity and physical units in one call -----------------------------------------
    @property
    def valid(self) -> np.ndarray:
        """Per sample: True when its MPU reading is real (no mpu_error, its block not flagged
        mpu_missing) and the header is trusted for accel and gyro."""
        fl = self.records["flags"]
        ok = ((fl & lf.REC_MPU_ERROR) == 0) & ((self.block_status & lf.BLK_MPU_MISSING) == 0)
        if not (self.known("accel") and self.known("gyro")):
            ok &= False
        return ok

    def calibrated(self, use_calibration: bool = True, records=None) -> dict:
        """The one path to physical units. Body-frame accel_mps2, gyro_dps, mag_gauss
        (n x 3 float64) with the calibration stored in the log's settings applied (gyro bias
        eq. 1, accel offsets eq. 3, hard iron eq. 10, soft iron when its flag is set).
        Refuses (LogFormatError) when the header is missing, damaged or contradicts itself
        for a quantity needed; the magnetometer is NaN where flagged or absent."""
        rec = self.records if records is None else records
        lpg, lpd = self._scale("accelerometer scale"), self._scale("gyro scale")
        lpm = self._scale("magnetometer scale")
        s = self._require("settings").settings if use_calibration else {}
        acc = rec["accel"].astype(np.float64)
        gyr = rec["gyro"].astype(np.float64)
        mag = rec["mag"].astype(np.float64)
        if use_calibration:
            acc -= np.asarray(s["accel_offset_lsb"], dtype=float)
            gyr -= np.asarray(s["gyro_bias_lsb"], dtype=float)
            mag -= np.asarray(s["mag_hard_iron_lsb"], dtype=float)
            if int(s["flags"]) & 1:
                w = np.asarray(s["mag_soft_iron_q14"], dtype=float).reshape(3, 3) / 16384.0
                mag = mag @ w.T
        if lpm:
            mag = mag / lpm
            bad = (rec["flags"] & (lf.REC_MAG_OVERFLOW | lf.REC_MAG_ERROR)) != 0
            mag[bad] = np.nan
        else:
            mag[:] = np.nan
        return {"accel_mps2": acc / lpg * lf.G_MPS2, "gyro_dps": gyr / lpd, "mag_gauss": mag}

    def columns(self, strict: bool = False) -> dict:
        """Every per-sample quantity as flat columns (what `export` writes): raw values
        scaled as logged, no calibration. A quantity the header cannot give is NaN (or,
        with strict=True, refused). Includes the validity / flag columns."""
        n = len(self.records)
        nan3 = np.full((n, 3), np.nan)

        def get(fn, shape):
            try:
                return np.asarray(fn(), dtype=float)
            except LogFormatError:
                if strict:
                    raise
                return np.full(shape, np.nan)

        acc = get(lambda: self.accel_mps2, (n, 3))
        gyr = get(lambda: self.gyro_dps, (n, 3))
        mag = get(lambda: self.mag_gauss, (n, 3))
        temp = get(lambda: self.temp_c, (n,))
        cols = {
            "time_s": np.asarray(self.time_s, dtype=float),
            "sample_index": np.asarray(self.sample_index, dtype=np.int64),
        }
        for arr, pre, unit in ((acc, "a", "mps2"), (gyr, "g", "dps"), (mag, "m", "gauss")):
            for i, ax in enumerate("xyz"):
                cols[f"{pre}{ax}_{unit}"] = arr[:, i] if arr.ndim == 2 else nan3[:, i]
        cols["temp_c"] = temp
        cols["baro_pa"] = np.asarray(self.baro_pa, dtype=float)
        for pre, arr in (("cf", self.cf_deg), ("kf", self.kf_deg)):
            for i, nm in enumerate(("roll", "pitch", "heading")):
                cols[f"{pre}_{nm}_deg"] = np.asarray(arr[:, i], dtype=float)
        q = self.quat
        for i, nm in enumerate("wxyz"):
            cols[f"q{nm}"] = np.asarray(q[:, i], dtype=float)
        cols["flags"] = np.asarray(self.records["flags"]).astype(np.int64)
        cols["block_status"] = np.asarray(self.block_status).astype(np.int64)
        cols["valid"] = self.valid.astype(np.int64)
        return cols

    def to_pandas(self):
        """pandas.DataFrame of `columns()` indexed by sample_index (optional extra: pandas)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise LogFormatError("to_pandas() needs pandas (pip install 'strapdown[pandas]')") from exc
        df = pd.DataFrame(self.columns())
        df.attrs["integrity"] = self.integrity.verdict()
        return df.set_index("sample_index", drop=False)

    def to_xarray(self):
        """xarray.Dataset of `columns()` over the sample_index dimension, with the header and
        the integrity verdict as attributes (optional extra: xarray)."""
        try:
            import xarray as xr
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise LogFormatError("to_xarray() needs xarray (pip install 'strapdown[xarray]')") from exc
        cols = self.columns()
        idx = cols.pop("sample_index")
        ds = xr.Dataset({k: ("sample_index", v) for k, v in cols.items()}, coords={"sample_index": idx})
        ds.attrs["integrity"] = self.integrity.verdict()
        ds.attrs["integrity_summary"] = self.integrity.summary()
        if self.header is not None:
            ds.attrs["firmware_version"] = self.header.firmware_version
            ds.attrs["run_number"] = self.header.run_number
            ds.attrs["nominal_rate_hz"] = self.header.sample_rate_hz
        return ds
