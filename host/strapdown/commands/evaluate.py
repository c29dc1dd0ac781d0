"""strapdown evaluate DATASET_DIR: every recording of a folder (directories with
scenario.rigin + truth.npz) through the qf firmware image on the virtual rig, then the total
orientation RMSE of the on-board qf, its double reference, VQF, Madgwick and the paper's
CF / KF (paper and recommended presets), per recording and mean, with the standing error
after the last motion and the qf's rest detection (strapdown.evaluate).

`--no-rig` samples the rows on the host instead (the core's fixed-point qf through its
binding; seconds instead of minutes). `--convert FORMAT:SRC` converts public recordings
(repoimu, imu_dataset, excerpt) into DATASET_DIR first (strapdown.sim.recordings)."""

from __future__ import annotations

import os

from .. import evaluate as E
from ..errors import UserError
from ..sim import recordings as R

NAME = "evaluate"
HELP = "orientation RMSE of every method over a folder of recordings with a reference"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("dataset", metavar="DATASET_DIR", help="folder of recordings (searched recursively)")
    p.add_argument(
        "--no-rig",
        action="store_true",
        help="sample the rows on the host and run the core directly (no simavr)",
    )
    p.add_argument(
        "-o",
        "--out",
        default="build/evaluate",
        help="rig outputs, evaluation.json/.md (default build/evaluate)",
    )
    p.add_argument("--limit", type=int, help="only the first N recordings")
    p.add_argument("--skip", type=float, default=None, help="start-up seconds excluded (default 2)")
    p.add_argument(
        "--convert",
        metavar="FORMAT:SRC",
        help="first convert the recordings under SRC (FORMAT repoimu, imu_dataset or excerpt: the .npz excerpts of tests/data/recordings) into DATASET_DIR, "
        "then stop",
    )
    p.add_argument(
        "--scenarios",
        metavar="NAMES",
        help="first write these strapdown.sim scenarios (comma-separated; `riser-family` for the "
        "riser family) into DATASET_DIR, then evaluate the folder",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of --scenarios (default 0)")
    p.add_argument("--firmware", help="qf image (default build/firmware-qf/strapdown.elf)")
    p.add_argument(
        "--sweep",
        action="store_true",
        help="also the on-board CF over alpha and KF over R/Q (core replay of the rig logs; "
        "paper and recommended presets marked)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON instead of the tables")


def run(args) -> int:
    if args.convert:
        fmt, _, src = args.convert.partition(":")
        if not src:
            raise UserError("--convert needs FORMAT:SRC, e.g. repoimu:/data/repoIMU_dataset")
        if not os.path.isdir(src):
            raise UserError(f"{src}: no such directory")
        try:
            out = R.convert_folder(fmt, src, args.dataset)
        except R.RecordingError as exc:
            raise UserError(str(exc)) from None
        print(f"converted {len(out)} recordings into {args.dataset}")
        return 0
    if args.scenarios:
        try:
            E.write_scenarios(
                [n.strip() for n in args.scenarios.split(",") if n.strip()], args.dataset, args.seed
            )
        except E.EvaluateError as exc:
            raise UserError(str(exc)) from None
    if not os.path.isdir(args.dataset):
        raise UserError(f"{args.dataset}: no such directory")
    if args.sweep and args.no_rig:
        raise UserError("--sweep replays the rig logs: it needs the rig (drop --no-rig)")
    skip = E.SKIP_S if args.skip is None else args.skip
    try:
        ev = E.evaluate_dataset(
            args.dataset,
            rig=not args.no_rig,
            out_dir=args.out,
            limit=args.limit,
            skip_s=skip,
            firmware=args.firmware,
            log=(lambda s: None) if args.json else print,
        )
    except E.EvaluateError as exc:
        raise UserError(str(exc)) from None
    if args.sweep:
        sw = E.preset_sweep([r["rig_out"] for r in ev["recordings"].values()], skip)
        ev["sweep"] = {
            "runs": sw["runs"],
            "cf": {str(a): v for a, v in sw["cf"].items()},
            "kf": {f"R {r} Q {q}": v for (r, q), v in sw["kf"].items()},
            "markdown": E.sweep_markdown(sw, os.path.basename(os.path.normpath(args.dataset))),
        }
    jp, mp = E.write_outputs(ev, args.out)
    if args.json:
        with open(jp) as fh:
            print(fh.read())
        return 0
    print()
    print(E.markdown(ev))
    nm = E.ned_markdown(ev)
    if nm:
        print()
        print(nm)
    if args.sweep:
        print()
        print(ev["sweep"]["markdown"])
    print(f"\nwritten: {jp}, {mp}")
    return 0
