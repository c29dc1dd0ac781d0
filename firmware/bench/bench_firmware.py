#!/usr/bin/env python3
"""Firmware budgets on the virtual rig (make bench-firmware; docs/budgets.md).

Runs build/firmware/strapdown.elf in build/rig/strapdown-rig and merges into the flat
results JSON: flash_bytes, static_ram_bytes, stack_free_min_bytes, cpu_load_250hz,
max_lossless_rate_hz, sd_stall_tolerance_ms (+ sd_stall_tolerance_source) and per-stage
cycles per sample. Everything is simulated time / cycles (deterministic), never wall time.
The firmware's constants (clock, batch, FIFO and block sizes) are read from the image
itself (firmware_constants: the absolute symbols sd_fw_* that main.cpp publishes), the
marker pins with the rig's one pins.bin reader (rig/rigtools.py).
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

_ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
sys.path.insert(0, os.path.join(_ROOT, "rig"))
import rigtools  # noqa: E402  (the one pins.bin reader)

TOOLS = {"nm": "avr-nm", "size": "avr-size"}   # --nm / --size: avr.mk's AVR_NM / AVR_SIZE
F_CPU = None                                   # from the image (main)


def firmware_constants(elf, nm=None):
    """{name: value} of the sd_fw_* absolute symbols of a firmware image (main.cpp
    publish_constants): f_cpu_hz, acq_batch, fifo_packets, records_per_block, ..."""
    out = subprocess.run([nm or TOOLS["nm"], elf], capture_output=True, text=True, check=True).stdout
    consts = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1] == "A" and parts[2].startswith("sd_fw_"):
            consts[parts[2][len("sd_fw_"):]] = int(parts[0], 16)
    need = {"f_cpu_hz", "acq_batch", "fifo_packets", "records_per_block"}
    if not need <= set(consts):
        raise SystemExit(f"{elf}: the firmware constants {sorted(need - set(consts))} are missing "
                         "(an image built before main.cpp published them? run make firmware)")
    return consts


def size_of(elf):
    out = subprocess.run([TOOLS["size"], "-A", elf], capture_output=True, text=True, check=True).stdout
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    flash = sec.get(".text", 0) + sec.get(".data", 0)
    ram = sec.get(".data", 0) + sec.get(".bss", 0) + sec.get(".noinit", 0)
    return flash, ram


def pins(path):
    """pins.bin as a structured array (c: cycle, pin, lvl), read by rigtools.read_pins."""
    return np.array(rigtools.read_pins(path), dtype=[("c", "<u8"), ("pin", "u1"), ("lvl", "u1")])


def high_fraction(rec, pin, t0_s, t1_s):
    """Fraction of [t0, t1] the pin was high (from the level-change records)."""
    r = rec[rec["pin"] == pin]
    c0, c1 = int(t0_s * F_CPU), int(t1_s * F_CPU)
    level, last, high = 0, c0, 0
    for c, lvl in zip(r["c"], r["lvl"]):
        c = int(c)
        if c <= c0:
            level = lvl
            continue
        if c >= c1:
            break
        if level:
            high += c - last
        last, level = c, lvl
    if level:
        high += c1 - last
    return high / float(c1 - c0)


def high_cycles(rec, pin, t0_s, t1_s):
    return high_fraction(rec, pin, t0_s, t1_s) * (t1_s - t0_s) * F_CPU


def high_and_busy_cycles(rec, pin, t0_s, t1_s, busy_pin=6):
    """Cycles in [t0, t1] with both `pin` (a stage marker) and D6 (busy) high: the CPU
    cycles of the stage, without the time the CPU slept inside it (I2C waits)."""
    c0, c1 = int(t0_s * F_CPU), int(t1_s * F_CPU)
    r = rec[(rec["pin"] == pin) | (rec["pin"] == busy_pin)]
    level = {pin: 0, busy_pin: 0}
    last, both = c0, 0
    for c, p, lvl in zip(r["c"], r["pin"], r["lvl"]):
        c = int(c)
        if c >= c1:
            break
        if c > c0:
            if level[pin] and level[busy_pin]:
                both += c - max(last, c0)
            last = c
        level[int(p)] = int(lvl)
    if level[pin] and level[busy_pin]:
        both += c1 - max(last, c0)
    return both


def run_rig(root, elf, out_dir, scenario, seconds, uart_lines=None, **opts):
    sys.path.insert(0, os.path.join(root, "host"))
    import strapdown
    import strapdown.sim as sim
    uart_in = None
    if uart_lines is not None:
        uart_in = os.path.join(out_dir, "uart-in.txt")
        os.makedirs(out_dir, exist_ok=True)
        with open(uart_in, "w") as fh:
            fh.write("".join(l + "\n" for l in uart_lines))
    res = sim.run(scenario, seconds=seconds, seed=1, out_dir=out_dir, firmware=elf,
                  rig=os.path.join(root, "build", "rig", "strapdown-rig"), build=False,
                  progress=False, uart_in=uart_in, **opts)
    log = strapdown.read_log(res.log_path) if res.log_path else None
    return res, log


def lossless(log, rate_hz, seconds, t0, records_per_block):
    if log is None or len(log.records) == 0:
        return False
    i = log.integrity
    expected = rate_hz * (seconds - t0)
    return (i.lost_samples == 0 and i.fifo_overflows == 0 and not i.sample_gaps
            and len(log.records) >= expected - 3 * records_per_block - 5)


def sd_run(root, sd_elf, out_dir, scenario, seconds, lines, faults=()):
    sys.path.insert(0, os.path.join(root, "host"))
    from strapdown.sim.runner import make_sd_image
    os.makedirs(out_dir, exist_ok=True)
    img = make_sd_image(os.path.join(out_dir, "card.img"))
    return run_rig(root, sd_elf, out_dir, scenario, seconds, uart_lines=lines, sd_image=img,
                   faults=list(faults))


def sd_bench(root, sd_elf, tmp, seconds=20.0):
    """The SD product image: flash/RAM, load and stack over a 20 s paper run logged to a
    card image (FAT32, 32 KiB clusters), and the longest card stall that loses nothing,
    found by a sweep and bisection to 5 ms (one stall of N ms at 2 s into a 4 s run)."""
    out = {}
    flash, ram = size_of(sd_elf)
    out.update(sd_flash_bytes=flash, sd_static_ram_bytes=ram)
    res, log = sd_run(root, sd_elf, os.path.join(tmp, "sd250"), "paper", seconds,
                      ["@0.05 start", "@%g stop" % (seconds - 0.6)])
    rec = pins(os.path.join(res.out_dir, "pins.bin"))
    from strapdown.sim.runner import run_loads             # (host path: sd_run)
    t_start = log.header.start_mcu_time_us / 1e6
    t1 = seconds - 0.7
    t0 = t_start + 0.5
    steady, transient = run_loads(res.rig_report, t_start, t1)
    out.update(sd_cpu_load_250hz=round(steady, 4),
               sd_cpu_load_250hz_kf_transient=round(transient, 4),
               sd_stack_free_min_bytes=res.rig_report.get("stack_free_min_bytes"),
               sd_lost_samples_250hz=int(log.integrity.lost_samples),
               sd_fw_cycles_per_sample_storage=round(high_cycles(rec, 5, t0, t1)
                                                     / (log.header.sample_rate_hz * (t1 - t0))))
    print("SD image %d B flash, %d B RAM: 250 Hz to the card, CPU load %.1f %% (KF transient %.1f %%), "
          "stack never touched %s B, lost %d" % (
              flash, ram, 100 * out["sd_cpu_load_250hz"], 100 * out["sd_cpu_load_250hz_kf_transient"],
              out["sd_stack_free_min_bytes"], out["sd_lost_samples_250hz"]))

    def clean(ms):
        r, lg = sd_run(root, sd_elf, os.path.join(tmp, "sdstall"), "static", 4.0,
                       ["@0.05 start", "@3.4 stop"], faults=["sd-stall@2.0+%d" % ms])
        i = lg.integrity if lg is not None else None
        ok = (i is not None and r.rig_report["sd"]["stalls_applied"] == 1 and i.lost_samples == 0
              and i.fifo_overflows == 0 and not i.sample_gaps)
        print("  SD stall %4d ms: %s" % (ms, "no loss" if ok else "LOSS (lost %s, overflows %s)" % (
            i.lost_samples if i else "-", i.fifo_overflows if i else "-")))
        return ok

    good, bad = 0, None
    for ms in (100, 250, 300, 350, 400, 500, 750, 1000):
        if clean(ms):
            good = ms
        else:
            bad = ms
            break
    while bad is not None and bad - good > 5:
        mid = (good + bad) // 2
        if clean(mid):
            good = mid
        else:
            bad = mid
    out["sd_stall_tolerance_ms"] = good
    out["sd_stall_tolerance_source"] = "measured on the SD image (sweep + bisection to 5 ms)"
    print("SD stall tolerance: %d ms without loss (first loss at %s ms)" % (good, bad))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--root", required=True)
    ap.add_argument("--results", required=True)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of the 250 Hz run")
    ap.add_argument("--elf", default=None, help="firmware image (default build/firmware/strapdown.elf)")
    ap.add_argument("--prefix", default="", help="prefix of every merged key and of the run folder, "
                    "e.g. qf_ for build/firmware-qf/strapdown.elf (no SD stall figure then)")
    ap.add_argument("--nm", default="avr-nm", help="avr-nm of the toolchain (avr.mk AVR_NM)")
    ap.add_argument("--size", default="avr-size", help="avr-size of the toolchain (avr.mk AVR_SIZE)")
    args = ap.parse_args()
    global F_CPU
    TOOLS.update(nm=args.nm, size=args.size)
    root = os.path.abspath(args.root)
    elf = os.path.abspath(args.elf) if args.elf else os.path.join(root, "build", "firmware", "strapdown.elf")
    sd_elf = os.path.join(root, "build", "firmware", "strapdown-sd.elf")
    sys.path.insert(0, os.path.join(root, "host"))
    from strapdown.benchresults import merge

    fw = firmware_constants(elf)
    F_CPU = fw["f_cpu_hz"]
    if F_CPU != rigtools.F_CPU:
        raise SystemExit(f"firmware clock {F_CPU} Hz, the rig simulates {rigtools.F_CPU} Hz")
    res_all = {}
    flash, ram = size_of(elf)
    res_all.update(flash_bytes=flash, static_ram_bytes=ram)
    tmp = os.path.join(root, "build", "bench", args.prefix + "firmware-runs")   # rig outputs, overwritten
    os.makedirs(tmp, exist_ok=True)

    # -- 250 Hz paper scenario: load, stages, stack
    res, log = run_rig(root, elf, os.path.join(tmp, "r250"), "paper", args.seconds)
    rep = res.rig_report
    rec = pins(os.path.join(res.out_dir, "pins.bin"))
    from strapdown.sim.runner import KF_TRANSIENT_S, run_loads   # (host path: run_rig)
    t_start = log.header.start_mcu_time_us / 1e6
    t0 = t_start + KF_TRANSIENT_S                          # steady state: after the KF transient
    t1 = args.seconds
    rate = log.header.sample_rate_hz                       # the firmware's default rate
    n_samples = rate * (t1 - t0)
    load, load_transient = run_loads(rep, t_start, t1)
    wall = {name: high_cycles(rec, pin, t0, t1) / n_samples
            for name, pin in (("acquire", 3), ("fusion", 4), ("storage", 5))}
    cpu = {name: high_and_busy_cycles(rec, pin, t0, t1) / n_samples
           for name, pin in (("acquire", 3), ("fusion", 4), ("storage", 5))}
    cpu["loop"] = load * F_CPU / rate
    res_all.update(
        cpu_load_250hz=round(load, 4),
        cpu_load_250hz_kf_transient=round(load_transient, 4),
        cpu_load_250hz_d6_pin=round(high_fraction(rec, 6, t0, t1), 4),
        stack_free_min_bytes=rep.get("stack_free_min_bytes"),
        fw_cycles_per_sample_acquire=round(cpu["acquire"]),
        fw_cycles_per_sample_acquire_wall=round(wall["acquire"]),
        fw_cycles_per_sample_fusion=round(cpu["fusion"]),
        fw_cycles_per_sample_storage=round(cpu["storage"]),
        fw_cycles_per_sample_total=round(cpu["loop"]),
        fw_lost_samples_250hz=int(log.integrity.lost_samples),
        fw_bench_seconds=args.seconds,
    )
    print("%d Hz, %.0f s simulated: CPU load %.1f %% after the KF transient (%.1f %% during its first 7 s), "
          "stack never touched %s B, lost %d"
          % (rate, args.seconds, 100 * load, 100 * load_transient, rep.get("stack_free_min_bytes"),
             log.integrity.lost_samples))
    print("CPU cycles per sample (steady state): acquire %d (wall %d: the CPU sleeps while bytes are on "
          "the I2C bus), fusion %d, storage %d, whole loop incl. interrupts %d (budget at 25 %%: %d)"
          % (cpu["acquire"], wall["acquire"], cpu["fusion"], cpu["storage"], cpu["loop"], 0.25 * F_CPU / rate))

    # -- highest lossless rate (rates dividing 1 kHz, serial at 1 Mbaud)
    best = 0
    for rate in (250, 500, 1000):                         # rates dividing 1 kHz
        secs = 3.0
        # default 500 kbaud carries 512 B per 10 samples up to ~970 Hz
        lines = ["@0.05 set rate_hz %d" % rate, "start"]
        r, lg = run_rig(root, elf, os.path.join(tmp, "rate%d" % rate), "paper", secs, uart_lines=lines)
        ok = lossless(lg, rate, secs, lg.header.start_mcu_time_us / 1e6 if lg else 0, fw["records_per_block"])
        print("rate %4d Hz: %s (lost %s, records %s)" % (
            rate, "lossless" if ok else "LOSSES", lg.integrity.lost_samples if lg else "-",
            len(lg.records) if lg else 0))
        if ok and lg.header.sample_rate_hz == rate:
            best = rate
        else:
            break
    res_all["max_lossless_rate_hz"] = best

    # -- SD image (SdFat present): its own figures and the measured stall tolerance
    if args.prefix:
        pass
    elif os.path.isfile(sd_elf):
        res_all.update(sd_bench(root, sd_elf, tmp))
    else:
        # design figure: the FIFO holds 85 samples; one block (10 samples) and a batch may
        # already wait (the numbers of this image)
        period_ms = 1000.0 / log.header.sample_rate_hz
        res_all["sd_stall_tolerance_ms"] = round(
            (fw["fifo_packets"] - fw["records_per_block"] - fw["acq_batch"]) * period_ms)
        res_all["sd_stall_tolerance_source"] = "fifo_design (no SdFat build here)"
    res_all = {args.prefix + k: v for k, v in res_all.items()}
    merge(args.results, res_all)
    print(json.dumps(res_all, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
