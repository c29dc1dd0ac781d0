"""Campaign framework: result rows, run context, bounded rig runs.

Every campaign is a function `campaign(ctx) -> list[Row]`. A row is one fault kind:
how often it was tried, the samples expected / recovered / lost, the losses the
firmware itself counted (lost must equal counted: never silent), recoveries and the
worst time to recover, and PASS/FAIL against the design claim (SKIP with a reason when
a dependency is absent). Nothing here may hang: every subprocess has a wall timeout
and every fuzz case works on a bounded input.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import time
from typing import List, Optional, Sequence

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"

#: campaign sizes; `medium` is what a lead runs when the long one does not fit in time
LEVELS = ("short", "medium", "long")


@dataclasses.dataclass
class Row:
    campaign: str
    fault: str
    tries: int = 0
    samples_expected: Optional[int] = None
    samples_recovered: Optional[int] = None
    samples_lost: Optional[int] = None
    lost_counted: Optional[int] = None  # by the firmware's own counters / flags
    recoveries: Optional[str] = None  # e.g. "20/20"
    recover_ms_max: Optional[float] = None
    claim: str = ""
    status: str = SKIP
    note: str = ""
    seconds: float = 0.0  # wall time the row took

    def to_dict(self):
        return dataclasses.asdict(self)


class Skip(Exception):
    """Raised by a campaign (or a helper) when a dependency is missing."""


def repo_root() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.abspath(os.path.join(here, "..", "..", ".."))


@dataclasses.dataclass
class Context:
    level: str = "short"
    out_dir: str = "build/reliability"
    seed: int = 6
    jobs: int = 1
    root: str = dataclasses.field(default_factory=repo_root)
    verbose: bool = False
    log: object = None  # callable(str) for progress lines
    firmware: Optional[str] = None  # --firmware ELF instead of build/firmware/strapdown.elf
    firmware_sd: Optional[str] = None  # --firmware-sd ELF instead of build/firmware/strapdown-sd.elf
    _snapshots: set = dataclasses.field(default_factory=set)
    firmware_used: dict = dataclasses.field(default_factory=dict)

    def say(self, msg: str):
        if self.log:
            self.log(msg)

    def pick(self, short, medium, long):
        return {"short": short, "medium": medium, "long": long}[self.level]

    # ---- locations of the parts the firmware and rig builds make -------------------
    @property
    def build(self):
        return os.path.join(self.root, "build")

    @property
    def rig_bin(self):
        return os.path.join(self.build, "rig", "strapdown-rig")

    @property
    def firmware_elf(self):
        return os.path.join(self.build, "firmware", "strapdown.elf")

    @property
    def firmware_sd_elf(self):
        return os.path.join(self.build, "firmware", "strapdown-sd.elf")

    @property
    def sdfat_present(self):
        return os.path.isdir(os.path.join(self.root, ".pio", "libdeps", "uno", "SdFat"))

    def workdir(self, *parts) -> str:
        d = os.path.join(self.out_dir, *parts)
        os.makedirs(d, exist_ok=True)
        return d

    def require_rig(self, sd: bool = False) -> str:
        """The firmware ELF to run, as a snapshot taken once per campaign run (so a
        rebuild while the campaign runs cannot mix two firmware versions)."""
        if not os.path.exists(self.rig_bin):
            raise Skip(f"rig binary {self.rig_bin} absent (make rig)")
        fw = (self.firmware_sd or self.firmware_sd_elf) if sd else (self.firmware or self.firmware_elf)
        if not os.path.exists(fw):
            if sd and not self.sdfat_present:
                raise Skip("SD firmware needs SdFat (.pio/libdeps/uno/SdFat absent)")
            raise Skip(f"firmware {fw} absent (make {'firmware-sd' if sd else 'firmware'})")
        snap = os.path.join(self.workdir("firmware"), "strapdown-sd.elf" if sd else "strapdown.elf")
        if snap not in self._snapshots:
            if os.path.abspath(fw) != os.path.abspath(snap):
                shutil.copyfile(fw, snap)
            self._snapshots.add(snap)
            with open(snap, "rb") as fh:
                self.firmware_used[os.path.basename(snap)] = (
                    fw,
                    hashlib.sha1(fh.read()).hexdigest()[:12],
                    os.path.getmtime(fw),
                )
        return snap


def run_bounded(cmd: Sequence[str], timeout_s: float, cwd=None, input_bytes=None):
    """Run a command with a hard wall timeout; never raises on timeout.

    Returns (returncode or None when killed, stdout bytes, stderr bytes, wall seconds).
    """
    t0 = time.monotonic()
    try:
        p = subprocess.run(list(cmd), cwd=cwd, input=input_bytes, capture_output=True, timeout=timeout_s)
        return p.returncode, p.stdout, p.stderr, time.monotonic() - t0
    except subprocess.TimeoutExpired as exc:
        return None, exc.stdout or b"", exc.stderr or b"", time.monotonic() - t0


def which_tool(name: str) -> Optional[str]:
    return shutil.which(name)


def write_json(path: str, obj) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path + ".tmp", "w") as fh:
        json.dump(obj, fh, indent=1, default=str)
        fh.write("\n")
    os.replace(path + ".tmp", path)


def rows_skip(campaign: str, faults: List[str], reason: str, claim: str = "") -> List[Row]:
    return [Row(campaign=campaign, fault=f, status=SKIP, note=reason, claim=claim) for f in faults]
