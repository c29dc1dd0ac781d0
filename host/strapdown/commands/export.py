"""strapdown export LOG -o FILE: CSV (the paper's columns), NPZ or HDF5."""

from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from ..log.reader import COLUMNS
from ._common import check_output, open_log, warn_if_not_clean, writing

NAME = "export"
HELP = "export a log to CSV (the paper's columns), NPZ or HDF5"

CSV_COLUMNS = COLUMNS  # the order of Log.columns()


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file ('-' reads standard input)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output file")
    p.add_argument(
        "--format",
        choices=("csv", "npz", "hdf5"),
        help="output format (default: from the file extension, else csv)",
    )


def columns(log) -> dict:
    """Physical-unit columns (as logged: raw values scaled, no calibration applied) plus
    the per-sample validity and flag columns (Log.columns: NaN where the header cannot
    give a unit)."""
    return log.columns()


def _format(args):
    if args.format:
        return args.format
    ext = os.path.splitext(args.output)[1].lower()
    return {".npz": "npz", ".h5": "hdf5", ".hdf5": "hdf5"}.get(ext, "csv")


def run(args) -> int:
    check_output(args.output, inputs=[args.log])
    fmt = _format(args)
    h5py = None
    if fmt == "hdf5":
        try:
            import h5py
        except ImportError as exc:
            raise UserError("HDF5 export needs h5py: pip install 'strapdown[hdf5]'") from exc
    log = open_log(args.log)
    warn_if_not_clean(log, NAME)
    cols = columns(log)
    blob = np.frombuffer(bytes(log.header.settings_blob if log.header is not None else b""), np.uint8)
    with writing(args.output):
        if fmt == "csv":
            n = len(cols["time_s"])
            fmts = []
            for c in CSV_COLUMNS:
                if c in ("sample_index", "flags", "block_status", "valid"):
                    fmts.append("%d")
                elif c.startswith("q") or c.endswith("_gauss"):
                    fmts.append("%.5f")
                elif c == "time_s":
                    fmts.append("%.6f")
                else:
                    fmts.append("%.4f")
            data = (
                np.column_stack([cols[c].astype(float) for c in CSV_COLUMNS])
                if n
                else np.zeros((0, len(CSV_COLUMNS)))
            )
            np.savetxt(args.output, data, delimiter=",", fmt=fmts, header=",".join(CSV_COLUMNS), comments="")
        elif fmt == "npz":
            extra = {"raw_" + k: np.asarray(log.records[k]) for k in log.records.dtype.names}
            with open(args.output, "wb") as fh:
                np.savez_compressed(
                    fh, settings_blob=blob, integrity=np.array(log.integrity.verdict()), **cols, **extra
                )
        else:
            with h5py.File(args.output, "w") as f:
                g = f.create_group("strapdown")
                for k, v in cols.items():
                    g.create_dataset(k, data=v, compression="gzip")
                f.create_dataset("records", data=np.asarray(log.records))
                f.attrs["settings_blob"] = blob
                f.attrs["integrity"] = log.integrity.verdict()
    print(f"export: {len(cols['time_s'])} samples -> {args.output} ({fmt})")
    return 0
