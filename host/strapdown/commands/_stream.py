"""The serial link of the capture and device commands: reading a port (PortReader) and
splitting its stream into log blocks and text lines (StreamParser = the one block
scanner's strapdown.log.scanner.StreamSplitter: magic + CRC-32, text between blocks)."""
from __future__ import annotations

import os
import struct
import time

from ..log.format import MAGIC_DATA, MAGIC_HEADER  # noqa: F401  (the one layout)
from ..log.scanner import StreamSplitter
from ..log.scanner import block_ok as _block_ok

def block_ok(b: bytes) -> bool:
    return _block_ok(b)


def data_seq(b: bytes) -> int:
    """Sequence number of a data block (uint32 after the 4-byte magic, sd_log.h)."""
    return struct.unpack_from("<I", b, 4)[0]


#: feed(bytes) -> list of events: ('block', bytes), ('line', str), ('garbage', nbytes);
#: the one block scanner of strapdown.log
StreamParser = StreamSplitter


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
