"""Firmware on the virtual rig with every sensor combination and with sensor faults:
identification, fresh/held flags, missing sensors reported and picked up again
(docs/firmware.md "Sensors")."""

import numpy as np
import pytest
from test_firmware_helpers import read, run, text_lines

REC_MAG_FRESH, REC_BARO_FRESH, REC_MAG_ERROR, REC_BARO_ERROR = 1, 4, 16, 32
BLK_MAG_MISSING, BLK_BARO_MISSING = 2, 4


@pytest.mark.parametrize(
    "mag,whoami,baro",
    [
        ("qmc", "0x68", True),
        ("hmc", "0x70", True),
        ("hmc", "0x72", True),
        ("hmc", "0x98", False),
        ("none", "0x68", False),
    ],
)
def test_boot_with_sensor_combination(tmp_path, mag, whoami, baro):
    res = run(
        tmp_path, f"{mag}-{whoami}-{baro}", "static", seconds=1.5, mag=mag, mpu_whoami=whoami, baro=baro
    )
    log = read(res)
    h = log.header
    assert h.mpu_whoami == int(whoami, 16)
    assert h.mag_kind == {"hmc": "hmc5883l", "qmc": "qmc5883l", "none": "none"}[mag]
    assert bool(h.baro_present) == baro
    flags = log.records["flags"]
    assert len(flags) > 250
    assert log.integrity.lost_samples == 0
    mag_fresh = (flags & REC_MAG_FRESH) != 0
    baro_fresh = (flags & REC_BARO_FRESH) != 0
    if mag == "none":
        assert not mag_fresh.any() and np.all(flags & REC_MAG_ERROR)
        assert np.all(log.blocks["status"] & BLK_MAG_MISSING)
    else:
        if mag == "hmc":
            # Single measurements triggered at 75 Hz by the firmware: never more than that.
            # These 1.2 s of records lie in the KF transient after `start` (its first 8 s,
            # KF_TRANSIENT_S), where a batch that waited for a UART block can span two
            # magnetometer periods and take one reading (docs/firmware.md "Acquisition"):
            # 65-80 /s as in test_firmware_serial, 66.7 /s measured here (80 of 90); the
            # steady state's 75 /s is test_firmware_load's. The WHO_AM_I does not change the
            # timing (0x68 gives the same records). No gap is longer than two periods.
            periods = 75 * len(flags) / 250
            assert 65 * len(flags) / 250 <= mag_fresh.sum() <= periods + 1
            assert np.diff(np.nonzero(mag_fresh)[0]).max() <= 2 * 250 / 75 + 1
        else:
            # QMC5883L free-running at 100 Hz, read when DRDY is set. While a serial block is
            # in flight (10.24 ms at 500 kbaud, longer than the QMC's 10 ms period) no sample is
            # processed and the mag is not read, so some conversions are overwritten unread
            # (the chip's DOR): 65-100 fresh readings per second, never a stale one marked fresh
            # (docs/firmware.md "Magnetometer"). How many depends on the QMC's conversion phase
            # against the batches, which `start` sets (it configures the part again); on the rig
            # both clocks are exact, so the phase stays where it starts (67 /s here).
            assert 0.65 * 100 * len(flags) / 250 <= mag_fresh.sum() <= 1.1 * 100 * len(flags) / 250
        assert not np.any(flags & REC_MAG_ERROR)
    if baro:
        assert baro_fresh.sum() > 0 and not np.any(flags & REC_BARO_ERROR)
    else:
        assert not baro_fresh.any() and np.all(flags & REC_BARO_ERROR)
        assert np.all(log.blocks["status"] & BLK_BARO_MISSING)
    lines = text_lines(res)
    assert any(l.startswith("# sensors mpu 0x%02x" % int(whoami, 16)) for l in lines), lines


def test_no_mpu_is_reported_and_start_refused(tmp_path):
    uart = tmp_path / "uart-in.txt"
    uart.write_text("@0.3 start\n@0.5 calibrate static\n@0.7 calibrate stop\n")
    res = run(tmp_path, "nompu", "static", seconds=1.0, mpu_whoami="none", uart_in=str(uart))
    lines = text_lines(res)
    assert any(l.startswith("# sensors mpu 0x00") for l in lines), lines
    # the final lines of the refused actions (docs/commands.md §2: "err <command>: <why>")
    for reply in ("err start: mpu missing", "err calibrate: mpu missing", "err calibrate: idle"):
        assert reply in lines, lines


def test_no_mpu_autostart_says_why(tmp_path):
    uart = tmp_path / "uart-in.txt"
    uart.write_text("@5.6 version\n")  # after the autostart (autostart_s 5, docs/commands.md)
    res = run(tmp_path, "nompu_auto", "static", seconds=5.8, mpu_whoami="none", uart_in=str(uart))
    lines = text_lines(res)
    assert "# autostart: mpu missing" in lines and lines[-1].startswith("ok version"), lines


def test_unplugged_magnetometer_is_flagged_and_picked_up_again(tmp_path):
    res = run(tmp_path, "unplug", "static", seconds=3.5, faults=["unplug:mag@1.0-1.6"])
    log = read(res)
    assert log.integrity.lost_samples == 0  # the MPU goes on
    flags = log.records["flags"]
    t = log.sample_index / 250.0 + log.header.start_mcu_time_us / 1e6
    err = (flags & REC_MAG_ERROR) != 0
    assert err.any(), "magnetometer loss not flagged"
    assert t[err].min() >= 1.0 and t[err].min() < 1.2
    # retried every 500 ms: back within 1 s of the fault's end
    assert t[err].max() < 1.6 + 1.0
    fresh_after = (flags & REC_MAG_FRESH) != 0
    assert fresh_after[t > 2.7].sum() > 40
    lines = text_lines(res)
    assert "# mag lost" in lines and "# mag back" in lines


def test_baro_nack_burst_is_flagged_and_recovered(tmp_path):
    res = run(tmp_path, "baronack", "static", seconds=3.0, faults=["nack:baro@1.0+300"])
    log = read(res)
    flags = log.records["flags"]
    t = log.sample_index / 250.0 + log.header.start_mcu_time_us / 1e6
    assert np.any(flags[(t > 1.0) & (t < 1.6)] & REC_BARO_ERROR)
    assert np.any(flags[t > 2.5] & REC_BARO_FRESH)
    assert log.integrity.lost_samples == 0


# ---- MPU outages: never drop silently --------------------------------
REC_AFTER_GAP, BLK_MPU_MISSING = 1 << 8, 1


# (A NACK or held-bus outage shorter than the FIFO loses nothing: test_firmware_outage.py.)
@pytest.mark.parametrize(
    "name,fault,max_lost",
    [
        ("unplug", "unplug:mpu@1.0-1.5", 230),  # 0.5 s unplugged + the back-off (<= 320 ms)
    ],
)
def test_mpu_outage_is_counted_flagged_and_short(tmp_path, name, fault, max_lost):
    """The samples the sensor clock produced while the MPU was gone are counted as lost
    (sample index advanced, lost counter, AFTER_GAP flag), the block spanning the outage
    names the MPU, and retries come soon (first after 20 ms, back-off to 500 ms)."""
    from strapdown_tools.reliability.rigrun import SILENT_TOLERANCE, silent_loss

    res = run(tmp_path, name, "static", seconds=3.0, faults=[fault])
    log = read(res)
    lost = log.integrity.lost_samples
    assert lost > 0, "an MPU outage lost no sample?"
    print(f"{name}: lost {lost}")
    assert lost <= max_lost, f"{lost} samples lost: the MPU stayed away too long"
    # the MCU clock agrees with the sample index: nothing passed without an index
    assert silent_loss(log, float(log.header.sample_rate_hz)) <= SILENT_TOLERANCE
    # the sample index jumps exactly by the counted loss, and the record after it is flagged
    idx = np.asarray(log.sample_index, dtype=np.int64)
    jumps = np.diff(idx)
    assert jumps.min() >= 1
    assert int((jumps - 1).sum()) == lost
    gap_at = np.nonzero(jumps > 1)[0] + 1
    assert np.all(log.records["flags"][gap_at] & REC_AFTER_GAP)
    assert np.any(log.blocks["status"] & BLK_MPU_MISSING), "no block names the MPU"
    lines = text_lines(res)
    assert "# mpu lost" in lines and "# mpu back" in lines
    # logging goes on to the end of the run
    t = idx / float(log.header.sample_rate_hz)
    assert t.max() - t.min() > 1.5
