"""strapdown device --port PORT COMMAND...: a connection with the firmware's text command
interface (docs/commands.md). One line per command; the device answers with lines ending
in one 'ok ...' or 'err ...' line. Log blocks interleaved in the stream (while logging to
serial) are recognised by magic + CRC and skipped.

Opening the port resets an Arduino UNO (DTR auto-reset; the bootloader runs ~1.4 s before
the firmware). So the connection first waits for the firmware's boot banner ('# strapdown
...'), then, when the commands need an idle board, sends 'stop' (an autostarted run, or
the autostart still pending, would answer 'err busy'), then runs every command given, in
order, in this one connection: a 'set' is lost at the next reset unless 'save' follows it in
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
  wait [SECONDS]                host side: keep the connection (and the board) running, until
                                Enter / Ctrl-C or SECONDS; `start wait stop` is a clean run
                                over USB (a later call would reset the board first)
  raw LINE...                   the rest of the words, sent verbatim as one line

A calibration answers when it is done: `calibrate static` after 60 s at rest, `calibrate
mag` when Ctrl-C is pressed (the connection sends `calibrate stop`) or after 180 s.

--no-reset: for a board whose auto-reset is disabled (or a port that does not reset it):
no banner is awaited.
"""

from __future__ import annotations

import re
import select
import sys
import time

from ..errors import UserError
from ..serial_link import (  # noqa: F401 (the device interface, also for scripts)
    BOOT_TIMEOUT_S,
    CALIBRATE_TIMEOUT_S,
    Device,
    DeviceError,
    open_session,
)

NAME = "device"
HELP = "talk to the board's command interface: status, get, set ... save, calibrate, start, stop"
DESCRIPTION = __doc__

# commands the firmware refuses while logging ('err busy: stop logging first')
NEEDS_IDLE = ("set", "save", "defaults", "preset", "calibrate")
# (word, number of arguments); get takes 0 or 1, raw the rest of the line
ARITY = {
    "status": 0,
    "version": 0,
    "help": 0,
    "save": 0,
    "defaults": 0,
    "start": 0,
    "stop": 0,
    "set": 2,
    "preset": 1,
    "calibrate": 1,
}


def add_arguments(p):
    p.add_argument("--port", required=True, help="serial port of the board (or a pty)")
    p.add_argument("--baud", type=int, default=500000, help="baud rate (default 500000, docs/commands.md)")
    p.add_argument("--timeout", type=float, default=3.0, help="reply timeout in seconds (default 3)")
    p.add_argument(
        "--no-reset",
        action="store_true",
        help="the board does not reset when the port opens (auto-reset disabled): "
        "do not wait for its boot banner",
    )
    p.add_argument(
        "--boot-timeout",
        type=float,
        default=BOOT_TIMEOUT_S,
        help=f"seconds to wait for the boot banner after opening (default {BOOT_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--keep-running",
        action="store_true",
        help="do not send 'stop' first even when the commands need an idle board",
    )
    p.add_argument(
        "commands",
        nargs="+",
        metavar="COMMAND",
        help="status | version | help | get [NAME] | set NAME VALUE | save | defaults | "
        "preset NAME | calibrate static|mag|stop | start | stop | wait [SECONDS] | raw LINE...",
    )


def parse_commands(words):
    """The command words of one connection -> list of command lines."""
    out, i = [], 0
    while i < len(words):
        w = words[i].lower()
        if w == "raw":
            if i + 1 >= len(words):
                raise UserError("usage: device raw LINE")
            out.append(" ".join(words[i + 1 :]))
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
            if (
                i + 1 < len(words)
                and words[i + 1].lower() not in ARITY
                and words[i + 1].lower() not in ("get", "raw", "wait")
            ):
                out.append(f"get {words[i + 1]}")
                i += 2
            else:
                out.append("get")
                i += 1
            continue
        if w not in ARITY:
            raise UserError(
                f"unknown command '{words[i]}' (status, version, help, get, set, save, defaults, "
                "preset, calibrate, start, stop, wait, raw)"
            )
        n = ARITY[w]
        args = words[i + 1 : i + 1 + n]
        if len(args) != n or any(a.lower() in ARITY or a.lower() in ("get", "raw", "wait") for a in args):
            usage = {
                "set": "set NAME VALUE",
                "preset": "preset paper|recommended",
                "calibrate": "calibrate static|mag|stop",
            }.get(w, w)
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
    """Keeps the connection open (the board is not reset) until Enter / Ctrl-C, or `seconds`;
    '# ' lines from the board are shown, log blocks skipped."""
    end = time.monotonic() + seconds if seconds is not None else None
    print(
        "strapdown device: waiting"
        + (f" {seconds:g} s" if seconds is not None else " (Enter or Ctrl-C to go on)"),
        file=sys.stderr,
        flush=True,
    )
    stdin_ok = seconds is None and sys.stdin is not None and sys.stdin.isatty()
    try:
        while end is None or time.monotonic() < end:
            for ln in dev._read_lines(time.monotonic() + 0.2):
                dev._note(ln)
            if stdin_ok:
                try:
                    r, _, _ = select.select([sys.stdin], [], [], 0)
                except (OSError, ValueError):  # Windows consoles: Ctrl-C only
                    r, stdin_ok = [], False
                if r:
                    sys.stdin.readline()
                    return
    except KeyboardInterrupt:
        return


def calibrate(dev, line, timeout_s):
    """A calibration command; Ctrl-C ends it with 'calibrate stop' (the results are kept)."""
    if line.lower() == "calibrate mag":
        print(
            "strapdown device: rotate the board 360 deg about each axis, then Ctrl-C "
            "(ends by itself after 180 s)",
            file=sys.stderr,
            flush=True,
        )
    try:
        return dev.command(line, timeout_s)
    except KeyboardInterrupt:
        print("strapdown device: sending 'calibrate stop'", file=sys.stderr, flush=True)
        return dev.command("calibrate stop")


def run(args) -> int:
    lines = parse_commands(args.commands)
    idle = needs_idle(lines) and not args.keep_running
    dev = open_session(
        args.port,
        args.baud,
        args.timeout,
        reset=not args.no_reset,
        boot_timeout_s=args.boot_timeout,
        idle=idle,
        echo=lambda ln: print(ln, file=sys.stderr),
    )
    try:
        for line in lines:
            word = line.split()[0].lower()
            if word == "wait":
                wait(dev, float(line.split()[1]) if len(line.split()) > 1 else None)
                continue

            def send(word=word, line=line):
                if word == "calibrate" and line.lower() != "calibrate stop":
                    return calibrate(dev, line, max(args.timeout, CALIBRATE_TIMEOUT_S))
                return dev.command(line, args.timeout)

            ok, reply = send()
            if not ok and reply[-1].startswith("err busy") and not args.keep_running:
                print(
                    f"strapdown device: the board is logging; sending 'stop' before '{line}'", file=sys.stderr
                )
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
