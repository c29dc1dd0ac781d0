"""Smoke test of an installed strapdown wheel, on any platform (cibuildwheel's test-command,
.ci/check-wheel.sh): the core compiled into the wheel replays the golden log bit-exactly
as on the reference platform, the BMP180 compensation gives the same integers, and
`strapdown verify` reaches the same verdict per check. The golden log is the format's test
vector (synthetic filter outputs and deliberate damage), so its replay check FAILS by
design; what must not change across platforms is every number below.

    python .ci/wheel_smoke.py tests/data/golden_v1.bin tests/data/golden_v1.replay.json
    python .ci/wheel_smoke.py --write tests/data/golden_v1.bin tests/data/golden_v1.replay.json
"""

import contextlib
import io
import json
import sys

import numpy as np

import strapdown
from strapdown import cli, core


def observe(log_path: str) -> dict:
    log = strapdown.read_log(log_path)
    fixed = core.replay_fixed(log)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        cli.main(["verify", "--json", log_path])
    checks = {c["name"]: c["ok"] for c in json.loads(out.getvalue())["checks"]}
    baro = log.baro_pa
    return {
        "checks": checks,
        "cf_bam16": fixed["cf_bam16"].tolist(),
        "kf_bam16": fixed["kf_bam16"].tolist(),
        "quat_q14": fixed["quat_q14"].tolist(),
        "baro_pa": [None if np.isnan(p) else int(p) for p in baro],
        "core_library": core.library_path(),
    }


def main(argv) -> int:
    write = argv[:1] == ["--write"]
    log_path, expected_path = argv[1:3] if write else argv[:2]
    got = observe(log_path)
    got.pop("core_library")
    if write:
        with open(expected_path, "w") as fh:
            json.dump(got, fh, separators=(",", ":"))
            fh.write("\n")
        return 0
    with open(expected_path) as fh:
        expected = json.load(fh)
    bad = [k for k in expected if got.get(k) != expected[k]]
    if bad:
        print(f"wheel smoke: differs from {expected_path}: {', '.join(bad)}", file=sys.stderr)
        return 1
    print(f"wheel smoke: {log_path}: replay, barometer and verify verdicts as expected ({core.library_path()})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
