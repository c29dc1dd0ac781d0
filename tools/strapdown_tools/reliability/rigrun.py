"""Bounded rig runs for the campaigns and the analysis every rig campaign shares.

A run goes through `strapdown.sim.run` (the one runner: scenario -> .rigin -> rig ->
serial.bin / log.bin / rig-report.json) with a wall timeout; nothing is built here (the
Makefile's `reliability` target depends on `firmware` and `rig`).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from typing import Dict, List, Optional, Sequence

import numpy as np

from strapdown import sim
from strapdown.log import Log
from strapdown.log.scanner import StreamSplitter as StreamParser

from .framework import Context, Skip

RATE_HZ = 250
AUTOSTART_S = 1  # provisioned into the EEPROM image the campaigns boot with
_SCEN_CACHE: Dict[tuple, object] = {}


def scenario(seconds: float, seed: int = 6, name: str = "static"):
    key = (name, round(seconds, 3), seed)
    if key not in _SCEN_CACHE:
        _SCEN_CACHE[key] = sim.make_scenario(name, seconds=seconds, seed=seed)
    return _SCEN_CACHE[key]


@dataclasses.dataclass
class RunOut:
    ok: bool  # the rig ran and wrote its report
    error: str
    out_dir: str
    report: dict  # rig-report.json
    serial: bytes
    log_path: Optional[str]
    sim_s: float
    wall_s: float


def run(
    ctx: Context,
    tag: str,
    seconds: float,
    faults: Sequence[str] = (),
    *,
    sd: bool = False,
    eeprom: Optional[str] = None,
    uart_lines: Sequence[str] = (),
    timeout_s: Optional[float] = None,
    scenario_name: str = "static",
    extra: Optional[dict] = None,
    firmware: Optional[str] = None,
    sd_image: Optional[str] = None,
) -> RunOut:
    fw = firmware or ctx.require_rig(sd=sd)
    out = ctx.workdir("runs", tag)
    for f in os.listdir(out):
        p = os.path.join(out, f)
        if os.path.isfile(p):
            os.remove(p)
    uart_in = None
    if uart_lines:
        uart_in = os.path.join(out, "uart-in.txt")
        with open(uart_in, "w") as fh:
            fh.write("\n".join(uart_lines) + "\n")
    ee = None
    if eeprom:
        ee = os.path.join(out, "eeprom.bin")
        shutil.copyfile(eeprom, ee)
    # the rig holds the last row beyond the input's end: a static scenario needs at most 60 s
    sc = scenario(min(max(seconds, 1.0), 60.0), seed=ctx.seed, name=scenario_name)
    timeout_s = timeout_s or max(60.0, 20.0 * seconds)
    try:
        res = sim.run(
            sc,
            seed=ctx.seed,
            out_dir=out,
            firmware=fw,
            rig=ctx.rig_bin,
            build=False,
            faults=list(faults),
            sd=sd and not sd_image,
            sd_image=sd_image,
            eeprom=ee,
            uart_in=uart_in,
            rig_seconds=seconds,
            progress=False,
            timeout_s=timeout_s,
            **(extra or {}),
        )
    except Exception as exc:  # noqa: BLE001 - SimError, timeouts: reported as a failed run
        serial = _read(os.path.join(out, "serial.bin"))
        return RunOut(False, f"{type(exc).__name__}: {exc}", out, {}, serial, None, seconds, 0.0)
    rep = res.rig_report or {}
    return RunOut(
        True,
        "",
        out,
        rep,
        _read(res.serial_path),
        res.log_path,
        float(rep.get("simulated_seconds", seconds)),
        float(rep.get("wall_seconds", 0.0)),
    )


def _read(path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return b""


def text_lines(serial: bytes) -> List[str]:
    """Printable lines between blocks (replies, messages) in stream order."""
    p = StreamParser()
    ev = p.feed(serial) + p.feed(b"\n")
    return [v for k, v in ev if k == "line"]


def provision_eeprom(ctx: Context, sd: bool = False) -> str:
    """An EEPROM image with autostart after AUTOSTART_S and the wanted backend, made by
    the firmware itself through its command interface (set ... / save) in a short run."""
    path = os.path.join(ctx.workdir("eeprom"), f"provisioned-{'sd' if sd else 'serial'}.bin")
    if os.path.exists(path):
        return path
    lines = [
        "@0.2 stop",
        f"@0.3 set autostart_s {AUTOSTART_S}",
        f"@0.35 set backend {'both' if sd else 'serial'}",
        "@0.4 save",
    ]
    blank = os.path.join(ctx.workdir("eeprom"), "blank.bin")
    with open(blank, "wb") as fh:
        fh.write(b"\xff" * 1024)  # ATmega328P EEPROM, erased
    r = run(ctx, f"provision-{'sd' if sd else 'serial'}", 1.2, uart_lines=lines, sd=sd, eeprom=blank)
    ee = os.path.join(r.out_dir, "eeprom.bin") if r.ok else None
    if not r.ok or not ee or not os.path.exists(ee):
        raise Skip(f"cannot provision the EEPROM through the command interface: {r.error or 'no eeprom.bin'}")
    replies = [l for l in text_lines(r.serial) if l.startswith(("ok", "err"))]
    if not any(l.startswith("ok save") for l in replies):
        raise Skip(f"firmware did not confirm `save` while provisioning (replies: {replies[:6]})")
    shutil.copyfile(ee, path)
    return path


# -------------------------------------------------------------------------------- analysis


@dataclasses.dataclass
class LogStats:
    records: int = 0
    first_index: int = 0
    last_index: int = -1
    expected: int = 0  # samples in [first, last] (the firmware indexes every sample)
    recovered: int = 0  # distinct sample indices present
    lost: int = 0  # expected - recovered
    lost_counted: int = 0  # firmware's cumulative lost counter (last block)
    overflows: int = 0
    status_flags: int = 0
    bad_blocks: int = 0
    header_ok: bool = False
    t0_s: float = 0.0  # MCU time of the first record
    rate_hz: float = RATE_HZ

    def row_counts(self) -> dict:
        """The sample columns of a report row (framework.Row) from this log."""
        return dict(
            samples_expected=self.expected,
            samples_recovered=self.recovered,
            samples_lost=self.lost,
            lost_counted=self.lost_counted,
        )

    silent_lost: int = 0  # samples the MCU clock says passed but the index skipped silently
    log: object = None


def log_stats(data_or_path) -> LogStats:
    if data_or_path is None:
        return LogStats()
    if isinstance(data_or_path, (bytes, bytearray)):
        if not data_or_path:
            return LogStats()
        try:
            log = Log.from_bytes(bytes(data_or_path), name="serial")
        except Exception:  # noqa: BLE001 - LogFormatError: no block at all
            return LogStats()
    else:
        try:
            log = Log.open(data_or_path)
        except Exception:  # noqa: BLE001
            return LogStats()
    s = LogStats(log=log)
    idx = np.unique(log.sample_index)
    s.records = len(log.records)
    rep = log.integrity
    s.bad_blocks = len(rep.bad_blocks)
    s.header_ok = bool(rep.header_ok)
    s.lost_counted = int(rep.lost_samples)
    s.overflows = int(rep.fifo_overflows)
    s.status_flags = int(rep.status_flags)
    if len(idx):
        s.first_index, s.last_index = int(idx[0]), int(idx[-1])
        s.expected = s.last_index - s.first_index + 1
        s.recovered = len(idx)
        s.lost = s.expected - s.recovered
    if log.header is not None and log.header.sample_rate_hz:
        s.rate_hz = float(log.header.sample_rate_hz)
    if len(log.blocks):
        s.t0_s = float(log.blocks["mcu_time_us"][0]) * 1e-6
        s.silent_lost = silent_loss(log, s.rate_hz)
    return s


SILENT_TOLERANCE = 2


def silent_loss(log, rate_hz: float) -> int:
    """Samples that passed on the MCU clock but never got a sample index (a loss the
    firmware did not count). Each block's offset = mcu_time * rate - first index; a
    counted loss moves both, an uncounted one only the time. Block times are taken when
    the block starts (a read after a stall is late, so medians of the first and last
    five blocks are compared). 0 when the log is too short to tell."""
    bl = log.blocks
    if len(bl) < 4:
        return 0
    t = np.unwrap(bl["mcu_time_us"].astype(np.float64), period=2.0**32) * 1e-6
    idx = bl["first_sample_index"].astype(np.float64)
    off = t * rate_hz - idx
    k = min(5, len(bl) // 2)
    d = float(np.median(off[-k:]) - np.median(off[:k]))
    return int(round(d)) if d > SILENT_TOLERANCE else 0


def record_times_s(log) -> np.ndarray:
    """MCU time of each record (s): its block's mcu_time_us + position / rate. The MCU
    clock starts with the simulation, so this is the rig's simulated time (to ~1 ms)."""
    bl = log.blocks
    rate = (
        float(log.header.sample_rate_hz) if log.header is not None and log.header.sample_rate_hz else RATE_HZ
    )
    counts = bl["record_count"].astype(np.int64)
    t_blk = np.unwrap(bl["mcu_time_us"].astype(np.float64), period=2.0**32) * 1e-6
    pos = np.concatenate([np.arange(c) for c in counts]) if len(counts) else np.zeros(0)
    return np.repeat(t_blk, counts) + pos / rate


def lines_with(serial: bytes, *words) -> List[str]:
    """Text lines containing any of `words` (case-insensitive)."""
    return [l for l in text_lines(serial) if any(w.lower() in l.lower() for w in words)]


def eeprom_warnings(serial: bytes) -> List[str]:
    """The firmware's boot warning about unusable EEPROM parameters, if any."""
    return [l for l in text_lines(serial) if "eeprom" in l.lower() and "warn" in l.lower()]
