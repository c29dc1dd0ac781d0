"""Reliability campaigns (power cuts, SD and sensor faults, counter wrap,
command-interface abuse, host fuzzing) and the generator of docs/reliability.md.

    from strapdown_tools import reliability
    rows = reliability.run(level="short", only=["fuzz-decoder"], out_dir="build/reliability")

Each campaign module defines NAME, DESCRIPTION and `run(ctx) -> list[Row]`.
"""

from __future__ import annotations

import importlib
import time
import traceback
from typing import Iterable, List, Optional

from .framework import FAIL, PASS, SKIP, Context, Row, Skip  # noqa: F401

#: campaign modules in report order
LEVEL_NOTES = {
    "short": "CI size, inside make test (3,000 decoder + 400 verify fuzz inputs, 300 inputs per structure-fuzz "
    "class, 6 power cuts, main sensor faults); the long campaign is `make reliability`",
    "medium": "REDUCED size, not the long campaign: 50,000 decoder + 5,000 verify fuzz inputs, 5,000 per "
    "structure-fuzz class, "
    "40 power cuts, every sensor fault x2, SD stall sweep of 8 values; the long campaign "
    "(`make reliability`) runs 1,000,000 + 100,000 inputs and 200 power cuts",
    "long": "full size: 1,000,000 decoder + 100,000 verify fuzz inputs, 200 power cuts, "
    "every sensor fault x4, SD stall sweep of 13 values x3",
}

CAMPAIGN_MODULES = ("fuzz", "fuzz_structure", "capture", "wrap", "cmdabuse", "power", "sdfaults", "sensors")


def campaigns():
    """(NAME, module) of every campaign, in report order."""
    out = []
    for m in CAMPAIGN_MODULES:
        mod = importlib.import_module(f"{__name__}.{m}")
        for name in getattr(mod, "NAMES", None) or (mod.NAME,):
            out.append((name, mod))
    return out


def run(
    level: str = "short",
    only: Optional[Iterable[str]] = None,
    out_dir: str = "build/reliability",
    seed: int = 6,
    jobs: int = 1,
    log=None,
    firmware=None,
    firmware_sd=None,
    ctx_out=None,
) -> List[Row]:
    ctx = Context(
        level=level,
        out_dir=out_dir,
        seed=seed,
        jobs=jobs,
        log=log,
        firmware=firmware,
        firmware_sd=firmware_sd,
    )
    if ctx_out is not None:
        ctx_out.append(ctx)
    only = set(only or [])
    known = {n for n, _ in campaigns()}
    unknown = only - known
    if unknown:
        raise ValueError(
            f"unknown campaign(s): {', '.join(sorted(unknown))}; " f"known: {', '.join(sorted(known))}"
        )
    rows: List[Row] = []
    for name, mod in campaigns():
        if only and name not in only:
            continue
        ctx.say(f"== {name}")
        t0 = time.monotonic()
        try:
            fn = getattr(mod, "run_" + name.replace("-", "_"), None) or mod.run
            got = fn(ctx)
        except Skip as exc:
            got = [Row(campaign=name, fault="(all)", status=SKIP, note=str(exc))]
        except Exception as exc:  # noqa: BLE001 - a broken campaign is a FAIL row, not a crash
            got = [
                Row(
                    campaign=name,
                    fault="(campaign crashed)",
                    status=FAIL,
                    note=f"{type(exc).__name__}: {exc}; "
                    + traceback.format_exc(limit=3).replace("\n", " ")[-400:],
                )
            ]
        dt = time.monotonic() - t0
        for r in got:
            if not r.seconds:
                r.seconds = dt / max(1, len(got))
            ctx.say(f"   {r.status:4} {r.fault}: tries={r.tries} lost={r.samples_lost} {r.note[:120]}")
        rows.extend(got)
    return rows
