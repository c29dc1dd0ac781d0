"""The oracle of the rig's clock-wrap run (strapdown_tools.reliability.wrap.check_wrap_run) on
synthetic logs: a clean log across the 2^32 us wrap passes; a timestamp glitch, a log that
does not cross the wrap, a lost block, or a rate that does not match the MPU clock fail."""

import zlib

import numpy as np

from strapdown.log import Log
from strapdown.log import format as lf
from strapdown.log import writer as logwriter
from strapdown_tools.reliability import wrap

PPM = 100.0
RATE = 250.0 * (1 + PPM * 1e-6)
START = wrap.PRESET_START_US


def make(n=2500, t0_us=(1 << 32) - 4_000_000, rate=RATE, drop=None, glitch=None):
    rec = logwriter.make_records(n, seed=1)
    rec["flags"] |= np.where(np.arange(n) % 5 == 0, lf.REC_BARO_FRESH, 0).astype(rec["flags"].dtype)
    idx = np.arange(n)
    if drop is not None:
        keep = (idx < drop) | (idx >= drop + 10)
        rec, idx = rec[keep], idx[keep]
    data = bytearray(
        logwriter.make_log(
            rec, sample_index=idx, rate_hz=rate, t0_us=t0_us, run_number=wrap.PRESET_RUN_NUMBER
        )
    )
    if glitch is not None:  # one block's timestamp off by `us`
        blk, us = glitch
        o = (blk + 1) * 512
        t = int.from_bytes(data[o + 12 : o + 16], "little")
        b = bytearray(data[o : o + 512])
        b[12:16] = ((t + us) & 0xFFFFFFFF).to_bytes(4, "little")
        data[o : o + 512] = b
        data[o + 508 : o + 512] = (zlib.crc32(bytes(data[o : o + 508])) & 0xFFFFFFFF).to_bytes(4, "little")
    return Log.from_bytes(bytes(data))


def check(log, **kw):
    return wrap.check_wrap_run(log, {}, START, PPM, replay=False, **kw)


def test_clean_log_across_the_wrap_passes():
    res = check(make())
    assert res["why"] == [], res["why"]
    assert res["wraps"] == 1 and abs(res["rate_ppm"] - PPM) < 0.5 and res["interval_dev_max_us"] <= 1.0
    assert abs(res["records"] - res["expected_by_rate"]) <= 1.0


def test_timestamp_glitch_fails():
    res = check(make(glitch=(120, 40)))
    assert any("interval" in w for w in res["why"]), res["why"]


def test_log_not_crossing_the_wrap_fails():
    assert any("does not cross" in w for w in check(make(t0_us=1_000_000))["why"])


def test_lost_block_fails():
    assert any("missing" in w for w in check(make(drop=1000))["why"])


def test_rate_not_the_mpu_clock_fails():
    assert any("fitted rate" in w for w in check(make(rate=250.0))["why"])


def test_wrong_run_number_fails():
    assert any("run number" in w for w in check(make(), run_number=7)["why"])
