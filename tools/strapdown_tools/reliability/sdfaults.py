"""SD card faults (campaign `sd-faults`, SdFat firmware with backend `both`): stall sweep
10 ms .. 1 s, card absent at boot, removed mid-run, card full, write errors.

Expected: no sample lost up to the stall the design claims (250 ms at 250 Hz: the
MPU-6050 FIFO holds 85 samples = 340 ms); beyond it, samples missing from the log equal
the firmware's lost counter exactly (never silent); the firmware keeps running (no
crash, no watchdog reset) and keeps streaming on serial.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import List

import numpy as np

from strapdown.sim.runner import _extract_sd_log, copy_sd_image, make_sd_image

from . import rigrun
from .framework import FAIL, PASS, Row, Skip

NAME = "sd-faults"
DESCRIPTION = "SD stall sweep 10 ms-1 s, card absent/removed/full, write errors"
DESIGN_STALL_MS = 250


def ensure_sd_firmware(ctx) -> str:
    """The SdFat firmware; built visibly with `make firmware-sd` when SdFat is present."""
    if ctx.firmware_sd:
        return ctx.require_rig(sd=True)
    if not ctx.sdfat_present:
        raise Skip(
            "SdFat absent (.pio/libdeps/uno/SdFat is git-ignored and not in CI): "
            "SD campaigns need `make firmware-sd`"
        )
    elf = ctx.firmware_sd_elf
    src = [os.path.join(ctx.root, "firmware", d) for d in ("src", os.path.join("lib", "strapdown"))]
    newest = max(
        (os.path.getmtime(os.path.join(dp, f)) for d in src for dp, _, fs in os.walk(d) for f in fs),
        default=0,
    )
    if ctx.level == "short":  # make test: use what `make firmware-sd` built
        if not os.path.exists(elf):
            raise Skip(
                f"{os.path.relpath(elf, ctx.root)} not built (make firmware-sd); the short "
                "campaign never builds it"
            )
        return ctx.require_rig(sd=True)
    if not os.path.exists(elf) or os.path.getmtime(elf) < newest:
        ctx.say(
            f"   {os.path.relpath(elf, ctx.root)} missing or older than its sources: running `make firmware-sd`"
        )
        p = subprocess.run(
            ["make", "--no-print-directory", "-C", ctx.root, "firmware-sd"],
            stdout=sys.stderr,
            stderr=sys.stderr,
            timeout=900,
        )
        if p.returncode != 0 or not os.path.exists(elf):
            raise Skip(f"`make firmware-sd` failed (exit {p.returncode})")
    return ctx.require_rig(sd=True)


def clean_image(ctx) -> str:
    p = os.path.join(ctx.workdir("sd"), "clean.img")
    if not os.path.exists(p):
        make_sd_image(Path(p))
    return p


def image_copy(ctx, tag) -> str:
    p = os.path.join(ctx.workdir("sd"), f"{tag}.img")
    return copy_sd_image(clean_image(ctx), p)


def sd_log_stats(image, out_dir):
    lp = _extract_sd_log(Path(image), out_dir)
    return rigrun.log_stats(lp) if lp else rigrun.LogStats(), lp


def one(ctx, tag, seconds, faults, fw, ee, sd=True, image=True):
    img = image_copy(ctx, tag) if image else None
    r = rigrun.run(ctx, tag, seconds, faults=faults, eeprom=ee, firmware=fw, sd=sd and not img, sd_image=img)
    out = {
        "r": r,
        "why": [],
        "serial": rigrun.log_stats(r.serial) if r.ok else rigrun.LogStats(),
        "sd": rigrun.LogStats(),
        "sd_path": None,
    }
    if not r.ok:
        out["why"].append(f"rig: {r.error[:200]}")
        return out
    if r.report.get("crashed"):
        out["why"].append("crashed")
    if int(r.report.get("resets", 0) or 0):
        out["why"].append(f"{r.report['resets']} resets (watchdog)")
    if img:
        out["sd"], out["sd_path"] = sd_log_stats(img, r.out_dir)
    s = out["serial"]
    if s.records == 0:
        out["why"].append("serial stream stopped (no records)")
    if s.lost != s.lost_counted:
        out["why"].append(f"serial: {s.lost} missing, firmware counted {s.lost_counted} (silent)")
    if s.silent_lost:
        out["why"].append(
            f"serial: ~{s.silent_lost} samples passed on the MCU clock without an index (silent)"
        )
    d = out["sd"]
    if d.silent_lost:
        out["why"].append(f"sd: ~{d.silent_lost} samples passed on the MCU clock without an index (silent)")
    if d.records and d.lost != d.lost_counted:
        out["why"].append(f"sd: {d.lost} missing, firmware counted {d.lost_counted} (silent)")
    return out


def _first_log_lba(image: str):
    """Card block of the log's header block on a raw image (None when absent)."""
    if not os.path.exists(image):
        return None
    buf = np.memmap(image, np.uint8, "r")
    n = len(buf) // 512
    slots = buf[: n * 512].reshape(n, 512)
    hit = np.flatnonzero(
        (slots[:, 0] == 0x53) & (slots[:, 1] == 0x44) & (slots[:, 2] == 0x4C) & (slots[:, 3] == 0x48)
    )
    return int(hit[0]) if len(hit) else None


def run(ctx) -> List[Row]:
    fw = ensure_sd_firmware(ctx)
    ee = rigrun.provision_eeprom(ctx, sd=True)
    t_fault = rigrun.AUTOSTART_S + 1.0
    rows = []
    # reference run without a fault: also tells where the log file starts on the card
    o = one(ctx, "sd-reference", t_fault + 1.5, [], fw, ee)
    ref_img = os.path.join(ctx.workdir("sd"), "sd-reference.img")
    first_lba = _first_log_lba(ref_img)
    d = o["sd"]
    why = list(o["why"])
    if not d.records:
        why.append("no SD log")
    if d.lost or o["serial"].lost:
        why.append(f"{max(d.lost, o['serial'].lost)} samples lost without a fault")
    rows.append(
        Row(
            campaign=NAME,
            fault="no fault (reference, SD + serial)",
            tries=1,
            **d.row_counts(),
            recoveries=None,
            claim="no loss on SD and serial",
            status=PASS if not why else FAIL,
            note=f"log file starts at card block {first_lba}; " + "; ".join(why),
        )
    )
    stalls = ctx.pick(
        [100, 250, 500],
        [10, 50, 100, 200, 250, 300, 500, 1000],
        [10, 25, 50, 100, 150, 200, 250, 275, 300, 400, 500, 750, 1000],
    )
    reps = ctx.pick(1, 1, 3)
    for ms in stalls:
        agg = {"exp": 0, "rec": 0, "lost": 0, "cnt": 0, "ok": 0, "why": []}
        for i in range(reps):
            o = one(
                ctx,
                f"sd-stall-{ms}-{i}",
                t_fault + ms / 1000 + 1.5,
                [f"sd-stall@{t_fault + 0.1 * i:.3f}+{ms}"],
                fw,
                ee,
            )
            d = o["sd"]
            why = list(o["why"])
            if not d.records:
                why.append("no SD log")
            if ms <= DESIGN_STALL_MS and (d.lost or o["serial"].lost):
                why.append(
                    f"{max(d.lost, o['serial'].lost)} samples lost at a {ms} ms stall (design: none up to "
                    f"{DESIGN_STALL_MS} ms)"
                )
            agg["exp"] += d.expected
            agg["rec"] += d.recovered
            agg["lost"] += d.lost
            agg["cnt"] += d.lost_counted
            agg["ok"] += not why
            agg["why"] += why
        rows.append(
            Row(
                campaign=NAME,
                fault=f"SD write stall {ms} ms",
                tries=reps,
                samples_expected=agg["exp"],
                samples_recovered=agg["rec"],
                samples_lost=agg["lost"],
                lost_counted=agg["cnt"],
                recoveries=f"{agg['ok']}/{reps}",
                claim=("no loss" if ms <= DESIGN_STALL_MS else "loss counted exactly, serial goes on"),
                status=PASS if agg["ok"] == reps else FAIL,
                note="; ".join(dict.fromkeys(agg["why"]))[:400],
            )
        )
    specials = [
        ("card absent at boot", ["sd-absent"], "serial logs, error reported"),
        (
            "card removed mid-run",
            [f"sd-remove@{t_fault:.3f}"],
            "serial goes on; SD part up to removal intact",
        ),
        ("card full", ["sd-full:{full}"], "SD stops with error flag; serial goes on"),
        ("write errors x3", [f"sd-write-error@{t_fault:.3f}x3"], "flagged; serial goes on"),
    ]
    for label, faults, claim in specials:
        # card capacity ends 40 blocks (400 samples, 1.6 s) into the log file
        full_blocks = (first_lba or 8192) + 40
        faults = [f.format(full=full_blocks) for f in faults]
        # without a card, boot and `start` each wait SdSpiCard's 2 s init timeout
        # (docs/firmware.md "SD backend"): that row runs 4 s longer
        extra_s = 4.0 if label == "card absent at boot" else 0.0
        o = one(ctx, "sd-" + label.replace(" ", "-"), t_fault + 2.0 + extra_s, faults, fw, ee)
        why = list(o["why"])
        s = o["serial"]
        if label == "card absent at boot" and not rigrun.lines_with(o["r"].serial, "# card: none"):
            why.append("no message about the missing card")
        if label == "card full":
            if o["sd"].records > 400:
                why.append(f"{o['sd'].records} records on a card that holds 400")
            if s.records and s.last_index < o["sd"].last_index + 100:
                why.append("serial did not go on after the card was full")
        if (
            label != "card absent at boot"
            and s.records
            and not (s.status_flags & (1 << 3))
            and label != "card full"
        ):
            why.append("no STORAGE_ERROR block flag on serial")
        rows.append(
            Row(
                campaign=NAME,
                fault=label,
                tries=1,
                **s.row_counts(),
                recoveries="1/1" if not why else "0/1",
                claim=claim,
                status=PASS if not why else FAIL,
                note=(
                    f"serial stream: {s.records} records; SD log: {o['sd'].records} records; "
                    + "; ".join(why)
                )[:500],
            )
        )
    return rows
