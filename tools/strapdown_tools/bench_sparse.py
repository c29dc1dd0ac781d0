"""Benchmark: `strapdown verify` on a 20 GiB sparse card image (a log followed by what a
raw card image holds after it: erased space). Peak RSS and wall-clock seconds of the
command in a child process, merged into build/bench/results.json:

    verify_sparse20g_rss_mb, verify_sparse20g_seconds, verify_sparse20g_mb_per_s
    verify_zeros1g_mb_per_s      (1 GiB of real, non-sparse zeros after the log: the read path)

    python -m strapdown_tools.bench_sparse --results build/bench/results.json

Goal: <= 256 MB peak RSS for any input size (docs/budgets.md).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

from strapdown.log import writer

from .benchresults import merge

GIB = 1 << 30


def _run_verify(path: str) -> tuple:
    """(seconds, peak RSS MB, exit code) of `strapdown verify --no-replay path` in a child."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    cp = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "verify", "--no-replay", path],
        capture_output=True,
        text=True,
    )
    dt = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    if peak <= before:
        peak = before
    return dt, peak / 1024.0, cp.returncode, cp.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m strapdown_tools.bench_sparse",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--results", help="merge figures into this flat JSON (build/bench/results.json)")
    ap.add_argument("--workdir", default=None, help="where to put the images (default: a temp dir)")
    ap.add_argument("--gib", type=float, default=20.0, help="sparse image size (default 20 GiB)")
    args = ap.parse_args(argv)
    wd = args.workdir or tempfile.mkdtemp(prefix="strapdown-bench-sparse-")
    os.makedirs(wd, exist_ok=True)
    log = writer.make_log(writer.make_records(60 * 250), end=False)  # 60 s at 250 Hz, power cut
    img = os.path.join(wd, "card-sparse.img")
    zeros = os.path.join(wd, "card-zeros.img")
    res = {}
    try:
        with open(img, "wb") as fh:
            fh.write(log)
            fh.truncate(int(args.gib * GIB))
        dt, rss, rc, out = _run_verify(img)
        if "15000 samples recovered" not in out:
            raise SystemExit(f"bench_sparse: verify did not recover the log: rc {rc}\n{out}")
        res.update(
            verify_sparse20g_seconds=round(dt, 2),
            verify_sparse20g_rss_mb=round(rss, 1),
            verify_sparse20g_mb_per_s=round(args.gib * 1024 / dt, 1),
        )
        os.remove(img)
        with open(zeros, "wb") as fh:
            fh.write(log)
            block = bytes(1 << 20)
            for _ in range(1024):
                fh.write(block)
        dt, rss2, rc, out = _run_verify(zeros)
        res.update(verify_zeros1g_mb_per_s=round((1024 + len(log) / 2**20) / dt, 1))
    finally:
        for p in (img, zeros):
            if os.path.exists(p):
                os.remove(p)
    print(
        f"verify, {args.gib:g} GiB sparse card image: {res['verify_sparse20g_seconds']} s, "
        f"peak RSS {res['verify_sparse20g_rss_mb']} MB (goal <= 256 MB)"
    )
    print(f"verify, 1 GiB of written zeros after the log: {res['verify_zeros1g_mb_per_s']} MB/s")
    if args.results:
        merge(args.results, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
