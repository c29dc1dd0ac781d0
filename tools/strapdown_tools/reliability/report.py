"""docs/reliability.md generator: the table is produced from campaign rows, never typed."""

from __future__ import annotations

import datetime
import os
import platform
import re
import subprocess
from typing import List

from .framework import FAIL, PASS, SKIP, Row

COLUMNS = [
    ("Campaign", "campaign"),
    ("Fault", "fault"),
    ("Tries", "tries"),
    ("Samples expected", "samples_expected"),
    ("Recovered", "samples_recovered"),
    ("Lost", "samples_lost"),
    ("Lost counted by firmware", "lost_counted"),
    ("Recoveries", "recoveries"),
    ("Max time to recover (ms)", "recover_ms_max"),
    ("Design claim", "claim"),
    ("Result", "status"),
]


# What a failing row's note means and who can fix it: analysis from the investigation of
# the failures (reproduce with the rig runs kept under DIR/runs/), matched on the note.
DIAGNOSES = [
    (
        r"sample index not continuous across the wrap",
        "strapdown.log.Log computes sample_index as the block's uint32 first_sample_index + position "
        "without unwrapping at 2^32, so the index (and time_s) jumps back by 2^32; reached only after "
        "198 days at 250 Hz. To fix in: the log reader (unwrap like mcu_time_us).",
    ),
    (
        r"reorders \[\(4294967295, 0\)\]",
        "the reader compares uint32 block sequence numbers without modular arithmetic (seq 0 after "
        "0xFFFFFFFF is taken as a reorder); reached after 5.4 years at 250 Hz. To fix in: the log reader.",
    ),
    (
        r"RX overrun",
        "while a 512-byte block goes out on the UART the firmware reads at most 16 command bytes per "
        "loop pass into a 32-byte RX buffer; the rest is dropped (counted in the UART's overrun "
        "counter, not told to sd_cmd), so lines merge and a dropped line end turns the next good "
        "command into an error. Settings were never changed by it. To fix in: the firmware (on an overrun, "
        "discard the current line and reply `err input overrun`; or a larger RX buffer).",
    ),
    (
        r"without a sample index \(silent loss",
        "after an MPU outage (NACK burst, unplug, SDA stuck low) the firmware drops the MPU, retries "
        "after 500 ms, re-initialises it and resumes the sample index without adding the outage's "
        "samples to the lost counter: the MCU timestamps of the blocks show the gap (~0.6 s = the "
        "500 ms retry period + the failed reads) but lost_samples does not. To fix in: the firmware (count "
        "the outage from the MCU clock or the data-ready edges; retry the MPU sooner than 500 ms so "
        "a 50 ms bus fault fits in the 340 ms FIFO).",
    ),
]


def diagnose(note: str) -> List[str]:
    return [text for rx, text in DIAGNOSES if re.search(rx, note or "")]


def _cell(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.1f}"
    s = str(v)
    return s.replace("|", "\\|").replace("\n", " ")


def git_revision(root: str) -> str:
    try:
        rev = subprocess.run(
            ["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return rev + (" (+ uncommitted changes)" if dirty else "")
    except Exception:  # noqa: BLE001 - the revision is informative only
        return "unknown"


def render(
    rows: List[Row],
    *,
    command: str,
    level: str,
    started: datetime.datetime,
    wall_s: float,
    root: str,
    level_note: str = "",
    campaign_docs=None,
    firmware_used=None,
) -> str:
    n_pass = sum(r.status == PASS for r in rows)
    n_fail = sum(r.status == FAIL for r in rows)
    n_skip = sum(r.status == SKIP for r in rows)
    out = []
    out.append("# Reliability campaigns\n")
    out.append("<!-- GENERATED FILE: do not edit by hand; rerun the command below. -->\n")
    out.append(f"* Produced by: `{command}`")
    out.append(f"* Date (UTC): {started.strftime('%Y-%m-%d %H:%M:%S')}; wall time {wall_s:.0f} s")
    out.append(f"* Campaign size: **{level}**" + (f" ({level_note})" if level_note else ""))
    out.append(
        f"* Source revision: {git_revision(root)}; host {platform.machine()} "
        f"Python {platform.python_version()}"
    )
    for _name, (src, sha, mtime) in sorted((firmware_used or {}).items()):
        built = datetime.datetime.fromtimestamp(mtime, datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
        rel = os.path.relpath(src, root) if os.path.isabs(src) and src.startswith(root) else src
        out.append(f"* Firmware under test: `{rel}` (sha1 {sha}, built {built} UTC)")
    out.append(f"* Summary: {n_pass} pass, {n_fail} fail, {n_skip} skipped\n")
    out.append(
        "Column meanings: *Tries* = fault instants or fuzz inputs; *Samples expected* = "
        "samples that the design says must survive; *Recovered* = samples read back "
        "intact; *Lost* = expected samples missing; *Lost counted by firmware* = losses "
        "the firmware reported itself (lost-sample counters / flags; must equal *Lost*: "
        "never silent); *Recoveries* = returns to normal operation / attempts; "
        "*Max time to recover* = from the end of the fault to the first good data.\n"
    )
    out.append("| " + " | ".join(c for c, _ in COLUMNS) + " |")
    out.append("|" + "---|" * len(COLUMNS))
    for r in rows:
        out.append("| " + " | ".join(_cell(getattr(r, k)) for _, k in COLUMNS) + " |")
    out.append("")
    notes = [r for r in rows if r.note]
    if notes:
        out.append("## Notes per row\n")
        for r in notes:
            out.append(f"* **{r.campaign} / {r.fault}** ({r.status}): {r.note}")
        out.append("")
    if campaign_docs:
        out.append("## How each campaign tests (from the campaign code)\n")
        seen = set()
        for name, desc, doc in campaign_docs:
            if doc in seen:
                out.append(f"* **{name}**: {desc}")
                continue
            seen.add(doc)
            out.append(f"* **{name}**: {desc}")
            body = " ".join(l.strip() for l in (doc or "").strip().splitlines())
            if body:
                out.append(f"  {body}")
        out.append("")
    out.append("## Reproduce\n")
    out.append(
        "* `make reliability` = `python -m strapdown_tools.reliability --long --report docs/reliability.md -o build/reliability` "
        "(about an hour on 2 cores); `--medium` about 15-25 min; `--short` is what `make test` runs "
        "(tests/rig/test_reliability_short.py, tests/host/test_fuzz_*.py)."
    )
    out.append(
        "* `--only NAME ...` runs single campaigns (`python -m strapdown_tools.reliability --list`); `--seed N` changes every "
        "random choice; every rig run keeps its outputs under `-o DIR/runs/`, fuzz inputs that failed are "
        "saved under `DIR/fuzz-failures/`, all rows as JSON in `DIR/results.json`."
    )
    out.append(
        "* SD campaigns need the SdFat firmware (`make firmware-sd`, only where `.pio/libdeps/uno/SdFat` exists).\n"
    )
    out.append("## Closing note\n")
    if n_fail == 0 and n_skip == 0:
        out.append("Every row shows nothing lost beyond what the design states.")
    else:
        if n_fail:
            out.append("What still fails, and why (from the rows above):\n")
            for r in rows:
                if r.status == FAIL:
                    out.append(f"* FAIL {r.campaign} / {r.fault}: {r.note or 'see row'}")
                    for d in diagnose(r.note):
                        out.append(f"  * Why: {d}")
            out.append("")
        if n_skip:
            out.append("Not run in this campaign (the reason is the missing dependency):\n")
            for r in rows:
                if r.status == SKIP:
                    out.append(f"* SKIP {r.campaign} / {r.fault}: {r.note or 'skipped'}")
            out.append("")
        if n_fail == 0:
            out.append("Every row that ran shows nothing lost beyond what the design states.")
    out.append("")
    return "\n".join(out)


def write(path: str, text: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    with open(path + ".tmp", "w") as fh:
        fh.write(text)
    os.replace(path + ".tmp", path)
