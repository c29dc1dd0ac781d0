"""strapdown analyze LOG [--truth truth.npz]: the paper's §4 comparison recomputed in float.

Methods (strapdown.methods, float numpy, on the log's calibrated data with the 10-tap
moving mean of §3.1): accelerometer/magnetometer angles (eqs. 4-9), gyro integration
(eq. 2), quaternion integration (eqs. 13-18), complementary filter (eqs. 19-21), Kalman
filter (eqs. 22-33); VQF, Madgwick, Mahony and xio Fusion when installed; and the
onboard (logged, fixed-point) CF, KF and quaternion filter. With ground truth (the
virtual rig's truth.npz) a table of roll/pitch/heading RMSE and the total orientation
error (angle of q_true^-1 q_est) per method, and the vibration quantity per method: the
NED acceleration error (rms per axis) and whether `spectrum` finds the true vibration
frequencies in that method's NED acceleration (analysis.vibration_check).

Truth alignment: strapdown.sim.truth_at puts record i at scenario time
t_first + i * period, from the rig report (rig-report.json beside the truth file) when it
gives them, else the header rate and an offset estimated from |gyro| vs the true |rate|.
The analysis runs over the longest gap-free segment.

--preset log|paper|recommended chooses the constants of the float CF/KF (log: the values
stored in the log header; paper: alpha 0.95, R 0.03, Q 0.001 dt; recommended: the
firmware's `preset recommended`, alpha 0.998, R 1.0, Q 0.0003 dt, docs/tuning.md).
--sweep adds an RMSE table over a small grid of alpha and KF R/Q.
"""

from __future__ import annotations

from ..analyze import LABELS, compute, markdown, sweep_markdown
from ..errors import UserError
from ._common import open_log, warn_if_not_clean, write_json

NAME = "analyze"
HELP = "the paper's method comparison in float, RMSE against ground truth"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file")
    p.add_argument("--truth", metavar="FILE", help="ground truth truth.npz from strapdown.sim")
    p.add_argument(
        "--preset",
        choices=("log", "paper", "recommended"),
        default="log",
        help="constants of the float CF/KF (default: the log's own settings)",
    )
    p.add_argument("--declination-deg", type=float, help="override the log's declination")
    p.add_argument("--skip-s", type=float, default=0.0, help="leave the first seconds out of the RMSE")
    p.add_argument("--no-external", action="store_true", help="skip VQF/Madgwick/Mahony/Fusion")
    p.add_argument(
        "--sweep", action="store_true", help="RMSE over a grid of CF alpha and KF R/Q (needs --truth)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument("-o", "--output", metavar="FILE", help="write a Markdown report")


def run(args) -> int:
    if args.sweep and not args.truth:
        raise UserError("--sweep needs --truth")
    log = open_log(args.log)
    warn_if_not_clean(log, NAME)
    rep = compute(
        log,
        args.truth,
        args.preset,
        args.declination_deg,
        args.skip_s,
        external=not args.no_external,
        sweep=args.sweep,
    )
    if args.output:
        with open(args.output, "w") as fh:
            fh.write(markdown(rep, args.log, args.truth))
    if args.json:
        write_json(
            {
                k: v
                for k, v in rep.items()
                if k
                in (
                    "segment",
                    "samples",
                    "rate_hz",
                    "preset",
                    "params",
                    "declination_deg",
                    "skipped",
                    "rmse",
                    "truth_alignment",
                    "sweep",
                    "vibration",
                )
            }
        )
        return 0
    print(f"analyze: {rep['samples']} samples at {rep['rate_hz']:.3f} Hz, preset {rep['preset']}")
    for k, v in rep.get("skipped", {}).items():
        print(f"  not run: {k}: {v}")
    if "rmse" in rep:
        print(f"{'method':<38} {'roll':>8} {'pitch':>8} {'heading':>8} {'total':>8}   (RMSE, deg)")
        for k, v in rep["rmse"].items():
            print(
                f"{LABELS.get(k, k):<38} {v['roll']:8.3f} {v['pitch']:8.3f} {v['heading']:8.3f} {v['total_rms']:8.3f}"
            )
        if rep.get("vibration"):
            print(
                f"{'method':<38} {'north':>8} {'east':>8} {'down':>8}   (NED acceleration error rms, m/s^2)"
                "  true frequencies found"
            )
            for k, v in rep["vibration"].items():
                e = v["rms_error_mps2"]
                f = {True: "yes", False: "no", None: "-"}[v["found"]]
                print(f"{LABELS.get(k, k):<38} {e[0]:8.3f} {e[1]:8.3f} {e[2]:8.3f}   {f}")
    else:
        last = {k: v[-1] for k, v in rep["euler"].items()}
        print(f"{'method':<38} {'roll':>8} {'pitch':>8} {'heading':>8}   (final angles, deg; no --truth)")
        for k, v in last.items():
            print(f"{LABELS.get(k, k):<38} {v[0]:8.2f} {v[1]:8.2f} {v[2]:8.2f}")
    if "sweep" in rep:
        print(sweep_markdown(rep["sweep"]))
    if args.output:
        print(f"report: {args.output}")
    return 0
