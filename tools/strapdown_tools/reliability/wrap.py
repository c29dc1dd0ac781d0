"""Counter wrap (campaign `counter-wrap`).

* core: every counter of sd_acq / sd_log started near its wrap or saturation point
  (tests/native/test_reliability_wrap: micros() deadlines, sensor retry, BMP180
  sequencer, sample index and lost counter across 2^32 and 2^31, uint16 counters);
* host: logs whose MCU microsecond clock (71.6 min) or sample index (2^32) wraps inside
  the log, through read_log and verify;
* rig, clock preset (every level): a firmware variant built with
  `-DSD_CLOCK_START_US=2^32 - 5 s` (firmware/src/clock.cpp; its own folder
  build/firmware-wrap) starts its micros() 5 s before the wrap, so ~10 s of logging at
  250 Hz over serial cross it (and the Timer1 overflow counter's own uint16 wrap); the
  EEPROM boot counter is preset so the run number is 2^32 - 1 (block field 0xFFFF).
  Checked with `strapdown verify` and against the same run of the normal firmware:
  timestamps monotonic, intervals 4 ms within the MPU clock's ppm, nothing lost, the
  sample count equal to the MPU's data-ready pulses and to rate x duration.
* rig, real time (long campaign only, when the rig is fast enough): the unmodified
  firmware logging across its micros() wrap, > 2^32 us = 4294.97 s of simulated time.

The block sequence number, the sample index and the lost counter start at 0 with every
run (docs/log-format.md §4) and only grow with logged samples: they reach 2^32 after 2^32
blocks (5.4 years) / samples (198 days at 250 Hz); the firmware offers no way to start
them elsewhere (and seq 0 marks the first block), so their wrap is covered in the core
(gtest: sd_acq/sd_log arithmetic across 2^32) and in the host reader (logs built with the
counters near 2^32), not on the rig. The FIFO-overflow counter saturates (gtest).
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import io
import os
import re
import shutil
import struct
from typing import List

import numpy as np

from strapdown import cli
from strapdown.log import Log, verify
from strapdown.log import format as lf
from strapdown.log import writer as logwriter

from . import rigrun
from .framework import FAIL, PASS, SKIP, Row, Skip, run_bounded

NAME = "counter-wrap"
DESCRIPTION = "32-bit us clock, sample index and every other counter started near their wrap"

WRAP_S = 2**32 / 1e6  # 4294.967296 s = 71.58 min
#: clock-preset variant: micros() starts this long before its 2^32 us wrap
PRESET_BEFORE_WRAP_US = 5_000_000
PRESET_START_US = (1 << 32) - PRESET_BEFORE_WRAP_US  # 0xFFB3B4C0
PRESET_MPU_PPM = 100.0  # MPU sample clock 100 ppm fast: the intervals must show it
PRESET_RUN_NUMBER = 0xFFFFFFFF  # boot counter preset: run number at its uint32 maximum
EEPROM_BOOT_COUNT_ADDR = 1020  # firmware/src/main.cpp SD_EEPROM_BOOT_COUNT_ADDR (uint32 LE)
INTERVAL_TOL_US = 16.0  # per-block interval vs 10 MPU periods: 4 us clock resolution
# + interrupt latency of the data-ready edge
SHIFT_TOL_US = 200  # preset run vs the normal firmware's run, beyond the preset


def _core_dir(ctx):
    return os.path.join(ctx.root, "firmware", "lib", "strapdown")


def gtest_binary(ctx, name):
    """build/native/NAME when it is newer than its sources, else compile it (bounded)."""
    src_dir = os.path.join(ctx.root, "tests", "native", name)
    srcs = glob.glob(os.path.join(src_dir, "*.cpp"))
    core = glob.glob(os.path.join(_core_dir(ctx), "*.cpp"))
    if not srcs:
        return None, f"{src_dir} missing"
    newest = max(os.path.getmtime(p) for p in srcs + core + glob.glob(os.path.join(_core_dir(ctx), "*.h")))
    cand = os.path.join(ctx.build, "native", name)
    if os.path.exists(cand) and os.path.getmtime(cand) >= newest:
        return cand, ""
    out = os.path.join(ctx.workdir("gtest"), name)
    if os.path.exists(out) and os.path.getmtime(out) >= newest:
        return out, ""
    cmd = (
        ["g++", "-std=gnu++11", "-O1", "-fno-exceptions", "-I", _core_dir(ctx)]
        + srcs
        + core
        + ["-lgtest", "-lpthread", "-o", out]
    )
    rc, so, se, _ = run_bounded(cmd, 300)
    if rc != 0:
        return None, f"compile failed: {se.decode(errors='replace')[-400:]}"
    return out, ""


def run_gtest(ctx, name, campaign, fault, claim) -> Row:
    exe, why = gtest_binary(ctx, name)
    if not exe:
        return Row(
            campaign=campaign, fault=fault, status=FAIL if "compile" in why else SKIP, note=why, claim=claim
        )
    rc, so, se, dt = run_bounded([exe, "--gtest_brief=1"], 120)
    text = so.decode(errors="replace")
    m = re.search(r"(\d+) tests? from \d+ test suites? ran", text)
    n = int(m.group(1)) if m else 0
    failed = re.findall(r"\[  FAILED  \] (\S+)", text)
    ok = rc == 0 and n > 0
    return Row(
        campaign=campaign,
        fault=fault,
        tries=n,
        recoveries=f"{n - len(set(failed))}/{n} tests pass",
        claim=claim,
        status=PASS if ok else FAIL,
        note=(
            f"{exe}"
            + (f"; failed: {', '.join(sorted(set(failed)))}" if failed else "")
            + ("; timed out" if rc is None else "")
        ),
    )


def host_wrap(ctx) -> List[Row]:
    rows = []
    n = 400
    recs = logwriter.make_records(n, seed=ctx.seed)
    cases = {
        "MCU us clock wraps inside the log (71.6 min)": [
            dict(first=0, t0_us=(1 << 32) - int(k * 4000) - 777) for k in range(0, 100, 7)
        ],
        "sample index wraps at 2^32 inside the log": [
            dict(first=(1 << 32) - k, t0_us=123456) for k in (1, 5, 10, 11, 37, 200)
        ],
    }
    for label, variants in cases.items():
        exp = rec = 0
        why = []
        for v in variants:
            d = logwriter.make_log(recs, sample_index=np.arange(n) + v["first"], t0_us=v["t0_us"])
            log = Log.from_bytes(d)
            exp += n
            rec += len(np.unique(log.sample_index))
            t = log.time_s
            dt = np.diff(t)
            if not (np.all(dt > 0) and np.allclose(dt, 1 / 250.0, rtol=1e-3)):
                why.append(
                    f"time axis not continuous (first {v['first']}, t0 {v['t0_us']}): "
                    f"min step {dt.min():.6g} s"
                )
            di = np.diff(log.sample_index)
            if not np.all(di == 1):
                why.append(f"sample index not continuous across the wrap (jump {int(di.min())})")
            rep = verify.verify_log(log, replay=False)
            bad = [c["name"] for c in rep["checks"] if c.get("ok") is False]
            if bad:
                why.append(f"verify fails {bad}")
        rows.append(
            Row(
                campaign=NAME,
                fault=f"host: {label}",
                tries=len(variants),
                samples_expected=exp,
                samples_recovered=rec,
                samples_lost=exp - rec,
                recoveries=None,
                claim="read_log/verify: continuous index and time, no false gap",
                status=PASS if not why else FAIL,
                note="; ".join(dict.fromkeys(why))[:500]
                + (
                    " (2^32 samples = 198 days at 250 Hz, 49.7 days at 1 kHz)"
                    if "index" in label and why
                    else ""
                ),
            )
        )
    # the data-block sequence number (uint32) wrapping: blocks built one by one
    exp = rec = 0
    why = []
    for start in ((1 << 32) - 1, (1 << 32) - 3, (1 << 32) - 20):
        blocks = [logwriter.header_block()]
        for k in range(40):
            blocks.append(
                logwriter.data_block(
                    recs[10 * k : 10 * k + 10],
                    seq=(start + k) & 0xFFFFFFFF,
                    first_sample_index=10 * k,
                    mcu_time_us=1000 + 40000 * k,
                    block_type=lf.BLOCK_END if k == 39 else lf.BLOCK_DATA,
                )
            )
        log = Log.from_bytes(b"".join(blocks))
        exp += 400
        rec += len(np.unique(log.sample_index))
        integ = log.integrity
        if integ.sequence_gaps or integ.sequence_reorders or integ.duplicate_blocks:
            why.append(
                f"seq from {start}: gaps {integ.sequence_gaps[:2]} reorders {integ.sequence_reorders[:2]}"
            )
        # a log starting at seq != 0 lacks the run's first blocks: that (and only that) must be flagged
        if integ.missing_first_blocks != start:
            why.append(f"seq from {start}: reader reports {integ.missing_first_blocks} missing first blocks")
        rep = verify.verify_log(log, replay=False)
        bad = [c["name"] for c in rep["checks"] if c.get("ok") is False]
        seq_c = [c for c in rep["checks"] if c["name"] == "sequence"][0]
        if bad != ["sequence"] or seq_c.get("sequence_gaps") or seq_c.get("missing_first_blocks") != start:
            why.append(f"verify fails {bad} (expected only `sequence`, for the missing start)")
    rows.append(
        Row(
            campaign=NAME,
            fault="host: block sequence number wraps at 2^32 inside the log",
            tries=3,
            samples_expected=exp,
            samples_recovered=rec,
            samples_lost=exp - rec,
            claim="no false gap / reorder; the missing start (seq != 0) flagged",
            status=PASS if not why else FAIL,
            note="; ".join(dict.fromkeys(why))[:400]
            + (" (2^32 blocks = 5.4 years at 250 Hz)" if why else ""),
        )
    )
    return rows


def rig_wrap(ctx) -> Row:
    """The firmware logging across its own micros() wrap: > 4295 s of simulated time."""
    fw = ctx.require_rig()
    ee = rigrun.provision_eeprom(ctx)
    seconds = WRAP_S + 20.0
    probe = rigrun.run(ctx, "micros-wrap-speed", 4.0, eeprom=ee, firmware=fw)
    speed = float(probe.report.get("speed_ratio") or 0.0) if probe.ok else 0.0
    budget_s = 45 * 60
    if speed <= 0 or seconds / speed > budget_s:
        raise Skip(
            f"needs {seconds:.0f} s of simulated time: {seconds / max(speed, 1e-9) / 60:.0f} min at the "
            f"rig speed measured now ({speed:.2f} sim s per wall s), over the {budget_s // 60} min budget; "
            "the clock-preset row (-DSD_CLOCK_START_US) covers the wrap in seconds"
        )
    r = rigrun.run(ctx, "micros-wrap", seconds, eeprom=ee, firmware=fw, timeout_s=3 * 3600)
    if not r.ok:
        return Row(
            campaign=NAME,
            fault="rig: firmware logs across its micros() wrap (71.6 min run)",
            tries=1,
            status=FAIL,
            note=f"rig: {r.error[:300]}",
        )
    st = rigrun.log_stats(r.log_path or r.serial)
    why = []
    if st.lost or st.lost_counted or st.silent_lost:
        why.append(f"{st.lost} lost, {st.lost_counted} counted, ~{st.silent_lost} silently")
    log = st.log
    if log is not None and st.records:
        t = rigrun.record_times_s(log)
        fl = log.records["flags"].astype(np.int64)
        after = t > WRAP_S + 1.0
        for nm, bit in (("mag", 1), ("baro", 4)):
            if not np.any(fl[after] & bit):
                why.append(f"no fresh {nm} reading after the wrap")
        if np.any(np.diff(t) <= 0):
            why.append("record times not monotonic across the wrap")
    else:
        why.append("no log")
    if r.report.get("resets"):
        why.append(f"{r.report['resets']} resets")
    return Row(
        campaign=NAME,
        fault="rig: firmware logs across its micros() wrap (71.6 min run)",
        tries=1,
        **st.row_counts(),
        recoveries=None,
        claim="no loss, sensors keep updating",
        status=PASS if not why else FAIL,
        note=f"{r.sim_s:.0f} s simulated in {r.wall_s:.0f} s; " + "; ".join(why),
    )


def build_wrap_firmware(ctx, start_us: int = PRESET_START_US) -> str:
    """The clock-preset firmware in its own folder (build/firmware-wrap), built with the
    normal firmware rules (firmware/firmware.mk FW_EXTRA_DEFS). Raises Skip without the
    AVR toolchain, RuntimeError when the build fails."""
    if not shutil.which("avr-g++") or not shutil.which("make"):
        raise Skip("avr-g++ / make not installed: cannot build the clock-preset firmware")
    out = os.path.join(ctx.build, "firmware-wrap")
    elf = os.path.join(out, "strapdown.elf")
    # the ELF target, not `firmware`: no flash-size gate for a test-only variant (it is a
    # few bytes larger than the shipped image; the rig's ATmega328P has the full 32 KB)
    cmd = [
        "make",
        "-C",
        ctx.root,
        "--no-print-directory",
        f"FW_OUT={out}",
        f"FW_EXTRA_DEFS=-DSD_CLOCK_START_US={start_us:#x}UL",
        elf,
    ]
    stamp = os.path.join(out, "clock-start-us.txt")
    if os.path.exists(stamp) and open(stamp).read().strip() != f"{start_us:#x}":
        shutil.rmtree(out, ignore_errors=True)  # other start value: rebuild everything
    rc, so, se, _ = run_bounded(cmd, 600)
    if rc != 0 or not os.path.exists(elf):
        raise RuntimeError(
            f"building the clock-preset firmware failed ({' '.join(cmd)}): "
            f"{(se or so).decode(errors='replace')[-400:]}"
        )
    os.makedirs(out, exist_ok=True)
    with open(stamp, "w") as fh:
        fh.write(f"{start_us:#x}\n")
    return elf


def _preset_eeprom(ctx, run_number: int) -> str:
    """The campaigns' provisioned EEPROM with the boot counter set so that this boot's
    run number (= boot count, serial backend) is `run_number`."""
    src = rigrun.provision_eeprom(ctx)
    dst = os.path.join(ctx.workdir("eeprom"), f"provisioned-run-{run_number:08x}.bin")
    data = bytearray(open(src, "rb").read())
    data[EEPROM_BOOT_COUNT_ADDR : EEPROM_BOOT_COUNT_ADDR + 4] = struct.pack(
        "<I", (run_number - 1) & 0xFFFFFFFF
    )
    with open(dst, "wb") as fh:
        fh.write(data)
    return dst


def check_wrap_run(
    log,
    report: dict,
    start_us: int,
    mpu_ppm: float,
    rate_hz: float = 250.0,
    baseline=None,
    replay: bool = True,
    run_number: int = PRESET_RUN_NUMBER,
) -> dict:
    """Oracles of the clock-preset run: returns {"why": [...], figures...} (no reason = PASS)."""
    why = []
    fig = {}
    bl = log.blocks
    n = len(log.records)
    fig["records"] = n
    if n < 20 or len(bl) < 3:
        return {"why": [f"only {n} records"], **fig}
    rep = verify.verify_log(log, replay=replay)
    checks = {c["name"]: c for c in rep["checks"]}
    fig["verify"] = {k: (c["ok"], c["detail"]) for k, c in checks.items()}
    bad = [k for k, c in checks.items() if c["ok"] is False]
    if bad:
        why.append("verify fails " + "; ".join(f"{k}: {checks[k]['detail'][:120]}" for k in bad))
    ts = checks.get("timestamps", {})
    fig["wraps"] = ts.get("wraps")
    fig["jitter_max_us"] = ts.get("jitter_max_us")
    t_raw = bl["mcu_time_us"].astype(np.int64)
    crossed = bool(np.any(np.diff(t_raw) < 0))
    if not crossed or ts.get("wraps") != 1:
        why.append(
            f"the log does not cross the 2^32 us wrap once (first {int(t_raw[0])}, last {int(t_raw[-1])}, "
            f"verify counted {ts.get('wraps')} wraps)"
        )
    # intervals: block to block, per sample, against the MPU clock (rig --mpu-ppm)
    t = t_raw.astype(np.float64)
    t_un = t[0] + np.r_[0, np.cumsum((np.diff(t_raw) + 2**31) % 2**32 - 2**31)]
    idx = bl["first_sample_index"].astype(np.float64)
    period_us = 1e6 / (rate_hz * (1 + mpu_ppm * 1e-6))
    dev = np.diff(t_un) - np.diff(idx) * period_us
    k_wrap = int(np.flatnonzero(np.diff(t_raw) < 0)[0]) if crossed else None
    fig["interval_dev_max_us"] = float(np.abs(dev).max())
    fig["interval_dev_at_wrap_us"] = float(dev[k_wrap]) if k_wrap is not None else None
    if np.any(np.diff(t_un) <= 0):
        why.append("block timestamps not monotonic after unwrapping")
    if fig["interval_dev_max_us"] > INTERVAL_TOL_US:
        why.append(
            f"a block interval is {fig['interval_dev_max_us']:.1f} us off its samples x "
            f"{period_us:.4f} us (tolerance {INTERVAL_TOL_US:g})"
        )
    fit = ts.get("rate_hz") or float("nan")
    fig["rate_hz"] = fit
    fig["rate_ppm"] = (fit / rate_hz - 1) * 1e6
    if not abs(fig["rate_ppm"] - mpu_ppm) <= 2.0:
        why.append(f"fitted rate {fit:.5f} Hz = {fig['rate_ppm']:+.1f} ppm, the MPU runs {mpu_ppm:+g} ppm")
    # sample count = rate x duration (MCU clock across the wrap) and = MPU data-ready pulses
    dur_s = (t_un[-1] - t_un[0]) * 1e-6 + int(bl["record_count"][-1]) / fit
    fig["duration_s"] = dur_s
    fig["expected_by_rate"] = fit * dur_s
    if abs(n - fit * dur_s) > 1.0 or abs(n - rate_hz * (1 + mpu_ppm * 1e-6) * dur_s) > 1.0:
        why.append(f"{n} records but rate x duration = {fit * dur_s:.1f}")
    pulses = ((report.get("stages") or {}).get("mpu_int") or {}).get("pulses")
    fig["mpu_pulses"] = pulses
    # not yet in a complete block at the end: the open block (<= 9 records), the block the
    # run's end cut on the wire (10) and the FIFO backlog (a few): the firmware tests' 24
    if pulses is not None and not (0 <= pulses - n <= 24):
        why.append(
            f"{n} records logged but the MPU signalled {pulses} samples (at most the open block, "
            "the block on the wire and the FIFO backlog may differ)"
        )
    lost = int(log.integrity.lost_samples)
    fig["lost_counted"] = lost
    if log.integrity.missing_samples or lost or log.integrity.fifo_overflows:
        why.append(
            f"{log.integrity.missing_samples} samples missing, firmware counted {lost} lost, "
            f"{log.integrity.fifo_overflows} FIFO overflows"
        )
    if log.header is not None and log.header.run_number != run_number:
        why.append(f"run number {log.header.run_number:#x}, expected {run_number:#x} (EEPROM preset)")
    if log.header is not None:
        d0 = (int(log.header.start_mcu_time_us) - start_us) % 2**32
        fig["header_us_after_start"] = d0
    fresh_after = None
    if crossed:
        rec_blk = np.repeat(np.arange(len(bl)), bl["record_count"].astype(np.int64))
        after = rec_blk > k_wrap
        fl = log.records["flags"].astype(np.int64)
        fresh_after = {"mag": int(np.sum(fl[after] & 1)), "baro": int(np.sum(fl[after] & 4))}
        fig["fresh_after_wrap"] = fresh_after
        for nm, c in fresh_after.items():
            if c == 0:
                why.append(f"no fresh {nm} reading after the wrap")
    if baseline is not None:
        # the same deterministic run of the normal firmware: the same samples (count, block
        # structure), timestamps shifted by the preset (mod 2^32) within SHIFT_TOL_US (the
        # normal ELF may be a build of other sources: boot code timing moves by some us).
        # Records are not compared bit for bit: the slow sensors (mag, baro) are read on a
        # schedule whose phase moves with the firmware's few-cycle timing differences.
        bb = baseline.blocks
        same = len(bb) == len(bl) and all(
            np.array_equal(bb[k], bl[k]) for k in ("seq", "first_sample_index", "record_count")
        )
        if len(baseline.records) != n or not same:
            why.append(
                f"sample/block structure differs from the normal firmware's run "
                f"({len(baseline.records)} vs {n} records, {len(bb)} vs {len(bl)} blocks)"
            )
        else:
            sh = (bl["mcu_time_us"].astype(np.int64) - bb["mcu_time_us"].astype(np.int64)) % 2**32 - start_us
            fig["shift_vs_baseline_us"] = [int(sh.min()), int(sh.max())]
            if sh.min() < -SHIFT_TOL_US or sh.max() > SHIFT_TOL_US:
                why.append(
                    f"timestamps vs the normal firmware: shift {fig['shift_vs_baseline_us']} us after the "
                    f"preset (must stay within {SHIFT_TOL_US:g} us)"
                )
    return {"why": why, **fig}


def _verify_command(path) -> int:
    """`strapdown verify PATH` (with the bit-exact replay) in process: its exit code."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli.main(["verify", path])


def rig_wrap_preset(ctx) -> Row:
    seconds = ctx.pick(10.3, 20.3, 60.3)
    fault = (
        f"rig: firmware with micros() preset 5 s before its 2^32 us wrap, {seconds - 0.3:.0f} s of serial "
        "logging at 250 Hz across it"
    )
    claim = "monotonic time, 4 ms intervals within the MPU ppm, no loss, count = rate x duration"
    fw_base = ctx.require_rig()
    try:
        elf = build_wrap_firmware(ctx)
    except RuntimeError as exc:
        return Row(campaign=NAME, fault=fault, tries=1, status=FAIL, claim=claim, note=str(exc)[:500])
    # a snapshot, as require_rig() does for the normal firmware (a rebuild cannot interfere)
    snap = os.path.join(ctx.workdir("firmware"), "strapdown-wrap.elf")
    shutil.copyfile(elf, snap)
    with open(snap, "rb") as fh:
        ctx.firmware_used["strapdown-wrap.elf"] = (
            elf,
            hashlib.sha1(fh.read()).hexdigest()[:12],
            os.path.getmtime(elf),
        )
    elf_used, elf = elf, snap
    ee = _preset_eeprom(ctx, PRESET_RUN_NUMBER)
    extra = {"mpu_ppm": PRESET_MPU_PPM}
    r = rigrun.run(ctx, "micros-wrap-preset", seconds, eeprom=ee, firmware=elf, extra=extra)
    b = rigrun.run(ctx, "micros-wrap-baseline", seconds, eeprom=ee, firmware=fw_base, extra=extra)
    if not r.ok:
        return Row(
            campaign=NAME, fault=fault, tries=1, status=FAIL, claim=claim, note=f"rig: {r.error[:300]}"
        )
    st = rigrun.log_stats(r.serial)
    base = rigrun.log_stats(b.serial).log if b.ok else None
    if st.log is None:
        return Row(
            campaign=NAME, fault=fault, tries=1, status=FAIL, claim=claim, note="no log in the serial stream"
        )
    # The simulation ends wherever the UART is: a block it cut in half is the harness's, not
    # the firmware's (verify would report it as a torn tail). Check and verify the capture up
    # to its last complete block.
    cap = os.path.join(r.out_dir, "serial.bin")
    log = st.log
    torn = int(getattr(log.integrity, "torn_tail_bytes", 0) or 0)
    if torn:
        with open(cap, "rb") as fh:
            data = fh.read()
        cap = os.path.join(r.out_dir, "serial-whole-blocks.bin")
        with open(cap, "wb") as fh:
            fh.write(data[: len(data) - torn])
        log = Log.open(cap)
    res = check_wrap_run(log, r.report, PRESET_START_US, PRESET_MPU_PPM, baseline=base)
    why = res["why"]
    # and the command itself on the captured stream (exit code 0 = every check passed)
    rc_cli = _verify_command(cap)
    if rc_cli != 0:
        why.append(f"`strapdown verify serial.bin` exit code {rc_cli}")
    if r.report.get("resets") or r.report.get("crashed"):
        why.append(f"rig: resets {r.report.get('resets')}, crashed {r.report.get('crashed')}")
    if base is None:
        why.append(f"baseline run of the normal firmware failed: {b.error[:200]}")
    note = (
        f"{res.get('records')} records over {res.get('duration_s', 0):.3f} s (MCU clock, across the wrap), "
        f"MPU {res.get('mpu_pulses')} data-ready pulses; rate {res.get('rate_hz', 0):.5f} Hz "
        f"({res.get('rate_ppm', 0):+.1f} ppm, MPU set {PRESET_MPU_PPM:+g} ppm); block intervals within "
        f"{res.get('interval_dev_max_us', float('nan')):.1f} us of samples x period "
        f"(the one across the wrap {res.get('interval_dev_at_wrap_us') or float('nan'):+.1f} us); "
        f"jitter max {res.get('jitter_max_us') or float('nan'):.1f} us; "
        f"{res.get('wraps')} wrap(s) seen by verify (`strapdown verify serial.bin` exit {rc_cli}); "
        f"run number {PRESET_RUN_NUMBER:#x}; "
        f"fresh after the wrap {res.get('fresh_after_wrap')}; timestamp shift vs the normal firmware's run "
        f"{res.get('shift_vs_baseline_us')} us after the preset; "
        f"firmware {os.path.relpath(elf_used, ctx.root)} (-DSD_CLOCK_START_US={PRESET_START_US:#x}UL)"
    )
    if why:
        note = "; ".join(why)[:600] + " | " + note
    return Row(
        campaign=NAME,
        fault=fault,
        tries=1,
        **st.row_counts(),
        recoveries=None,
        claim=claim,
        status=PASS if not why else FAIL,
        note=note,
    )


def run(ctx) -> List[Row]:
    rows = [
        run_gtest(
            ctx,
            "test_reliability_wrap",
            NAME,
            "core: micros() deadlines, sensor retry, BMP180 sequencer, sample index/lost counter "
            "across 2^32 and 2^31, uint16 counters saturating (gtest)",
            "no stall, exact counts, saturation instead of wrap",
        )
    ]
    try:
        rows += host_wrap(ctx)
    except ImportError as exc:
        rows.append(Row(campaign=NAME, fault="host: wrap in logs", status=SKIP, note=str(exc)))
    try:
        rows.append(rig_wrap_preset(ctx))
    except Skip as exc:
        rows.append(
            Row(
                campaign=NAME,
                fault="rig: firmware with micros() preset before its 2^32 us wrap",
                status=SKIP,
                note=str(exc),
            )
        )
    if ctx.level == "long":
        try:
            rows.append(rig_wrap(ctx))
        except Exception as exc:  # noqa: BLE001
            if not isinstance(exc, Skip):
                raise
            rows.append(
                Row(
                    campaign=NAME,
                    fault="rig: firmware logs across its micros() wrap",
                    status=SKIP,
                    note=str(exc),
                )
            )
    else:
        rows.append(
            Row(
                campaign=NAME,
                fault="rig: firmware logs across its micros() wrap (71.6 min run)",
                status=SKIP,
                note="long campaign only (a 4315 s simulation); the clock-preset row "
                "above takes the same firmware across the same wrap in seconds",
            )
        )
    return rows
