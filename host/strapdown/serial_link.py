"""The serial link to the board: reading a port (PortReader), splitting its stream into
log blocks and text lines (StreamParser, the one block scanner of strapdown.log: magic +
CRC-32, text between blocks), the firmware's text command interface (Device, open_session;
docs/commands.md), writing the log blocks of a stream to files (Capture) and sending a
calibration to the board. Used by the capture, device, calibrate and demo commands and by
the developer tools; printing and argument parsing stay in strapdown.commands.

Opening the port resets an Arduino UNO (DTR auto-reset; the bootloader runs ~1.4 s before
the firmware), so a Device first waits for the firmware's boot banner ('# strapdown ...').
"""

from __future__ import annotations

import os
import struct
import time

import serial

from .errors import UserError
from .log.format import MAGIC_DATA, MAGIC_HEADER  # noqa: F401  (the one layout)
from .log.scanner import StreamSplitter
from .log.scanner import block_ok as _block_ok

# Optiboot after an external reset: 375 ms of LED flashes + its 1 s watchdog (rig/port.c),
# then the firmware's setup before the banner; 2.5x that, for slow USB enumeration.
BOOT_TIMEOUT_S = 5.0
# the banner is followed by the sensor and card lines of setup(); the first command goes
# out once the line has been quiet this long
BOOT_QUIET_S = 0.3
BOOT_SETTLE_MAX_S = 2.0  # ... but not longer than this after the banner
BANNER_PREFIX = "# strapdown "
# onboard calibrations take their time: static 60 s at rest (paper §3.1), mag until
# `calibrate stop` or 180 s (firmware/src/console.cpp SD_MAG_CAL_MAX_S); with margin
CALIBRATE_TIMEOUT_S = 200.0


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
        try:
            waiting = self.ser.in_waiting
            return self.ser.read(max(1, min(waiting, n)) if waiting else 1) + (
                self.ser.read(self.ser.in_waiting) if self.ser.in_waiting else b""
            )
        except (serial.SerialException, OSError) as exc:
            raise ConnectionError(str(exc)) from exc

    def write(self, data: bytes):
        if self.is_file:
            return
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


class DeviceError(UserError):
    pass


class Device:
    """One connection on the board's port. With reset=True (an UNO with auto-reset) the
    constructor waits for the boot banner; `banner` holds the lines seen."""

    def __init__(
        self, port, baud=500000, timeout_s=3.0, reset=True, boot_timeout_s=BOOT_TIMEOUT_S, echo=None
    ):
        self.port = port
        self.baud = baud
        self.timeout_s = timeout_s
        self.echo = echo  # callable(line) for '# ' lines seen, or None
        self.banner = []
        self.stopped_run = False
        try:
            self.reader = PortReader(port, baud)
        except (ConnectionError, OSError) as exc:
            raise DeviceError(f"cannot open {port}: {exc}") from exc
        if self.reader.is_file:
            self.reader.close()
            raise DeviceError(f"{port} is a regular file, not a serial port")
        self.parser = StreamParser()
        self.keep_blocks = False  # capture: keep the log blocks that arrive during commands
        self.blocks = []
        if reset:
            try:
                self.wait_banner(boot_timeout_s)
            except DeviceError:
                self.close()
                raise

    # ---- reading
    def _read_lines(self, until):
        """Lines received before `until` (monotonic); [] on timeout."""
        while time.monotonic() < until:
            try:
                data = self.reader.read(4096)
            except ConnectionError as exc:
                raise DeviceError(f"{self.port}: disconnected: {exc}") from exc
            lines = []
            for kind, val in self.parser.feed(data):
                if kind == "line":
                    lines.append(val)
                elif kind == "block" and self.keep_blocks:
                    self.blocks.append(val)
            if lines:
                return lines
        return []

    def wait_banner(self, timeout_s):
        """Waits for '# strapdown <version> ...' (the firmware's first line after a reset)
        and the setup lines after it, until the line is quiet."""
        deadline = time.monotonic() + timeout_s
        while not self.banner:
            lines = self._read_lines(deadline)
            if not lines:
                raise DeviceError(
                    f"no boot banner ('{BANNER_PREFIX.strip()} ...') from {self.port} within {timeout_s:g} s "
                    f"of opening it. Check that the Strapdown firmware is flashed (pio run -e uno -t upload), "
                    f"that --baud matches its 'baud' setting (default 500000), and that the port is the "
                    f"board's; a board whose auto-reset is disabled does not restart on open: use --no-reset"
                )
            for i, ln in enumerate(lines):
                if ln.startswith(BANNER_PREFIX):
                    self.banner = lines[i:]
                    break
        quiet_until = time.monotonic() + BOOT_QUIET_S
        settle_end = time.monotonic() + BOOT_SETTLE_MAX_S
        while time.monotonic() < min(quiet_until, settle_end):
            more = self._read_lines(quiet_until)
            if more:
                self.banner += more
                quiet_until = time.monotonic() + BOOT_QUIET_S
        for ln in self.banner:
            self._note(ln)
        return self.banner

    def _note(self, line):
        if self.echo and line.startswith("#"):
            self.echo(line)

    # ---- commands
    def command(self, line: str, timeout_s=None):
        """Send one command line; returns (ok, reply_lines) where the last line is the
        'ok ...'/'err ...' status line."""
        if "\n" in line or "\r" in line:
            raise DeviceError("a command must be a single line")
        try:
            self.reader.write(line.encode("ascii") + b"\n")
        except UnicodeEncodeError as exc:
            raise DeviceError("commands are ASCII") from exc
        except ConnectionError as exc:
            raise DeviceError(f"{self.port}: write failed: {exc}") from exc
        t = timeout_s or self.timeout_s
        deadline = time.monotonic() + t
        lines = []
        while True:
            got = self._read_lines(deadline)
            if not got:
                break
            for val in got:
                lines.append(val)
                word = val.split(" ", 1)[0]
                if word in ("ok", "err"):
                    return word == "ok", lines
        raise DeviceError(f"no reply to '{line}' from {self.port} within {t:g} s")

    def check(self, line, timeout_s=None):
        ok, lines = self.command(line, timeout_s)
        if not ok and lines[-1].startswith("err busy"):
            # the board is logging (an autostart fired during the connection): stop it, retry once
            self.stop_run()
            ok, lines = self.command(line, timeout_s)
        if not ok:
            raise DeviceError(f"device refused '{line}': {lines[-1]}")
        return lines

    def stop_run(self):
        """'stop': ends a run (autostarted or not) with its END block; when the firmware
        is idle it is a no-op answered 'ok stop'."""
        ok, lines = self.command("stop")
        if not ok:
            raise DeviceError(f"device refused 'stop': {lines[-1]}")
        self.stopped_run = True
        return lines

    def set(self, name, value):
        if isinstance(value, (list, tuple)):
            value = ",".join(str(int(round(v))) if isinstance(v, float) else str(v) for v in value)
        return self.check(f"set {name} {value}")

    def close(self):
        self.reader.close()


def open_session(
    port, baud=500000, timeout_s=3.0, reset=True, boot_timeout_s=BOOT_TIMEOUT_S, idle=True, echo=None
):
    """A Device ready for commands: banner awaited (reset=True) and, with idle=True, any
    run or pending autostart stopped (messages through echo)."""
    dev = Device(port, baud, timeout_s, reset=reset, boot_timeout_s=boot_timeout_s, echo=echo)
    if idle:
        try:
            for ln in dev.stop_run():
                dev._note(ln)
        except DeviceError:
            dev.close()
            raise
    return dev


class Capture:
    def __init__(self, output):
        self.output = output
        self.fh = None
        self.header = None
        self.run = 0
        self.data_blocks = 0
        self.lost_blocks = 0
        self.duplicates = 0
        self.last_seq = None
        self.files = []
        self.blocks_before_header = 0
        self.missing_first_blocks = 0  # sum over files of the first data block's seq
        self.file_first_seq = {}  # file -> seq of its first data block
        self.file_header = {}  # file -> a header block was written to it

    def _open(self, path):
        if self.fh:
            self.fh.close()
        self.fh = open(path, "wb")
        self.files.append(path)
        self.file_header[path] = False

    def block(self, b):
        if b[:4] == MAGIC_HEADER:
            if self.header == b:
                return  # repeated header of the same run
            if self.header is not None or self.data_blocks:  # a new run (or the first header after
                self.run += 1  # headerless blocks): a new file
                stem, ext = os.path.splitext(self.output)
                self._open(f"{stem}.run{self.run}{ext}")
                self.last_seq = None
            elif self.fh is None:
                self._open(self.output)
            self.header = b
            self.file_header[self.files[-1]] = True
        else:
            if self.fh is None:
                self._open(self.output)
            if self.header is None:
                self.blocks_before_header += 1
            s = data_seq(b)
            if self.last_seq is not None:
                if s == self.last_seq:
                    self.duplicates += 1
                    return
                gap = (s - self.last_seq - 1) & 0xFFFFFFFF
                if gap < (1 << 31):
                    self.lost_blocks += gap
            elif self.files[-1] not in self.file_first_seq:
                # first data block of this file: a run's first data block has seq 0
                self.file_first_seq[self.files[-1]] = s
                self.missing_first_blocks += s
            self.last_seq = s
            self.data_blocks += 1
        self.fh.write(b)
        self.fh.flush()

    def warnings(self):
        """Human-readable problems of the written files (missing start, missing header)."""
        out = []
        for f in self.files:
            s0 = self.file_first_seq.get(f)
            if s0:
                out.append(
                    f"FIRST DATA BLOCK MISSING in {f}: it starts at seq {s0}, the run's first {s0} "
                    "data block(s) were not received"
                )
            if not self.file_header.get(f) and s0 is not None:
                out.append(
                    f"no header block in {f} (capture started mid-run); restart logging on the "
                    "device to get one"
                )
        return out

    def close(self):
        if self.fh:
            self.fh.flush()
            os.fsync(self.fh.fileno())
            self.fh.close()
            self.fh = None


# firmware/src/storage.h ST_SD_ABSENT: no card or its init failed (the run then goes to serial)
SD_ST_ABSENT = 1


def sd_status(dev):
    """The `sd_status` bits of `status` (SD image only; None on an image without SD)."""
    ok, reply = dev.command("status")
    for ln in reply if ok else []:
        w = ln.split()
        if "sd_status" in w and w.index("sd_status") + 1 < len(w):
            try:
                return int(w[w.index("sd_status") + 1])
            except ValueError:
                return None
    return None


def device_settings(values) -> list:
    """(name, value) pairs of the firmware's parameters (docs/commands.md §3) for a
    calibration: gyro_bias_x/y/z, accel_offset_x/y/z, mag_hard_iron_x/y/z (LSB),
    mag_si_xx..mag_si_zz (4 decimals) and soft_iron 1."""
    out = []
    for key, name in (
        ("gyro_bias_lsb", "gyro_bias"),
        ("accel_offset_lsb", "accel_offset"),
        ("mag_hard_iron_lsb", "mag_hard_iron"),
    ):
        if key in values:
            out += [(f"{name}_{ax}", str(int(round(v)))) for ax, v in zip("xyz", values[key])]
    if "mag_soft_iron_q14" in values:
        w = [v / 16384.0 for v in values["mag_soft_iron_q14"]]
        out += [
            (f"mag_si_{r}{c}", f"{w[3 * i + j]:.4f}")
            for i, r in enumerate("xyz")
            for j, c in enumerate("xyz")
        ]
        out.append(("soft_iron", "1"))
    return out


def send_calibration(values, port, baud=500000, reset=True):
    """Sets the calibration on the board and saves it to EEPROM ('save'), in one session."""
    dev = open_session(port, baud, reset=reset)
    sent = []
    try:
        for name, val in device_settings(values):
            dev.check(f"set {name} {val}")
            sent.append(name)
        dev.check("save")
    finally:
        dev.close()
    return sent
