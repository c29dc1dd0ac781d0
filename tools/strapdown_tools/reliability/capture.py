"""`capture` under a stream of garbage, gaps and disconnects (campaign `capture`).

Three parts:
* stream: the capture machinery (`strapdown.serial_link.StreamParser` + `strapdown.serial_link.Capture`,
  the very objects `strapdown capture` uses) fed in random chunk sizes with garbage (text
  lines, random bytes, false block magics), torn blocks, omitted blocks (gaps) and
  disconnects, between blocks or mid-block, with or without the rest of the torn block
  arriving after the reconnect (the parser is restarted, as capture does after reopening
  the port). Many seeded tries, in process.
* pty: the real `strapdown capture --port LINK` process reading a pseudo-terminal through a
  symlink; mid-stream the pty is closed (disconnect) and a new one appears at the link
  (the board re-enumerated), so capture must reopen the port and carry on.

* cut start: logs and serial streams whose header block and/or first data blocks (seq 0,
  1, ...) are missing: removed, damaged, or cut off at any byte (a capture started late).
  `read_log`, `strapdown verify` and `capture` must each flag the missing header
  (`header_missing`, verify `header` FAIL) and the missing first data blocks (reader
  `missing_first_blocks`, verify `sequence` FAIL, capture's warning and count) with the
  exact number of blocks, and still recover every intact block.

Expected: every block whose 512 bytes arrived inside one connection is in the output file
(read back with strapdown.read_log), no other block is, and omitted blocks are reported
as lost (capture's count and the reader's sequence gaps; blocks missing before the first
received one as a missing start), never silently.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pty
import select
import subprocess
import sys
import termios
import time
import tty
from typing import List

import numpy as np

from strapdown import cli, read_log
from strapdown.errors import LogFormatError
from strapdown.log import Log, verify
from strapdown.log import writer as logwriter
from strapdown.log.scanner import StreamSplitter as StreamParser
from strapdown.serial_link import Capture

from .framework import FAIL, PASS, Row, Skip

NAME = "capture"
DESCRIPTION = "capture with garbage, gaps and disconnects loses no complete block"

GARBAGE = (
    b"ok start\n",
    b"# sensor mag lost\n",
    b"err unknown command (try help)\n",
    b"SDLD",
    b"SDLH\x01\x00",
    b"\x00" * 17,
    b"\xff" * 40,
    b"\r\n",
)


def _source_log(seed: int, n_samples: int):
    recs = logwriter.make_records(n_samples, seed=seed)
    data = logwriter.make_log(recs, end=True)
    blocks = [data[i : i + 512] for i in range(0, len(data), 512)]
    return blocks, recs


def build_stream(rng, blocks):
    """Returns (segments, delivered_blocks, omitted_data_blocks). segments: list of byte
    strings, each one connection; a block counts as delivered when sent whole."""
    segments, cur = [], bytearray()
    delivered, omitted = set(), 0
    for k, blk in enumerate(blocks):
        r = rng.random()
        if r < 0.25:
            for _ in range(int(rng.integers(1, 4))):
                cur += GARBAGE[int(rng.integers(0, len(GARBAGE)))]
        if r > 0.25 and r < 0.35:
            cur += rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes()
        if k > 0 and rng.random() < 0.05:  # the firmware dropped a block (gap)
            omitted += 1
            continue
        if k > 0 and rng.random() < 0.05:  # torn block: part of it, then garbage
            cur += blk[: int(rng.integers(1, 511))]
            cur += b"\n"
            continue
        if k > 0 and rng.random() < 0.06:  # disconnect, maybe in the middle of this block
            if rng.random() < 0.5:
                cut = int(rng.integers(1, 511))
                cur += blk[:cut]
                segments.append(bytes(cur))
                cur = bytearray()
                if rng.random() < 0.5:  # the rest of the torn block arrives after the
                    cur += blk[cut:]  # reconnect (buffered by the OS/USB bridge)
                continue
            segments.append(bytes(cur))
            cur = bytearray()
        cur += blk
        delivered.add(k)
    segments.append(bytes(cur))
    return segments, delivered, omitted


def _check_output(path, blocks, delivered):
    """(expected_samples, recovered_samples, foreign_blocks)."""
    with open(path, "rb") as fh:
        out = fh.read()
    got = [out[i : i + 512] for i in range(0, len(out), 512)]
    want = [blocks[k] for k in sorted(delivered)]
    got_set = set(got)
    foreign = sum(1 for g in got if g not in set(blocks))
    exp = sum(int(b[16]) for b in want if b[:4] == b"SDLD")
    rec = sum(int(b[16]) for b in want if b[:4] == b"SDLD" and b in got_set)
    if out:
        log = read_log(path)
        if log.integrity.bad_blocks:
            foreign += len(log.integrity.bad_blocks)
    return exp, rec, foreign, log.integrity if out else None


def stream_tries(ctx, tries: int) -> Row:
    rng = np.random.default_rng(ctx.seed + 101)
    wd = ctx.workdir("capture-stream")
    exp_t = rec_t = foreign_t = omitted_t = counted_t = head_tries = head_reported = 0
    fails: List[str] = []
    for t in range(tries):
        blocks, _ = _source_log(ctx.seed + t, int(rng.integers(50, 400)))
        segs, delivered, omitted = build_stream(rng, blocks)
        path = os.path.join(wd, f"cap-{t % 4}.bin")
        cap = Capture(path)
        for seg in segs:
            parser = StreamParser()  # a reconnect: new parser
            pos = 0
            while pos < len(seg):
                n = int(rng.integers(1, 1500))
                for kind, val in parser.feed(seg[pos : pos + n]):
                    if kind == "block":
                        cap.block(val)
                pos += n
        cap.close()
        exp, rec, foreign, integ = _check_output(path, blocks, delivered)
        # blocks that never arrived whole (omitted, torn, cut by a disconnect) are gaps
        # the capture must report
        not_delivered = sum(1 for k, b in enumerate(blocks) if k not in delivered and b[:4] == b"SDLD")
        exp_t += exp
        rec_t += rec
        foreign_t += foreign
        omitted_t += not_delivered
        counted_t += cap.lost_blocks
        gaps = sum(m for _, m in integ.sequence_gaps) if integ is not None else 0
        # a missing last block is not visible as a gap (nothing comes after it)
        tail_missing = 0
        for k in range(len(blocks) - 1, 0, -1):
            if k in delivered:
                break
            tail_missing += 1
        # missing first data blocks (seq 0.. before the first received one): a finding of
        # its own (sd_log.h says the first data block has seq 0), kept out of PASS/FAIL
        head_missing = 0
        for k in range(1, len(blocks)):
            if k in delivered:
                break
            head_missing += 1
        # the reader and capture must both report them (first data block seq != 0)
        head_cap = cap.missing_first_blocks
        head_rd = integ.missing_first_blocks if integ is not None else 0
        if head_missing:
            head_tries += 1
            if (
                head_cap == head_missing
                and head_rd == head_missing
                and any("FIRST DATA BLOCK MISSING" in w for w in cap.warnings())
            ):
                head_reported += 1
        if (
            rec != exp
            or foreign
            or cap.lost_blocks != not_delivered - tail_missing - head_missing
            or gaps != cap.lost_blocks
            or head_cap != head_missing
            or head_rd != head_missing
        ):
            if len(fails) < 5:
                fails.append(
                    f"try {t}: expected {exp} recovered {rec} foreign {foreign} "
                    f"capture lost {cap.lost_blocks} vs not delivered {not_delivered} "
                    f"(tail {tail_missing}, head {head_missing}) reader gaps {gaps}; missing first "
                    f"blocks: capture {head_cap}, reader {head_rd}"
                )
    ok = not fails
    return Row(
        campaign=NAME,
        fault="stream: garbage, text, torn blocks, gaps, disconnects (in process)",
        tries=tries,
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=exp_t - rec_t,
        lost_counted=None,
        recoveries=f"{tries}/{tries}" if ok else f"{tries - len(fails)}+/{tries}",
        claim="no complete block lost; gaps and a missing first block counted",
        status=PASS if ok else FAIL,
        note=(
            f"{omitted_t} blocks not delivered whole, capture counted {counted_t} lost between received "
            f"blocks (a missing final block cannot be seen as a gap); {foreign_t} foreign/bad blocks in "
            f"output; {head_tries} tries lost the first data block(s) (seq 0): capture and read_log "
            f"reported the exact number in {head_reported}" + ("; " + " | ".join(fails) if fails else "")
        ),
    )


def _feed_capture(path, data: bytes, rng=None):
    """capture's own objects over `data` (random chunking): returns the Capture."""
    cap = Capture(path)
    parser = StreamParser()
    pos = 0
    while pos < len(data):
        n = int(rng.integers(1, 1500)) if rng is not None else len(data)
        for kind, val in parser.feed(data[pos : pos + n]):
            if kind == "block":
                cap.block(val)
        pos += n
    cap.close()
    return cap


def _verify_cli(path):
    """`strapdown verify --json --no-replay PATH` in process: (exit code, report)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = cli.main(["verify", path, "--json", "--no-replay"])
    try:
        return rc, json.loads(buf.getvalue())
    except ValueError:
        return rc, None


def cut_start_case(rng, blocks, serial: bool):
    """One damaged start: (bytes, expected header_missing, expected missing_first_blocks,
    intact data blocks, label)."""
    kind = str(rng.choice(["no-header", "drop-first", "no-header+drop-first", "front-cut", "damage-first"]))
    data_blocks = blocks[1:]
    sep = (lambda: b"# status\n" if rng.random() < 0.5 else b"ok\n") if serial else (lambda: b"")
    k = int(rng.integers(1, 4))
    hdr_missing, head, keep_hdr, keep, damaged = False, 0, True, list(range(len(data_blocks))), None
    if kind == "no-header":
        hdr_missing, keep_hdr = True, False
    elif kind == "drop-first":
        head, keep = k, keep[k:]
    elif kind == "no-header+drop-first":
        hdr_missing, keep_hdr, head, keep = True, False, k, keep[k:]
    elif kind == "damage-first":
        head, damaged = 1, 0
    parts = [blocks[0] + sep()] if keep_hdr else []
    for i in keep:
        b = data_blocks[i]
        if i == damaged:
            b = bytearray(b)
            b[int(rng.integers(28, 508))] ^= 0x40  # CRC fails: the block is bad
            b = bytes(b)
        parts.append(b + sep())
    data = b"".join(parts)
    intact = [i for i in keep if i != damaged]
    if kind == "front-cut":
        # the stream starts at any byte inside the header or the first data blocks
        o = int(rng.integers(1, 4 * 512))
        starts = np.cumsum([0] + [len(p) for p in parts])
        data = data[o:]
        hdr_missing = True
        first_whole = int(np.searchsorted(starts, o, side="left"))  # part index of the first whole block
        head = max(first_whole - 1, 0)  # parts[0] is the header
        intact = [i for i in keep if i + 1 >= first_whole]
    return data, hdr_missing, head, intact, kind


def cut_start_tries(ctx, tries: int) -> Row:
    rng = np.random.default_rng(ctx.seed + 303)
    wd = ctx.workdir("capture-cut-start")
    exp_t = rec_t = 0
    kinds = {}
    fails: List[str] = []
    for t in range(tries):
        blocks, _ = _source_log(ctx.seed + 2000 + t, int(rng.integers(60, 200)))
        serial = bool(rng.random() < 0.5)
        data, hdr_missing, head, intact, kind = cut_start_case(rng, blocks, serial)
        kinds[kind] = kinds.get(kind, 0) + 1
        want = [blocks[1 + i] for i in intact]
        exp = sum(int(b[16]) for b in want)
        path = os.path.join(wd, f"cut-{t % 4}.bin")
        with open(path, "wb") as fh:
            fh.write(data)
        why = []
        try:
            log = Log.open(path)
        except LogFormatError as exc:
            why.append(f"read_log refused it: {exc}")
            log = None
        rec = 0
        if log is not None:
            got_first = set(log.blocks["first_sample_index"].tolist())
            rec = sum(int(b[16]) for b in want if int.from_bytes(b[8:12], "little") in got_first)
            integ = log.integrity
            if integ.header_missing != hdr_missing:
                why.append(f"reader header_missing {integ.header_missing}, expected {hdr_missing}")
            if integ.missing_first_blocks != head:
                why.append(f"reader missing_first_blocks {integ.missing_first_blocks}, expected {head}")
            if integ.ok:
                why.append("reader says ok")
            rep = verify.verify_log(log, replay=False)
            c = {x["name"]: x for x in rep["checks"]}
            if (
                rep["ok"]
                or (
                    head
                    and (
                        c["sequence"]["ok"]
                        or c["sequence"]["missing_first_blocks"] != head
                        or "FIRST DATA BLOCK MISSING" not in c["sequence"]["detail"]
                    )
                )
                or (hdr_missing and (c["header"]["ok"] or "MISSING" not in c["header"]["detail"]))
            ):
                why.append(
                    f"verify: ok {rep['ok']}, blocks {c['blocks']['detail'][:80]}, "
                    f"sequence {c['sequence']['detail'][:80]}"
                )
            if t % 5 == 0:  # the command itself, exit code and JSON
                rc, jrep = _verify_cli(path)
                if rc != 1 or not jrep or jrep["ok"]:
                    why.append(f"`strapdown verify` exit {rc}")
        cap = _feed_capture(os.path.join(wd, f"cap-{t % 4}.bin"), data, rng)
        warns = " ".join(cap.warnings())
        if cap.missing_first_blocks != head or (head and "FIRST DATA BLOCK MISSING" not in warns):
            why.append(f"capture missing_first_blocks {cap.missing_first_blocks}, expected {head}")
        if hdr_missing and cap.data_blocks and "no header block" not in warns:
            why.append("capture did not warn about the missing header")
        if rec != exp:
            why.append(f"{exp - rec} intact samples not recovered")
        exp_t += exp
        rec_t += rec
        if why and len(fails) < 5:
            fails.append(f"try {t} ({kind}, {'serial' if serial else 'SD'}): " + "; ".join(why))
        elif why:
            fails.append("")
    ok = not fails
    return Row(
        campaign=NAME,
        fault="cut start: header and/or first data block(s) missing, damaged or cut at "
        "any byte (read_log, verify, capture)",
        tries=tries,
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=exp_t - rec_t,
        recoveries=f"{tries - len(fails)}/{tries} flagged exactly",
        claim="missing header and missing seq 0 flagged (exact count) by all three; intact blocks kept",
        status=PASS if ok else FAIL,
        note=(
            "cases: "
            + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))
            + (f"; {len(fails)} failing: " + " | ".join(f for f in fails if f) if fails else "")
        ),
    )


def _raw(fd):
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


def _write(fd, data: bytes, timeout: float = 5.0) -> bool:
    """Write everything or give up after `timeout` (never blocks forever)."""
    t0 = time.monotonic()
    view = memoryview(data)
    while view:
        if time.monotonic() - t0 > timeout:
            return False
        _, w, _ = select.select([], [fd], [], 0.1)
        if not w:
            continue
        try:
            n = os.write(fd, view[:1024])
        except BlockingIOError:
            continue
        view = view[n:]
    return True


def _has_open(pid: int, dev: str) -> bool:
    """True when process `pid` holds `dev` open (Linux /proc)."""
    d = f"/proc/{pid}/fd"
    try:
        for fd in os.listdir(d):
            try:
                if os.readlink(os.path.join(d, fd)) == dev:
                    return True
            except OSError:
                pass
    except OSError:
        return False
    return False


def _wait_open(pid, dev, timeout):
    t0 = time.monotonic()
    while not _has_open(pid, dev) and time.monotonic() - t0 < timeout:
        time.sleep(0.02)
    return _has_open(pid, dev)


def pty_try(ctx, t: int, rng, wd):
    """One run of the real capture command. Returns (exp, rec, foreign, reconnects seen,
    disconnects, [reconnect seconds], note)."""
    blocks, _ = _source_log(ctx.seed + 1000 + t, 600)
    link = os.path.join(wd, f"port-{t}")
    out = os.path.join(wd, f"pty-{t}.bin")
    for p in (link, out):
        if os.path.lexists(p):
            os.remove(p)
    master, slave = pty.openpty()
    _raw(slave)
    os.set_blocking(master, False)
    dev = os.ttyname(slave)
    os.symlink(dev, link)
    cmd = [
        sys.executable,
        "-m",
        "strapdown.cli",
        "capture",
        "--port",
        link,
        "-o",
        out,
        "--reconnect-s",
        "8",
        "--idle-s",
        "2",
        "--baud",
        "115200",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    delivered = set()
    n_disc = 0
    t_reconnect = []
    note = ""
    try:
        cut_at = sorted(int(x) for x in rng.choice(range(5, len(blocks) - 5), 2, replace=False))
        if not _wait_open(proc.pid, dev, 20.0):
            raise RuntimeError("capture never opened the port")
        for k, blk in enumerate(blocks):
            if k % 7 == 3:
                _write(master, b"# status line\n" + bytes(rng.integers(0, 256, 30, dtype=np.uint8)))
            if k in cut_at:
                _write(master, blk[:200])  # the connection dies mid-block
                _wait_blocks(out, len(delivered), 5.0)
                os.close(master)
                os.close(slave)
                time.sleep(0.3)
                master, slave = pty.openpty()  # the board comes back (maybe elsewhere)
                _raw(slave)
                os.set_blocking(master, False)
                dev = os.ttyname(slave)
                os.remove(link)
                os.symlink(dev, link)
                n_disc += 1
                t0 = time.monotonic()
                if not _wait_open(proc.pid, dev, 10.0):  # data sent before the port is open is
                    note = "capture did not reopen the port"  # flushed by the OS, as on a real port
                    break
                got0 = _nblocks(out)
                _write(master, blk)
                delivered.add(k)
                _wait_blocks(out, got0 + 1, 8.0)
                t_reconnect.append(time.monotonic() - t0)
                continue
            if not _write(master, blk):
                note = f"capture stopped reading at block {k}"
                break
            delivered.add(k)
        _wait_blocks(out, len(delivered), 8.0)
    except RuntimeError as exc:
        note = str(exc)
    finally:
        try:
            so, se = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            so, se = proc.communicate()
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if os.path.lexists(link):
            os.remove(link)
    with open(out + ".stderr.txt", "wb") as fh:
        fh.write(se)
    if not os.path.exists(out):
        return (
            0,
            0,
            0,
            0,
            n_disc,
            t_reconnect,
            f"no output; {note}; capture said {se.decode(errors='replace')[-300:]}",
        )
    exp, rec, foreign, _ = _check_output(out, blocks, delivered)
    summary = (so.decode(errors="replace").strip().splitlines() or [""])[-1][:200]
    return (
        exp,
        rec,
        foreign,
        se.decode(errors="replace").count("reconnecting"),
        n_disc,
        t_reconnect,
        (note + "; " if note else "") + summary,
    )


def _nblocks(path):
    try:
        return os.path.getsize(path) // 512
    except OSError:
        return 0


def _wait_blocks(path, n, timeout):
    t0 = time.monotonic()
    while _nblocks(path) < n and time.monotonic() - t0 < timeout:
        time.sleep(0.02)


def pty_tries(ctx, tries: int) -> Row:
    rng = np.random.default_rng(ctx.seed + 202)
    wd = ctx.workdir("capture-pty")
    exp_t = rec_t = foreign_t = 0
    disc_t = seen_t = 0
    tr = []
    notes = []
    for t in range(tries):
        exp, rec, foreign, seen, n_disc, t_rec, note = pty_try(ctx, t, rng, wd)
        exp_t += exp
        rec_t += rec
        foreign_t += foreign
        disc_t += n_disc
        seen_t += seen
        tr += t_rec
        if note and len(notes) < 2:
            notes.append(note)
    ok = exp_t > 0 and rec_t == exp_t and foreign_t == 0 and seen_t == disc_t
    return Row(
        campaign=NAME,
        fault="pty: real `strapdown capture`, 2 disconnects + replug per run, garbage",
        tries=tries,
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=exp_t - rec_t,
        recoveries=f"{seen_t}/{disc_t} reconnects",
        recover_ms_max=(max(tr) * 1000 if tr else None),
        claim="no complete block lost; port reopened",
        status=PASS if ok else FAIL,
        note=f"{foreign_t} foreign/bad blocks in output; capture summary: " + " | ".join(notes),
    )


def run(ctx) -> List[Row]:
    rows = [stream_tries(ctx, ctx.pick(60, 1000, 5000)), cut_start_tries(ctx, ctx.pick(40, 400, 2000))]
    try:
        rows.append(pty_tries(ctx, ctx.pick(1, 4, 10)))
    except Skip as exc:
        rows.append(Row(campaign=NAME, fault="pty: real `strapdown capture`", status="SKIP", note=str(exc)))
    return rows
