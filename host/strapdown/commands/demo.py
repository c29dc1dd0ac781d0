"""strapdown demo -o DIR: the main job. The virtual rig runs the firmware through the
paper's scenario (strapdown.sim), then `verify`, `analyze --truth` and `plot` write
DIR/report.md (verify summary, RMSE table, figure list) and the figures into DIR."""

from __future__ import annotations

import json
import os
import shutil
import time

from .. import analyze, plots, sim
from ..errors import UserError
from ..log.verify import verify_log
from ..serial_link import device_settings
from ._common import open_log, write_json
from .calibrate import mag_from_log, static_from_log

NAME = "demo"
HELP = "rig runs the firmware through the paper scenario; verify, analyze, plot -> DIR/report.md"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument(
        "-o", "--output", default="build/demo", metavar="DIR", help="output folder (default build/demo)"
    )
    p.add_argument("--scenario", default="paper", help="strapdown.sim scenario (default paper)")
    p.add_argument("--seconds", type=float, help="scenario length (default: the scenario's own)")
    p.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    p.add_argument("--log", metavar="LOG", help="skip the rig: use this log (with --truth)")
    p.add_argument("--truth", metavar="FILE", help="ground truth for --log")
    p.add_argument("--no-external", action="store_true", help="skip VQF/Madgwick/Mahony/Fusion")
    p.add_argument(
        "--no-calibration",
        action="store_true",
        help="skip the paper's calibration runs (static, mag-cal): the board runs uncalibrated",
    )
    p.add_argument(
        "--declination-deg",
        type=float,
        default=None,
        help="declination sent to the board (default: the scenario site's, paper §4.2)",
    )


def _calibration_runs(out, seed, log):
    """Paper §3.1 in the rig with the same board (same seed = same sensor errors): a 60 s
    rest (`static` scenario) -> gyro bias and accelerometer offsets; turns of 360 deg about
    z, x, y (`mag-cal`) -> hard iron, eq. 10 (the paper saw no soft iron, so none is fitted).
    Returns the calibration dict and the log paths."""
    cal, logs = {}, {}
    for name in ("static", "mag-cal"):
        log(f"demo: calibration run '{name}' in the virtual rig ...")
        res = sim.run(name, seed=seed, out_dir=os.path.join(out, "sim-" + name))
        if not res.log_path:
            raise UserError(f"the rig produced no log for the '{name}' calibration run")
        logs[name] = res.log_path
        lg = open_log(res.log_path)
        if name == "static":
            r = static_from_log(lg, min_rest_s=10.0)
            cal["gyro_bias_lsb"] = [int(round(v)) for v in r["gyro_bias_lsb"]]
            cal["accel_offset_lsb"] = [int(round(v)) for v in r["accel_offset_lsb"]]
        else:
            cal["mag_hard_iron_lsb"] = mag_from_log(lg, soft_iron=False)["mag_hard_iron_lsb"]
    return cal, logs


def _verify_md(rep):
    lines = ["| check | result | detail |", "|---|---|---|"]
    for c in rep["checks"]:
        tag = {True: "PASS", False: "**FAIL**", None: "n/a"}[c["ok"]]
        lines.append(f"| {c['name']} | {tag} | {c['detail'].replace('|', '/')} |")
    return "\n".join(lines)


def run(args) -> int:
    out = args.output
    os.makedirs(out, exist_ok=True)
    t0 = time.monotonic()
    sim_summary = None
    if args.log:
        if not args.truth:
            raise UserError("--log needs --truth")
        log_path, truth_path = args.log, args.truth
    else:
        sim_dir = os.path.join(out, "sim")
        uart_in = None
        cal = None
        if not args.no_calibration:
            cal, cal_logs = _calibration_runs(out, args.seed, lambda m: print(m, flush=True))
            with open(os.path.join(out, "calib.json"), "w") as fh:
                json.dump(cal, fh, indent=1)
            dec = args.declination_deg
            if dec is None:
                dec = float(
                    sim.make_scenario(args.scenario, seconds=1, seed=args.seed)
                    .meta.get("environment", {})
                    .get("declination_deg", 0.0)
                )
            lines = [f"set {n} {v}" for n, v in device_settings(cal)] + [
                f"set declination_deg {dec:.3f}",
                "start",
            ]
            os.makedirs(sim_dir, exist_ok=True)
            uart_in = os.path.join(sim_dir, "uart-in.txt")
            with open(uart_in, "w") as fh:  # rig/README.md: UART input format
                # one command every 50 ms: each gets its reply before the next arrives
                fh.write("".join(f"@{0.2 + 0.2 * i:.2f} {ln}\n" for i, ln in enumerate(lines)))
        print(
            f"demo: running the firmware in the virtual rig through the '{args.scenario}' scenario ...",
            flush=True,
        )
        res = sim.run(args.scenario, seconds=args.seconds, seed=args.seed, out_dir=sim_dir, uart_in=uart_in)
        if not res.log_path:
            raise UserError(f"the rig produced no log (see {sim_dir}/report.txt)")
        log_path, truth_path = res.log_path, res.truth_path
        shutil.copyfile(log_path, os.path.join(out, "log.bin"))
        shutil.copyfile(truth_path, os.path.join(out, "truth.npz"))
        sim_summary = os.path.join(sim_dir, "report.txt")
    t_sim = time.monotonic() - t0
    cal_note = ""
    if not args.log:
        if cal:
            cal_note = (
                "Calibration as in the paper (§3.1), in the rig with the same board (seed): `static` run -> "
                f"gyro bias {cal['gyro_bias_lsb']} LSB, accelerometer offsets {cal['accel_offset_lsb']} LSB; "
                f"`mag-cal` run -> hard iron {cal['mag_hard_iron_lsb']} LSB (eq. 10). Sent to the board over "
                "the serial line before `start` with the site's declination "
                "([`calib.json`](calib.json), [`sim/uart-in.txt`](sim/uart-in.txt))."
            )
        else:
            cal_note = "The board ran uncalibrated (`--no-calibration`)."
    log = open_log(log_path)
    if not args.log and cal:
        # did the board take the calibration? (the header records the settings of the run)
        st = log.header.settings if log.header is not None else {}
        diffs = [
            f"{k} sent {v}, logged {st.get(k)}" for k, v in cal.items() if list(st.get(k, [])) != list(v)
        ]
        cal_note += (
            " The log header shows the board applied all of it."
            if not diffs
            else " **The log header differs from what was sent:** " + "; ".join(diffs) + "."
        )
        if diffs:
            print(
                "demo: warning: calibration not fully applied by the board: " + "; ".join(diffs), flush=True
            )
    print("demo: verify ...", flush=True)
    ver = verify_log(log)
    with open(os.path.join(out, "verify.json"), "w") as fh:
        write_json(dict(ver, file=log_path), fh)
    print("demo: analyze --truth ...", flush=True)
    rep = analyze.compute(log, truth_path, external=not args.no_external)
    with open(os.path.join(out, "analyze.json"), "w") as fh:
        write_json(
            {
                k: rep[k]
                for k in (
                    "segment",
                    "samples",
                    "rate_hz",
                    "params",
                    "declination_deg",
                    "skipped",
                    "rmse",
                    "truth_alignment",
                )
                if k in rep
            },
            fh,
        )
    print("demo: plot ...", flush=True)
    figs = plots.plot_all(log, out, truth_path, rep=rep)
    src = (
        f"Scenario `{args.scenario}` (seed {args.seed}) run by the firmware in the virtual rig; "
        if not args.log
        else "Given log (no rig run); "
    )
    md = [
        "# Strapdown demo: the paper's run in the virtual rig" if not args.log else "# Strapdown report",
        "",
        f"{src}log `{os.path.relpath(log_path, out)}`, "
        f"ground truth `{os.path.relpath(truth_path, out)}`. Wall time: rig {t_sim:.1f} s, "
        f"host {time.monotonic() - t0 - t_sim:.1f} s.",
        "",
    ]
    if sim_summary and os.path.exists(sim_summary):
        md += ["Rig summary: [`sim/report.txt`](sim/report.txt).", ""]
    if cal_note:
        md += [cal_note, ""]
    md += [
        "## verify (integrity and bit-exact replay of the onboard filters)",
        "",
        f"Overall: **{'OK' if ver['ok'] else 'FAILED'}**",
        "",
        _verify_md(ver),
        "",
        "## analyze --truth (RMSE against ground truth)",
        "",
        analyze.markdown(rep, log_path, truth_path).split("\n", 2)[2],
        "",
        "## Figures",
        "",
    ]
    for f in figs:
        md.append(f"- [`{os.path.basename(f)}`]({os.path.basename(f)})")
    md.append("")
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write("\n".join(md))
    print(
        f"demo: verify {'OK' if ver['ok'] else 'FAILED'}; {len(figs)} figures; report {os.path.join(out, 'report.md')}"
    )
    if "rmse" in rep:
        for k in ("onboard_cf", "onboard_kf", "cf", "kf", "vqf"):
            if k in rep["rmse"]:
                v = rep["rmse"][k]
                print(
                    f"  {analyze.LABELS.get(k, k):<38} RMSE roll {v['roll']:.3f} pitch {v['pitch']:.3f} "
                    f"heading {v['heading']:.3f} deg"
                )
    with open(os.path.join(out, "demo.json"), "w") as fh:
        json.dump({"verify_ok": ver["ok"], "figures": [os.path.basename(f) for f in figs]}, fh, indent=1)
    return 0 if ver["ok"] else 1
