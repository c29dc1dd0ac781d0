"""Byte layout of the Strapdown log (docs/log-format.md): the one Python place that knows it.

Mirrors firmware/lib/strapdown/sd_log.h; both are checked against tests/data/golden_v1.*.
Everything is little-endian; blocks are 512 bytes and end in CRC-32 (zlib.crc32) of bytes 0..507.
"""
from __future__ import annotations

import numpy as np

BLOCK_SIZE = 512
CRC_OFFSET = 508
BLOCK_HEADER_SIZE = 28
RECORD_SIZE = 48
RECORDS_PER_BLOCK = 10
VERSION_MAJOR = 1
VERSION_MINOR = 0                # what the host's log writer produces (compensated baro)
MINOR_BARO_RAW = 1               # firmware logs from minor 1 on: raw BMP180 UP / UT in the baro fields
FW_VERSION_LEN = 16
SETTINGS_SIZE = 96
QF_SETTINGS_SIZE = 32

MAGIC_HEADER = b"SDLH"
MAGIC_DATA = b"SDLD"
MAGIC_HEADER_U32 = int.from_bytes(MAGIC_HEADER, "little")
MAGIC_DATA_U32 = int.from_bytes(MAGIC_DATA, "little")

# Data block types (byte 17).
BLOCK_DATA = 1
BLOCK_END = 2            # last block of a run: logging stopped cleanly

# Record flags (uint16 at record offset 26); bits 11..15 reserved (0).
REC_MAG_FRESH = 1 << 0
REC_MAG_OVERFLOW = 1 << 1
REC_BARO_FRESH = 1 << 2
REC_MPU_ERROR = 1 << 3
REC_MAG_ERROR = 1 << 4
REC_BARO_ERROR = 1 << 5
REC_ACCEL_SAT = 1 << 6
REC_GYRO_SAT = 1 << 7
REC_AFTER_GAP = 1 << 8
REC_CALIBRATING = 1 << 9
REC_BARO_VALID = 1 << 10
RECORD_FLAGS = {
    "mag_fresh": REC_MAG_FRESH, "mag_overflow": REC_MAG_OVERFLOW, "baro_fresh": REC_BARO_FRESH,
    "mpu_error": REC_MPU_ERROR, "mag_error": REC_MAG_ERROR, "baro_error": REC_BARO_ERROR,
    "accel_saturated": REC_ACCEL_SAT, "gyro_saturated": REC_GYRO_SAT, "after_gap": REC_AFTER_GAP,
    "calibrating": REC_CALIBRATING, "baro_valid": REC_BARO_VALID,
}

# Block status flags (uint16 at block offset 18).
BLK_MPU_MISSING = 1 << 0
BLK_MAG_MISSING = 1 << 1
BLK_BARO_MISSING = 1 << 2
BLK_STORAGE_ERROR = 1 << 3
BLK_FIFO_OVERFLOW = 1 << 4
BLK_CALIBRATING = 1 << 5
BLK_LOW_STACK = 1 << 6
BLOCK_STATUS_FLAGS = {
    "mpu_missing": BLK_MPU_MISSING, "mag_missing": BLK_MAG_MISSING, "baro_missing": BLK_BARO_MISSING,
    "storage_error": BLK_STORAGE_ERROR, "fifo_overflow": BLK_FIFO_OVERFLOW,
    "calibrating": BLK_CALIBRATING, "low_stack": BLK_LOW_STACK,
}

BACKENDS = {1: "sd", 2: "serial", 3: "both"}
RESET_CAUSES = {1: "power-on", 2: "external", 4: "brown-out", 8: "watchdog"}   # ATmega328P MCUSR
MAG_KINDS = {0: "none", 1: "hmc5883l", 2: "qmc5883l"}
GYRO_RANGES_DPS = (250, 500, 1000, 2000)
ACCEL_RANGES_G = (2, 4, 8, 16)
BMP180_CALIB_NAMES = ("AC1", "AC2", "AC3", "AC4", "AC5", "AC6", "B1", "B2", "MB", "MC", "MD")
BMP180_CALIB_UNSIGNED = ("AC4", "AC5", "AC6")    # BMP180 datasheet §3.4
G_MPS2 = 9.80665

RECORD_DTYPE = np.dtype([
    ("accel", "<i2", (3,)),          # raw LSB
    ("temp", "<i2"),                 # MPU TEMP_OUT raw
    ("gyro", "<i2", (3,)),
    ("mag", "<i2", (3,)),
    ("baro_pa", "<i4"),              # Pa
    ("baro_temp_c10", "<i2"),        # 0.1 degC
    ("flags", "<u2"),                # REC_*
    ("cf", "<i2", (3,)),             # bam16 roll, pitch, heading
    ("kf", "<i2", (3,)),
    ("quat", "<i2", (4,)),           # q14 w, x, y, z
])
assert RECORD_DTYPE.itemsize == RECORD_SIZE

BLOCK_HEADER_FIELDS = [
    ("magic", "S4"),
    ("seq", "<u4"),
    ("first_sample_index", "<u4"),
    ("mcu_time_us", "<u4"),
    ("record_count", "u1"),
    ("block_type", "u1"),
    ("status", "<u2"),
    ("lost_samples", "<u4"),
    ("fifo_overflows", "<u2"),
    ("run_number", "<u2"),
]
BLOCK_HEADER_DTYPE = np.dtype(BLOCK_HEADER_FIELDS)
assert BLOCK_HEADER_DTYPE.itemsize == BLOCK_HEADER_SIZE

DATA_BLOCK_DTYPE = np.dtype(BLOCK_HEADER_FIELDS + [
    ("records", RECORD_DTYPE, (RECORDS_PER_BLOCK,)),
    ("crc", "<u4"),
])
assert DATA_BLOCK_DTYPE.itemsize == BLOCK_SIZE

HEADER_BLOCK_DTYPE = np.dtype([
    ("magic", "S4"),                 # 0
    ("version_major", "u1"),         # 4
    ("version_minor", "u1"),         # 5
    ("block_size", "<u2"),           # 6
    ("firmware_version", "S16"),     # 8  NUL padded ASCII
    ("run_number", "<u4"),           # 24
    ("reset_cause", "u1"),           # 28 MCUSR bits
    ("storage_backend", "u1"),       # 29
    ("records_per_block", "u1"),     # 30
    ("record_size", "u1"),           # 31
    ("start_mcu_time_us", "<u4"),    # 32
    ("start_uptime_ms", "<u4"),      # 36
    ("sample_rate_hz", "<u2"),       # 40
    ("smplrt_div", "u1"),            # 42
    ("dlpf_cfg", "u1"),              # 43
    ("gyro_range", "u1"),            # 44 FS_SEL
    ("accel_range", "u1"),           # 45 AFS_SEL
    ("mag_kind", "u1"),              # 46
    ("mag_gain", "u1"),              # 47
    ("gyro_lsb_per_kdps", "<u4"),    # 48 LSB per 1000 deg/s
    ("accel_lsb_per_g", "<u4"),      # 52
    ("mag_lsb_per_gauss", "<u4"),    # 56
    ("temp_lsb_per_c100", "<u2"),    # 60 LSB per 100 degC (34000)
    ("temp_offset_c100", "<i2"),     # 62 0.01 degC at raw 0 (3653)
    ("mpu_whoami", "u1"),            # 64
    ("mag_id", "u1", (3,)),          # 65
    ("baro_present", "u1"),          # 68
    ("baro_chip_id", "u1"),          # 69
    ("baro_oss", "u1"),              # 70
    ("reserved0", "u1"),             # 71
    ("bmp180_calib", "<u2", (11,)),  # 72 AC1..MD as read
    ("reserved1", "<u2"),            # 94
    ("settings_blob", "u1", (SETTINGS_SIZE,)),  # 96 sd_fusion_settings_pack
    ("settings_size", "<u2"),        # 192
    ("reserved2", "u1", (2,)),       # 194 zero
    ("run_id", "<u4"),               # 196 minor 2: the run's identity (never 0); reserved 0 before
    ("boot_count", "<u4"),           # 200 minor 2: EEPROM boot counter at the run's start
    ("reserved3", "u1", (CRC_OFFSET - 204,)),   # 204..507 zero
    ("crc", "<u4"),                  # 508
])
assert HEADER_BLOCK_DTYPE.itemsize == BLOCK_SIZE

# sd_fusion_settings_t as packed by sd_fusion_settings_pack (field order of sd_fusion.h,
# little-endian, no padding; qf blob then zero padding up to 96 bytes).
SETTINGS_DTYPE = np.dtype([
    ("sample_rate_hz", "<u2"),
    ("gyro_range", "u1"),
    ("accel_range", "u1"),
    ("mag_kind", "u1"),
    ("mag_gain", "u1"),
    ("movmean_taps", "u1"),
    ("flags", "u1"),
    ("cf_alpha_q16", "<u2"),
    ("kf_r_udeg2", "<u4"),
    ("kf_q_angle_udeg2_per_s", "<u4"),
    ("kf_q_bias_udps2_per_s", "<u4"),
    ("declination_bam16", "<i2"),
    ("gyro_bias_lsb", "<i2", (3,)),
    ("accel_offset_lsb", "<i2", (3,)),
    ("mag_hard_iron_lsb", "<i2", (3,)),
    ("mag_soft_iron_q14", "<i2", (9,)),
    ("qf", "u1", (QF_SETTINGS_SIZE,)),
    ("reserved", "u1", (SETTINGS_SIZE - 60 - QF_SETTINGS_SIZE,)),
])
assert SETTINGS_DTYPE.itemsize == SETTINGS_SIZE


def decode_settings(blob: bytes) -> dict:
    """The 96-byte fusion settings blob -> dict of raw integer fields plus derived units."""
    blob = bytes(blob)
    if len(blob) != SETTINGS_SIZE:
        raise ValueError(f"settings blob must be {SETTINGS_SIZE} bytes, got {len(blob)}")
    rec = np.frombuffer(blob, SETTINGS_DTYPE)[0]
    out = {}
    for name in SETTINGS_DTYPE.names:
        if name == "reserved":
            continue
        v = rec[name]
        out[name] = bytes(v.tobytes()) if name == "qf" else (v.tolist() if np.ndim(v) else int(v))
    # Derived values in everyday units (docs/log-format.md §6).
    out["cf_alpha"] = out["cf_alpha_q16"] / 65536.0
    out["kf_r_deg2"] = out["kf_r_udeg2"] * 1e-6
    out["kf_q_angle_deg2_per_s"] = out["kf_q_angle_udeg2_per_s"] * 1e-6
    out["kf_q_bias_dps2_per_s"] = out["kf_q_bias_udps2_per_s"] * 1e-6
    out["declination_deg"] = out["declination_bam16"] * 180.0 / 32768.0
    out["soft_iron"] = bool(out["flags"] & 1)
    out["mag_soft_iron"] = (np.array(out["mag_soft_iron_q14"], float) / 16384.0).reshape(3, 3).tolist()
    return out


def encode_settings(settings: dict) -> bytes:
    """Inverse of decode_settings (raw integer fields only; missing fields are 0)."""
    arr = np.zeros(1, SETTINGS_DTYPE)
    for name in SETTINGS_DTYPE.names:
        if name in settings and name != "reserved":
            v = settings[name]
            arr[name] = np.frombuffer(bytes(v), np.uint8) if name == "qf" else v
    return arr.tobytes()


def decode_bmp180_calib(words) -> dict:
    """11 words as read -> {AC1: .., ..., MD: ..} with the datasheet's signedness."""
    out = {}
    for name, w in zip(BMP180_CALIB_NAMES, [int(x) for x in words]):
        out[name] = w if name in BMP180_CALIB_UNSIGNED else (w - 65536 if w >= 32768 else w)
    return out


def flag_names(flags: int, table: dict = RECORD_FLAGS) -> list:
    return [name for name, bit in table.items() if flags & bit]


def gyro_lsb_per_kdps(gyro_range: int) -> int:
    """MPU-6050 product spec Table 6.1 (131, 65.5, 32.8, 16.4 LSB per deg/s) x 1000."""
    return (131000, 65500, 32800, 16400)[gyro_range]


def accel_lsb_per_g(accel_range: int) -> int:
    return 16384 >> accel_range        # MPU-6050 product spec Table 6.2


def mag_lsb_per_gauss(mag_kind: int, mag_gain: int) -> int:
    if mag_kind == 1:                  # HMC5883L datasheet Table 9
        return (1370, 1090, 820, 660, 440, 390, 330, 230)[mag_gain]
    if mag_kind == 2:                  # QMC5883L datasheet §9.2.3
        return (12000, 3000)[mag_gain]
    return 0
