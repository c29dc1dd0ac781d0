#!/usr/bin/env python3
"""Maps a strapdown-rig PC profile to functions (development aid, rig/README.md).

    RIG_PROFILE=/tmp/prof.txt RIG_PROFILE_FROM_S=10 build/rig/strapdown-rig ...   (or strapdown sim)
    python3 rig/profile.py build/firmware/strapdown.elf /tmp/prof.txt --per 2500

Each line of the profile is "byte_address count", one count per 61 cycles the CPU ran
(not slept) at that address. --per N divides the cycle estimates by N (e.g. the number of
samples in the profiled window) to print cycles per sample.
"""
import argparse
import bisect
import collections
import re
import subprocess
import sys

PERIOD_CYCLES = 61      # rig_main.c PROF_PERIOD


def functions(elf):
    out = subprocess.run(["avr-nm", "-C", "-S", "--defined-only", elf],
                         capture_output=True, text=True, check=True).stdout
    syms = []
    for line in out.splitlines():
        p = line.split(None, 3)
        if len(p) == 4 and p[2] in "tTwW":
            syms.append((int(p[0], 16), int(p[1], 16), p[3]))
    return sorted(syms)


def name_of(syms, starts, pc):
    i = bisect.bisect_right(starts, pc) - 1
    return syms[i][2] if i >= 0 and pc < syms[i][0] + max(syms[i][1], 2) else "?"


def call_returns(elf):
    """Addresses right after every call instruction (where a return address points)."""
    out = subprocess.run(["avr-objdump", "-d", elf], capture_output=True, text=True, check=True).stdout
    rets = set()
    for m in re.finditer(r"^\s+([0-9a-f]+):\s+(?:[0-9a-f]{2} ){2,4}\s*(call|rcall|icall)\b", out, re.M):
        rets.add(int(m.group(1), 16) + (4 if m.group(2) == "call" else 2))
    return rets


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("elf")
    ap.add_argument("profile")
    ap.add_argument("--per", type=float, default=1.0, help="divide cycle figures by this")
    ap.add_argument("--top", type=int, default=40)
    a = ap.parse_args(argv)
    syms = functions(a.elf)
    starts = [s[0] for s in syms]
    per_fn, total, deepest = collections.Counter(), 0, None
    with open(a.profile) as f:
        for line in f:
            if line.startswith("#"):
                deepest = line.strip()
                continue
            pc, n = (int(x) for x in line.split())
            total += n
            per_fn[name_of(syms, starts, pc)] += n
    if not total:
        print("empty profile", file=sys.stderr)
        return 1
    for name, n in per_fn.most_common(a.top):
        print("%9.0f  %5.1f %%  %s" % (n * PERIOD_CYCLES / a.per, 100.0 * n / total, name))
    print("%9.0f  total cycles (running, not sleeping)" % (total * PERIOD_CYCLES / a.per))
    if deepest:
        # "# deepest sp S pc P above B..": the lowest stack pointer sampled and the bytes
        # above it; return addresses found there (word addresses after a call) name the chain
        parts = deepest.split()
        sp, pc, above = int(parts[3], 16), int(parts[5], 16), [int(x, 16) for x in parts[7:]]
        print("deepest stack sampled: SP 0x%04x in %s" % (sp, name_of(syms, starts, pc)))
        rets = call_returns(a.elf)
        for i in range(len(above) - 1):
            ret = ((above[i] << 8) | above[i + 1]) * 2
            if ret in rets:
                print("  SP+%-3d return into %s" % (i + 1, name_of(syms, starts, ret)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
