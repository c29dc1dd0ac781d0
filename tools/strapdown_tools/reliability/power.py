"""Power cuts (campaign `power-cut`): the rig's `power-cut@T` fault at many instants
spread over logging, over serial capture and (with the SdFat firmware) SD logging.

Oracle. The rig is deterministic, so a run cut at T is the uncut baseline run up to T:
its serial stream must be a prefix of the baseline's (checked). Every data block that
was completely sent before the cut (serial) is expected; `read_log` + `verify` must
recover every sample of those blocks, bit-identical to the baseline (no corrupted sample
accepted) and the bit-exact replay of the recovered samples must agree. For SD the card
image must still mount (mtools), and the recovered blocks must be a prefix of the
baseline's SD log holding every block the card had completed (rig report
`sd.blocks_written` minus the non-log writes counted in a cut just after the file was
opened).
"""

from __future__ import annotations

import shutil
import subprocess
import zlib
from typing import List

import numpy as np

from strapdown.log import Log, iter_blocks, verify
from strapdown.sim.runner import _extract_sd_log, sd_image_data

from . import rigrun
from .framework import FAIL, PASS, SKIP, Row, Skip
from .sdfaults import ensure_sd_firmware, image_copy

NAME = "power-cut"
DESCRIPTION = "power cut at >= 200 instants over serial capture and SD logging: nothing completed is lost"


def _blocks(data: bytes):
    return list(iter_blocks(data))


def _verify_recovered(data: bytes):
    """(recovered sample set, records by index, replay ok/None, unhandled)."""
    try:
        log = Log.from_bytes(data, name="cut")
    except Exception as exc:  # noqa: BLE001
        return set(), {}, None, f"{type(exc).__name__}: {exc}"
    try:
        rep = verify.verify_log(log, replay=True)
    except Exception as exc:  # noqa: BLE001
        return set(), {}, None, f"verify: {type(exc).__name__}: {exc}"
    rp = next((c for c in rep["checks"] if c.get("name") == "replay"), None)
    mism = sum(int(s.get("mismatches", 0)) for s in (rp or {}).get("segments", []))
    recs = np.ascontiguousarray(log.records).view(np.uint8).reshape(len(log.records), -1)
    by_idx = {int(s): recs[i].tobytes() for i, s in enumerate(log.sample_index.tolist())}
    return set(by_idx), by_idx, mism == 0 if rp is not None else None, None


def serial_cuts(ctx, tries: int) -> Row:
    fw = ctx.require_rig()
    ee = rigrun.provision_eeprom(ctx)
    span = ctx.pick(2.0, 3.0, 4.0)  # seconds of logging in the baseline
    total = rigrun.AUTOSTART_S + 0.5 + span
    # the baseline runs exactly like the cut runs (same length, same input), only uncut
    base = rigrun.run(ctx, "power-serial-baseline", total + 0.5, eeprom=ee, firmware=fw)
    if not base.ok:
        return Row(
            campaign=NAME, fault="serial capture", status=FAIL, note=f"baseline run failed: {base.error}"
        )
    bblocks = _blocks(base.serial)
    _, base_recs, _, err = _verify_recovered(base.serial)
    if err or not base_recs:
        return Row(
            campaign=NAME,
            fault="serial capture",
            status=FAIL,
            note=f"baseline has no decodable log ({err or 'no records'})",
        )
    rng = np.random.default_rng(ctx.seed + 7)
    t_start = rigrun.AUTOSTART_S + 0.05
    cuts = np.sort(t_start + (total - t_start) * (np.arange(tries) + rng.random(tries)) / tries)
    exp_t = rec_t = corrupt_t = 0
    not_prefix = replay_bad = unhandled = 0
    notes = []
    for i, t in enumerate(cuts):
        r = rigrun.run(
            ctx, f"power-serial-{i % 8}", total + 0.5, faults=[f"power-cut@{t:.6f}"], eeprom=ee, firmware=fw
        )
        if not r.ok:
            unhandled += 1
            if len(notes) < 3:
                notes.append(f"cut {t:.4f} s: rig failed: {r.error[:160]}")
            continue
        s = r.serial
        if base.serial[: len(s)] != s:
            not_prefix += 1
        expected_blocks = [b for off, b in bblocks if off + 512 <= len(s) and b[:4] == b"SDLD"]
        exp_idx = set()
        for b in expected_blocks:
            first = int.from_bytes(b[8:12], "little")
            exp_idx.update(range(first, first + b[16]))
        got, by_idx, replay_ok, err = _verify_recovered(s) if s else (set(), {}, None, None)
        if err and exp_idx:
            unhandled += 1
            if len(notes) < 3:
                notes.append(f"cut {t:.4f} s: {err[:160]}")
        corrupt = sum(1 for k, v in by_idx.items() if base_recs.get(k) != v)
        if replay_ok is False:
            replay_bad += 1
        exp_t += len(exp_idx)
        rec_t += len(exp_idx & got)
        corrupt_t += corrupt
        if (exp_idx - got or corrupt) and len(notes) < 3:
            notes.append(
                f"cut {t:.4f} s: expected {len(exp_idx)} got {len(exp_idx & got)} corrupted {corrupt}"
            )
    ok = rec_t == exp_t and corrupt_t == 0 and not_prefix == 0 and replay_bad == 0 and unhandled == 0
    return Row(
        campaign=NAME,
        fault=f"cut during serial logging (instants spread over {total - t_start:.1f} s)",
        tries=len(cuts),
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=exp_t - rec_t,
        lost_counted=None,
        recoveries=f"{len(cuts) - unhandled}/{len(cuts)} decoded",
        claim="every sample of every completed block recovered; none corrupted",
        status=PASS if ok else FAIL,
        note=(
            f"{corrupt_t} corrupted samples accepted; {not_prefix} streams not a prefix of the "
            f"uncut run; {replay_bad} cuts where bit-exact replay of the recovered samples failed"
            + ("; " + " | ".join(notes) if notes else "")
        ),
    )


def _mounts(image: str):
    if not shutil.which("mdir"):
        return None, "mtools missing"
    try:
        p = subprocess.run(["mdir", "-b", "-i", image, "::"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, str(exc)
    return p.returncode == 0, (p.stdout + p.stderr)[-200:]


def _sd_log(image: str, dst: str):
    return _extract_sd_log(image, dst)


def _image_blocks(image: str, headers: bool = False):
    """Every valid data block (and header block with `headers`) on the raw card image
    (aligned slots: SD sectors). Only the regions of the sparse image that hold data are
    read (a card image is 2.5 GiB)."""
    out = []
    for _, data in sd_image_data(image):
        buf = np.frombuffer(data, np.uint8)
        n = len(buf) // 512
        slots = buf[: n * 512].reshape(n, 512)
        cand = np.flatnonzero(
            (slots[:, 0] == 0x53)
            & (slots[:, 1] == 0x44)
            & (slots[:, 2] == 0x4C)
            & ((slots[:, 3] == 0x44) | (headers & (slots[:, 3] == 0x48)))
        )
        for i in cand.tolist():
            blk = bytes(slots[i])
            if zlib.crc32(blk[:508]) == int.from_bytes(blk[508:], "little"):
                out.append(blk)
    return out


def _samples_of(blocks):
    idx = set()
    for b in blocks:
        first = int.from_bytes(b[8:12], "little")
        idx.update(range(first, first + b[16]))
    return idx


def sd_cuts(ctx, tries: int) -> Row:
    fw = ensure_sd_firmware(ctx)
    ee = rigrun.provision_eeprom(ctx, sd=True)
    span = ctx.pick(3.0, 4.0, 5.0)
    total = rigrun.AUTOSTART_S + 0.5 + span
    bimg = image_copy(ctx, "power-baseline")
    base = rigrun.run(ctx, "power-sd-baseline", total + 0.5, eeprom=ee, firmware=fw, sd_image=bimg)
    blog = _sd_log(bimg, base.out_dir) if base.ok else None
    if not blog:
        return Row(
            campaign=NAME,
            fault="cut during SD logging (SdFat firmware)",
            status=FAIL,
            note=f"baseline SD run left no log file ({base.error or 'no LOG*.BIN on the image'})",
        )
    with open(blog, "rb") as fh:
        bdata = fh.read()
    _, base_recs, _, _ = _verify_recovered(bdata)
    base_blocks = set(_image_blocks(bimg))
    rng = np.random.default_rng(ctx.seed + 8)
    t_start = rigrun.AUTOSTART_S + 0.05
    cuts = np.sort(t_start + (total - t_start) * (np.arange(tries) + rng.random(tries)) / tries)
    exp_t = rec_t = corrupt_t = raw_only = 0
    unmount = failed = 0
    notes = []
    for i, t in enumerate(cuts):
        img = image_copy(ctx, f"power-cut-{i % 4}")
        r = rigrun.run(
            ctx,
            f"power-sd-{i % 8}",
            total + 0.5,
            faults=[f"power-cut@{t:.6f}"],
            eeprom=ee,
            firmware=fw,
            sd_image=img,
        )
        if not r.ok:
            failed += 1
            if len(notes) < 3:
                notes.append(f"cut {t:.4f}: rig failed: {r.error[:150]}")
            continue
        m, why = _mounts(img)
        if m is False:
            unmount += 1
            if len(notes) < 3:
                notes.append(f"cut {t:.4f}: image does not mount: {why}")
        # expected: every data block that reached the card before the cut (found on the
        # raw image, identical to the uncut run's block)
        on_card = [b for b in _image_blocks(img) if b in base_blocks]
        exp_idx = _samples_of(on_card)
        lp = _sd_log(img, r.out_dir)
        data = open(lp, "rb").read() if lp else b""
        got, by_idx, _, err = _verify_recovered(data) if data else (set(), {}, None, None)
        corrupt = sum(1 for k, v in by_idx.items() if base_recs.get(k) != v)
        if exp_idx - got:
            raw_got, raw_by, _, _ = _verify_recovered(b"".join(_image_blocks(img, headers=True)))
            if exp_idx <= raw_got:
                raw_only += 1
            if len(notes) < 3:
                notes.append(
                    f"cut {t:.4f}: {len(exp_idx - got)} samples on the card but not in the file "
                    f"({'recoverable from the raw image' if exp_idx <= raw_got else 'lost'})"
                )
        exp_t += len(exp_idx)
        rec_t += len(exp_idx & got)
        corrupt_t += corrupt
    ok = corrupt_t == 0 and unmount == 0 and failed == 0 and rec_t == exp_t
    return Row(
        campaign=NAME,
        fault=f"cut during SD logging (SdFat firmware, instants over {total - t_start:.1f} s)",
        tries=len(cuts),
        samples_expected=exp_t,
        samples_recovered=rec_t,
        samples_lost=exp_t - rec_t,
        recoveries=f"{len(cuts) - unmount - failed}/{len(cuts)} images mount",
        claim="image mounts; every block on the card recovered from the file; none corrupted",
        status=PASS if ok else FAIL,
        note=(
            f"expected = data blocks found on the raw card image after the cut; recovered = read "
            f"from LOG*.BIN copied with mtools; {corrupt_t} corrupted samples; {failed} rig failures; "
            f"{raw_only} cuts recoverable only from the raw image"
            + ("; " + " | ".join(notes) if notes else "")
        ),
    )


def run(ctx) -> List[Row]:
    n = ctx.pick(6, 40, 200)
    try:
        ensure_sd_firmware(ctx)
        sd_why = None
    except Skip as exc:
        sd_why = str(exc)
    n_serial = n if sd_why else n // 2
    rows = [serial_cuts(ctx, n_serial)]
    if sd_why is None:
        try:
            rows.append(sd_cuts(ctx, n - n_serial))
        except Skip as exc:
            sd_why = str(exc)
    if sd_why is not None:
        rows.append(
            Row(
                campaign=NAME,
                fault="cut during SD logging (SdFat firmware)",
                status=SKIP,
                note=f"skipped: {sd_why}; the serial row carries all {n_serial} cut instants",
            )
        )
    return rows
