"""strapdown capture --port PORT -o FILE: record the firmware's serial stream into a file
identical in format to an SD log (header block, then data blocks).

Blocks are found by magic + CRC (garbage and torn blocks are skipped, text lines between
blocks are printed to stderr with --show-text), every complete block is written and
flushed immediately, so an interrupted capture keeps everything received. A disconnect
(USB unplugged, board reset) is survived by reopening the port until --reconnect-s
expires. Repeated header blocks are dropped; a different header (a new run) starts a
new file FILE stem + '.runN' + suffix. PORT may be a serial device, a pty or a file.

--start runs a `strapdown device` connection first: opening the port resets an UNO, so it
waits for the boot banner, stops an autostarted run, checks that the board sends its log
over USB (`backend serial` or `both`; the SD image's default `sd` writes the card only) and
sends `start`: the file holds the run from its header and sample 0; when the board ends
that run by itself (`# stop button`, `# stop max_duration_s`) the capture ends with it and
says so. Without --start, a
board that sends no log block within --no-data-s gets asked for its `backend`, and the
reason is printed.

Never silent about what is missing: blocks lost between received ones (sequence gaps),
a file whose first data block is not seq 0 (the run's first blocks were not received:
capture started late, or they were torn by a disconnect) and a file without a header
block are counted in the summary and warned about on stderr.
"""

from __future__ import annotations

import os
import sys
import time

from tqdm import tqdm

from ..errors import UserError
from ..serial_link import (  # noqa: F401 (Capture: the capture machinery, also for scripts)
    SD_ST_ABSENT,
    Capture,
    DeviceError,
    PortReader,
    StreamParser,
    open_session,
    sd_status,
)

NAME = "capture"
HELP = "record the firmware's serial stream into an SD-identical log file"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("--port", required=True, help="serial port (e.g. /dev/ttyACM0), pty or file")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output log file")
    p.add_argument(
        "--baud", type=int, default=500000, help="baud rate (default 500000, the firmware's default)"
    )
    p.add_argument("--seconds", type=float, help="stop after this many seconds")
    p.add_argument("--blocks", type=int, help="stop after this many data blocks")
    p.add_argument(
        "--reconnect-s",
        type=float,
        default=10.0,
        help="keep trying to reopen a disconnected port this long (default 10 s)",
    )
    p.add_argument(
        "--idle-s",
        type=float,
        default=None,
        help="stop when no byte arrived for this long (default: never for ports)",
    )
    p.add_argument("--show-text", action="store_true", help="print the text lines seen between blocks")
    p.add_argument(
        "--start",
        action="store_true",
        help="start a run first (waits for the boot banner, stops an autostarted run, checks "
        "the backend, sends 'start')",
    )
    p.add_argument(
        "--no-reset",
        action="store_true",
        help="with --start: the board does not reset when the port opens (auto-reset disabled)",
    )
    p.add_argument(
        "--no-data-s",
        type=float,
        default=10.0,
        help="ask the board why after this long without a log block (default 10 s)",
    )


BACKEND_ADVICE = (
    "the board logs to its SD card only (backend sd, the SD image's default): nothing comes "
    "over USB. To stream: `strapdown device --port {port} set backend both save` (card and USB) "
    "or `set backend serial save` (USB only), then capture again"
)


def start_session(args):
    """A device connection (banner, stop, backend check) that has sent 'start'."""
    dev = open_session(
        args.port, args.baud, reset=not args.no_reset, echo=lambda ln: print(f"device: {ln}", file=sys.stderr)
    )
    dev.keep_blocks = True
    try:
        ok, reply = dev.command("get backend")
        backend = reply[-1].split()[-1].lower() if ok else None
        if backend == "sd":
            card = sd_status(dev)
            if card is not None and not card & SD_ST_ABSENT:
                raise UserError(BACKEND_ADVICE.format(port=args.port))
            if card is not None:
                print(
                    "capture: backend sd but no card: the board streams the run over USB instead",
                    file=sys.stderr,
                )
        dev.check("start")
    except (DeviceError, UserError):
        dev.close()
        raise
    return dev


def backend_reason(backend, port):
    """Why a board whose `backend` is this sends no log bytes."""
    if backend == "sd":
        return BACKEND_ADVICE.format(port=port)
    return (
        f"the board's backend is {backend}, so it streams while logging, but it is not logging "
        f"(autostart_s 0, or it was stopped): use --start, or `strapdown device --port {port} start`"
    )


# the firmware's line when it ends a run by itself (console.cpp: '# stop button',
# '# stop max_duration_s'); with --start the capture then ends instead of waiting for ever
RUN_ENDED_PREFIX = "# stop "

NO_ANSWER = (
    "no answer to 'get backend' from a Strapdown firmware: check the port, the baud rate "
    "(--baud, default 500000) and that the firmware is flashed"
)


def run(args) -> int:
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise UserError(f"{args.output}: directory {out_dir} does not exist")
    board = None
    if args.start:
        board = start_session(args)
        reader, parser_in = board.reader, board.parser
    else:
        try:
            reader = PortReader(args.port, args.baud)
        except ConnectionError as exc:
            raise UserError(f"cannot open {args.port}: {exc}") from exc
        except OSError as exc:
            raise UserError(f"cannot open {args.port}: {exc}") from exc
        parser_in = None
    print(f"capture: reading {args.port} -> {args.output}", file=sys.stderr, flush=True)
    bar = tqdm(total=args.blocks, unit="blk", desc="capture", disable=not sys.stderr.isatty())
    cap = Capture(args.output)
    parser = parser_in or StreamParser()
    t0 = time.monotonic()
    last_data = t0
    reconnects = 0
    lines = 0
    garbage_before = 0  # garbage counted by parsers before a reconnect
    asked_backend = False
    asked_at = None
    ended = None  # the board ended the run it was told to start
    try:
        if board is not None:
            for b in board.blocks:  # the header (and blocks) sent with 'ok start'
                cap.block(b)
            board.blocks = []
        while True:
            now = time.monotonic()
            if args.seconds is not None and now - t0 >= args.seconds:
                break
            if args.blocks is not None and cap.data_blocks >= args.blocks:
                break
            if args.idle_s is not None and now - last_data >= args.idle_s:
                break
            try:
                data = reader.read(8192)
            except ConnectionError as exc:
                print(f"capture: {args.port} disconnected ({exc}); reconnecting", file=sys.stderr)
                if not reader.reopen(time.monotonic() + args.reconnect_s):
                    print(
                        f"capture: {args.port} did not come back within {args.reconnect_s:g} s",
                        file=sys.stderr,
                    )
                    break
                reconnects += 1
                print(f"capture: {args.port} reopened", file=sys.stderr, flush=True)
                garbage_before += parser.garbage_bytes + len(parser.buf)  # a partial block before the cut
                parser = StreamParser()  # is lost (counted as garbage)
                continue
            if data:
                last_data = time.monotonic()
            elif reader.eof:
                break
            before = cap.data_blocks
            for kind, val in parser.feed(data):
                if kind == "block":
                    cap.block(val)
                elif kind == "line":
                    lines += 1
                    if board is not None and val.startswith(RUN_ENDED_PREFIX):
                        ended = val[len(RUN_ENDED_PREFIX) :].strip() or "?"
                    if asked_at is not None and val.lower().startswith("ok backend"):
                        asked_at = None
                        why = backend_reason(val.split()[-1].lower(), args.port)
                        print(
                            f"capture: no log block in {args.no_data_s:g} s: {why}",
                            file=sys.stderr,
                            flush=True,
                        )
                    if args.show_text:
                        print(f"device: {val}", file=sys.stderr)
                if args.blocks is not None and cap.data_blocks >= args.blocks:
                    break
            if ended is not None:
                break
            if (
                not asked_backend
                and not cap.data_blocks
                and cap.header is None
                and not reader.is_file
                and args.no_data_s is not None
                and time.monotonic() - t0 >= args.no_data_s
            ):
                asked_backend = True  # harmless while logging; answered between blocks
                try:
                    reader.write(b"get backend\n")
                    asked_at = time.monotonic()
                except ConnectionError:
                    asked_at = None
            if asked_at is not None and time.monotonic() - asked_at > 3.0:
                asked_at = None
                print(
                    f"capture: no log block in {args.no_data_s:g} s: {NO_ANSWER}", file=sys.stderr, flush=True
                )
            if cap.data_blocks != before:
                bar.update(cap.data_blocks - before)
                el = max(time.monotonic() - t0, 1e-9)
                bar.set_postfix(rate=f"{cap.data_blocks / el:.1f} blk/s", lost=cap.lost_blocks)
    except KeyboardInterrupt:
        print("capture: interrupted, keeping what was received", file=sys.stderr)
    finally:
        bar.close()
        cap.close()
        reader.close()
    el = time.monotonic() - t0
    files = ", ".join(cap.files) or "(nothing written)"
    print(
        f"capture: {cap.data_blocks} data blocks{' + header' if cap.header else ''} in {el:.1f} s -> "
        f"{files}; {cap.lost_blocks} lost blocks, {cap.missing_first_blocks} missing at the start, "
        f"{cap.duplicates} duplicates, {garbage_before + parser.garbage_bytes} garbage bytes, {lines} text lines, "
        f"{reconnects} reconnects"
    )
    if ended is not None:
        print(
            f"capture: the board ended the run ('{RUN_ENDED_PREFIX}{ended}': the stop button or "
            f"max_duration_s, docs/commands.md); nothing more comes from it",
            file=sys.stderr,
        )
    for w in cap.warnings():
        print(f"capture: warning: {w}", file=sys.stderr)
    if not cap.data_blocks and cap.header is None:
        raise UserError(f"no log block received from {args.port}")
    return 0
