"""What the reader found in a log (`IntegrityReport`) and what it means (`verdicts`).

The report is filled by strapdown.log.reader; docs/log-format.md §8 lists every situation
and how it is reported. `verdicts()` turns it into the distinct statements every command
shows (stopped cleanly / ended without END block / torn tail / truncated / flagged blocks /
END in the middle / foreign blocks / header problems), each OK, WARN or FAIL.
Lists are capped (LIST_MAX entries) so a crafted input cannot make the report grow with
its size; the counts are always exact.
"""

from __future__ import annotations

import dataclasses
from typing import Dict, List, Optional, Tuple

from . import format as lf

LIST_MAX = 1000

# Reasons a block is bad (IntegrityReport.bad_blocks[i][2]).
REASON_CRC = "crc mismatch"
REASON_FIELD = "invalid field"
REASON_MAGIC = "no block magic (garbage)"
REASON_ERASED = "erased (0x00/0xFF) inside the log"
REASON_OTHER_RUN = "block of another run"
REASON_HEADER_CRC = "header block crc mismatch"
REASON_TORN = "torn block (bytes lost, next block follows)"
REASON_INCONSISTENT = "block inconsistent with the run (sequence / sample index / time / counters)"
REASON_AFTER_END = "block after the run's END block"

OK, WARN, FAIL = "OK", "WARN", "FAIL"
_RANK = {OK: 0, WARN: 1, FAIL: 2}

#: block status flags that mean lost or unsafe data (FAIL); the others WARN or inform
STATUS_FAIL = ("mpu_missing", "storage_error", "fifo_overflow", "low_stack")
STATUS_WARN = ("mag_missing", "baro_missing")


@dataclasses.dataclass
class IntegrityReport:
    """What the reader found. Offsets are byte offsets in the file; `index` = offset // 512."""

    file_size: int = 0
    total_blocks: int = 0  # 512-byte slots in the file (incl. header block)
    valid_blocks: int = 0  # valid data blocks used for records
    format_version: Optional[Tuple[int, int]] = None
    header_ok: bool = False  # a CRC-valid header block of a known major version
    header_offset: Optional[int] = None
    header_missing: bool = False  # no header block at all (not even a damaged one at offset 0)
    header_crc_bad: bool = False  # a header block with a bad CRC: it contributes nothing
    header_errors: List[Tuple[str, str]] = dataclasses.field(default_factory=list)  # (name, message)
    header_flags: List[Tuple[str, str]] = dataclasses.field(default_factory=list)  # (name, message)
    unknown_quantities: List[str] = dataclasses.field(default_factory=list)  # accel/gyro/.. not decodable
    identity: Optional[dict] = None  # {"kind": "run_id"|"run_number", "value": int}
    bad_blocks: List[Tuple[int, int, str]] = dataclasses.field(default_factory=list)  # first LIST_MAX
    bad_block_count: int = 0  # exact
    bad_reason_counts: Dict[str, int] = dataclasses.field(default_factory=dict)
    torn_tail: bool = False  # the file ends inside a block
    torn_tail_bytes: int = 0
    trailing_erased_blocks: int = 0  # 0x00/0xFF slots after the last block (preallocated file)
    erased_blocks_inside: int = 0
    garbage_bytes: int = 0  # bytes between blocks that are no block (serial text)
    text_lines: List[str] = dataclasses.field(default_factory=list)  # printable lines between blocks
    resynced: bool = False  # blocks were found at non-aligned offsets
    duplicate_blocks: List[Tuple[int, int, int]] = dataclasses.field(
        default_factory=list
    )  # (index, offset, seq)
    duplicate_block_count: int = 0
    foreign_blocks: int = 0  # CRC-valid blocks of another run (identity or header order)
    foreign_after_last: int = 0  # ... of them after this run's last block
    stale_tail_blocks: int = 0  # rejected blocks (any reason) after this run's last block
    inconsistent_blocks: int = 0  # same identity, but breaking sequence / index / time continuity
    after_end_blocks: int = 0  # blocks after an END block (1.0/1.1: another run)
    end_in_middle: int = 0  # END blocks that are not the run's last block
    other_run_blocks: int = 0  # foreign + inconsistent + after END (1.0/1.1 name)
    extra_headers: int = 0  # further valid header blocks (another run started)
    sequence_gaps: List[Tuple[int, int]] = dataclasses.field(
        default_factory=list
    )  # (seq after which, missing)
    sequence_reorders: List[Tuple[int, int]] = dataclasses.field(
        default_factory=list
    )  # (seq, next seq) in file order
    reordered_blocks: int = 0  # blocks out of sequence order in the file (decoded in order)
    zero_records: int = 0  # all-zero record slots inside record_count (not samples)
    sample_gaps: List[Tuple[int, int]] = dataclasses.field(default_factory=list)  # missing [start, stop)
    sample_gap_count: int = 0
    missing_samples: int = 0
    lost_samples: int = 0  # firmware counter (last valid block)
    fifo_overflows: int = 0  # firmware counter (last valid block; 1.2: unwrapped)
    lost_counter_mismatch: int = 0  # gaps whose size differs from the lost_samples step
    status_flags: int = 0  # OR of block status flags
    status_flag_blocks: Dict[str, int] = dataclasses.field(default_factory=dict)
    status_flag_samples: Dict[str, int] = dataclasses.field(default_factory=dict)
    stopped_cleanly: bool = False  # last valid block is an END block
    ends_at_block_boundary: bool = False  # nothing after the last block (no erased tail, no torn bytes)
    storage_backend: Optional[str] = None
    records: int = 0
    first_seq: Optional[int] = None  # seq of the first valid data block
    missing_first_blocks: int = 0  # = first_seq when > 0
    missing_first_samples: int = 0  # samples of the run before the log's first record

    # ---- recording (bounded) ------------------------------------------------------------
    def add_bad(self, offset: int, reason: str):
        self.bad_block_count += 1
        self.bad_reason_counts[reason] = self.bad_reason_counts.get(reason, 0) + 1
        if len(self.bad_blocks) < LIST_MAX:
            self.bad_blocks.append((int(offset // lf.BLOCK_SIZE), int(offset), reason))

    @property
    def damaged_block_count(self) -> int:
        """Slots that are damaged (CRC, fields, garbage, erased inside, torn), not foreign."""
        return sum(
            self.bad_reason_counts.get(r, 0)
            for r in (REASON_CRC, REASON_FIELD, REASON_MAGIC, REASON_ERASED, REASON_TORN)
        )

    @property
    def ok(self) -> bool:
        """True when nothing at all was lost, damaged, stale or doubtful."""
        return all(v[0] == OK for v in self.verdicts())

    @property
    def clean(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["ok"] = self.ok
        d["status_flag_names"] = lf.flag_names(self.status_flags, lf.BLOCK_STATUS_FLAGS)
        d["verdicts"] = [{"level": a, "code": b, "text": c} for a, b, c in self.verdicts()]
        d["verdict"] = self.verdict()
        return d

    # ---- meaning ----------------------------------------------------------------------
    def verdicts(self) -> List[Tuple[str, str, str]]:
        """[(OK|WARN|FAIL, code, one line)] : every distinct thing the log says about itself."""
        v = []
        rec = f"{self.valid_blocks} blocks, {self.records} samples recovered"
        if self.header_missing:
            v.append(
                (
                    FAIL,
                    "header_missing",
                    "header block missing: sensor scales, calibration and settings unknown",
                )
            )
        elif self.header_crc_bad:
            v.append(
                (
                    FAIL,
                    "header_crc",
                    "header block DAMAGED (CRC mismatch): none of its fields is used; "
                    "physical units, barometer and calibration unknown",
                )
            )
        for name, msg in self.header_errors:
            v.append((FAIL, "header_field", f"header field {name}: {msg}"))
        for name, msg in self.header_flags:
            v.append((WARN, "header_flag", f"header {name}: {msg}"))
        if self.stopped_cleanly and not self.end_in_middle:
            v.append((OK, "stopped_cleanly", f"stopped cleanly (END block); {rec}"))
        elif self.valid_blocks and self.ends_at_block_boundary and self.storage_backend in ("sd", "both"):
            v.append(
                (
                    FAIL,
                    "truncated",
                    f"TRUNCATED: the SD file ends at a block boundary without an END block "
                    f"(no erased preallocated tail: the rest of the run is missing); {rec}",
                )
            )
        elif self.valid_blocks:
            why = (
                "power cut or reset"
                if self.trailing_erased_blocks or self.stale_tail_blocks or self.torn_tail
                else "power cut, reset, or the capture stopped"
            )
            v.append((WARN, "no_end", f"ended without END block ({why}); {rec}"))
        if self.torn_tail:
            v.append(
                (
                    WARN,
                    "torn_tail",
                    f"torn tail: the file ends {self.torn_tail_bytes} bytes into a block "
                    "(power cut while writing, or a cut copy)",
                )
            )
        if self.end_in_middle:
            v.append((FAIL, "end_in_middle", f"{self.end_in_middle} END block(s) in the middle of the run"))
        tail = self.stale_tail_blocks
        inside = self.foreign_blocks + self.inconsistent_blocks + self.after_end_blocks - tail
        if inside > 0:
            parts = []
            if self.foreign_blocks - self.foreign_after_last:
                parts.append(f"{self.foreign_blocks - self.foreign_after_last} of another run")
            rest = inside - (self.foreign_blocks - self.foreign_after_last)
            if rest:
                parts.append(
                    f"{rest} inconsistent with the run (sequence restart, sample index or time "
                    "going backwards or jumping, after its END)"
                )
            v.append((FAIL, "foreign", "block(s) mixed into the log rejected: " + ", ".join(parts)))
        if tail:
            v.append(
                (
                    WARN,
                    "stale_tail",
                    f"{tail} block(s) of an older run after the last block rejected "
                    "(stale data of a reused card)",
                )
            )
        if self.extra_headers:
            v.append(
                (
                    WARN,
                    "more_runs",
                    f"{self.extra_headers} further header block(s): later runs in this "
                    "capture are not part of this log",
                )
            )
        for name, nb in sorted(self.status_flag_blocks.items()):
            lvl = FAIL if name in STATUS_FAIL else WARN if name in STATUS_WARN else OK
            v.append(
                (
                    lvl,
                    "status_" + name,
                    f"firmware flagged {nb} block(s) {name} "
                    f"({self.status_flag_samples.get(name, 0)} samples)",
                )
            )
        if self.missing_first_blocks:
            v.append(
                (
                    FAIL,
                    "first_missing",
                    f"first {self.missing_first_blocks} data block(s) of the run missing "
                    f"(log starts at seq {self.first_seq}, sample {self.missing_first_samples})",
                )
            )
        mid_bad = self.damaged_block_count
        if mid_bad > 0:
            v.append((FAIL, "bad_blocks", f"{mid_bad} bad block(s) inside the log"))
        if self.reordered_blocks:
            v.append(
                (
                    WARN,
                    "reordered",
                    f"{self.reordered_blocks} block(s) out of sequence order in the file "
                    "(decoded in sequence order)",
                )
            )
        if self.zero_records:
            v.append(
                (
                    FAIL,
                    "zero_records",
                    f"{self.zero_records} all-zero record slot(s) inside a block's "
                    "record count (not samples: the count is not the firmware's)",
                )
            )
        if self.duplicate_block_count:
            v.append((WARN, "duplicates", f"{self.duplicate_block_count} duplicated block(s) ignored"))
        if self.sequence_gaps:
            v.append((FAIL, "sequence_gaps", f"{len(self.sequence_gaps)} sequence gap(s)"))
        if self.sample_gap_count:
            v.append(
                (
                    FAIL,
                    "sample_gaps",
                    f"{self.missing_samples} samples missing in {self.sample_gap_count} gap(s)",
                )
            )
        if self.lost_samples or self.fifo_overflows:
            v.append(
                (
                    FAIL,
                    "lost",
                    f"firmware: {self.lost_samples} lost samples, {self.fifo_overflows} FIFO overflows",
                )
            )
        if self.lost_counter_mismatch:
            v.append(
                (
                    WARN,
                    "lost_counter",
                    f"{self.lost_counter_mismatch} gap(s) whose size differs from the "
                    "firmware's lost-sample counter",
                )
            )
        if not self.valid_blocks:
            v.append((FAIL, "empty", "no data block"))
        return v

    def verdict(self) -> str:
        """The worst level of all verdicts: OK, WARN or FAIL."""
        return max((x[0] for x in self.verdicts()), key=_RANK.get, default=OK)

    def problems(self) -> List[str]:
        return [t for lvl, _, t in self.verdicts() if lvl != OK]

    def summary(self) -> str:
        parts = [f"{self.valid_blocks} valid data blocks, {self.records} records"]
        parts += self.problems()
        if self.trailing_erased_blocks:
            parts.append(f"{self.trailing_erased_blocks} trailing erased blocks")
        if self.garbage_bytes:
            parts.append(f"{self.garbage_bytes} bytes between blocks")
        return "; ".join(parts)

    def warning_line(self) -> Optional[str]:
        """One line for stderr when the log is not clean (None when it is)."""
        bad = [(lvl, t) for lvl, _, t in self.verdicts() if lvl != OK]
        if not bad:
            return None
        bad.sort(key=lambda x: -_RANK[x[0]])
        worst = FAIL if any(lvl == FAIL for lvl, _ in bad) else WARN
        more = f" (+{len(bad) - 1} more; see `strapdown verify`)" if len(bad) > 1 else ""
        return f"log not clean ({worst}): {bad[0][1]}{more}"
