"""strapdown plot LOG -o DIR [--truth truth.npz]: the paper's figures as PNG.

fig03 magnetometer before/after hard iron (Fig. 3), fig04 raw time histories (Fig. 4),
fig05 gyro with/without moving mean (Fig. 5), fig06 Euler angles from accel/mag, gyro
integration and CF (Fig. 6), fig08/fig09 CF vs KF vs quaternion and a pitch zoom
(Figs. 8-9), fig10 sensors only vs treated (Fig. 10), fig11 accelerations in sensor and
NED frames (Fig. 11); with --truth also fig12, the error against ground truth."""

from __future__ import annotations

from .. import plots
from ._common import check_output, open_log, warn_if_not_clean, writing

NAME = "plot"
HELP = "the paper's figures (PNG) for a log"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    p.add_argument("--truth", metavar="FILE", help="ground truth truth.npz (adds truth curves)")


def run(args) -> int:
    check_output(args.output, inputs=[args.log, args.truth], directory=True)
    log = open_log(args.log)
    warn_if_not_clean(log, NAME)
    with writing(args.output):
        files = plots.plot_all(log, args.output, args.truth)
    for f in files:
        print(f)
    return 0
