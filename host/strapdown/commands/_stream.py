"""Splitting the firmware's serial stream into 512-byte log blocks and text lines.

The firmware sends the same blocks as on SD; text lines (command replies, messages, each
ending in '\\n') only appear between blocks (docs/architecture.md §4). The parser finds
blocks by their magic ("SDLH" header, "SDLD" data) AND a valid CRC-32 of the first 508
bytes (sd_log.h), so garbage, torn blocks and text that happens to contain a magic are
skipped and it resynchronises on the next real block.
"""
from __future__ import annotations

import os
import struct
import time
import zlib

from ..logformat import BLOCK_SIZE, CRC_OFFSET, MAGIC_DATA, MAGIC_HEADER  # the one layout

MAX_LINE = 1024


def block_ok(b: bytes) -> bool:
    return len(b) == BLOCK_SIZE and b[:4] in (MAGIC_HEADER, MAGIC_DATA) and \
        zlib.crc32(b[:CRC_OFFSET]) & 0xFFFFFFFF == struct.unpack_from("<I", b, CRC_OFFSET)[0]


def data_seq(b: bytes) -> int:
    """Sequence number of a data block (uint32 after the 4-byte magic, sd_log.h)."""
    return struct.unpack_from("<I", b, 4)[0]


class StreamParser:
    """feed(bytes) -> list of events: ('block', bytes), ('line', str), ('garbage', nbytes)."""

    def __init__(self):
        self.buf = bytearray()
        self.garbage_bytes = 0

    def _find_magic(self, start):
        """First complete block magic at or after start, -1 if none. One search for the
        common prefix "SDL": searching for each magic separately scanned the whole buffer
        for the header magic at every block, quadratic in a stream fed at once (a 71.6-min
        run's 55 MB took ~2 h; now ~1 s)."""
        buf = self.buf
        prefix = MAGIC_DATA[:3]
        tails = (MAGIC_DATA[3], MAGIC_HEADER[3])
        while True:
            p = buf.find(prefix, start)
            if p < 0 or p + 3 >= len(buf):
                return -1
            if buf[p + 3] in tails:
                return p
            start = p + 1

    def _text(self, chunk: bytes, events):
        """Bytes known to be outside blocks: complete lines become 'line' events (only
        printable ones; the rest is counted as garbage)."""
        for piece in chunk.split(b"\n"):
            if not piece:
                continue
            s = piece.rstrip(b"\r")
            if s and all(32 <= c < 127 or c == 9 for c in s):
                events.append(("line", s.decode("ascii")))
            else:
                self.garbage_bytes += len(piece)
                events.append(("garbage", len(piece)))

    def feed(self, data: bytes):
        events = []
        self.buf += data
        pos = 0
        while True:
            p = self._find_magic(pos)
            if p < 0:
                # keep a possible partial magic and a partial line; emit complete lines
                # (a magic holds no newline: a partial one can only follow the last newline)
                nl = self.buf.rfind(b"\n", pos)
                if nl >= 0:
                    self._text(bytes(self.buf[pos:nl + 1]), events)
                    pos = nl + 1
                if len(self.buf) - pos > MAX_LINE:
                    cut = len(self.buf) - 3
                    self.garbage_bytes += cut - pos
                    events.append(("garbage", cut - pos))
                    pos = cut
                break
            if p > pos:
                # text before the magic: whole lines; a partial line here is garbage
                self._text(bytes(self.buf[pos:p]), events)
                pos = p
            if len(self.buf) - p < BLOCK_SIZE:
                break                                   # wait for the rest of the block
            cand = bytes(self.buf[p:p + BLOCK_SIZE])
            if block_ok(cand):
                events.append(("block", cand))
                pos = p + BLOCK_SIZE
            else:
                self.garbage_bytes += 1
                pos = p + 1                             # false or torn magic: resync after it
        del self.buf[:pos]
        return events


class PortReader:
    """Reads bytes from a serial port (pyserial), a pseudo-terminal or a plain file.
    A regular file is read to its end (then `eof` is True). For ports, a disconnect
    raises ConnectionError from read(); reopen() tries to open the same path again."""

    def __init__(self, port: str, baud: int = 500000, timeout: float = 0.1):
        self.port = port
        self.baud = baud
        self.timeout = timeout
        self.fh = None
        self.ser = None
        self.eof = False
        self.is_file = os.path.isfile(port)
        self.open()

    def open(self):
        if self.is_file:
            self.fh = open(self.port, "rb")
            return
        import serial
        try:
            self.ser = serial.serial_for_url(self.port, baudrate=self.baud, timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise ConnectionError(str(exc)) from exc

    def read(self, n=4096) -> bytes:
        if self.is_file:
            d = self.fh.read(n)
            if not d:
                self.eof = True
            return d
        import serial
        try:
            waiting = self.ser.in_waiting
            return self.ser.read(max(1, min(waiting, n)) if waiting else 1) + \
                (self.ser.read(self.ser.in_waiting) if self.ser.in_waiting else b"")
        except (serial.SerialException, OSError) as exc:
            raise ConnectionError(str(exc)) from exc

    def write(self, data: bytes):
        if self.is_file:
            return
        import serial
        try:
            self.ser.write(data)
            self.ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise ConnectionError(str(exc)) from exc

    def close(self):
        for h in (self.fh, self.ser):
            try:
                if h is not None:
                    h.close()
            except Exception:  # noqa: BLE001 - closing a dead port may fail, that is fine
                pass
        self.fh = self.ser = None

    def reopen(self, deadline: float, interval: float = 0.2) -> bool:
        self.close()
        while time.monotonic() < deadline:
            try:
                self.open()
                return True
            except ConnectionError:
                time.sleep(interval)
        return False
