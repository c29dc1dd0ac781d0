"""Byte layout of the Strapdown log (docs/log-format.md): the one Python place that knows it.

Owns the dtypes, the constants and the rules a header's fields must satisfy
(`check_header`). Mirrors firmware/lib/strapdown/sd_log.h; both are checked against
tests/data/golden_v1.* and tests/data/golden_v12.*. Everything is little-endian; blocks
are 512 bytes and end in CRC-32 (zlib.crc32) of bytes 0..507.
"""

from __future__ import annotations

import numpy as np

from .. import core

BLOCK_SIZE = 512
CRC_OFFSET = 508
BLOCK_HEADER_SIZE = 28
RECORD_SIZE = 48
RECORDS_PER_BLOCK = 10
VERSION_MAJOR = 1
VERSION_MINOR = 0  # what the host's log writer produces by default (compensated baro)
MINOR_BARO_RAW = 1  # firmware logs from minor 1 on: raw BMP180 UP / UT in the baro fields
MINOR_RUN_ID = 2  # from minor 2 on: a 32-bit run identity in the header and every data block
MINOR_KNOWN = 2  # the newest minor whose meaning this reader knows
FW_VERSION_LEN = 16
SETTINGS_SIZE = 96
QF_SETTINGS_SIZE = 32

MAGIC_HEADER = b"SDLH"
MAGIC_DATA = b"SDLD"
MAGIC_HEADER_U32 = int.from_bytes(MAGIC_HEADER, "little")
MAGIC_DATA_U32 = int.from_bytes(MAGIC_DATA, "little")

# Data block types (byte 17).
BLOCK_DATA = 1
BLOCK_END = 2  # last block of a run: logging stopped cleanly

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
    "mag_fresh": REC_MAG_FRESH,
    "mag_overflow": REC_MAG_OVERFLOW,
    "baro_fresh": REC_BARO_FRESH,
    "mpu_error": REC_MPU_ERROR,
    "mag_error": REC_MAG_ERROR,
    "baro_error": REC_BARO_ERROR,
    "accel_saturated": REC_ACCEL_SAT,
    "gyro_saturated": REC_GYRO_SAT,
    "after_gap": REC_AFTER_GAP,
    "calibrating": REC_CALIBRATING,
    "baro_valid": REC_BARO_VALID,
}

# Block status flags (uint16 at block offset 18).
BLK_MPU_MISSING = 1 << 0
BLK_MAG_MISSING = 1 << 1
BLK_BARO_MISSING = 1 << 2
BLK_STORAGE_ERROR = 1 << 3
BLK_FIFO_OVERFLOW = 1 << 4
BLK_CALIBRATING = 1 << 5
BLK_LOW_STACK = 1 << 6
STATUS_FLAGS_MASK = 0x7F  # bits 0..6; minor 2: bits 8..15 = FIFO overflow count mod 256
STATUS_FIFO_COUNT_SHIFT = 8
BLOCK_STATUS_FLAGS = {
    "mpu_missing": BLK_MPU_MISSING,
    "mag_missing": BLK_MAG_MISSING,
    "baro_missing": BLK_BARO_MISSING,
    "storage_error": BLK_STORAGE_ERROR,
    "fifo_overflow": BLK_FIFO_OVERFLOW,
    "calibrating": BLK_CALIBRATING,
    "low_stack": BLK_LOW_STACK,
}

BACKENDS = {1: "sd", 2: "serial", 3: "both"}
RESET_CAUSES = {1: "power-on", 2: "external", 4: "brown-out", 8: "watchdog"}  # ATmega328P MCUSR
MAG_KINDS = {0: "none", 1: "hmc5883l", 2: "qmc5883l"}
GYRO_RANGES_DPS = (250, 500, 1000, 2000)
ACCEL_RANGES_G = (2, 4, 8, 16)
BMP180_CALIB_NAMES = ("AC1", "AC2", "AC3", "AC4", "AC5", "AC6", "B1", "B2", "MB", "MC", "MD")
BMP180_CALIB_UNSIGNED = ("AC4", "AC5", "AC6")  # BMP180 datasheet §3.4
G_MPS2 = 9.80665

RECORD_DTYPE = np.dtype(
    [
        ("accel", "<i2", (3,)),  # raw LSB
        ("temp", "<i2"),  # MPU TEMP_OUT raw
        ("gyro", "<i2", (3,)),
        ("mag", "<i2", (3,)),
        ("baro_pa", "<i4"),  # Pa
        ("baro_temp_c10", "<i2"),  # 0.1 degC
        ("flags", "<u2"),  # REC_*
        ("cf", "<i2", (3,)),  # bam16 roll, pitch, heading
        ("kf", "<i2", (3,)),
        ("quat", "<i2", (4,)),  # q14 w, x, y, z
    ]
)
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
    ("fifo_overflows", "<u2"),  # minor 0/1; minor 2: low half of run_id
    ("run_number", "<u2"),  # minor 0/1; minor 2: high half of run_id
]
RUN_ID_OFFSET = 24  # data block: u32 run_id in minor 2 (fifo_overflows | run_number << 16 before)
HEADER_RUN_ID_OFFSET = 196
BLOCK_HEADER_DTYPE = np.dtype(BLOCK_HEADER_FIELDS)
assert BLOCK_HEADER_DTYPE.itemsize == BLOCK_HEADER_SIZE

DATA_BLOCK_DTYPE = np.dtype(
    BLOCK_HEADER_FIELDS
    + [
        ("records", RECORD_DTYPE, (RECORDS_PER_BLOCK,)),
        ("crc", "<u4"),
    ]
)
assert DATA_BLOCK_DTYPE.itemsize == BLOCK_SIZE

HEADER_BLOCK_DTYPE = np.dtype(
    [
        ("magic", "S4"),  # 0
        ("version_major", "u1"),  # 4
        ("version_minor", "u1"),  # 5
        ("block_size", "<u2"),  # 6
        ("firmware_version", "S16"),  # 8  NUL padded ASCII
        ("run_number", "<u4"),  # 24
        ("reset_cause", "u1"),  # 28 MCUSR bits
        ("storage_backend", "u1"),  # 29
        ("records_per_block", "u1"),  # 30
        ("record_size", "u1"),  # 31
        ("start_mcu_time_us", "<u4"),  # 32
        ("start_uptime_ms", "<u4"),  # 36
        ("sample_rate_hz", "<u2"),  # 40
        ("smplrt_div", "u1"),  # 42
        ("dlpf_cfg", "u1"),  # 43
        ("gyro_range", "u1"),  # 44 FS_SEL
        ("accel_range", "u1"),  # 45 AFS_SEL
        ("mag_kind", "u1"),  # 46
        ("mag_gain", "u1"),  # 47
        ("gyro_lsb_per_kdps", "<u4"),  # 48 LSB per 1000 deg/s
        ("accel_lsb_per_g", "<u4"),  # 52
        ("mag_lsb_per_gauss", "<u4"),  # 56
        ("temp_lsb_per_c100", "<u2"),  # 60 LSB per 100 degC (34000)
        ("temp_offset_c100", "<i2"),  # 62 0.01 degC at raw 0 (3653)
        ("mpu_whoami", "u1"),  # 64
        ("mag_id", "u1", (3,)),  # 65
        ("baro_present", "u1"),  # 68
        ("baro_chip_id", "u1"),  # 69
        ("baro_oss", "u1"),  # 70
        ("reserved0", "u1"),  # 71
        ("bmp180_calib", "<u2", (11,)),  # 72 AC1..MD as read
        ("reserved1", "<u2"),  # 94
        ("settings_blob", "u1", (SETTINGS_SIZE,)),  # 96 sd_fusion_settings_pack
        ("settings_size", "<u2"),  # 192
        ("reserved2", "u1", (2,)),  # 194 zero
        ("run_id", "<u4"),  # 196 minor 2: the run's identity (never 0); reserved 0 before
        ("boot_count", "<u4"),  # 200 minor 2: EEPROM boot counter at the run's start
        ("reserved3", "u1", (CRC_OFFSET - 204,)),  # 204..507 zero
        ("crc", "<u4"),  # 508
    ]
)
assert HEADER_BLOCK_DTYPE.itemsize == BLOCK_SIZE

# sd_fusion_settings_t as packed by sd_fusion_settings_pack (field order of sd_fusion.h,
# little-endian, no padding; qf blob then zero padding up to 96 bytes).
SETTINGS_DTYPE = np.dtype(
    [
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
    ]
)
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


# The sensor scales come from the core's one table (sd_sensor.h, through strapdown.core).
def gyro_lsb_per_kdps(gyro_range: int) -> int:
    """MPU-6050 gyro LSB per 1000 deg/s for FS_SEL 0..3 (product spec Table 6.1: 131 .. 16.4 x 1000)."""
    return int(round(core.gyro_lsb_per_dps(gyro_range) * 1000))


def accel_lsb_per_g(accel_range: int) -> int:
    """MPU-6050 accelerometer LSB per g for AFS_SEL 0..3 (product spec Table 6.2: 16384 .. 2048)."""
    return int(core.accel_lsb_per_g(accel_range))


def mag_lsb_per_gauss(mag_kind: int, mag_gain: int) -> int:
    """Magnetometer LSB per gauss by kind and gain code (HMC5883L datasheet Table 9, QMC5883L
    §9.2.3); 0 for a kind or gain without a scale (no magnetometer)."""
    try:
        return int(core.mag_lsb_per_gauss(mag_kind, mag_gain))
    except core.CoreError:
        return 0


# ---- header field rules (docs/log-format.md §3.1) ---------------------------------------
MPU_WHOAMI_KNOWN = (0x68, 0x70, 0x72, 0x98)  # genuine MPU-6050 and the clones in §3
TEMP_LSB_PER_C100 = 34000  # MPU-6050 register map §4.18: 340 LSB/degC
TEMP_OFFSET_C100 = 3653  # 36.53 degC at raw 0
BMP180_CHIP_ID = 0x55  # BMP180 datasheet §5.4 (register 0xD0)
RATE_MIN_HZ, RATE_MAX_HZ = 1, 1000  # 1 kHz / (1 + SMPLRT_DIV) with the DLPF on
# Calibration values the firmware's calibration can produce for a sane board: gyro bias
# within the MPU-6050's zero-rate output tolerance (product spec Table 6.1: +-20 deg/s),
# accel offset within 0.25 g (zero-g tolerance +-80 mg x/y, +-150 mg z, Table 6.2, with
# margin), hard iron within the HMC5883L's ADC range, soft-iron entries within 0.25..4 on
# the diagonal and +-1 off it.
GYRO_BIAS_MAX_DPS = 20.0
ACCEL_OFFSET_MAX_G = 0.25
MAG_HARD_IRON_MAX_LSB = 2048
SOFT_IRON_DIAG = (0.25, 4.0)
SOFT_IRON_OFFDIAG_MAX = 1.0

#: What each header field feeds (a field in error makes these quantities unknown).
QUANTITIES = ("accel", "gyro", "mag", "temp", "baro", "settings", "rate")


def check_header(h) -> list:
    """Every field of a header block (HEADER_BLOCK_DTYPE record) against docs/log-format.md
    §3.1. Returns [(name, severity, quantities, message)]: severity 'error' (the quantities
    listed are unknown: NaN or refused) or 'flag' (a named oddity, values still usable)."""
    out = []

    def add(name, sev, qty, msg):
        out.append((name, sev, tuple(qty), msg))

    minor = int(h["version_minor"])
    if minor > MINOR_KNOWN:
        add(
            "newer_minor",
            "flag",
            (),
            f"format 1.{minor} is newer than this reader (1.{MINOR_KNOWN}): " "new fields are ignored",
        )
    layout = (
        int(h["block_size"]),
        int(h["records_per_block"]),
        int(h["record_size"]),
        int(h["settings_size"]),
    )
    if layout != (BLOCK_SIZE, RECORDS_PER_BLOCK, RECORD_SIZE, SETTINGS_SIZE):
        add(
            "layout",
            "error",
            QUANTITIES,
            f"layout block/records/record/settings = {layout}, expected "
            f"{(BLOCK_SIZE, RECORDS_PER_BLOCK, RECORD_SIZE, SETTINGS_SIZE)}",
        )
    gr, ar, mk, mg = int(h["gyro_range"]), int(h["accel_range"]), int(h["mag_kind"]), int(h["mag_gain"])
    if gr > 3:
        add("gyro_range", "error", ("gyro",), f"gyro range code {gr} (0..3)")
    elif int(h["gyro_lsb_per_kdps"]) != gyro_lsb_per_kdps(gr):
        add(
            "gyro_scale",
            "error",
            ("gyro",),
            f"gyro scale {int(h['gyro_lsb_per_kdps'])} LSB/kdps contradicts "
            f"range code {gr} ({gyro_lsb_per_kdps(gr)})",
        )
    if ar > 3:
        add("accel_range", "error", ("accel",), f"accel range code {ar} (0..3)")
    elif int(h["accel_lsb_per_g"]) != accel_lsb_per_g(ar):
        add(
            "accel_scale",
            "error",
            ("accel",),
            f"accel scale {int(h['accel_lsb_per_g'])} LSB/g contradicts "
            f"range code {ar} ({accel_lsb_per_g(ar)})",
        )
    if mk not in MAG_KINDS:
        add("mag_kind", "error", ("mag",), f"unknown magnetometer kind {mk}")
    elif (mk == 1 and mg > 7) or (mk == 2 and mg > 1):
        add("mag_gain", "error", ("mag",), f"magnetometer gain code {mg} invalid for {MAG_KINDS[mk]}")
    elif int(h["mag_lsb_per_gauss"]) != mag_lsb_per_gauss(mk, mg if mk else 0):
        add(
            "mag_scale",
            "error",
            ("mag",),
            f"magnetometer scale {int(h['mag_lsb_per_gauss'])} LSB/gauss "
            f"contradicts {MAG_KINDS[mk]} gain {mg} ({mag_lsb_per_gauss(mk, mg if mk else 0)})",
        )
    if int(h["temp_lsb_per_c100"]) != TEMP_LSB_PER_C100 or int(h["temp_offset_c100"]) != TEMP_OFFSET_C100:
        add(
            "temp_scale",
            "error",
            ("temp",),
            f"temperature scale {int(h['temp_lsb_per_c100'])}/"
            f"{int(h['temp_offset_c100'])} (expected {TEMP_LSB_PER_C100}/{TEMP_OFFSET_C100})",
        )
    rate, div, dlpf = int(h["sample_rate_hz"]), int(h["smplrt_div"]), int(h["dlpf_cfg"])
    if not RATE_MIN_HZ <= rate <= RATE_MAX_HZ:
        add("rate", "error", ("rate",), f"sample rate {rate} Hz outside {RATE_MIN_HZ}..{RATE_MAX_HZ}")
    elif not 1 <= dlpf <= 6:
        add("dlpf_cfg", "flag", (), f"DLPF_CFG {dlpf}: the 1 kHz sample clock needs 1..6")
    elif 1000 // (1 + div) != rate:
        add(
            "rate_divider",
            "flag",
            (),
            f"sample rate {rate} Hz contradicts SMPLRT_DIV {div} " f"({1000 // (1 + div)} Hz)",
        )
    if int(h["storage_backend"]) not in BACKENDS:
        add("storage_backend", "flag", (), f"unknown storage backend {int(h['storage_backend'])}")
    if int(h["reset_cause"]) & ~0x0F:
        add(
            "reset_cause", "flag", (), f"reset cause 0x{int(h['reset_cause']):02x} has bits beyond MCUSR 0..3"
        )
    if int(h["mpu_whoami"]) not in MPU_WHOAMI_KNOWN:
        add("mpu_whoami", "flag", (), f"MPU WHO_AM_I 0x{int(h['mpu_whoami']):02x} is not a known part")
    fw = bytes(h["firmware_version"]).split(b"\0")[0]
    if not all(32 <= c < 127 for c in fw):
        add("firmware_version", "flag", (), "firmware version is not printable ASCII")
    bp = int(h["baro_present"])
    if bp > 1:
        add("baro_present", "error", ("baro",), f"baro_present = {bp} (0 or 1)")
    elif bp and minor >= MINOR_BARO_RAW:
        if int(h["baro_chip_id"]) != BMP180_CHIP_ID:
            add("baro_chip_id", "error", ("baro",), f"BMP180 chip id 0x{int(h['baro_chip_id']):02x} (0x55)")
        if int(h["baro_oss"]) > 3:
            add("baro_oss", "error", ("baro",), f"BMP180 oversampling {int(h['baro_oss'])} (0..3)")
        words = [int(w) for w in h["bmp180_calib"]]
        if any(w in (0, 0xFFFF) for w in words):  # BMP180 datasheet §3.4: never 0 or 0xFFFF
            add(
                "bmp180_calib", "error", ("baro",), "BMP180 calibration word 0 or 0xFFFF (not read correctly)"
            )
    reserved = (
        int(h["reserved0"]),
        int(h["reserved1"]),
        bytes(h["reserved2"].tobytes()),
        bytes(h["reserved3"].tobytes()),
    )
    if minor < MINOR_RUN_ID and (int(h["run_id"]) or int(h["boot_count"])):
        reserved += (b"\1",)
    if reserved[0] or reserved[1] or any(reserved[2]) or any(reserved[3]) or len(reserved) > 4:
        add("reserved_nonzero", "flag", (), "reserved header bytes are not 0")
    if minor >= MINOR_RUN_ID and int(h["run_id"]) == 0:
        add("run_id_zero", "error", ("identity",), "run_id 0 (a 1.2 run identity is never 0)")
    out.extend(check_settings(h, gr if gr <= 3 else None, ar if ar <= 3 else None))
    return out


def check_settings(h, gr, ar) -> list:
    """The settings blob (§6) of a header against the header's own fields and sane ranges."""
    out = []
    try:
        s = decode_settings(bytes(h["settings_blob"].tobytes()))
    except ValueError as exc:
        return [("settings_blob", "error", ("settings",), str(exc))]
    mism = [
        k
        for k in ("sample_rate_hz", "gyro_range", "accel_range", "mag_kind", "mag_gain")
        if s[k] != int(h[k])
    ]
    if mism:
        out.append(
            (
                "settings_mismatch",
                "error",
                ("settings",),
                "settings blob disagrees with the header on " + ", ".join(mism),
            )
        )
    if not 1 <= s["movmean_taps"] <= 64 or s["cf_alpha_q16"] == 0 or s["flags"] & ~1:
        out.append(
            (
                "settings_range",
                "error",
                ("settings",),
                f"settings out of range (movmean_taps {s['movmean_taps']}, cf_alpha_q16 {s['cf_alpha_q16']}, "
                f"flags 0x{s['flags']:02x})",
            )
        )
    bad = []
    if (
        gr is not None
        and max(abs(v) for v in s["gyro_bias_lsb"]) > GYRO_BIAS_MAX_DPS * gyro_lsb_per_kdps(gr) / 1000
    ):
        bad.append(f"gyro bias {s['gyro_bias_lsb']} LSB")
    if ar is not None and max(abs(v) for v in s["accel_offset_lsb"]) > ACCEL_OFFSET_MAX_G * accel_lsb_per_g(
        ar
    ):
        bad.append(f"accel offset {s['accel_offset_lsb']} LSB")
    if max(abs(v) for v in s["mag_hard_iron_lsb"]) > MAG_HARD_IRON_MAX_LSB:
        bad.append(f"hard iron {s['mag_hard_iron_lsb']} LSB")
    if s["flags"] & 1:
        w = np.asarray(s["mag_soft_iron_q14"], float).reshape(3, 3) / 16384.0
        off = w - np.diag(np.diag(w))
        if not (
            np.all((np.diag(w) >= SOFT_IRON_DIAG[0]) & (np.diag(w) <= SOFT_IRON_DIAG[1]))
            and np.abs(off).max() <= SOFT_IRON_OFFDIAG_MAX
        ):
            bad.append("soft-iron matrix")
    if bad:
        out.append(
            ("calibration_range", "error", ("settings",), "calibration out of range: " + "; ".join(bad))
        )
    if any(s_ for s_ in bytes(h["settings_blob"].tobytes())[92:]):
        out.append(("settings_reserved", "flag", (), "reserved settings bytes are not 0"))
    return out
