"""Flash taken by the quaternion filter's fixed-point part in the UNO image.

Compiles firmware/lib/strapdown/sd_qf.cpp, its arithmetic kit sd_qf_kit.cpp and sd_fixed.cpp
with the firmware's compiler flags, links them (--gc-sections) with a stub main that calls
what the firmware calls (sd_qf_settings_default/pack/unpack, sd_qf_init, sd_qf_update), and
sums the sections the linker kept from sd_qf.o and sd_qf_kit.o (code + tables) using the
linker map. The host/bench-only entry points (sd_qf_batch in sd_replay, sd_qf_mul_selftest,
the double reference sd_qf_ref) are not referenced, so they are not counted; the sd_fixed
functions the filter calls (atan2, sincos, div_q30) are shared with CF/KF in the firmware
and are not counted either.

    python firmware/bench/qf/qf_size.py --flags "$(FW_CXXFLAGS)" --core firmware/lib/strapdown \
        --out build/bench/qf/size [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys

STUB = r"""
#include "sd_qf.h"
static sd_qf_settings_t qs;
static sd_qf_sensor_t sn;
static sd_qf_t qf;
static sd_raw_sample_t smp;
static uint8_t blob[SD_QF_SETTINGS_SIZE];
volatile int16_t sink;
int main() {
  sd_qf_settings_default(&qs);
  sd_qf_settings_pack(&qs, blob);
  sd_qf_settings_unpack(&qs, blob);
  sd_qf_init(&qf, &qs, &sn);
  int16_t q[4];
  for (;;) { sd_qf_update(&qf, &qs, &sn, &smp, q); sink = q[0]; }
}
"""


def kept_sections(map_text: str, obj_name: str) -> list[tuple[int, str]]:
    """(size, section) of every non-debug input section of obj_name kept in the output."""
    start = map_text.find("Linker script and memory map")
    lines = map_text[start:].splitlines()
    rows = []
    i = 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"^ (\.\S+)\s*$", line)           # long section name: values on the next line
        if m and i + 1 < len(lines):
            sec, i = m.group(1), i + 1
            m2 = re.match(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)", lines[i])
        else:
            m2 = re.match(r"^ (\.\S+)\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)", line)
            sec = m2.group(1) if m2 else ""
            if m2:
                m2 = re.match(r"^ \S+\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)", line)
        if m2 and m2.group(3).endswith(obj_name) and not sec.startswith((".debug", ".comment", ".stab")):
            size = int(m2.group(2), 16)
            if size:
                rows.append((size, sec))
        i += 1
    return rows


def measure(flags: str, core: str, out: str, cxx: str = "avr-g++") -> tuple[int, list[tuple[int, str]]]:
    os.makedirs(out, exist_ok=True)
    stub = os.path.join(out, "qf_size_main.cpp")
    with open(stub, "w") as fh:
        fh.write(STUB)
    # per-object sections are only visible without LTO (the map names ltrans objects
    # otherwise); the LTO figure is the qf image minus the serial image (docs/budgets.md)
    fl = [f for f in shlex.split(flags) if not f.startswith(("-flto", "-fno-fat-lto"))]
    objs = []
    for src in (os.path.join(core, "sd_qf.cpp"), os.path.join(core, "sd_qf_kit.cpp"),
                os.path.join(core, "sd_fixed.cpp"), stub):
        obj = os.path.join(out, os.path.basename(src)[:-4] + ".o")
        subprocess.run([cxx, *fl, "-I" + core, "-c", src, "-o", obj], check=True)
        objs.append(obj)
    mcu = [f for f in fl if f.startswith("-mmcu=")] or ["-mmcu=atmega328p"]
    elf, mp = os.path.join(out, "qf_size.elf"), os.path.join(out, "qf_size.map")
    subprocess.run([cxx, *mcu, "-Os", "-mrelax", "-Wl,--gc-sections", "-Wl,-Map," + mp, "-o", elf, *objs],
                   check=True)
    with open(mp) as fh:
        text = fh.read()
    rows = kept_sections(text, "sd_qf.o") + kept_sections(text, "sd_qf_kit.o")
    return sum(s for s, _ in rows), sorted(rows, reverse=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--flags", required=True, help="the firmware's C++ flags (FW_CXXFLAGS)")
    ap.add_argument("--core", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cxx", default="avr-g++")
    ap.add_argument("--json", default=None)
    ap.add_argument("--top", type=int, default=12, help="largest sections to list")
    a = ap.parse_args(argv)
    total, rows = measure(a.flags, a.core, a.out, a.cxx)
    print(f"sd_qf fixed point as linked in the UNO image (firmware flags): {total} bytes")
    for size, sec in rows[: a.top]:
        print(f"  {size:6d}  {sec}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"quat_flash_bytes_avr": total}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
