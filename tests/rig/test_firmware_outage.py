"""MPU outages on the bus (NACKs, a held SDA line) while logging: the part keeps sampling
into its FIFO and pulsing data-ready, so the firmware drains the intact FIFO when the part
answers again (nothing lost while the outage is shorter than the FIFO's 340 ms), and after
a longer one counts the overflow and exactly the samples the FIFO could not hold. Sample
indices and record times stay on the MPU's sample grid throughout (docs/firmware.md
"MPU outages")."""

import numpy as np
import pytest
from test_firmware_helpers import read, run, text_lines

REC_AFTER_GAP, BLK_MPU_MISSING, BLK_FIFO_OVERFLOW = 1 << 8, 1, 1 << 4
# The rig's MCU clock is exact and its MPU has no clock error here (ppm 0): a record's
# time may differ from its sample's true instant only by the data-ready interrupt's
# latency and micros()'s 4 us resolution. The defect this guards against was 2.7 ms.
TIME_TOL_US = 60.0


def grid_residual_us(log, report):
    """Each block's first-record MCU time minus the true instant of its sample on the rig's
    MPU grid (first_sample_s + k * period since the last configuration), the constant
    offset of the MCU clock (~1 ms late start) removed. Index errors show as whole periods,
    timestamp errors as anything else."""
    mpu = report["mpu"]
    period = float(mpu["sample_period_s"])
    grid0 = float(mpu["first_sample_s"])
    bl = log.blocks
    t = np.unwrap(bl["mcu_time_us"].astype(np.float64), period=2.0**32) * 1e-6
    idx = bl["first_sample_index"].astype(np.float64)
    j0 = np.round(np.median(t - grid0 - idx * period) / period)  # grid sample of index 0
    r = (t - (grid0 + (idx + j0) * period)) * 1e6
    return r - np.median(r), period


def outage_run(tmp_path, name, fault, seconds=3.0):
    res = run(tmp_path, name, "static", seconds=seconds, faults=[fault])
    return res, read(res)


@pytest.mark.parametrize(
    "name,fault",
    [
        ("nack100", "nack:mpu@1.0+100"),  # 100 ms of NACKs: drop, retries 20, 40, 80 ms apart
        ("sdalow50", "sda-low@1.0+50"),  # 50 ms held SDA: timeouts, bus recovery
    ],
)
def test_short_outage_loses_nothing_and_keeps_time(tmp_path, name, fault):
    res, log = outage_run(tmp_path, name, fault)
    integ = log.integrity
    assert integ.lost_samples == 0 and integ.sample_gaps == [] and integ.fifo_overflows == 0
    idx = np.asarray(log.sample_index, dtype=np.int64)
    assert idx[0] == 0 and np.all(np.diff(idx) == 1)
    assert not np.any(log.records["flags"] & REC_AFTER_GAP)
    rep = res.rig_report
    assert rep["mpu"]["fifo_overflows"] == 0 and rep["mpu"]["resets"] == 2  # boot + start only
    assert rep["faults"][0]["applied"] > 0, "the fault never hit: the test tests nothing"
    lines = text_lines(res)
    assert "# mpu lost" in lines and "# mpu back" in lines
    assert np.any(log.blocks["status"] & BLK_MPU_MISSING), "no block names the outage"
    r, _ = grid_residual_us(log, rep)
    print(f"{name}: time residual {r.min():+.1f} .. {r.max():+.1f} us")
    assert np.abs(r).max() <= TIME_TOL_US
    # the run went on to its end at the sensor rate
    t = idx / float(log.header.sample_rate_hz)
    assert t.max() - t.min() > 2.4


def test_long_outage_counts_the_overflow_and_exactly_the_loss(tmp_path):
    """1 s of NACKs: the FIFO overflows after 340 ms (its packets are then misaligned and
    all of it is dropped). Lost = the samples between the last one read before the outage
    and the first one read after it, exactly (their true instants are the gap on the MPU
    grid); the rig's FIFO overflow is in the log's counter; the times after it are exact."""
    res, log = outage_run(tmp_path, "nack1000", "nack:mpu@1.0+1000", seconds=3.5)
    rep = res.rig_report
    integ = log.integrity
    idx = np.asarray(log.sample_index, dtype=np.int64)
    d = np.diff(idx)
    assert d.min() >= 1
    gaps = np.flatnonzero(d > 1)
    assert len(gaps) == 1, f"one gap expected, got {len(gaps)}"
    missing = int(d[gaps[0]] - 1)
    assert integ.lost_samples == missing
    rate = float(log.header.sample_rate_hz)
    print(f"nack1000: lost {missing} samples ({missing / rate * 1e3:.0f} ms)")
    # the loss is the outage (1 s) plus the retry back-off beyond it, minus nothing: the
    # samples still in the FIFO at the overflow are gone with it
    assert 1.0 * rate <= missing <= 1.6 * rate
    assert np.all(log.records["flags"][gaps + 1] & REC_AFTER_GAP)
    # the overflow: counted by the rig once (its FIFO_OFLOW_INT stays set), by the log once
    assert rep["mpu"]["fifo_overflows"] == 1
    assert integ.fifo_overflows == 1
    assert np.any(log.blocks["status"] & BLK_FIFO_OVERFLOW)
    assert rep["mpu"]["resets"] == 2  # never re-initialised
    r, _ = grid_residual_us(log, rep)
    print(f"nack1000: time residual {r.min():+.1f} .. {r.max():+.1f} us")
    assert np.abs(r).max() <= TIME_TOL_US
