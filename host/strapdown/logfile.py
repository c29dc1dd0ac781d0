"""Reader of Strapdown logs (SD files and serial captures): `Log`, `LogHeader`, `IntegrityReport`.

docs/architecture.md §4 is the API contract, docs/log-format.md the byte layout and the
recovery rules. The reader never raises on damage: it decodes every valid block and says
exactly which blocks are bad and why. It raises `LogFormatError` only when the input is not
a Strapdown log at all or has an unknown major format version.

Decoding is vectorised: blocks are viewed in place (numpy.memmap), CRCs are checked with
zlib.crc32 per block, and the records are extracted with one fancy-index/view per file.
Byte-level resynchronisation (serial captures with text between blocks, shifted blocks)
runs only over the regions the aligned fast path could not explain.
"""
from __future__ import annotations

import dataclasses
import os
import warnings
import zlib
from typing import List, Optional, Tuple

import numpy as np

from . import logformat as lf
from .errors import LogFormatError, UserError

_U32 = np.dtype("<u4")
# CRC-32 of a whole block (data + its little-endian CRC) is this constant when the CRC is right.
CRC_RESIDUE = 0x2144DF1C

# Reasons a block is bad (IntegrityReport.bad_blocks[i][2]).
REASON_CRC = "crc mismatch"
REASON_FIELD = "invalid field"
REASON_MAGIC = "no block magic (garbage)"
REASON_ERASED = "erased (0x00/0xFF) inside the log"
REASON_OTHER_RUN = "block of another run"
REASON_HEADER_CRC = "header block crc mismatch"
REASON_TORN = "torn block (bytes lost, next block follows)"


def unwrap_u32(values) -> np.ndarray:
    """uint32 counters in file order as int64, unwrapped across 2^32 (sample index, block
    sequence): consecutive values are taken as a signed 32-bit step apart."""
    v = np.asarray(values).astype(np.int64)
    if len(v) < 2:
        return v
    d = np.diff(v)
    d = (d + 2 ** 31) % 2 ** 32 - 2 ** 31
    return v[0] + np.concatenate(([0], np.cumsum(d)))


@dataclasses.dataclass
class IntegrityReport:
    """What the reader found. Offsets are byte offsets in the file; `index` = offset // 512."""
    file_size: int = 0
    total_blocks: int = 0                 # 512-byte slots in the file (incl. header block)
    valid_blocks: int = 0                 # valid data blocks used for records
    header_ok: bool = False
    header_offset: Optional[int] = None
    header_missing: bool = False          # no header block at all (not even a damaged one at offset 0):
                                          # e.g. a serial capture started after the run began
    bad_blocks: List[Tuple[int, int, str]] = dataclasses.field(default_factory=list)  # (index, offset, reason)
    torn_tail: bool = False               # the file ends inside a block
    torn_tail_bytes: int = 0
    trailing_erased_blocks: int = 0       # 0x00/0xFF slots after the last block (preallocated file)
    garbage_bytes: int = 0                # bytes between blocks that are no block (serial text)
    text_lines: List[str] = dataclasses.field(default_factory=list)   # printable lines found between blocks
    resynced: bool = False                # blocks were found at non-aligned offsets
    duplicate_blocks: List[Tuple[int, int, int]] = dataclasses.field(default_factory=list)  # (index, offset, seq)
    other_run_blocks: int = 0
    sequence_gaps: List[Tuple[int, int]] = dataclasses.field(default_factory=list)  # (seq after which, missing count)
    sequence_reorders: List[Tuple[int, int]] = dataclasses.field(default_factory=list)  # (seq, next seq) going back
    sample_gaps: List[Tuple[int, int]] = dataclasses.field(default_factory=list)  # missing [start, stop) sample ranges
    missing_samples: int = 0
    lost_samples: int = 0                 # firmware counter (last valid block)
    fifo_overflows: int = 0               # firmware counter (last valid block)
    status_flags: int = 0                 # OR of block status flags
    stopped_cleanly: bool = False         # last valid block is an END block
    records: int = 0
    # The first data block of a run has seq 0 (docs/log-format.md §4): a log whose first
    # valid data block has seq N > 0 lacks the run's first N data blocks (capture started
    # late, blocks lost or cut off at the start). Not a sequence gap (nothing precedes them).
    first_seq: Optional[int] = None       # seq of the first valid data block
    missing_first_blocks: int = 0         # = first_seq when > 0
    missing_first_samples: int = 0        # samples of the run before the log's first record

    @property
    def bad_block_count(self) -> int:
        return len(self.bad_blocks)

    @property
    def ok(self) -> bool:
        """True when nothing at all was lost or damaged."""
        return (self.header_ok and not self.bad_blocks and not self.torn_tail and not self.sequence_gaps
                and not self.missing_first_blocks and not self.sample_gaps and not self.duplicate_blocks
                and self.lost_samples == 0 and self.fifo_overflows == 0 and not self.sequence_reorders)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["ok"] = self.ok
        d["bad_block_count"] = self.bad_block_count
        d["status_flag_names"] = lf.flag_names(self.status_flags, lf.BLOCK_STATUS_FLAGS)
        return d

    def summary(self) -> str:
        parts = [f"{self.valid_blocks} valid data blocks, {self.records} records"]
        if self.header_missing:
            parts.append("header block missing")
        elif not self.header_ok:
            parts.append("header block damaged")
        if self.missing_first_blocks:
            parts.append(f"first {self.missing_first_blocks} data block(s) of the run missing (log starts at "
                         f"seq {self.first_seq}, sample {self.missing_first_samples})")
        if self.bad_blocks:
            parts.append(f"{len(self.bad_blocks)} bad blocks")
        if self.torn_tail:
            parts.append(f"torn last block ({self.torn_tail_bytes} bytes)")
        if self.trailing_erased_blocks:
            parts.append(f"{self.trailing_erased_blocks} trailing erased blocks")
        if self.duplicate_blocks:
            parts.append(f"{len(self.duplicate_blocks)} duplicated blocks")
        if self.sample_gaps:
            parts.append(f"{self.missing_samples} samples missing in {len(self.sample_gaps)} gaps")
        if self.lost_samples or self.fifo_overflows:
            parts.append(f"firmware: {self.lost_samples} lost samples, {self.fifo_overflows} FIFO overflows")
        if self.garbage_bytes:
            parts.append(f"{self.garbage_bytes} bytes between blocks")
        return "; ".join(parts)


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

    @classmethod
    def from_block(cls, block: bytes, offset: int = 0, crc_ok: bool = True) -> "LogHeader":
        h = np.frombuffer(bytes(block[:lf.BLOCK_SIZE]), lf.HEADER_BLOCK_DTYPE)[0]
        gr, ar, mk = int(h["gyro_range"]), int(h["accel_range"]), int(h["mag_kind"])
        blob = bytes(h["settings_blob"].tobytes())
        return cls(
            format_version=(int(h["version_major"]), int(h["version_minor"])),
            firmware_version=bytes(h["firmware_version"]).split(b"\0")[0].decode("ascii", "replace"),
            run_number=int(h["run_number"]),
            reset_cause=int(h["reset_cause"]),
            reset_cause_names=[n for b, n in lf.RESET_CAUSES.items() if int(h["reset_cause"]) & b],
            storage_backend=lf.BACKENDS.get(int(h["storage_backend"]), f"unknown({int(h['storage_backend'])})"),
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
        )

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["mag_id"] = self.mag_id.hex()
        d["settings_blob"] = self.settings_blob.hex()
        d["settings"] = {k: (v.hex() if isinstance(v, bytes) else v) for k, v in self.settings.items()}
        return d


def _crc_ok(buf, offsets) -> np.ndarray:
    """CRC check of the 512-byte blocks at `offsets` of the uint8 array `buf`."""
    offsets = np.asarray(offsets, np.int64)
    if len(offsets) == 0:
        return np.zeros(0, bool)
    mv = memoryview(buf)
    ends = (offsets + lf.BLOCK_SIZE).tolist()
    blocks = map(mv.__getitem__, map(slice, offsets.tolist(), ends))
    return np.fromiter(map(zlib.crc32, blocks), np.uint32, count=len(offsets)) == CRC_RESIDUE


def _crc_ok_rows(rows: np.ndarray) -> np.ndarray:
    """CRC check of every row of a (n, 512) uint8 array (C-contiguous rows)."""
    if len(rows) == 0:
        return np.zeros(0, bool)
    return np.fromiter(map(zlib.crc32, rows), np.uint32, count=len(rows)) == CRC_RESIDUE


def _find_magic(buf: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Offsets o in [start, stop) where a block magic ('SDL' + 'D'/'H') begins."""
    seg = buf[start:stop]
    if len(seg) < 4:
        return np.zeros(0, np.int64)
    m = (seg[:-3] == 0x53) & (seg[1:-2] == 0x44) & (seg[2:-1] == 0x4C) & ((seg[3:] == 0x44) | (seg[3:] == 0x48))
    return np.flatnonzero(m).astype(np.int64) + start


def _is_erased(chunk: np.ndarray) -> bool:
    return len(chunk) > 0 and (not chunk.any() or bool((chunk == 0xFF).all()))


def _erased_rows(slots: np.ndarray, chunk_rows: int = 8192) -> np.ndarray:
    """Per 512-byte slot: all 0x00 or all 0xFF. In chunks: a preallocated SD file is
    256 MiB, almost all of it erased, and must not take a Python loop per slot."""
    out = np.zeros(len(slots), bool)
    for i in range(0, len(slots), chunk_rows):
        c = slots[i:i + chunk_rows]
        lo, hi = c.min(axis=1), c.max(axis=1)
        out[i:i + chunk_rows] = (hi == 0) | (lo == 0xFF)
    return out


class Log:
    """A decoded Strapdown log; see docs/architecture.md §4. Open with `Log.open(path)`."""

    def __init__(self, data, path: Optional[str] = None):
        self.path = path
        if isinstance(data, np.ndarray):
            buf = data.reshape(-1).view(np.uint8).view(np.ndarray)   # plain ndarray: no memmap overhead
        else:
            buf = np.frombuffer(data, np.uint8)
        self._buf = buf
        self._cache = {}
        self._decode()

    # ---- construction ---------------------------------------------------------------
    @classmethod
    def open(cls, path, **kwargs) -> "Log":
        path = os.fspath(path)
        try:
            size = os.path.getsize(path)
        except OSError as exc:
            raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from exc
        if size == 0:
            raise LogFormatError(f"{path}: not a Strapdown log (empty file)")
        data = np.memmap(path, np.uint8, "r")
        return cls(data, path=path, **kwargs)

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "<bytes>") -> "Log":
        if len(data) == 0:
            raise LogFormatError(f"{name}: not a Strapdown log (empty)")
        return cls(np.frombuffer(bytes(data), np.uint8), path=name)

    # ---- decoding ---------------------------------------------------------------------
    def _decode(self):
        buf = self._buf
        size = len(buf)
        name = self.path or "<log>"
        rep = IntegrityReport(file_size=size, total_blocks=(size + lf.BLOCK_SIZE - 1) // lf.BLOCK_SIZE)
        n_full = size // lf.BLOCK_SIZE
        slots = buf[:n_full * lf.BLOCK_SIZE].reshape(n_full, lf.BLOCK_SIZE)
        magic = slots[:, :4].copy().view(_U32).reshape(-1) if n_full else np.zeros(0, _U32)

        # 1. aligned fast path: every slot with a magic gets its CRC checked.
        cand = np.flatnonzero((magic == lf.MAGIC_DATA_U32) | (magic == lf.MAGIC_HEADER_U32))
        ok = _crc_ok_rows(slots if len(cand) == n_full else slots[cand])
        valid_off = list((cand[ok] * lf.BLOCK_SIZE).tolist())
        crc_bad_off = set((cand[~ok] * lf.BLOCK_SIZE).tolist())

        # 2. regions not explained by valid aligned blocks: resynchronise byte by byte.
        covered = np.zeros(n_full, bool)
        covered[cand[ok]] = True
        needs_scan = False
        if n_full and not covered.all():
            unexplained_idx = np.flatnonzero(~covered)
            # Erased slots need no search; anything else (garbage, a bad CRC that may be a
            # torn block followed by a shifted one) is searched byte by byte.
            needs_scan = not _erased_rows(slots[unexplained_idx] if len(unexplained_idx) < n_full
                                          else slots).all()
        tail = buf[n_full * lf.BLOCK_SIZE:]
        if len(tail) and not _is_erased(tail) and n_full:
            needs_scan = True
        extra = []
        if needs_scan:
            extra = self._resync(buf, covered)
            if extra:
                rep.resynced = True
        all_valid = np.sort(np.concatenate((np.asarray(valid_off, np.int64), np.asarray(extra, np.int64))))

        # 3. the header block: the first valid header-magic block.
        self.header = None
        header_major_unknown = None
        is_hdr = buf[all_valid + 3] == 0x48 if len(all_valid) else np.zeros(0, bool)   # 'H'
        data_off = all_valid[~is_hdr]
        header_runs = []   # (offset, run_number)
        for o in all_valid[is_hdr].tolist():
            major = int(buf[o + 4])
            if major != lf.VERSION_MAJOR:
                header_major_unknown = header_major_unknown or (major, int(buf[o + 5]))
                continue
            if self.header is None:
                self.header = LogHeader.from_block(buf[o:o + lf.BLOCK_SIZE], offset=o)
                rep.header_ok = True
                rep.header_offset = o
            # format 1.2: the run identity u32 @196 (every data block carries it @24)
            run_id = int.from_bytes(bytes(buf[o + 196:o + 200]), "little") if int(buf[o + 5]) >= 2 else 0
            header_runs.append((o, run_id or int.from_bytes(bytes(buf[o + 24:o + 28]), "little")))
        self.damaged_header = None
        damaged_major_unknown = None
        if self.header is None and n_full and magic[0] == lf.MAGIC_HEADER_U32:
            major = int(buf[4])
            if major != lf.VERSION_MAJOR:
                damaged_major_unknown = (major, int(buf[5]))
            else:
                # Damaged header (CRC mismatch): kept as `damaged_header`; it is used as
                # `header` (flagged crc_ok=False) only if its layout fields and scale factors
                # are consistent with the datasheet values of its range codes.
                try:
                    self.damaged_header = LogHeader.from_block(buf[:lf.BLOCK_SIZE], offset=0, crc_ok=False)
                except Exception:  # noqa: BLE001 - garbage fields: no header at all
                    self.damaged_header = None
                rep.header_offset = 0
                if self.damaged_header is not None and _header_plausible(buf[:lf.BLOCK_SIZE]):
                    self.header = self.damaged_header
        if damaged_major_unknown is not None and not len(data_off) and header_major_unknown is None:
            header_major_unknown = damaged_major_unknown
        if header_major_unknown is not None and self.header is None:
            raise LogFormatError(
                f"{name}: unsupported Strapdown log format version {header_major_unknown[0]}.{header_major_unknown[1]} "
                f"(this reader understands {lf.VERSION_MAJOR}.x)")
        # 4. decode the data block headers, check fields.
        if len(data_off):
            if len(data_off) == n_full - 1 and not rep.resynced and data_off[0] == lf.BLOCK_SIZE:
                raw = slots[1:]                                  # common case: no copy
            elif not rep.resynced and np.all(data_off % lf.BLOCK_SIZE == 0):
                raw = slots[data_off // lf.BLOCK_SIZE]
            else:
                raw = buf[data_off[:, None] + np.arange(lf.BLOCK_SIZE)]
            blocks = raw.view(lf.DATA_BLOCK_DTYPE).reshape(-1)
        else:
            raw = np.zeros((0, lf.BLOCK_SIZE), np.uint8)
            blocks = np.zeros(0, lf.DATA_BLOCK_DTYPE)
        field_ok = (blocks["record_count"] <= lf.RECORDS_PER_BLOCK) & (
            (blocks["block_type"] == lf.BLOCK_DATA) | (blocks["block_type"] == lf.BLOCK_END))
        bad = []   # (offset, reason)
        for o in data_off[~field_ok].tolist():
            bad.append((o, REASON_FIELD))

        # Run membership: blocks belong to the run of the header that precedes them.
        # Format 1.2: the identity is the u32 run_id @24 (fifo_overflows | run_number << 16
        # in the 1.0/1.1 dtype), the overflow count modulo 256 is status bits 8..15.
        v12 = (self.header is not None and self.header.format_version[1] >= 2
               and int(buf[self.header.offset + 196:self.header.offset + 200].view("<u4")[0]) != 0)
        id_mask = 0xFFFFFFFF if v12 else 0xFFFF
        blk_run = (blocks["fifo_overflows"].astype(np.int64) | (blocks["run_number"].astype(np.int64) << 16)
                   if v12 else blocks["run_number"].astype(np.int64))
        run = np.full(len(blocks), -1, np.int64)
        if header_runs:
            hdr_offs = np.array([h[0] for h in header_runs], np.int64)
            hdr_runs = np.array([h[1] & id_mask for h in header_runs], np.int64)
            pos = np.searchsorted(hdr_offs, data_off, side="right") - 1
            run = np.where(pos >= 0, hdr_runs[np.clip(pos, 0, None)], hdr_runs[0])
        elif len(blocks):
            run[:] = int(blk_run[field_ok][0]) if field_ok.any() else -1
        if self.header is not None and self.header.crc_ok:
            my_run = header_runs[0][1] & id_mask if header_runs else self.header.run_number & 0xFFFF
        else:
            # No trustworthy header: the run of the first CRC-valid data block.
            my_run = int(run[0]) if len(run) else -1
            if not header_runs and len(run):
                first_ok = np.flatnonzero(field_ok)
                my_run = int(blk_run[first_ok[0]]) if len(first_ok) else -1
                run[:] = my_run
        run_ok = (blk_run == my_run) & (run == my_run)
        for o in data_off[field_ok & ~run_ok].tolist():
            bad.append((o, REASON_OTHER_RUN))
        rep.other_run_blocks = int((field_ok & ~run_ok).sum())
        keep = field_ok & run_ok

        # Duplicates (same sequence number again): keep the first one in file order.
        seq = blocks["seq"].astype(np.int64)
        kidx = np.flatnonzero(keep)
        if len(kidx):
            _, first_pos = np.unique(seq[kidx], return_index=True)
            dup_mask = np.ones(len(kidx), bool)
            dup_mask[first_pos] = False
            for i in kidx[dup_mask].tolist():
                rep.duplicate_blocks.append((int(data_off[i] // lf.BLOCK_SIZE), int(data_off[i]), int(seq[i])))
            keep[kidx[dup_mask]] = False

        # 5. account for every byte that is not a valid block.
        self._account(buf, all_valid, crc_bad_off, bad, rep, n_full)
        rep.bad_blocks = sorted(set((int(o // lf.BLOCK_SIZE), int(o), r) for o, r in bad), key=lambda t: t[1])
        if rep.header_offset == 0 and not rep.header_ok:
            rep.bad_blocks = [b for b in rep.bad_blocks if b[1] != 0]
            rep.bad_blocks.insert(0, (0, 0, REASON_HEADER_CRC))

        if self.header is None and not keep.any():
            raise LogFormatError(f"{name}: not a Strapdown log (no header block and no valid data block)")

        # 6. records.
        all_kept = bool(keep.all())
        vb = blocks if all_kept else blocks[keep]
        vraw = raw if all_kept else raw[keep]
        counts = vb["record_count"].astype(np.int64)
        rec_bytes = vraw[:, lf.BLOCK_HEADER_SIZE:lf.CRC_OFFSET]
        first = unwrap_u32(vb["first_sample_index"])[:, None] + np.arange(lf.RECORDS_PER_BLOCK)
        if np.all(counts == lf.RECORDS_PER_BLOCK):
            records = np.ascontiguousarray(rec_bytes).view(lf.RECORD_DTYPE).reshape(-1)
            sample_index = first.reshape(-1)
        else:
            mask = np.arange(lf.RECORDS_PER_BLOCK)[None, :] < counts[:, None]
            records = np.ascontiguousarray(
                rec_bytes.reshape(len(vb), lf.RECORDS_PER_BLOCK, lf.RECORD_SIZE)[mask]).view(lf.RECORD_DTYPE).reshape(-1)
            sample_index = first[mask]
        self.records = records
        self.sample_index = sample_index
        hdr_fields = [n for n, _ in lf.BLOCK_HEADER_FIELDS if n != "magic"]
        bl = np.zeros(len(vb), np.dtype([(n, lf.BLOCK_HEADER_DTYPE[n]) for n in hdr_fields] + [("offset", "<i8")]))
        for n in hdr_fields:
            bl[n] = vb[n]
        bl["offset"] = data_off[keep]
        self.blocks = bl

        # 7. continuity.
        rep.valid_blocks = len(vb)
        rep.records = len(records)
        if len(vb):
            s = unwrap_u32(bl["seq"])
            d = np.diff(s)
            for i in np.flatnonzero(d > 1).tolist():
                rep.sequence_gaps.append((int(s[i]), int(d[i] - 1)))
            for i in np.flatnonzero(d < 1).tolist():
                rep.sequence_reorders.append((int(s[i]), int(s[i + 1])))
            rep.lost_samples = int(bl["lost_samples"][-1])
            if v12:   # the count modulo 256, unwrapped across consecutive blocks; the
                # 1.1 columns get their 1.1 meaning (cumulative overflows, run number)
                ovf8 = (bl["status"].astype(np.int64) >> 8) & 0xFF
                cum = ovf8[0] + np.concatenate(([0], np.cumsum(np.diff(ovf8) % 256)))
                rep.fifo_overflows = int(cum[-1])
                bl["fifo_overflows"] = np.minimum(cum, 0xFFFF)
                bl["run_number"] = self.header.run_number & 0xFFFF
                bl["status"] &= 0x7F
            else:
                rep.fifo_overflows = int(bl["fifo_overflows"][-1])
            rep.status_flags = int(np.bitwise_or.reduce(bl["status"].astype(np.int64)))
            rep.stopped_cleanly = bool(bl["block_type"][-1] == lf.BLOCK_END)
            rep.first_seq = int(bl["seq"][0])
            if rep.first_seq > 0:
                rep.missing_first_blocks = rep.first_seq
                rep.missing_first_samples = int(bl["first_sample_index"][0])
        rep.header_missing = not rep.header_ok and not any(b[2] == REASON_HEADER_CRC for b in rep.bad_blocks)
        if len(sample_index) > 1:
            d = np.diff(sample_index)
            for i in np.flatnonzero(d > 1).tolist():
                rep.sample_gaps.append((int(sample_index[i] + 1), int(sample_index[i + 1])))
            rep.missing_samples = int(np.sum(d[d > 1] - 1))
        self.integrity = rep

    @staticmethod
    def _resync(buf: np.ndarray, covered: np.ndarray) -> list:
        """Valid blocks at non-aligned offsets inside the regions not covered by aligned blocks."""
        size = len(buf)
        found = []
        # Uncovered byte intervals (aligned slots not covered + the tail).
        n_full = len(covered)
        edges = np.flatnonzero(np.diff(np.concatenate(([True], covered, [True])).astype(np.int8)))
        intervals = [(int(a) * lf.BLOCK_SIZE, int(b) * lf.BLOCK_SIZE) for a, b in zip(edges[::2], edges[1::2])]
        if intervals and intervals[-1][1] == n_full * lf.BLOCK_SIZE:
            intervals[-1] = (intervals[-1][0], size)
        elif size > n_full * lf.BLOCK_SIZE:
            intervals.append((n_full * lf.BLOCK_SIZE, size))
        for start, stop in intervals:
            if stop - start < lf.BLOCK_SIZE:
                continue
            cands = _find_magic(buf, start, stop - lf.BLOCK_SIZE + 4)
            cands = cands[(cands + lf.BLOCK_SIZE <= stop) & (cands % lf.BLOCK_SIZE != 0)]
            pos = start
            if len(cands) == 0:
                continue
            oks = _crc_ok(buf, cands)
            for o, good in zip(cands.tolist(), oks.tolist()):
                if o < pos or not good:
                    continue
                found.append(o)
                pos = o + lf.BLOCK_SIZE
        return found

    @staticmethod
    def _account(buf, valid_offsets, crc_bad_off, bad, rep, n_full):
        """Classify every byte range not covered by a valid block (bad blocks, erased, text, tail)."""
        size = len(buf)
        valid_offsets = np.asarray(valid_offsets, np.int64)
        starts = np.concatenate((valid_offsets, [size]))
        ends = np.concatenate(([0], valid_offsets + lf.BLOCK_SIZE))
        g = np.flatnonzero(starts > ends)
        gaps = list(zip(ends[g].tolist(), starts[g].tolist()))
        last_valid_end = int(valid_offsets[-1] + lf.BLOCK_SIZE) if len(valid_offsets) else 0
        for a, b in gaps:
            at_end = b == size and a >= last_valid_end
            if a % lf.BLOCK_SIZE == 0 and (b % lf.BLOCK_SIZE == 0 or b == size):
                # Aligned region: judge slot by slot, except an erased end (the unused
                # part of a preallocated file), counted at once.
                o = a
                erased_run = 0
                tail0 = buf[a + (b - a) // lf.BLOCK_SIZE * lf.BLOCK_SIZE:b]
                if at_end and (len(tail0) == 0 or _is_erased(tail0)):
                    n = (b - a) // lf.BLOCK_SIZE
                    er = _erased_rows(buf[a:a + n * lf.BLOCK_SIZE].reshape(n, lf.BLOCK_SIZE))
                    keep = int(np.flatnonzero(~er)[-1]) + 1 if (~er).any() else 0
                    rep.trailing_erased_blocks += n - keep
                    b = a + keep * lf.BLOCK_SIZE      # an erased partial slot after it: ignored
                while o + lf.BLOCK_SIZE <= b:
                    s = buf[o:o + lf.BLOCK_SIZE]
                    if _is_erased(s):
                        erased_run += 1
                    else:
                        if erased_run:
                            for k in range(erased_run):
                                bad.append((o - (erased_run - k) * lf.BLOCK_SIZE, REASON_ERASED))
                            erased_run = 0
                        bad.append((o, REASON_CRC if o in crc_bad_off or _has_magic(s) else REASON_MAGIC))
                    o += lf.BLOCK_SIZE
                tail = buf[o:b]
                tail_erased = len(tail) == 0 or _is_erased(tail)
                if erased_run:
                    if at_end and tail_erased:
                        rep.trailing_erased_blocks += erased_run
                    else:
                        for k in range(erased_run):
                            bad.append((o - (erased_run - k) * lf.BLOCK_SIZE, REASON_ERASED))
                if len(tail) and not tail_erased:
                    if at_end and len(tail) >= 4 and _has_magic(tail):
                        rep.torn_tail = True
                        rep.torn_tail_bytes = len(tail)
                    else:
                        _text(tail, rep)
                continue
            # Non-aligned region (serial capture): bad blocks where a magic starts, text otherwise.
            mags = _find_magic(buf, a, b)
            p = a
            for m in mags.tolist():
                if m < p:
                    continue
                _text(buf[p:m], rep)
                if m + lf.BLOCK_SIZE <= b:
                    bad.append((m, REASON_CRC))
                    p = m + lf.BLOCK_SIZE
                    continue
                if b == size:
                    rep.torn_tail = True
                    rep.torn_tail_bytes = size - m
                else:
                    bad.append((m, REASON_TORN))
                p = b
                break
            if p < b:
                rest = buf[p:b]
                if at_end and _is_erased(rest):
                    rep.trailing_erased_blocks += len(rest) // lf.BLOCK_SIZE
                else:
                    _text(rest, rep)

    # ---- physical units ---------------------------------------------------------------
    def _need_header(self, what: str) -> "LogHeader":
        if self.header is None:
            raise LogFormatError(f"{self.path}: header block missing or damaged, {what} unknown "
                                 "(raw integer fields are still available)")
        return self.header

    def _scale(self, what: str) -> float:
        """A scale factor of the header, checked: never 0, and when the header CRC failed it
        must equal the datasheet value for the range code (else the unit is refused)."""
        h = self._need_header(what)
        raw = np.frombuffer(bytes(self._buf[h.offset:h.offset + lf.BLOCK_SIZE]), lf.HEADER_BLOCK_DTYPE)[0]
        gr, ar = int(raw["gyro_range"]), int(raw["accel_range"])
        mk, mg = int(raw["mag_kind"]), int(raw["mag_gain"])
        if what == "accelerometer scale":
            value, expect = h.lsb_per_g, (lf.accel_lsb_per_g(ar) if ar < 4 else None)
        elif what == "gyro scale":
            value, expect = h.lsb_per_dps, (lf.gyro_lsb_per_kdps(gr) / 1000.0 if gr < 4 else None)
        elif what == "magnetometer scale":
            ok_code = (mk == 1 and mg < 8) or (mk == 2 and mg < 2) or mk == 0
            value, expect = h.lsb_per_gauss, (lf.mag_lsb_per_gauss(mk, mg) if ok_code else None)
            if h.crc_ok and value == 0:
                return 0.0                     # no magnetometer: NaN view
        else:
            value, expect = h.temp_lsb_per_c, 340.0
        if not h.crc_ok and (expect is None or value != expect):
            raise LogFormatError(f"{self.path}: header block damaged (CRC mismatch), {what} unknown "
                                 "(raw integer fields are still available)")
        if not value or not np.isfinite(value):
            raise LogFormatError(f"{self.path}: header gives a zero {what}")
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
        h = self._need_header("temperature scale")
        scale = self._scale("temperature scale")
        offset = h.temp_offset_c if h.crc_ok else 36.53     # MPU-6050 register map §4.18
        return self._cached("t", lambda: self.records["temp"] / scale + offset)

    def _baro(self) -> tuple:
        """(pressure Pa, temperature degC) as float arrays, held between fresh readings, NaN
        before the first reading, on error, or when a raw log cannot be compensated here."""
        def f():
            fl = self.records["flags"]
            bad = ((fl & lf.REC_BARO_VALID) == 0) | ((fl & lf.REC_BARO_ERROR) != 0)
            h = self.header
            if h is None:           # without the header the baro fields' meaning is unknown
                nan = np.full(len(self.records), np.nan)
                return nan, nan.copy()
            if h.format_version[1] >= lf.MINOR_BARO_RAW:
                # raw UP / UT (format minor 1): the firmware's own compensation, via the core
                p = np.full(len(self.records), np.nan)
                t = np.full(len(self.records), np.nan)
                ok = ~bad
                if ok.any():
                    from . import core
                    try:
                        ut = self.records["baro_temp_c10"][ok].astype(np.int32) & 0xFFFF
                        words = [h.bmp180_calib[n] for n in lf.BMP180_CALIB_NAMES]   # core masks to uint16
                        tc10, pa = core.bmp180_compensate(words, h.baro_oss, ut, self.records["baro_pa"][ok])
                        p[ok], t[ok] = pa, tc10 / 10.0
                    except (UserError, OSError) as exc:   # no C++ compiler: the rest still decodes
                        warnings.warn(f"barometer left uncompensated (NaN): {exc}")
                return p, t
            p = self.records["baro_pa"].astype(np.float64)
            t = self.records["baro_temp_c10"] / 10.0
            p[bad] = np.nan
            t[bad] = np.nan
            return p, t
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
        nominal = float(self.header.sample_rate_hz) if self.header is not None and self.header.sample_rate_hz else 250.0
        if len(bl) < 2:
            t0 = float(bl["mcu_time_us"][0]) if len(bl) else 0.0
            i0 = float(bl["first_sample_index"][0]) if len(bl) else 0.0
            return {"rate_hz": nominal, "offset_us": t0 - i0 * 1e6 / nominal, "residual_rms_us": 0.0,
                    "residual_max_us": 0.0, "fitted": False, "blocks": len(bl)}
        t = bl["mcu_time_us"].astype(np.int64)
        d = np.diff(t)
        d = (d + 2 ** 31) % 2 ** 32 - 2 ** 31           # signed 32-bit difference: unwraps micros()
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
        return {"rate_hz": 1e6 / slope, "offset_us": float(offset), "residual_rms_us": float(np.sqrt(np.mean(res ** 2))),
                "residual_max_us": float(np.max(np.abs(res))), "fitted": True, "blocks": len(bl)}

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

    def to_pandas(self):
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise LogFormatError("to_pandas() needs pandas (pip install 'strapdown[pandas]')") from exc
        cols = {"sample_index": self.sample_index, "time_s": self.time_s}
        for name, arr in (("accel_mps2", self.accel_mps2), ("gyro_dps", self.gyro_dps), ("mag_gauss", self.mag_gauss),
                          ("cf_deg", self.cf_deg), ("kf_deg", self.kf_deg)):
            for k, ax in enumerate("xyz" if "deg" not in name else ("roll", "pitch", "heading")):
                cols[f"{name.split('_')[0]}_{ax}_{name.split('_', 1)[1]}"] = arr[:, k]
        for k, c in enumerate("wxyz"):
            cols[f"quat_{c}"] = self.quat[:, k]
        cols["temp_c"] = self.temp_c
        cols["baro_pa"] = self.baro_pa
        cols["flags"] = self.records["flags"]
        return pd.DataFrame(cols)


def _header_plausible(block: np.ndarray) -> bool:
    """Layout fields and scale factors of a (damaged) header agree with the format and the
    datasheet values of its range codes."""
    h = np.frombuffer(bytes(block[:lf.BLOCK_SIZE]), lf.HEADER_BLOCK_DTYPE)[0]
    gr, ar, mk, mg = int(h["gyro_range"]), int(h["accel_range"]), int(h["mag_kind"]), int(h["mag_gain"])
    if (int(h["block_size"]), int(h["records_per_block"]), int(h["record_size"]), int(h["settings_size"])) != (
            lf.BLOCK_SIZE, lf.RECORDS_PER_BLOCK, lf.RECORD_SIZE, lf.SETTINGS_SIZE):
        return False
    if gr > 3 or ar > 3 or mk > 2 or (mk == 1 and mg > 7) or (mk == 2 and mg > 1):
        return False
    if int(h["gyro_lsb_per_kdps"]) != lf.gyro_lsb_per_kdps(gr) or int(h["accel_lsb_per_g"]) != lf.accel_lsb_per_g(ar):
        return False
    if int(h["mag_lsb_per_gauss"]) != lf.mag_lsb_per_gauss(mk, mg if mk else 0):
        return False
    rate = int(h["sample_rate_hz"])
    return int(h["temp_lsb_per_c100"]) == 34000 and 1 <= rate <= 1000


def _has_magic(s: np.ndarray) -> bool:
    return bool(s[0] == 0x53 and s[1] == 0x44 and s[2] == 0x4C and s[3] in (0x44, 0x48))


def _text(chunk: np.ndarray, rep: IntegrityReport):
    """Bytes between blocks: counted; printable lines kept (firmware messages in a capture)."""
    if len(chunk) == 0:
        return
    rep.garbage_bytes += len(chunk)
    if len(rep.text_lines) < 1000:
        for line in bytes(chunk).split(b"\n"):
            line = line.strip(b"\r")
            if line and all(32 <= c < 127 for c in line):
                rep.text_lines.append(line.decode("ascii"))


def read_log(path, **kwargs) -> Log:
    return Log.open(path, **kwargs)
