"""The one block scanner: finds 512-byte log blocks in any byte stream (SD file, card image,
serial capture, the rig's serial output) and accounts for every byte between them.

A block is found by its magic ("SDLH" header, "SDLD" data) AND a valid CRC-32
(docs/log-format.md §1-2); field checks are the reader's. The scanner is incremental:
`feed(bytes)` as the data arrives (a serial port, a file read in chunks), `finish()` at
the end; memory is O(chunk) whatever the input size, time linear. Holes of a sparse file
and erased regions are counted without a per-slot Python step (`feed_zeros`).

Events (a list per call, in stream order; offsets are absolute stream offsets):
  ("block", offset, bytes)              a CRC-valid block
  ("blocks", offset, bytes)             a run of consecutive CRC-valid data blocks (n x 512 bytes)
  ("text", offset, bytes)               bytes between blocks that are no block (lines, noise)
  ("bad", offset, nbytes, reason, head) a block-sized region that is not a valid block
                                        (head: its bytes when at offset 0, else b"")
  ("erased", offset, nbytes)            0x00 / 0xFF run between blocks (aligned slots)
  ("torn", offset, nbytes)              the stream ends inside a block
Erased runs are reported as soon as something follows them; a run still pending at
`finish()` is the stream's erased tail: ("erased_tail", offset, nbytes).
"""

from __future__ import annotations

import os
import zlib

import numpy as np

from .format import BLOCK_SIZE, MAGIC_DATA, MAGIC_HEADER

# CRC-32 of a whole block (data + its little-endian CRC) is this constant when the CRC is right.
CRC_RESIDUE = 0x2144DF1C
_PREFIX = MAGIC_DATA[:3]
_MAGIC_DATA_U32 = int.from_bytes(MAGIC_DATA, "little")
_TAILS = (MAGIC_DATA[3], MAGIC_HEADER[3])

REASON_CRC = "crc mismatch"
REASON_MAGIC = "no block magic (garbage)"
REASON_TORN = "torn block (bytes lost, next block follows)"


def block_ok(b) -> bool:
    """Magic and CRC of one 512-byte block."""
    return (
        len(b) == BLOCK_SIZE and bytes(b[:3]) == _PREFIX and b[3] in _TAILS and zlib.crc32(b) == CRC_RESIDUE
    )


def _erased_slot_mask(view: memoryview, nslots: int) -> np.ndarray:
    a = np.frombuffer(view, np.uint8, count=nslots * BLOCK_SIZE).reshape(nslots, BLOCK_SIZE)
    return (a.max(axis=1) == 0) | (a.min(axis=1) == 0xFF)


def _all_erased(b) -> bool:
    if not len(b):
        return True
    a = np.frombuffer(b, np.uint8)
    return not a.any() or bool((a == 0xFF).all())


class BlockScanner:
    """Incremental block scanner; see the module text for the events."""

    def __init__(self):
        self.buf = bytearray()
        self.base = 0  # stream offset of buf[0]
        self.pos = 0  # buf index: everything before it is accounted for
        self.search = 0  # buf index: no block magic starts in [pos, search) unchecked
        self.pending_bad = []  # buf indices of magics whose CRC failed, inside [pos, search)
        self.erased_start = None  # stream offset of a pending erased run
        self.erased_bytes = 0
        self.total = 0

    # ---- input -------------------------------------------------------------------------
    FEED_PIECE = 1 << 20  # scanned per step: bounds the candidate list of crafted input

    def feed(self, data) -> list:
        ev = []
        mv = memoryview(data)
        for i in range(0, len(mv), self.FEED_PIECE):
            piece = mv[i : i + self.FEED_PIECE]
            self.buf += piece
            self.total += len(piece)
            self._scan(ev, final=False)
            self._compact()
        mv.release()
        return ev

    def feed_zeros(self, n: int) -> list:
        """n zero bytes (a hole of a sparse file) without materialising them."""
        ev = []
        first = min(n, 2 * BLOCK_SIZE)
        ev += self.feed(bytes(first))
        n -= first
        if n <= 0:
            return ev
        # After 1 KiB of zeros no pending candidate can still complete with a valid CRC
        # beyond them unless it started inside them (zeros hold no magic): the rest is an
        # erased run whatever the alignment.
        self._scan(ev, final=True)
        self._compact()
        start = self.base + self.pos
        if self.erased_start is None:
            self.erased_start = start
        self.erased_bytes += n
        self.base += n
        self.total += n
        return ev

    def finish(self) -> list:
        ev = []
        self._scan(ev, final=True)
        if self.erased_bytes:
            ev.append(("erased_tail", self.erased_start, self.erased_bytes))
            self.erased_start, self.erased_bytes = None, 0
        self._compact()
        return ev

    # ---- machinery ---------------------------------------------------------------------
    def _compact(self):
        if self.pos > (1 << 18) or (self.pos and self.pos == len(self.buf)):
            del self.buf[: self.pos]
            self.base += self.pos
            self.search -= self.pos
            self.pending_bad = [p - self.pos for p in self.pending_bad]
            self.pos = 0

    def _next_magic(self, start: int) -> int:
        buf = self.buf
        while True:
            p = buf.find(_PREFIX, start)
            if p < 0 or p + 3 >= len(buf):
                return -1 if p < 0 else p
            if buf[p + 3] in _TAILS:
                return p
            start = p + 1

    def _scan(self, ev, final):
        buf = self.buf
        mv = memoryview(buf)
        try:
            while True:
                if (
                    self.search == self.pos
                    and (self.base + self.pos) % BLOCK_SIZE == 0
                    and not self.erased_bytes
                ):
                    k = self._aligned_run(mv)
                    if k:
                        p = self.pos
                        ev.append(("blocks", self.base + p, bytes(mv[p : p + k * BLOCK_SIZE])))
                        self.pos = self.search = p + k * BLOCK_SIZE
                        self.pending_bad = []
                        continue
                p = self._next_magic(self.search)
                if p >= 0 and p + BLOCK_SIZE <= len(buf):
                    if zlib.crc32(mv[p : p + BLOCK_SIZE]) == CRC_RESIDUE:
                        self._gap(ev, p, complete=True, mv=mv)
                        self._flush_erased(ev)
                        ev.append(("block", self.base + p, bytes(mv[p : p + BLOCK_SIZE])))
                        self.pos = self.search = p + BLOCK_SIZE
                        self.pending_bad = []
                    else:
                        self.pending_bad.append(p)
                        self.search = p + 1
                    continue
                # No complete candidate: no valid block starts before `safe`.
                if final:
                    if p >= 0:
                        self.pending_bad.append(p)  # a magic without its 512 bytes: torn
                    self.search = len(buf)
                    self._gap(ev, len(buf), complete=True, mv=mv, at_end=True)
                else:
                    if p >= 0:
                        safe = p
                    else:  # hold back only a possible start of a magic at the very end
                        hold = next((m for m in (3, 2, 1) if buf.endswith(_PREFIX[:m])), 0)
                        safe = max(self.search, len(buf) - hold)
                    self.search = max(self.search, safe)
                    self._gap(ev, safe, complete=False, mv=mv)
                return
        finally:
            mv.release()

    def _aligned_run(self, mv) -> int:
        """Number of consecutive CRC-valid DATA blocks at pos (aligned): the common case of
        an SD file, taken without a search (the one-block path handles everything else)."""
        n = (len(self.buf) - self.pos) // BLOCK_SIZE
        if n < 2:
            return 0
        a = np.frombuffer(mv[self.pos : self.pos + n * BLOCK_SIZE], np.uint8).reshape(n, BLOCK_SIZE)
        magic = a[:, :4].copy().view("<u4").reshape(-1) == _MAGIC_DATA_U32
        k = int(np.argmin(magic)) if not magic.all() else n
        if k == 0:
            return 0
        p = self.pos
        ok = (
            np.fromiter(
                map(zlib.crc32, (mv[p + i * BLOCK_SIZE : p + (i + 1) * BLOCK_SIZE] for i in range(k))),
                np.uint32,
                count=k,
            )
            == CRC_RESIDUE
        )
        return int(np.argmin(ok)) if not ok.all() else k

    def _flush_erased(self, ev):
        if self.erased_bytes:
            ev.append(("erased", self.erased_start, self.erased_bytes))
            self.erased_start, self.erased_bytes = None, 0

    def _erased(self, ev, offset, n):
        if self.erased_start is None or self.erased_start + self.erased_bytes != offset:
            self._flush_erased(ev)  # a new run (the previous one is reported)
            self.erased_start, self.erased_bytes = offset, 0
        self.erased_bytes += n

    def _gap(self, ev, limit, complete, mv, at_end=False):
        """Account for buf[pos:limit): no valid block starts in it. `complete`: a block
        (or the end of the stream) follows at limit; otherwise only the part that cannot
        change with more data is accounted for."""
        q = self.pos
        bad = [b for b in self.pending_bad if b < limit]
        bi = 0
        while q < limit:
            while bi < len(bad) and bad[bi] < q:
                bi += 1
            off = self.base + q
            if off % BLOCK_SIZE == 0 and q + BLOCK_SIZE <= limit:
                # aligned slots (an SD file): judged slot by slot, erased runs vectorised
                n = min((limit - q) // BLOCK_SIZE, 1 << 14)
                m = _erased_slot_mask(mv[q : q + n * BLOCK_SIZE], n)
                live = np.flatnonzero(~m)
                text = _printable_slots(mv[q : q + n * BLOCK_SIZE], n) if len(live) else m
                # slots that are neither erased, text nor a magic: garbage, taken in runs
                junk = ~m & ~text
                if bi < len(bad):
                    bs = np.asarray(bad[bi:], np.int64) - q
                    bs = bs[(bs >= 0) & (bs < n * BLOCK_SIZE) & (bs % BLOCK_SIZE == 0)] // BLOCK_SIZE
                    junk[bs] = False
                junk_idx = np.flatnonzero(~junk)
                k = 0
                while k < n:
                    qq = q + k * BLOCK_SIZE
                    while bi < len(bad) and bad[bi] < qq:
                        bi += 1
                    offk = self.base + qq
                    if bi < len(bad) and bad[bi] == qq:
                        self._flush_erased(ev)
                        ev.append(
                            (
                                "bad",
                                offk,
                                BLOCK_SIZE,
                                REASON_CRC,
                                bytes(mv[qq : qq + BLOCK_SIZE]) if offk == 0 else b"",
                            )
                        )
                        k += 1
                        continue
                    if m[k]:
                        j = int(np.searchsorted(live, k))
                        r = int(live[j]) if j < len(live) else n
                        nxt_bad = bad[bi] if bi < len(bad) else None
                        if nxt_bad is not None and nxt_bad < q + r * BLOCK_SIZE:
                            r = max(k + 1, (nxt_bad - q) // BLOCK_SIZE)
                        self._erased(ev, offk, (r - k) * BLOCK_SIZE)
                        k = r
                        continue
                    self._flush_erased(ev)
                    if text[k]:
                        ev.append(("text", offk, bytes(mv[qq : qq + BLOCK_SIZE])))
                        k += 1
                        continue
                    j = int(np.searchsorted(junk_idx, k))
                    r = int(junk_idx[j]) if j < len(junk_idx) else n
                    nxt_bad = bad[bi] if bi < len(bad) else None
                    if nxt_bad is not None and nxt_bad < q + r * BLOCK_SIZE:
                        r = max(k + 1, min(r, -(-(nxt_bad - q) // BLOCK_SIZE)))
                    ev.append(("bad", offk, (r - k) * BLOCK_SIZE, REASON_MAGIC, b""))
                    k = r
                q += n * BLOCK_SIZE
                continue
            # unaligned bytes (serial capture) or a partial slot before the limit
            nxt = bad[bi] if bi < len(bad) else limit
            if nxt == q:
                if q + BLOCK_SIZE <= limit:
                    self._flush_erased(ev)
                    ev.append(
                        (
                            "bad",
                            off,
                            BLOCK_SIZE,
                            REASON_CRC,
                            bytes(mv[q : q + BLOCK_SIZE]) if off == 0 else b"",
                        )
                    )
                    q += BLOCK_SIZE
                    continue
                if not complete:
                    break
                self._flush_erased(ev)
                if at_end:
                    ev.append(("torn", off, limit - q))
                else:
                    ev.append(("bad", off, limit - q, REASON_TORN, b""))
                q = limit
                continue
            # text up to the next bad magic, the next slot boundary or the limit
            stop = min(nxt, limit)
            slot_end = (off // BLOCK_SIZE + 1) * BLOCK_SIZE - self.base
            if off % BLOCK_SIZE == 0:
                slot_end = q + BLOCK_SIZE
            if stop - q >= BLOCK_SIZE and slot_end < stop:
                stop = slot_end  # realign: the next slot may be judged whole
            if (
                not complete
                and stop == limit
                and bi >= len(bad)
                and off % BLOCK_SIZE == 0
                and limit - q < BLOCK_SIZE
            ):
                # a partial aligned slot: wait for the rest (an SD slot is judged whole),
                # except complete text lines (a reply on a serial link must not wait)
                nl = bytes(mv[q:limit]).rfind(b"\n")
                if nl < 0 or not _printable(mv[q : q + nl + 1]):
                    break
                stop = q + nl + 1
            chunk = mv[q:stop]
            if at_end and stop == limit and _all_erased(chunk):
                self._erased(ev, off, stop - q)
            elif at_end and stop == limit and off % BLOCK_SIZE == 0 and _torn_prefix(chunk):
                self._flush_erased(ev)
                ev.append(("torn", off, stop - q))
            elif _all_erased(chunk) and len(chunk) >= 64:
                self._erased(ev, off, stop - q)
            else:
                self._flush_erased(ev)
                ev.append(("text", off, bytes(chunk)))
            q = stop
        self.pos = q
        if q > self.search:
            self.search = q
        if self.pending_bad and self.pending_bad[0] < q:
            self.pending_bad = [b for b in self.pending_bad if b >= q]


def _printable(s) -> bool:
    """A slot of text (command replies / messages in a capture): printable ASCII lines."""
    a = np.frombuffer(s, np.uint8)
    return bool(np.any(a == 10)) and bool(np.all(((a >= 32) & (a < 127)) | (a == 10) | (a == 13) | (a == 9)))


def _printable_slots(view: memoryview, nslots: int) -> np.ndarray:
    """Per slot: printable ASCII lines (see _printable), vectorised."""
    a = np.frombuffer(view, np.uint8, count=nslots * BLOCK_SIZE).reshape(nslots, BLOCK_SIZE)
    lo_ok = a.min(axis=1) >= 9
    if not lo_ok.any():
        return lo_ok
    out = np.zeros(nslots, bool)
    for i in np.flatnonzero(lo_ok & (a.max(axis=1) < 127)).tolist():
        out[i] = _printable(view[i * BLOCK_SIZE : (i + 1) * BLOCK_SIZE])
    return out


def _torn_prefix(chunk) -> bool:
    """A partial slot at the end of an aligned stream: the start of a block cut short
    (any non-erased bytes; an SD file is written in whole blocks)."""
    return len(chunk) > 0 and not _all_erased(chunk)


def scan_bytes(data) -> list:
    """All events of a complete byte string."""
    s = BlockScanner()
    ev = s.feed(data)
    ev += s.finish()
    return ev


def iter_blocks(data):
    """(offset, block) of every valid block of a complete byte string (the rig runner's
    log extraction, the power-cut campaign)."""
    for e in scan_bytes(data):
        if e[0] == "block":
            yield e[1], e[2]
        elif e[0] == "blocks":
            for i in range(0, len(e[2]), BLOCK_SIZE):
                yield e[1] + i, e[2][i : i + BLOCK_SIZE]


CHUNK_BYTES = 8 << 20


def scan_file(fh, chunk: int = CHUNK_BYTES, seekable: bool = True, scanner: BlockScanner = None):
    """Events of a file object read in chunks; holes of a sparse file (SEEK_DATA /
    SEEK_HOLE) are fed as zeros without reading them. Yields event lists; the stream's
    length is `scanner.total` at the end."""
    s = scanner if scanner is not None else BlockScanner()
    fd = fh.fileno() if seekable else None
    size = os.fstat(fd).st_size if fd is not None else None
    pos = 0
    use_holes = fd is not None and hasattr(os, "SEEK_DATA")
    while True:
        if use_holes and size is not None:
            if pos >= size:
                break
            try:
                data_at = os.lseek(fd, pos, os.SEEK_DATA)
            except OSError:  # ENXIO: only a hole up to the end
                data_at = size
            if data_at > pos:
                yield s.feed_zeros(data_at - pos)
                pos = data_at
                if pos >= size:
                    break
            try:
                hole_at = os.lseek(fd, pos, os.SEEK_HOLE)
            except OSError:
                hole_at = size
            os.lseek(fd, pos, os.SEEK_SET)
            want = min(chunk, max(hole_at - pos, 1))
            data = fh.read(want)
        else:
            data = fh.read(chunk)
        if not data:
            break
        pos += len(data)
        yield s.feed(data)
    yield s.finish()


MAX_LINE = 1024


class StreamSplitter:
    """A serial stream (the firmware's blocks with text lines between them) split into
    events as it arrives: feed(bytes) -> [("block", bytes) | ("line", str) | ("garbage", n)].
    The host capture, the device link and the rig runner all use it (one scanner)."""

    def __init__(self):
        self.scanner = BlockScanner()
        self.pending = bytearray()  # text not yet ended by a newline
        self.garbage_bytes = 0

    def feed(self, data) -> list:
        return self._events(self.scanner.feed(data))

    @property
    def buf(self) -> bytes:
        """Bytes received but not yet part of an event (a partial block or line)."""
        sc = self.scanner
        return bytes(self.pending) + bytes(sc.buf[sc.pos :])

    def finish(self) -> list:
        out = self._events(self.scanner.finish())
        self._flush(out)
        return out

    def _garbage(self, out, n):
        if n:
            self.garbage_bytes += n
            out.append(("garbage", n))

    def _flush(self, out):
        if self.pending:
            self._piece(out, bytes(self.pending))
            self.pending = bytearray()

    def _piece(self, out, piece):
        s = piece.rstrip(b"\r")
        if s and all(32 <= c < 127 or c == 9 for c in s):
            out.append(("line", s.decode("ascii")))
        elif piece:
            self._garbage(out, len(piece))

    def _events(self, events) -> list:
        out = []
        for e in events:
            kind = e[0]
            if kind == "text":
                self.pending += e[2]
                *lines, rest = bytes(self.pending).split(b"\n")
                for ln in lines:
                    if ln:
                        self._piece(out, ln)
                self.pending = bytearray(rest)
                if len(self.pending) > MAX_LINE:
                    self._garbage(out, len(self.pending))
                    self.pending = bytearray()
            elif kind == "block":
                self._flush(out)
                out.append(("block", e[2]))
            elif kind == "blocks":
                self._flush(out)
                b = e[2]
                out.extend(("block", b[i : i + BLOCK_SIZE]) for i in range(0, len(b), BLOCK_SIZE))
            else:
                self._flush(out)
                self._garbage(out, e[2])
        return out


def stream_events(data) -> list:
    """All StreamSplitter events of a complete serial stream."""
    s = StreamSplitter()
    return s.feed(data) + s.finish()
