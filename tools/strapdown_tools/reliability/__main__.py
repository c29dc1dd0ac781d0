"""python -m strapdown_tools.reliability: run the fault campaigns and write the results table
(`make reliability` runs --long into docs/reliability.md; tests/rig/test_reliability_short.py
runs the short size)."""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time

import strapdown_tools.reliability as reliability
from strapdown.errors import UserError
from strapdown_tools.reliability import framework, report

PROG = "python -m strapdown_tools.reliability"
HELP = "run fault campaigns (power cut, SD, sensors, wrap, commands, fuzzing) -> results table"
DESCRIPTION = (
    HELP + ". --short is what `make test` runs (minutes), --long what `make reliability` "
    "runs (about an hour). Writes DIR/results.json and, with --report, a Markdown table."
)


def add_arguments(p):
    size = p.add_mutually_exclusive_group()
    size.add_argument(
        "--short", dest="level", action="store_const", const="short", help="CI-sized campaigns (default)"
    )
    size.add_argument(
        "--medium",
        dest="level",
        action="store_const",
        const="medium",
        help="between short and long (~10-15 min)",
    )
    size.add_argument(
        "--long",
        dest="level",
        action="store_const",
        const="long",
        help="full campaigns (>= 200 power cuts, >= 1,000,000 fuzz inputs)",
    )
    p.set_defaults(level="short")
    p.add_argument(
        "--only", nargs="+", metavar="NAME", default=None, help="run only these campaigns (see --list)"
    )
    p.add_argument("--list", action="store_true", help="list the campaigns and exit")
    p.add_argument(
        "--report",
        metavar="MD",
        default=None,
        help="write the generated Markdown table here (e.g. docs/reliability.md)",
    )
    p.add_argument(
        "-o",
        "--out",
        metavar="DIR",
        default="build/reliability",
        help="work directory for rig runs and results.json (default build/reliability)",
    )
    p.add_argument("--seed", type=int, default=6, help="seed of every random choice (default 6)")
    p.add_argument(
        "-j",
        "--jobs",
        type=int,
        default=None,
        help="parallel fuzz workers (default: 1 for --short, 2 otherwise when 2 cores exist)",
    )
    p.add_argument(
        "--firmware",
        metavar="ELF",
        default=None,
        help="firmware to test (default build/firmware/strapdown.elf; copied once per run)",
    )
    p.add_argument(
        "--firmware-sd",
        metavar="ELF",
        default=None,
        help="SdFat firmware for the SD campaigns (default build/firmware/strapdown-sd.elf)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def run(args) -> int:
    if args.list:
        for name, mod in reliability.campaigns():
            desc = getattr(mod, "DESCRIPTIONS", {}).get(name, getattr(mod, "DESCRIPTION", ""))
            print(f"{name:16} {desc}")
        return 0
    if args.jobs is None:
        args.jobs = 1 if args.level == "short" else min(2, os.cpu_count() or 1)
    if args.jobs < 1:
        raise UserError("--jobs must be >= 1")
    started = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.monotonic()
    log = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    for f in (args.firmware, args.firmware_sd):
        if f and not os.path.isfile(f):
            raise UserError(f"firmware {f} not found")
    ctxs = []
    try:
        rows = reliability.run(
            level=args.level,
            only=args.only,
            out_dir=args.out,
            seed=args.seed,
            jobs=args.jobs,
            log=log,
            firmware=args.firmware,
            firmware_sd=args.firmware_sd,
            ctx_out=ctxs,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None
    fw_used = ctxs[0].firmware_used if ctxs else {}
    wall = time.monotonic() - t0
    argv = (
        f"{PROG} --{args.level}"
        + (f" --only {' '.join(args.only)}" if args.only else "")
        + (f" --report {args.report}" if args.report else "")
        + f" -o {args.out}"
    )
    framework.write_json(
        os.path.join(args.out, "results.json"),
        {
            "command": argv,
            "level": args.level,
            "started_utc": started.isoformat(),
            "wall_s": wall,
            "firmware": fw_used,
            "rows": [r.to_dict() for r in rows],
        },
    )
    if args.report:
        text = report.render(
            rows,
            command=argv,
            level=args.level,
            started=started,
            wall_s=wall,
            root=framework.repo_root(),
            level_note=reliability.LEVEL_NOTES.get(args.level, ""),
            firmware_used=fw_used,
            campaign_docs=[
                (n, getattr(m, "DESCRIPTIONS", {}).get(n, getattr(m, "DESCRIPTION", "")), m.__doc__ or "")
                for n, m in reliability.campaigns()
                if not args.only or n in args.only
            ],
        )
        report.write(args.report, text)
    n_fail = sum(r.status == framework.FAIL for r in rows)
    width = max([len(r.campaign) + len(r.fault) + 3 for r in rows] + [10])
    for r in rows:
        label = f"{r.campaign} / {r.fault}"
        print(
            f"{r.status:4}  {label:{width}}  tries={r.tries}"
            + (
                f" expected={r.samples_expected} lost={r.samples_lost}"
                if r.samples_expected is not None
                else ""
            )
        )
    print(
        f"{len(rows)} rows: {len(rows) - n_fail - sum(r.status == framework.SKIP for r in rows)} pass, "
        f"{n_fail} fail, {sum(r.status == framework.SKIP for r in rows)} skipped; {wall:.0f} s"
        + (f"; report {args.report}" if args.report else "")
    )
    return 1 if n_fail else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    sys.exit(main())
