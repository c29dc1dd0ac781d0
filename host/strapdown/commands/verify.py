"""strapdown verify LOG: integrity checks and bit-exact replay of the onboard filters.

The checks are strapdown.log.verify's (header, run, blocks, status, sequence, samples,
timestamps, lost, saturation, stuck, mag, replay); each PASS, WARN or FAIL. Exit 1 if any
fails; a log that is not clean but lost nothing it completed (a power cut) is WARN, exit 0.
"""

from __future__ import annotations

from ..log.verify import verify_log
from ._common import open_log, positive_seconds, write_json

NAME = "verify"
HELP = "check a log's integrity and replay the onboard filters bit-exactly"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file ('-' reads standard input)")
    p.add_argument("--json", action="store_true", help="print a machine-readable report on stdout")
    p.add_argument("--no-replay", action="store_true", help="skip the bit-exact replay")
    p.add_argument(
        "--stuck-s",
        type=positive_seconds,
        default=1.0,
        help="a sensor repeating the same reading this long is stuck (default 1 s)",
    )
    p.add_argument(
        "--mag-max-gap-s",
        type=positive_seconds,
        default=0.5,
        help="longest allowed time without a fresh magnetometer reading (default 0.5 s)",
    )


def run(args) -> int:
    log = open_log(args.log)
    rep = verify_log(log, replay=not args.no_replay, stuck_s=args.stuck_s, mag_max_gap_s=args.mag_max_gap_s)
    rep["file"] = args.log
    if args.json:
        write_json(rep)
    else:
        for c in rep["checks"]:
            print(f"{c['level']:<4}  {c['name']:<11} {c['detail']}")
        print(
            "verify: "
            + {"OK": "OK", "WARN": "WARN (not clean, nothing completed lost: see above)", "FAIL": "FAILED"}[
                rep["verdict"]
            ]
        )
    return 0 if rep["ok"] else 1
