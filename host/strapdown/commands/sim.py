"""strapdown sim SCENARIO -o DIR: run the firmware in the virtual rig on a scenario."""

from __future__ import annotations

import argparse
import json
import sys

from .. import sim
from ..errors import UserError
from ..sim.runner import SimError
from ..sim.scenarios import SCENARIOS

NAME = "sim"
HELP = "run the firmware in the virtual rig on a motion scenario with ground truth"
DESCRIPTION = """Generate a scenario (motion + sensor errors, docs/scenarios.md), run the
firmware ELF in the virtual rig (simavr ATmega328P + simulated GY-87) and write to DIR:
scenario.rigin, truth.npz, serial.bin, log.bin (the log extracted from the stream or the
SD image), pins.bin, rig-report.json and report.txt (per-stage cycles, CPU load, speed,
lost samples). Builds nothing silently: a missing or stale firmware/rig is reported and
rebuilt with `make firmware` / `make rig` in the open. `--list` shows the scenarios."""


def _scenario_help():
    return "; ".join(f"{n} ({s.default_seconds:g} s)" for n, s in SCENARIOS.items())


def _whoami(text):
    if text.lower() == "none":
        return "none"
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 0x68, 0x70, 0x72, 0x98 or none, got {text!r}") from None
    if not 0 <= v <= 0xFF:
        raise argparse.ArgumentTypeError(f"WHO_AM_I is one byte, got {text!r}")
    return f"0x{v:02x}"


def _positive(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"seconds must be > 0, got {text!r}")
    return v


def _seed(text):
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError("seed must be >= 0")
    return v


def add_arguments(p):
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", help="built-in scenario: " + _scenario_help())
    p.add_argument("-o", "--out", metavar="DIR", help="output directory (created)")
    p.add_argument(
        "--seconds",
        type=_positive,
        metavar="S",
        help="scenario length (sequences such as paper/mag-cal are time-scaled)",
    )
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--firmware", metavar="ELF", help="firmware ELF (default build/firmware/strapdown.elf)")
    p.add_argument("--rig", metavar="BIN", help="rig binary (default build/rig/strapdown-rig)")
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="rig fault hook, repeatable (see rig/README.md)",
    )
    p.add_argument("--mag", choices=("hmc", "qmc", "none"), help="magnetometer part (rig default hmc)")
    p.add_argument(
        "--mpu-whoami", type=_whoami, metavar="X", help="MPU WHO_AM_I: 0x68, 0x70, 0x72, 0x98, none"
    )
    p.add_argument("--mpu-ppm", type=float, metavar="PPM", help="MPU sample-clock error in ppm")
    p.add_argument("--no-baro", action="store_true", help="no BMP180 on the bus")
    p.add_argument("--sd", action="store_true", help="attach an SD card (FAT32 image DIR/sd.img)")
    p.add_argument("--sd-image", metavar="FILE", help="attach this SD image instead")
    p.add_argument(
        "--errors",
        default="datasheet",
        choices=("datasheet", "none"),
        help="sensor error model (default datasheet; none = ideal sensors)",
    )
    p.add_argument("--mag-disturbance", action="store_true", help="add passing ferrous objects")
    p.add_argument("--taps", type=int, default=0, metavar="N", help="add N accel taps")
    p.add_argument(
        "--start",
        choices=("command", "autostart"),
        default="command",
        help="start logging with a `start` command right after boot (default) or "
        "wait for the firmware's autostart_s",
    )
    p.add_argument(
        "--rig-seconds",
        type=_positive,
        metavar="S",
        help="simulated time to run (default: the scenario length)",
    )
    p.add_argument(
        "--no-build",
        action="store_true",
        help="fail instead of running make when the firmware or rig is stale",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args) -> int:
    if args.list:
        for n, s in sim.SCENARIOS.items():
            print(f"{n:<16} {s.default_seconds:5g} s  {s.description}")
        return 0
    if not args.scenario:
        raise UserError("give a SCENARIO (one of: " + ", ".join(sim.SCENARIOS) + ") or --list")
    if args.scenario not in sim.SCENARIOS:
        raise UserError(f"unknown scenario {args.scenario!r}; choose one of: " + ", ".join(sim.SCENARIOS))
    if not args.out:
        raise UserError("give the output directory with -o DIR")
    if args.taps < 0:
        raise UserError("--taps must be >= 0")
    opts = {"errors": args.errors}
    if args.mag_disturbance:
        opts["mag_disturbance"] = True
    if args.taps:
        opts["taps"] = args.taps
    try:
        res = sim.run(
            args.scenario,
            seconds=args.seconds,
            seed=args.seed,
            out_dir=args.out,
            firmware=args.firmware,
            rig=args.rig,
            build=not args.no_build,
            faults=args.fault,
            mag=args.mag,
            mpu_whoami=args.mpu_whoami,
            mpu_ppm=args.mpu_ppm,
            baro=False if args.no_baro else None,
            sd=args.sd,
            sd_image=args.sd_image,
            rig_seconds=args.rig_seconds,
            start=args.start,
            progress=None if not args.no_progress else False,
            scenario_options=opts,
        )
    except SimError:
        raise
    except OSError as exc:
        raise UserError(f"cannot run the rig: {exc}") from None
    if args.json:
        print(json.dumps({k: v for k, v in res.report.items() if k != "rig"}, indent=1, default=str))
    else:
        with open(f"{res.out_dir}/report.txt") as fh:
            sys.stdout.write(fh.read())
    if res.returncode != 0:
        print(
            f"strapdown sim: warning: the rig exited with {res.returncode} (see {res.out_dir}/rig-stderr.txt)",
            file=sys.stderr,
        )
        return 1
    if not res.log_path:
        print("strapdown sim: warning: no complete log block was captured", file=sys.stderr)
        return 1
    return 0
