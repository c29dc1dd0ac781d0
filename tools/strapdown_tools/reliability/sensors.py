"""Sensor faults (campaign `sensor-faults`): NACK bursts, a sensor absent at boot,
unplugged and replugged mid-run, SDA held low for 50 ms, wrong chips (QMC5883L instead
of HMC5883L, clone MPU-6050 WHO_AM_I), probabilistic NACKs.

Per run: the rig must not report a crash and the firmware must not be reset by its
watchdog (the loop never hangs); samples missing from the log must equal the firmware's
own lost counter (never silent); the other sensors keep logging (MPU samples continue,
the magnetometer / barometer keep delivering fresh readings); a record flag or block
status names the failing sensor; the sensor is back (fresh, error flag clear) within
1 s after the fault ends.
"""

from __future__ import annotations

from typing import List, Optional

import numpy as np

from . import rigrun
from .framework import FAIL, PASS, Row

NAME = "sensor-faults"
DESCRIPTION = (
    "NACKs, absent/unplugged sensors, SDA stuck low, wrong chips: loop never hangs, flags, back within 1 s"
)

T_FAULT = rigrun.AUTOSTART_S + 0.7  # fault instant (s): logging runs since ~AUTOSTART_S
BACK_WITHIN_S = 1.0

# (label, faults, rig options, sensor, fault end (s) or None for permanent, run seconds)
CASES = [
    ("NACK burst mag 200 ms", ["nack:mag@{t}+200"], {}, "mag", 0.2),
    ("NACK burst baro 200 ms", ["nack:baro@{t}+200"], {}, "baro", 0.2),
    ("NACK burst mpu 100 ms", ["nack:mpu@{t}+100"], {}, "mpu", 0.1),
    ("NACK mag p=0.05", ["nack:mag~0.05"], {}, "mag", None),
    ("mag absent at boot", ["absent:mag"], {}, "mag", "absent"),
    ("baro absent at boot", ["absent:baro"], {}, "baro", "absent"),
    ("mpu absent at boot", ["absent:mpu"], {}, "mpu", "absent"),
    ("mag unplugged 0.5 s, replugged", ["unplug:mag@{t}-{t2}"], {}, "mag", 0.5),
    ("baro unplugged 0.5 s, replugged", ["unplug:baro@{t}-{t2}"], {}, "baro", 0.5),
    ("mpu unplugged 0.5 s, replugged", ["unplug:mpu@{t}-{t2}"], {}, "mpu", 0.5),
    ("SDA held low 50 ms", ["sda-low@{t}+50"], {}, "bus", 0.05),
    ("QMC5883L instead of HMC5883L", [], {"mag": "qmc"}, "chip-mag", None),
    ("clone MPU WHO_AM_I 0x70", [], {"mpu_whoami": "0x70"}, "chip-mpu", None),
    ("clone MPU WHO_AM_I 0x72", [], {"mpu_whoami": "0x72"}, "chip-mpu", None),
    ("clone MPU WHO_AM_I 0x98", [], {"mpu_whoami": "0x98"}, "chip-mpu", None),
]
SHORT = (
    "NACK burst mag 200 ms",
    "mpu unplugged 0.5 s, replugged",
    "SDA held low 50 ms",
    "QMC5883L instead of HMC5883L",
)

FLAG = {"mag": 1 << 4, "baro": 1 << 5, "mpu": 1 << 3}  # REC_*_ERROR (strapdown.log.format)
FRESH = {"mag": 1 << 0, "baro": 1 << 2}
AFTER_GAP = 1 << 8
MISSING = {"mpu": 1 << 0, "mag": 1 << 1, "baro": 1 << 2}  # BLK_*_MISSING


def _recovery_s(log, times, sensor, t_end) -> Optional[float]:
    """Seconds from the fault end to the first record with the sensor healthy again."""
    fl = log.records["flags"].astype(np.int64)
    after = times >= t_end
    if sensor == "mpu":
        good = after & ((fl & FLAG["mpu"]) == 0)
    else:
        good = after & ((fl & FLAG[sensor]) == 0) & ((fl & FRESH[sensor]) != 0)
    i = np.flatnonzero(good)
    return float(times[i[0]] - t_end) if len(i) else None


def one_case(ctx, label, faults, opts, sensor, dur, seed_off, ee, fw):
    t = T_FAULT + 0.037 * (seed_off % 5)  # vary the instant a little per try
    t2 = t + (dur if isinstance(dur, float) else 0)
    specs = [f.format(t=f"{t:.3f}", t2=f"{t2:.3f}") for f in faults]
    # long enough to see the sensor back: fault end + 1 s + margin
    seconds = t2 + BACK_WITHIN_S + 0.4 if isinstance(dur, float) else T_FAULT + 1.5
    r = rigrun.run(ctx, f"sensor-{seed_off}", seconds, faults=specs, eeprom=ee, firmware=fw, extra=opts)
    res = {
        "ok": False,
        "why": [],
        "expected": 0,
        "recovered": 0,
        "lost": 0,
        "counted": 0,
        "recovery_s": None,
        "recovered_flag": None,
    }
    if not r.ok:
        res["why"].append(f"rig: {r.error[:200]}")
        return res
    rep = r.report
    if rep.get("crashed"):
        res["why"].append("firmware crashed")
    if int(rep.get("resets", 0) or 0):
        res["why"].append(f"{rep.get('resets')} resets (watchdog: the loop hung)")
    boots = rigrun.lines_with(r.serial, "# strapdown ")
    if len(boots) > 1:
        res["why"].append(f"{len(boots)} boots")
    st = rigrun.log_stats(r.serial)
    res.update(expected=st.expected, recovered=st.recovered, lost=st.lost, counted=st.lost_counted)
    if st.lost != st.lost_counted:
        res["why"].append(
            f"{st.lost} samples missing but the firmware counted {st.lost_counted} (silent loss)"
        )
    if st.silent_lost:
        res["why"].append(
            f"~{st.silent_lost} samples passed on the MCU clock without a sample index "
            f"(silent loss, not in the lost counter)"
        )
        res["lost"] += st.silent_lost
        res["expected"] += st.silent_lost
    log = st.log
    if sensor == "mpu" and dur == "absent":
        # nothing can be logged; the firmware must say so and keep answering
        said = rigrun.lines_with(r.serial, "mpu")
        if not said:
            res["why"].append("no message about the missing MPU")
        res["ok"] = not res["why"]
        res["recovered_flag"] = bool(said)
        return res
    if log is None or st.records == 0:
        res["why"].append("no records logged")
        return res
    times = rigrun.record_times_s(log)
    fl = log.records["flags"].astype(np.int64)
    bst = int(np.bitwise_or.reduce(log.blocks["status"].astype(np.int64))) if len(log.blocks) else 0
    if sensor in ("mag", "baro", "mpu"):
        flagged = bool(np.any(fl & FLAG[sensor])) or bool(bst & MISSING[sensor])
        if sensor == "mpu":  # a sample gap is the MPU's own flag
            flagged = flagged or bool(np.any(fl & AFTER_GAP))
        res["recovered_flag"] = flagged
        if not flagged:
            res["why"].append(f"no record flag / block status names the {sensor}")
        # records are paced by the MPU: during an MPU fault there is no record to carry the others
        others = [s for s in ("mag", "baro") if s != sensor] if sensor != "mpu" else []
        for o in others:
            win = (times >= t) & (times < t + max(0.3, dur if isinstance(dur, float) else 1.0))
            if dur == "absent":
                win = times >= times[0] + 0.5
            if win.any() and not np.any(fl[win] & FRESH[o]):
                res["why"].append(f"{o} stopped delivering while the {sensor} failed")
        if sensor != "mpu" and st.lost:
            res["why"].append(f"{st.lost} MPU samples lost during a {sensor} fault")
        if isinstance(dur, float):
            rs = _recovery_s(log, times, sensor, t2)
            res["recovery_s"] = rs
            if rs is None or rs > BACK_WITHIN_S:
                res["why"].append(f"{sensor} not back within {BACK_WITHIN_S:g} s (got {rs})")
    elif sensor == "bus":
        rs = _recovery_s(log, times, "mpu", t2)
        res["recovery_s"] = rs
        if rs is None or rs > BACK_WITHIN_S:
            res["why"].append(f"bus not back within {BACK_WITHIN_S:g} s")
        mg = _recovery_s(log, times, "mag", t2)
        if mg is None or mg > BACK_WITHIN_S:
            res["why"].append(f"mag not back within {BACK_WITHIN_S:g} s after the bus fault (got {mg})")
        res["recovery_s"] = (
            max(x for x in (rs, mg) if x is not None) if (rs is not None or mg is not None) else None
        )
    elif sensor == "chip-mag":
        h = log.header
        if h is None or "qmc" not in str(h.mag_kind).lower():
            res["why"].append(f"header says mag {getattr(h, 'mag_kind', None)}, expected qmc5883l")
        if not np.any(fl & FRESH["mag"]):
            res["why"].append("no fresh QMC5883L readings")
        if st.lost:
            res["why"].append(f"{st.lost} samples lost")
    elif sensor == "chip-mpu":
        h = log.header
        want = int(opts["mpu_whoami"], 16)
        if h is None or int(h.mpu_whoami) != want:
            res["why"].append(f"header WHO_AM_I {getattr(h, 'mpu_whoami', None)}, expected 0x{want:02x}")
        if st.lost:
            res["why"].append(f"{st.lost} samples lost")
    res["ok"] = not res["why"]
    return res


def run(ctx) -> List[Row]:
    fw = ctx.require_rig()
    ee = rigrun.provision_eeprom(ctx)
    reps = ctx.pick(1, 2, 4)
    cases = [c for c in CASES if ctx.level != "short" or c[0] in SHORT]
    rows = []
    k = 0
    for label, faults, opts, sensor, dur in cases:
        tries = reps if isinstance(dur, float) else 1
        agg = {"exp": 0, "rec": 0, "lost": 0, "cnt": 0, "ok": 0, "rs": [], "why": []}
        for _ in range(tries):
            r = one_case(ctx, label, faults, opts, sensor, dur, k, ee, fw)
            k += 1
            agg["exp"] += r["expected"]
            agg["rec"] += r["recovered"]
            agg["lost"] += r["lost"]
            agg["cnt"] += r["counted"]
            agg["ok"] += bool(r["ok"])
            if r["recovery_s"] is not None:
                agg["rs"].append(r["recovery_s"])
            agg["why"] += r["why"]
        if isinstance(dur, float):
            claim = "loop never hangs; flagged; others log; back within 1 s; losses counted"
        elif dur == "absent":
            claim = "keeps running, says so, the others log"
        elif sensor.startswith("chip"):
            claim = "detected and logged, nothing lost"
        else:
            claim = "errors flagged, never silent, nothing else lost"
        rows.append(
            Row(
                campaign=NAME,
                fault=label,
                tries=tries,
                samples_expected=agg["exp"],
                samples_recovered=agg["rec"],
                samples_lost=agg["lost"],
                lost_counted=agg["cnt"],
                recoveries=f"{agg['ok']}/{tries}",
                recover_ms_max=(max(agg["rs"]) * 1000 if agg["rs"] else None),
                claim=claim,
                status=PASS if agg["ok"] == tries else FAIL,
                note="; ".join(dict.fromkeys(agg["why"]))[:600],
            )
        )
    return rows
