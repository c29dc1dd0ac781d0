"""strapdown device --port PORT COMMAND...: a session with the firmware's text command
interface (docs/commands.md). One line per command; the device answers with lines ending
in one 'ok ...' or 'err ...' line. Log blocks interleaved in the stream (while logging to
serial) are recognised by magic + CRC and skipped.

Opening the port resets an Arduino UNO (DTR auto-reset; the bootloader runs ~1.4 s before
the firmware). So the session first waits for the firmware's boot banner ('# strapdown
...'), then, when the commands need an idle board, sends 'stop' (an autostarted run, or
the autostart still pending, would answer 'err busy'), then runs every command given, in
order, in this one session: a 'set' is lost at the next reset unless 'save' follows it in
the same call.

  strapdown device --port /dev/ttyACM0 set gyro_range_dps 2000 set declination_deg -19.5 save

Commands (any number, in order):
  status | version | help       device state, versions, command list
  get [NAME]                    one parameter, or all
  set NAME VALUE                set a parameter (RAM copy; VALUE may be a comma-separated vector)
  save                          write the parameters to EEPROM (kept over resets and power cycles)
  defaults | preset paper|recommended
  calibrate static|mag|stop     run / end an onboard calibration
  start | stop                  start / stop logging
  wait [SECONDS]                host side: keep the session (and the board) running, until
                                Enter / Ctrl-C or SECONDS; `start wait stop` is a clean run
                                over USB (a later call would reset the board first)
  raw LINE...                   the rest of the words, sent verbatim as one line

A calibration answers when it is done: `calibrate static` after 60 s at rest, `calibrate
mag` when Ctrl-C is pressed (the session sends `calibrate stop`) or after 180 s.

--no-reset: for a board whose auto-reset is disabled (or a port that does not reset it):
no banner is awaited.
"""
from __future__ import annotations

import re
import sys
import time

from ..errors import UserError
from ._stream import PortReader, StreamParser

NAME = "device"
HELP = "talk to the board's command interface: status, get, set ... save, calibrate, start, stop"
DESCRIPTION = __doc__

# Optiboot after an external reset: 375 ms of LED flashes + its 1 s watchdog (rig/port.c),
# then the firmware's setup before the banner; 2.5x that, for slow USB enumeration.
BOOT_TIMEOUT_S = 5.0
# the banner is followed by the sensor and card lines of setup(); the first command goes
# out once the line has been quiet this long
BOOT_QUIET_S = 0.3
BOOT_SETTLE_MAX_S = 2.0                  # ... but not longer than this after the banner
BANNER_PREFIX = "# strapdown "
# commands the firmware refuses while logging ('err busy: stop logging first')
NEEDS_IDLE = ("set", "save", "defaults", "preset", "calibrate")
# (word, number of arguments); get takes 0 or 1, raw the rest of the line
ARITY = {"status": 0, "version": 0, "help": 0, "save": 0, "defaults": 0, "start": 0, "stop": 0,
         "set": 2, "preset": 1, "calibrate": 1}
# onboard calibrations take their time: static 60 s at rest (paper §3.1), mag until
# `calibrate stop` or 180 s (firmware/src/console.cpp SD_MAG_CAL_MAX_S); with margin
CALIBRATE_TIMEOUT_S = 200.0


class DeviceError(UserError):
    pass


class Device:
    """One session on the board's port. With reset=True (an UNO with auto-reset) the
    constructor waits for the boot banner; `banner` holds the lines seen."""

    def __init__(self, port, baud=500000, timeout_s=3.0, reset=True, boot_timeout_s=BOOT_TIMEOUT_S,
                 echo=None):
        self.port = port
        self.baud = baud
        self.timeout_s = timeout_s
        self.echo = echo                         # callable(line) for '# ' lines seen, or None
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
        self.keep_blocks = False                 # capture: keep the log blocks that arrive during commands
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
                    f"board's; a board whose auto-reset is disabled does not restart on open: use --no-reset")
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
            # the board is logging (an autostart fired during the session): stop it, retry once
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


def add_arguments(p):
    p.add_argument("--port", required=True, help="serial port of the board (or a pty)")
    p.add_argument("--baud", type=int, default=500000, help="baud rate (default 500000, docs/commands.md)")
    p.add_argument("--timeout", type=float, default=3.0, help="reply timeout in seconds (default 3)")
    p.add_argument("--no-reset", action="store_true",
                   help="the board does not reset when the port opens (auto-reset disabled): "
                        "do not wait for its boot banner")
    p.add_argument("--boot-timeout", type=float, default=BOOT_TIMEOUT_S,
                   help=f"seconds to wait for the boot banner after opening (default {BOOT_TIMEOUT_S:g})")
    p.add_argument("--keep-running", action="store_true",
                   help="do not send 'stop' first even when the commands need an idle board")
    p.add_argument("commands", nargs="+", metavar="COMMAND",
                   help="status | version | help | get [NAME] | set NAME VALUE | save | defaults | "
                        "preset NAME | calibrate static|mag|stop | start | stop | wait [SECONDS] | raw LINE...")


def parse_commands(words):
    """The command words of one session -> list of command lines."""
    out, i = [], 0
    while i < len(words):
        w = words[i].lower()
        if w == "raw":
            if i + 1 >= len(words):
                raise UserError("usage: device raw LINE")
            out.append(" ".join(words[i + 1:]))
            break
        if w == "wait":
            if i + 1 < len(words) and re.fullmatch(r"\d+(\.\d*)?", words[i + 1]):
                out.append(f"wait {words[i + 1]}")
                i += 2
            else:
                out.append("wait")
                i += 1
            continue
        if w == "get":
            if i + 1 < len(words) and words[i + 1].lower() not in ARITY and \
                    words[i + 1].lower() not in ("get", "raw", "wait"):
                out.append(f"get {words[i + 1]}")
                i += 2
            else:
                out.append("get")
                i += 1
            continue
        if w not in ARITY:
            raise UserError(f"unknown command '{words[i]}' (status, version, help, get, set, save, defaults, "
                            "preset, calibrate, start, stop, wait, raw)")
        n = ARITY[w]
        args = words[i + 1:i + 1 + n]
        if len(args) != n or any(a.lower() in ARITY or a.lower() in ("get", "raw", "wait") for a in args):
            usage = {"set": "set NAME VALUE", "preset": "preset paper|recommended",
                     "calibrate": "calibrate static|mag|stop"}.get(w, w)
            raise UserError(f"usage: device {usage}")
        if w == "calibrate" and args[0].lower() not in ("static", "mag", "stop"):
            raise UserError("usage: device calibrate static|mag|stop")
        out.append(" ".join([w] + args))
        i += 1 + n
    if not out:
        raise UserError("no command given")
    return out


def needs_idle(lines):
    return any(ln.split()[0].lower() in NEEDS_IDLE and ln.lower() != "calibrate stop" for ln in lines)


def wait(dev, seconds=None):
    """Keeps the session open (the board is not reset) until Enter / Ctrl-C, or `seconds`;
    '# ' lines from the board are shown, log blocks skipped."""
    end = time.monotonic() + seconds if seconds is not None else None
    print("strapdown device: waiting" + (f" {seconds:g} s" if seconds is not None else
                                        " (Enter or Ctrl-C to go on)"), file=sys.stderr, flush=True)
    stdin_ok = seconds is None and sys.stdin is not None and sys.stdin.isatty()
    try:
        while end is None or time.monotonic() < end:
            for ln in dev._read_lines(time.monotonic() + 0.2):
                dev._note(ln)
            if stdin_ok:
                import select
                try:
                    r, _, _ = select.select([sys.stdin], [], [], 0)
                except (OSError, ValueError):       # Windows consoles: Ctrl-C only
                    r, stdin_ok = [], False
                if r:
                    sys.stdin.readline()
                    return
    except KeyboardInterrupt:
        return


def calibrate(dev, line, timeout_s):
    """A calibration command; Ctrl-C ends it with 'calibrate stop' (the results are kept)."""
    if line.lower() == "calibrate mag":
        print("strapdown device: rotate the board 360 deg about each axis, then Ctrl-C "
              "(ends by itself after 180 s)", file=sys.stderr, flush=True)
    try:
        return dev.command(line, timeout_s)
    except KeyboardInterrupt:
        print("strapdown device: sending 'calibrate stop'", file=sys.stderr, flush=True)
        return dev.command("calibrate stop")


def open_session(port, baud=500000, timeout_s=3.0, reset=True, boot_timeout_s=BOOT_TIMEOUT_S,
                 idle=True, echo=None):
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


def run(args) -> int:
    lines = parse_commands(args.commands)
    idle = needs_idle(lines) and not args.keep_running
    dev = open_session(args.port, args.baud, args.timeout, reset=not args.no_reset,
                       boot_timeout_s=args.boot_timeout, idle=idle,
                       echo=lambda ln: print(ln, file=sys.stderr))
    try:
        for line in lines:
            word = line.split()[0].lower()
            if word == "wait":
                wait(dev, float(line.split()[1]) if len(line.split()) > 1 else None)
                continue
            def send():
                if word == "calibrate" and line.lower() != "calibrate stop":
                    return calibrate(dev, line, max(args.timeout, CALIBRATE_TIMEOUT_S))
                return dev.command(line, args.timeout)
            ok, reply = send()
            if not ok and reply[-1].startswith("err busy") and not args.keep_running:
                print(f"strapdown device: the board is logging; sending 'stop' before '{line}'", file=sys.stderr)
                dev.stop_run()
                ok, reply = send()
            for ln in reply:
                print(ln)
            if not ok:
                print(f"strapdown device: error: '{line}': {reply[-1]}", file=sys.stderr)
                return 1
    finally:
        dev.close()
    return 0
