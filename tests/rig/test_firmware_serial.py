"""Firmware end to end on the virtual rig over the serial backend: lossless 250 Hz logging,
sample count, raw records against the rig's ground truth, fused angles against the core
(docs/firmware.md "Tests")."""

import numpy as np
import pytest
from test_firmware_helpers import (
    START_OFFSET_MAX_S,
    assert_lossless_run,
    assert_realtime,
    read,
    run,
    text_lines,
)

from strapdown import core

RATE_HZ = 250


@pytest.fixture(scope="module")
def static_run(tmp_path_factory):
    return run(tmp_path_factory.mktemp("fw"), "static", "static", seconds=4.0)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    # no sensor errors: the raw records must equal the re-quantised ground truth
    return run(
        tmp_path_factory.mktemp("fw"), "paper", "paper", seconds=4.0, scenario_options={"errors": "none"}
    )


def test_header_describes_the_run(static_run):
    log = read(static_run)
    h = log.header
    assert h.format_version[0] == 1
    assert h.firmware_version.startswith("strapdown-")
    assert h.sample_rate_hz == RATE_HZ and h.smplrt_div == 3
    assert h.dlpf_cfg == 2  # 98 Hz gyro bandwidth < 125 Hz Nyquist
    assert h.lsb_per_dps == pytest.approx(131.0) and h.lsb_per_g == 16384
    assert h.mpu_whoami == 0x68 and h.mag_kind == "hmc5883l" and h.baro_present
    assert h.reset_cause_names == ["power-on"]
    assert h.storage_backend == "serial"


def test_static_run_is_lossless_and_counts_every_sample(static_run):
    log = read(static_run)
    assert_realtime(static_run)
    # sample count = rate x logged duration (start offset and held-back tail documented)
    assert_lossless_run(log, 4.0, RATE_HZ, START_OFFSET_MAX_S)
    # the rig's MPU produced exactly these samples (sensor clock pacing)
    assert static_run.rig_report["mpu"]["measured_rate_hz"] == pytest.approx(RATE_HZ, rel=1e-6)


def test_text_only_between_blocks(static_run):
    log = read(static_run)
    assert log.integrity.bad_blocks == []
    lines = text_lines(static_run)
    assert any(l.startswith("# strapdown") for l in lines)
    assert any(l.startswith("ok start") for l in lines)


def test_raw_records_match_ground_truth(paper_run):
    sim = __import__("strapdown.sim", fromlist=["truth_at"])
    log = read(paper_run)
    tr = sim.truth_at(log, paper_run.truth_path, paper_run.rig_report)
    rec = log.records
    h = log.header
    # body axes after the firmware's chip->body mapping; quantisation to LSB (round) and
    # the rig sampling the scenario at the same instants: within 2 LSB
    acc_lsb = np.asarray(tr["specific_force_g"]) * h.lsb_per_g
    gyr_lsb = np.asarray(tr["rate_dps"]) * h.lsb_per_dps
    assert np.max(np.abs(rec["accel"] - acc_lsb)) <= 2.0
    assert np.max(np.abs(rec["gyro"] - gyr_lsb)) <= 2.0
    fresh = log.mag_fresh
    # the run's first record carries a real reading (held values are never from an earlier
    # run or zero: the host's float filters start their heading from them)
    assert fresh[0] and np.any(rec["mag"][0] != 0)
    # HMC5883L at 75 Hz. The slow sensors are read once per batch of 3 samples (docs/firmware.md
    # "Acquisition"): in these first seconds (the KF transient) a batch that waited for a
    # UART block can span two magnetometer periods and take one reading; from ~8 s on every
    # reading is taken (tests/rig/test_firmware_load.py checks 75 Hz there)
    assert 65 <= fresh.sum() / (len(rec) / RATE_HZ) <= 80
    mag_lsb = np.asarray(tr["mag_gauss"]) * h.lsb_per_gauss
    # a magnetometer sample is taken up to one MPU period before/after its record
    assert np.max(np.abs(rec["mag"][fresh] - mag_lsb[fresh])) <= 0.01 * h.lsb_per_gauss + 2
    baro = log.baro_fresh
    assert baro.sum() > 0
    # raw UP/UT in the log (format minor 1), compensated by the reader with the core
    assert h.format_version[1] >= 1
    assert np.max(np.abs(log.baro_pa[baro] - np.asarray(tr["pressure_pa"])[baro])) < 30


def test_fused_angles_are_the_cores(paper_run):
    log = read(paper_run)
    assert log.integrity.sample_gaps == [], "replay needs a gap-free run"
    fixed = core.replay_fixed(log)
    # the firmware runs the same fixed-point code: bit-exact
    np.testing.assert_array_equal(fixed["cf_bam16"], log.records["cf"])
    np.testing.assert_array_equal(fixed["kf_bam16"], log.records["kf"])
    # and against the core's double reference on the same logged raw data
    ref = core.replay_ref(log)
    for key_f, key_r in (("cf", "cf_deg"), ("kf", "kf_deg")):
        d = core.bam16_to_deg(log.records[key_f]) - ref[key_r]
        d = (d + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(d[:, :2])) < 0.5, key_f  # roll, pitch


def test_image_publishes_the_constants_the_tools_read():
    """main.cpp publishes the firmware's constants as absolute ELF symbols; the bench reads
    them (firmware/bench/bench_firmware.py) instead of copies, and the host's own views of
    the same numbers must agree with the image."""
    import sys

    from test_firmware_helpers import FW_ELF, ROOT

    sys.path.insert(0, str(ROOT / "firmware" / "bench"))
    import bench_firmware
    import rigtools

    from strapdown.log import format as lf
    from strapdown_tools.reliability import wrap

    c = bench_firmware.firmware_constants(str(FW_ELF))
    assert c["f_cpu_hz"] == rigtools.F_CPU
    assert c["records_per_block"] == lf.RECORDS_PER_BLOCK
    assert c["fifo_packets"] == 1024 // 12  # MPU-6050 FIFO / accel+gyro packet
    assert 1 <= c["acq_batch"] < c["fifo_packets"] - c["records_per_block"]
    assert c["eeprom_boot_count_addr"] == wrap.EEPROM_BOOT_COUNT_ADDR
