"""strapdown info LOG: integrity summary, header, duration, samples, gaps, sensors, parameters."""

from __future__ import annotations

import numpy as np

from ._common import fitted_rate_hz, hget, open_log, settings_of, write_json

NAME = "info"
HELP = "integrity summary, header, duration, samples, gaps, sensors and parameters of a log"


def add_arguments(p):
    p.add_argument("log", metavar="LOG", help="log file (SD card LOGnnnnn.BIN or a serial capture)")
    p.add_argument("--json", action="store_true", help="print a machine-readable summary")


def summary(log) -> dict:
    h = log.header
    integ = log.integrity
    n = int(len(log.records))
    idx = np.asarray(log.sample_index)
    rate = fitted_rate_hz(log)
    span = int(idx[-1] - idx[0] + 1) if n else 0
    segs = log.segments()
    out = {
        "format_version": hget(h, "format_version"),
        "firmware_version": hget(h, "firmware_version"),
        "run_number": hget(h, "run_number"),
        "reset_cause": hget(h, "reset_cause"),
        "nominal_rate_hz": hget(h, "sample_rate_hz"),
        "fitted_rate_hz": round(rate, 4),
        "samples": n,
        "sample_span": span,
        "missing_samples": span - n,
        "duration_s": round(span / rate, 3) if n else 0.0,
        "segments": len(segs),
        "blocks_total": hget(integ, "total_blocks"),
        "blocks_valid": hget(integ, "valid_blocks"),
        "blocks_bad": integ.bad_block_count,
        "integrity": integ.verdict(),
        "integrity_verdicts": [{"level": a, "code": b, "text": c} for a, b, c in integ.verdicts()],
        "header_state": (
            "missing"
            if integ.header_missing
            else "damaged (CRC mismatch), not used"
            if integ.header_crc_bad
            else "errors: " + ", ".join(n for n, _ in integ.header_errors)
            if integ.header_errors
            else "ok"
        ),
        "identity": integ.identity,
        "gyro_lsb_per_dps": hget(h, "lsb_per_dps"),
        "accel_lsb_per_g": hget(h, "lsb_per_g"),
        "mag_kind": hget(h, "mag_kind"),
        "mag_lsb_per_gauss": hget(h, "lsb_per_gauss"),
        "mpu_whoami": hget(h, "mpu_whoami"),
        "mag_id": hget(h, "mag_id"),
        "baro_present": hget(h, "baro_present"),
        "settings": settings_of(log),
    }
    return out


def run(args) -> int:
    log = open_log(args.log)
    s = summary(log)
    if args.json:
        write_json(s)
        return 0
    who = s["mpu_whoami"]
    print(f"file          {args.log}")
    print(f"integrity     {s['integrity']}")
    for v in s["integrity_verdicts"]:
        print(f"  {v['level']:<4}        {v['text']}")
    print(
        f"header        {s['header_state']}"
        + (f", identity {s['identity']['kind']} {s['identity']['value']:#x}" if s["identity"] else "")
    )
    print(
        f"format        {s['format_version']}   firmware {s['firmware_version']}   run {s['run_number']}"
        f"   reset cause {s['reset_cause']}"
    )
    print(f"rate          nominal {s['nominal_rate_hz']} Hz, fitted {s['fitted_rate_hz']} Hz")
    print(
        f"samples       {s['samples']} in {s['segments']} segment(s), {s['missing_samples']} missing,"
        f" duration {s['duration_s']} s"
    )
    print(f"blocks        {s['blocks_total']} total, {s['blocks_valid']} valid, {s['blocks_bad']} bad")
    print(
        f"sensors       MPU WHO_AM_I {('0x%02x' % who) if isinstance(who, int) else who},"
        f" mag {s['mag_kind']} ({s['mag_lsb_per_gauss']} LSB/gauss), baro {s['baro_present']}"
    )
    print(f"scales        gyro {s['gyro_lsb_per_dps']} LSB/(deg/s), accel {s['accel_lsb_per_g']} LSB/g")
    st = s["settings"]
    if st:
        print("parameters    " + ", ".join(f"{k}={v}" for k, v in st.items() if k != "qf"))
    return 0
