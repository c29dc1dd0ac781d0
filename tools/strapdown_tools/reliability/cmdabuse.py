"""Command interface on the running firmware (campaign `commands`), plus the core-level
gtest of sd_cmd / sd_params under random input (tests/native/test_reliability_cmd).

Rig part: random bytes, over-long lines and invalid values sent over the UART before
and while logging. Expected: one clear reply (`ok ...` / `err ...`) per line, no crash,
no reset, logging goes on without loss, and the EEPROM left valid (the next boot prints
no EEPROM warning and still has the provisioned settings). Corrupted EEPROM images
(bit flips, erased, zeroed, torn write) must boot with the defaults and a warning.
"""

from __future__ import annotations

import os
from typing import List

import numpy as np

from . import rigrun
from .framework import FAIL, PASS, SKIP, Row, Skip
from .wrap import run_gtest

NAME = "commands"
DESCRIPTION = "random bytes, over-long lines, invalid values, corrupted EEPROM: clear replies, no crash"

INVALID = [
    "set rate_hz 0",
    "set rate_hz 333",
    "set alpha 1.5",
    "set alpha 0.123456",
    "set kf_r 0",
    "set taps 17",
    "set declination_deg 999",
    "set baud 9600",
    "set backend none",
    "set gyro_range_dps 300",
    "set nosuch 1",
    "set",
    "frobnicate",
    "preset fast",
    "calibrate wobble",
    "get nosuch",
    "set rate_hz 99999999999999999999",
]


def abuse_script(rng, t0: float, n_lines: int):
    """uart-in lines (rig format '@t text') and the number of replies expected."""
    lines, expect = [], 0
    t = t0
    for _ in range(n_lines):
        t += 0.008
        r = rng.random()
        if r < 0.35:
            body = "".join(
                f"\\x{int(b):02x}"
                for b in rng.integers(0, 256, int(rng.integers(1, 40)))
                if b not in (0x0A, 0x0D)
            )
        elif r < 0.55:
            body = "x" * int(rng.integers(49, 300))  # over-long (48 max)
        elif r < 0.8:
            body = INVALID[int(rng.integers(0, len(INVALID)))]
        else:
            body = "".join(
                chr(int(c))
                for c in rng.integers(33, 127, int(rng.integers(1, 40)))
                if chr(int(c)) not in "\\@"
            )
        if not body.replace("\\x20", "").replace("\\x09", "").strip(" \t"):
            continue  # an empty line gets no reply
        lines.append(f"@{t:.3f} {body}")
        expect += 1
    return lines, expect, t


def rig_abuse(ctx, tries: int) -> Row:
    fw = ctx.require_rig()
    ee = rigrun.provision_eeprom(ctx)
    rng = np.random.default_rng(ctx.seed + 31)
    n_lines = ctx.pick(40, 120, 250)
    ok_runs = 0
    why_all = []
    exp_t = rec_t = lost_t = cnt_t = 0
    replies_t = expect_t = 0
    for i in range(tries):
        # before logging: one reply per line (the first byte cancels the autostart, so the
        # run is started by `start` after the mark); while logging: the 512-byte block
        # transmissions delay the reader, so fast input may overrun the RX buffer: every
        # reply must still be clear and no damaged line may change a setting
        n_pre = min(n_lines // 2, 60)  # what fits before autostart
        pre, e1, t_pre = abuse_script(rng, 0.2, n_pre)
        post, e2, t_end = abuse_script(rng, rigrun.AUTOSTART_S + 0.3, n_lines - n_pre)
        if t_pre > rigrun.AUTOSTART_S - 0.2:
            why_all.append("abuse script too long for the pre-logging window")
        mark = "get autostart_s"
        tail = [f"@{t_end + 0.3:.3f} {mark}"]  # after a quiet pause
        seconds = t_end + 0.9
        r = rigrun.run(
            ctx,
            f"cmd-abuse-{i % 4}",
            seconds,
            eeprom=ee,
            firmware=fw,
            uart_lines=pre + [f"@{t_pre + 0.1:.3f} {mark}", f"@{t_pre + 0.2:.3f} start"] + post + tail,
        )
        why = []
        if not r.ok:
            why.append(f"rig: {r.error[:200]}")
        else:
            rep = r.report
            if rep.get("crashed"):
                why.append("crashed")
            if int(rep.get("resets", 0) or 0):
                why.append(f"{rep['resets']} resets")
            lines = rigrun.text_lines(r.serial)
            finals = [l for l in lines if l.startswith(("ok", "err"))]
            unclear = [l for l in lines if not l.startswith(("ok", "err", "#"))]
            want = f"ok autostart_s {rigrun.AUTOSTART_S}"
            marks = [k for k, l in enumerate(finals) if l == want]
            got_pre = marks[0] if marks else -1
            replies_t += len(finals)
            expect_t += e1 + e2 + 3
            if got_pre >= 0 and got_pre != e1:
                why.append(f"before logging: {got_pre} ok/err replies for {e1} lines")
            if len(finals) > e1 + e2 + 3:
                why.append(f"{len(finals)} replies for {e1 + e2 + 3} lines (more than one per line)")
            merged = e1 + e2 + 3 - len(finals)
            if merged > 0:
                why_all.append(
                    f"{merged} lines while logging got no reply of their own (RX overrun "
                    f"merged them; firmware rx overruns are not reported to the parser)"
                )
            if unclear:
                why.append(f"unclear reply lines: {unclear[:3]}")
            changed = [l for l in finals if l.startswith("ok autostart_s") and l != want]
            if changed:
                why.append(f"settings changed by the abuse: {changed[:2]}")
            elif len(marks) < 2 or finals[-1] != want:
                why.append(
                    f"the last line (`{mark}` after a 0.3 s pause) was answered "
                    f"'{finals[-1] if finals else None}': its line was merged with the one before "
                    f"(RX overrun dropped that line's end)"
                )
            st = rigrun.log_stats(r.serial)
            exp_t += st.expected
            rec_t += st.recovered
            lost_t += st.lost
            cnt_t += st.lost_counted
            if st.records == 0:
                why.append("logging did not run")
            if st.lost or st.silent_lost:
                why.append(f"{st.lost} samples lost (+{st.silent_lost} silently) while commands were abused")
            # the EEPROM left behind must boot clean (no warning) with the provisioned values
            ee_after = os.path.join(r.out_dir, "eeprom.bin")
            r2 = rigrun.run(
                ctx,
                f"cmd-reboot-{i % 4}",
                0.6,
                firmware=fw,
                uart_lines=["@0.3 get autostart_s"],
                eeprom=ee_after,
            )
            warn = rigrun.eeprom_warnings(r2.serial)
            got = [l for l in rigrun.text_lines(r2.serial) if l.startswith("ok autostart_s")]
            if warn:
                why.append(f"EEPROM left invalid: {warn[0]}")
            if got != [want]:
                why.append(f"after reboot: {got}")
        ok_runs += not why
        why_all += why
    return Row(
        campaign=NAME,
        fault=f"random bytes, over-long lines, invalid values ({n_lines} lines/run, "
        "before and while logging)",
        tries=tries,
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=lost_t,
        lost_counted=cnt_t,
        recoveries=f"{ok_runs}/{tries}",
        claim="one clear reply per line; no crash; settings and EEPROM valid; no loss",
        status=PASS if ok_runs == tries else FAIL,
        note=f"{replies_t} replies for {expect_t} lines; " + "; ".join(dict.fromkeys(why_all))[:500],
    )


def _corrupt(kind, img: bytearray, rng):
    if kind == "bit flips":
        for _ in range(3):
            i = int(rng.integers(0, 128))
            img[i] ^= 1 << int(rng.integers(0, 8))
    elif kind == "erased":
        img[0:128] = b"\xff" * 128
    elif kind == "zeroed":
        img[0:128] = b"\x00" * 128
    elif kind == "torn write":
        cut = int(rng.integers(8, 120))
        img[cut:128] = bytes(int(x) for x in rng.integers(0, 256, 128 - cut))
    return img


def rig_eeprom(ctx) -> Row:
    fw = ctx.require_rig()
    ee = rigrun.provision_eeprom(ctx)
    rng = np.random.default_rng(ctx.seed + 41)
    kinds = ["bit flips", "erased", "zeroed", "torn write"]
    ok = 0
    why_all = []
    for i, kind in enumerate(kinds):
        img = bytearray(open(ee, "rb").read())
        _corrupt(kind, img, rng)
        p = os.path.join(ctx.workdir("eeprom"), f"corrupt-{i}.bin")
        with open(p, "wb") as fh:
            fh.write(img)
        r = rigrun.run(
            ctx,
            f"eeprom-{i}",
            0.8,
            eeprom=p,
            firmware=fw,
            uart_lines=["@0.4 get autostart_s", "@0.45 get rate_hz"],
        )
        why = []
        if not r.ok:
            why.append(f"rig: {r.error[:200]}")
        else:
            warn = rigrun.eeprom_warnings(r.serial)
            got = [l for l in rigrun.text_lines(r.serial) if l.startswith(("ok autostart_s", "ok rate_hz"))]
            if not warn:
                why.append(f"{kind}: no EEPROM warning")
            if got != ["ok autostart_s 5", "ok rate_hz 250"]:
                why.append(f"{kind}: not the defaults: {got}")
            if r.report.get("crashed") or int(r.report.get("resets", 0) or 0):
                why.append(f"{kind}: crash/reset")
        ok += not why
        why_all += why
    return Row(
        campaign=NAME,
        fault="corrupted EEPROM (bit flips, erased, zeroed, torn write)",
        tries=len(kinds),
        recoveries=f"{ok}/{len(kinds)} booted with defaults + warning",
        claim="defaults with a warning",
        status=PASS if ok == len(kinds) else FAIL,
        note="; ".join(why_all)[:500],
    )


def run(ctx) -> List[Row]:
    rows = [
        run_gtest(
            ctx,
            "test_reliability_cmd",
            NAME,
            "core: sd_cmd/sd_params with random lines, raw bytes, over-long lines, invalid values, "
            "corrupted EEPROM images (gtest)",
            "one reply per line; params/EEPROM never invalid; corruption -> defaults",
        )
    ]
    try:
        rows.append(rig_abuse(ctx, ctx.pick(1, 3, 6)))
        rows.append(rig_eeprom(ctx))
    except Exception as exc:  # noqa: BLE001 - Skip included
        if isinstance(exc, Skip):
            rows.append(Row(campaign=NAME, fault="on the firmware (rig)", status=SKIP, note=str(exc)))
        else:
            raise
    return rows
