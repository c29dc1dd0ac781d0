"""Golden files: the Python reader decodes, and the Python writer reproduces, the bytes the
C builder (firmware/lib/strapdown/sd_log.cpp, tests/native/test_log) wrote."""

import json
import pathlib
import zlib

import numpy as np
import pytest
from hostlog_util import golden_data_blocks, golden_header_block, golden_records

import strapdown
import strapdown.log
from strapdown import core
from strapdown.log import format as lf
from strapdown.log import writer as logwriter

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
BIN = DATA / "golden_v1.bin"
EXP = json.loads((DATA / "golden_v1.json").read_text())


def test_dtypes_match_the_documented_sizes():
    assert lf.RECORD_DTYPE.itemsize == 48
    assert lf.BLOCK_HEADER_DTYPE.itemsize == 28
    assert lf.DATA_BLOCK_DTYPE.itemsize == 512
    assert lf.HEADER_BLOCK_DTYPE.itemsize == 512
    assert lf.SETTINGS_DTYPE.itemsize == 96
    assert lf.HEADER_BLOCK_DTYPE.fields["settings_blob"][1] == 96
    assert lf.DATA_BLOCK_DTYPE.fields["records"][1] == 28


def test_golden_file_is_intact():
    data = BIN.read_bytes()
    assert zlib.crc32(data) == EXP["file_crc32"]
    assert len(data) == 512 * (1 + len(EXP["blocks"]))


def test_golden_header_decodes_to_expected_values():
    log = strapdown.read_log(BIN)
    h, e = log.header, EXP["header"]
    assert h.format_version == tuple(e["format_version"])
    assert h.firmware_version == e["firmware_version"]
    assert h.run_number == e["run_number"]
    assert h.reset_cause == e["reset_cause"]
    assert set(h.reset_cause_names) == {"power-on", "watchdog"}
    assert h.storage_backend == "both"
    assert h.start_mcu_time_us == e["start_mcu_time_us"]
    assert h.sample_rate_hz == e["sample_rate_hz"] and h.smplrt_div == e["smplrt_div"]
    assert h.lsb_per_dps == e["gyro_lsb_per_kdps"] / 1000 == 65.5
    assert h.lsb_per_g == e["accel_lsb_per_g"] == 8192
    assert h.lsb_per_gauss == e["mag_lsb_per_gauss"] == 1090
    assert h.gyro_range_dps == 500 and h.accel_range_g == 4 and h.mag_kind == "hmc5883l"
    assert h.temp_lsb_per_c == 340.0 and h.temp_offset_c == 36.53
    assert h.mpu_whoami == e["mpu_whoami"] and h.mag_id == bytes(e["mag_id"])
    assert h.baro_present and h.baro_oss == e["baro_oss"]
    # BMP180 datasheet example coefficients with their signedness.
    assert h.bmp180_calib == {
        "AC1": 408,
        "AC2": -72,
        "AC3": -14383,
        "AC4": 32741,
        "AC5": 32757,
        "AC6": 23153,
        "B1": 6190,
        "B2": 4,
        "MB": -32768,
        "MC": -8711,
        "MD": 2868,
    }
    for k, v in EXP["settings"].items():
        assert h.settings[k] == v, k
    assert h.settings["declination_deg"] == pytest.approx(-19.48, abs=0.006)
    assert h.crc_ok


def test_golden_records_and_blocks_decode_to_expected_values():
    log = strapdown.read_log(BIN)
    recs = EXP["records"]
    assert len(log.records) == len(recs)
    for name in lf.RECORD_DTYPE.names:
        np.testing.assert_array_equal(log.records[name], np.array([r[name] for r in recs]), err_msg=name)
    np.testing.assert_array_equal(log.sample_index, [r["sample_index"] for r in recs])
    for name in (
        "seq",
        "first_sample_index",
        "mcu_time_us",
        "record_count",
        "block_type",
        "status",
        "lost_samples",
        "fifo_overflows",
        "run_number",
    ):
        np.testing.assert_array_equal(log.blocks[name], [b[name] for b in EXP["blocks"]], err_msg=name)
    rep = log.integrity
    assert rep.bad_blocks == [] and not rep.torn_tail
    assert rep.sample_gaps == [(10, 15)] and rep.missing_samples == 5
    assert rep.lost_samples == 5 and rep.fifo_overflows == 1
    assert rep.stopped_cleanly
    assert log.segments() == [(0, 10), (10, 24)]
    # Timestamps wrap through 2^32 in the last block; the fitted clock is still 250 Hz.
    assert log.clock["rate_hz"] == pytest.approx(250.0, rel=1e-9)
    np.testing.assert_allclose(log.time_s, log.sample_index / 250.0)
    # Flag views.
    assert log.mag_fresh.tolist() == [bool(r["flags"] & lf.REC_MAG_FRESH) for r in recs]
    k7 = 7
    assert log.records["flags"][k7] & lf.REC_ACCEL_SAT and log.records["flags"][k7] & lf.REC_MAG_OVERFLOW
    assert np.isnan(log.mag_gauss[k7]).all()
    assert log.records["flags"][10] & lf.REC_AFTER_GAP


def test_golden_physical_units():
    log = strapdown.read_log(BIN)
    r0 = EXP["records"][0]
    np.testing.assert_allclose(log.accel_mps2[0], np.array(r0["accel"]) / 8192 * 9.80665)
    np.testing.assert_allclose(log.gyro_dps[0], np.array(r0["gyro"]) / 65.5)
    np.testing.assert_allclose(log.mag_gauss[0], np.array(r0["mag"]) / 1090)
    np.testing.assert_allclose(log.temp_c[0], r0["temp"] / 340 + 36.53)
    np.testing.assert_allclose(log.cf_deg[0], np.array(r0["cf"]) * 180 / 32768)
    np.testing.assert_allclose(log.kf_deg[0], np.array(r0["kf"]) * 180 / 32768)
    np.testing.assert_allclose(log.quat[0], np.array(r0["quat"]) / 16384)
    if tuple(EXP["header"]["format_version"]) >= (1, lf.MINOR_BARO_RAW):
        # raw UP / UT in the file: the reader compensates with the core (datasheet §3.5)
        t10, pa = core.bmp180_compensate(
            EXP["header"]["bmp180_calib"],
            EXP["header"]["baro_oss"],
            [r0["baro_temp_c10"] & 0xFFFF],
            [r0["baro_pa"]],
        )
        assert log.baro_pa[0] == float(pa[0])
        assert log.baro_temp_c[0] == pytest.approx(t10[0] / 10)
    else:
        assert log.baro_pa[0] == r0["baro_pa"]
        assert log.baro_temp_c[0] == pytest.approx(r0["baro_temp_c10"] / 10)


def test_python_writer_reproduces_the_c_bytes():
    e, data = EXP["header"], BIN.read_bytes()
    blob = lf.encode_settings(EXP["settings"])
    assert blob == data[96:192]
    hdr = golden_header_block(e, blob)
    assert hdr == data[:512]
    recs = golden_records(EXP["records"])
    out = [hdr] + golden_data_blocks(EXP["blocks"], recs, "status", "run_number")
    assert b"".join(out) == data
    # make_log splits at the gap exactly like the firmware.
    idx = [r["sample_index"] for r in EXP["records"]]
    whole = logwriter.make_log(
        recs,
        sample_index=idx,
        header=hdr,
        rate_hz=250.0,
        t0_us=e["start_mcu_time_us"],
        run_number=e["run_number"],
        lost_samples=[0] * 10 + [5] * 14,
    )
    got = strapdown.log.Log.from_bytes(whole)
    np.testing.assert_array_equal(got.blocks["mcu_time_us"], [b["mcu_time_us"] for b in EXP["blocks"]])
    np.testing.assert_array_equal(got.records, recs)


def test_settings_blob_decoder_matches_the_core_pack():
    """The field order of strapdown.log.format.SETTINGS_DTYPE is the core's sd_fusion_settings_pack."""
    blob = core.default_settings_blob()
    s = lf.decode_settings(blob)
    assert s["sample_rate_hz"] == 250 and s["movmean_taps"] == 10
    assert s["cf_alpha_q16"] == 62259 and s["kf_r_udeg2"] == 30000
    assert s["mag_soft_iron_q14"] == [16384, 0, 0, 0, 16384, 0, 0, 0, 16384]
    assert lf.encode_settings(s) == bytes(blob)


def _c_enum(text, prefix):
    import re

    return {
        m.group(1): int(m.group(2)) for m in re.finditer(prefix + r"([A-Z_]+)\s*=\s*1u\s*<<\s*(\d+)", text)
    }


def test_flag_bits_and_offsets_agree_with_the_c_header():
    """strapdown/log/format.py and sd_log.h/.cpp name the same bits and offsets (no silent drift)."""
    import re

    core = pathlib.Path(__file__).resolve().parents[2] / "firmware" / "lib" / "strapdown"
    h = (core / "sd_log.h").read_text()
    cpp = (core / "sd_log.cpp").read_text()
    rec = _c_enum(h, "SD_REC_")
    py_rec = {k: v for k, v in vars(lf).items() if k.startswith("REC_")}
    assert {f"REC_{k}": 1 << b for k, b in rec.items()} == py_rec
    blk = _c_enum(h, "SD_BLK_")
    py_blk = {k: v for k, v in vars(lf).items() if k.startswith("BLK_")}
    assert {f"BLK_{k}": 1 << b for k, b in blk.items()} == py_blk
    # Header block offsets (enum H_* in sd_log.cpp) against the numpy dtype.
    names = {
        "MAGIC": "magic",
        "VER_MAJOR": "version_major",
        "VER_MINOR": "version_minor",
        "BLOCK_SIZE": "block_size",
        "FW_VERSION": "firmware_version",
        "RUN": "run_number",
        "RESET": "reset_cause",
        "BACKEND": "storage_backend",
        "RECS_PER_BLOCK": "records_per_block",
        "REC_SIZE": "record_size",
        "START_US": "start_mcu_time_us",
        "START_MS": "start_uptime_ms",
        "RATE": "sample_rate_hz",
        "SMPLRT_DIV": "smplrt_div",
        "DLPF": "dlpf_cfg",
        "GYRO_RANGE": "gyro_range",
        "ACCEL_RANGE": "accel_range",
        "MAG_KIND": "mag_kind",
        "MAG_GAIN": "mag_gain",
        "GYRO_SCALE": "gyro_lsb_per_kdps",
        "ACCEL_SCALE": "accel_lsb_per_g",
        "MAG_SCALE": "mag_lsb_per_gauss",
        "TEMP_SCALE": "temp_lsb_per_c100",
        "TEMP_OFFSET": "temp_offset_c100",
        "WHOAMI": "mpu_whoami",
        "MAG_ID": "mag_id",
        "BARO_PRESENT": "baro_present",
        "BARO_ID": "baro_chip_id",
        "BARO_OSS": "baro_oss",
        "BMP_CALIB": "bmp180_calib",
        "SETTINGS": "settings_blob",
        "SETTINGS_SIZE": "settings_size",
        "RUN_ID": "run_id",
        "BOOT_COUNT": "boot_count",
    }
    c_off = {m.group(1): int(m.group(2)) for m in re.finditer(r"\bH_([A-Z_]+) = (\d+)", cpp)}
    assert set(c_off) == set(names)
    for c, py in names.items():
        assert lf.HEADER_BLOCK_DTYPE.fields[py][1] == c_off[c], c
    b_off = {m.group(1).lower(): int(m.group(2)) for m in re.finditer(r"\bB_([A-Z_]+) = (\d+)", cpp)}
    alias = {
        "first": "first_sample_index",
        "time": "mcu_time_us",
        "count": "record_count",
        "type": "block_type",
        "lost": "lost_samples",
        "overflows": "fifo_overflows",
        "run": "run_number",
        "run_id": "fifo_overflows",
    }  # format 1.2: u32 run_id where 1.1 had the two u16
    for c, off in b_off.items():
        assert lf.BLOCK_HEADER_DTYPE.fields[alias.get(c, c)][1] == off, c
    r_off = {m.group(1).lower(): int(m.group(2)) for m in re.finditer(r"\bR_([A-Z_]+) = (\d+)", cpp)}
    ralias = {"baro_t": "baro_temp_c10"}
    assert len(r_off) == len(lf.RECORD_DTYPE.names)
    for c, off in r_off.items():
        assert lf.RECORD_DTYPE.fields[ralias.get(c, c)][1] == off, c
