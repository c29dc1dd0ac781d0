"""Writer of the Strapdown log format (tests, simulations, fixtures, the golden files).

Produces the same bytes as the firmware's C builder (sd_log_build_header / sd_log_block_*)
for the same inputs; tests/host/test_logformat_golden.py checks it on tests/data/golden_v1.*
and tests/data/golden_v12.* (format 1.2: the run identity in every block).
"""

from __future__ import annotations

import zlib
from typing import Iterable, Optional

import numpy as np

from . import format as lf


def _crc(block: bytearray) -> bytes:
    block[lf.CRC_OFFSET : lf.BLOCK_SIZE] = zlib.crc32(bytes(block[: lf.CRC_OFFSET])).to_bytes(4, "little")
    return bytes(block)


def default_settings_blob(sample_rate_hz: int = 250) -> bytes:
    """The paper's settings (sd_fusion_settings_default) as a blob, for tests without the core."""
    return lf.encode_settings(
        {
            "sample_rate_hz": sample_rate_hz,
            "gyro_range": 0,
            "accel_range": 0,
            "mag_kind": 1,
            "mag_gain": 0,
            "movmean_taps": 10,
            "flags": 0,
            "cf_alpha_q16": 62259,
            "kf_r_udeg2": 30000,
            "kf_q_angle_udeg2_per_s": 1000,
            "kf_q_bias_udps2_per_s": 3000,
            "declination_bam16": 0,
            "mag_soft_iron_q14": [16384, 0, 0, 0, 16384, 0, 0, 0, 16384],
        }
    )


def header_block(
    *,
    firmware_version: str = "py-writer",
    run_number: int = 1,
    reset_cause: int = 1,
    storage_backend: int = 1,
    start_mcu_time_us: int = 0,
    start_uptime_ms: int = 0,
    sample_rate_hz: Optional[int] = None,
    smplrt_div: Optional[int] = None,
    dlpf_cfg: int = 2,
    settings_blob: Optional[bytes] = None,
    gyro_lsb_per_kdps: Optional[int] = None,
    accel_lsb_per_g: Optional[int] = None,
    mag_lsb_per_gauss: Optional[int] = None,
    temp_lsb_per_c100: int = 34000,
    temp_offset_c100: int = 3653,
    mpu_whoami: int = 0x68,
    mag_id: bytes = b"H43",
    baro_present: int = 1,
    baro_chip_id: int = 0x55,
    baro_oss: int = 0,
    bmp180_calib: Iterable[int] = (0,) * 11,
    version: tuple = (lf.VERSION_MAJOR, lf.VERSION_MINOR),
    run_id: int = 0,
    boot_count: int = 0,
) -> bytes:
    """One 512-byte header block. Ranges, mag kind/gain come from the settings blob (as in C);
    scale factors default to the datasheet values for those ranges."""
    blob = settings_blob if settings_blob is not None else default_settings_blob(sample_rate_hz or 250)
    s = lf.decode_settings(blob)
    h = np.zeros(1, lf.HEADER_BLOCK_DTYPE)
    h["magic"] = lf.MAGIC_HEADER
    h["version_major"], h["version_minor"] = version
    h["block_size"] = lf.BLOCK_SIZE
    fw = firmware_version.encode("ascii")[: lf.FW_VERSION_LEN]
    h["firmware_version"] = fw
    h["run_number"] = run_number
    h["reset_cause"] = reset_cause
    h["storage_backend"] = storage_backend
    h["records_per_block"] = lf.RECORDS_PER_BLOCK
    h["record_size"] = lf.RECORD_SIZE
    h["start_mcu_time_us"] = start_mcu_time_us
    h["start_uptime_ms"] = start_uptime_ms
    rate = sample_rate_hz if sample_rate_hz is not None else s["sample_rate_hz"]
    h["sample_rate_hz"] = rate
    h["smplrt_div"] = smplrt_div if smplrt_div is not None else max(0, 1000 // max(rate, 1) - 1)
    h["dlpf_cfg"] = dlpf_cfg
    h["gyro_range"], h["accel_range"] = s["gyro_range"], s["accel_range"]
    h["mag_kind"], h["mag_gain"] = s["mag_kind"], s["mag_gain"]
    h["gyro_lsb_per_kdps"] = (
        gyro_lsb_per_kdps if gyro_lsb_per_kdps is not None else lf.gyro_lsb_per_kdps(s["gyro_range"] & 3)
    )
    h["accel_lsb_per_g"] = (
        accel_lsb_per_g if accel_lsb_per_g is not None else lf.accel_lsb_per_g(s["accel_range"] & 3)
    )
    h["mag_lsb_per_gauss"] = (
        mag_lsb_per_gauss
        if mag_lsb_per_gauss is not None
        else lf.mag_lsb_per_gauss(s["mag_kind"], s["mag_gain"])
    )
    h["temp_lsb_per_c100"] = temp_lsb_per_c100
    h["temp_offset_c100"] = temp_offset_c100
    h["mpu_whoami"] = mpu_whoami
    h["mag_id"] = np.frombuffer(bytes(mag_id)[:3].ljust(3, b"\0"), np.uint8)
    h["baro_present"] = baro_present
    h["baro_chip_id"] = baro_chip_id
    h["baro_oss"] = baro_oss
    h["bmp180_calib"] = np.asarray(list(bmp180_calib), np.int64) & 0xFFFF
    h["settings_blob"] = np.frombuffer(blob, np.uint8)
    h["settings_size"] = lf.SETTINGS_SIZE
    if version[1] >= lf.MINOR_RUN_ID:
        h["run_id"] = run_id & 0xFFFFFFFF
        h["boot_count"] = boot_count & 0xFFFFFFFF
    return _crc(bytearray(h.tobytes()))


def data_block(
    records,
    *,
    seq: int,
    first_sample_index: int,
    mcu_time_us: int,
    run_number: int = 1,
    block_type: int = lf.BLOCK_DATA,
    status: int = 0,
    lost_samples: int = 0,
    fifo_overflows: int = 0,
    run_id: Optional[int] = None,
) -> bytes:
    """One 512-byte data block holding 0..10 records (RECORD_DTYPE array).

    `run_id` given: format 1.2 (u32 run identity at 24; status bits 8..15 carry the
    cumulative FIFO overflow count modulo 256). Else 1.0/1.1 (fifo_overflows u16 at 24,
    run_number u16 at 26)."""
    records = np.asarray(records, lf.RECORD_DTYPE).reshape(-1)
    if len(records) > lf.RECORDS_PER_BLOCK:
        raise ValueError(f"a data block holds at most {lf.RECORDS_PER_BLOCK} records")
    b = np.zeros(1, lf.DATA_BLOCK_DTYPE)
    b["magic"] = lf.MAGIC_DATA
    b["seq"] = seq & 0xFFFFFFFF
    b["first_sample_index"] = first_sample_index & 0xFFFFFFFF
    b["mcu_time_us"] = mcu_time_us & 0xFFFFFFFF
    b["record_count"] = len(records)
    b["block_type"] = block_type
    b["lost_samples"] = lost_samples
    if run_id is None:
        b["status"] = status
        b["fifo_overflows"] = min(fifo_overflows, 0xFFFF)
        b["run_number"] = run_number & 0xFFFF
    else:
        b["status"] = (status & lf.STATUS_FLAGS_MASK) | (
            (fifo_overflows & 0xFF) << lf.STATUS_FIFO_COUNT_SHIFT
        )
        b["fifo_overflows"] = run_id & 0xFFFF
        b["run_number"] = (run_id >> 16) & 0xFFFF
    b["records"][0, : len(records)] = records
    return _crc(bytearray(b.tobytes()))


def make_records(n: int, seed: int = 0) -> np.ndarray:
    """Deterministic plausible records (for tests): rest with noise, 1 g on z."""
    rng = np.random.default_rng(seed)
    r = np.zeros(n, lf.RECORD_DTYPE)
    r["accel"] = rng.integers(-200, 200, (n, 3))
    r["accel"][:, 2] += 16384
    r["gyro"] = rng.integers(-50, 50, (n, 3))
    r["mag"] = rng.integers(-400, 400, (n, 3))
    r["temp"] = rng.integers(-2000, 2000, n)
    r["baro_pa"] = 101325 + rng.integers(-50, 50, n)
    r["baro_temp_c10"] = 215
    r["flags"] = np.where(np.arange(n) % 3 == 0, lf.REC_MAG_FRESH, 0) | lf.REC_BARO_VALID
    r["cf"] = rng.integers(-32768, 32767, (n, 3))
    r["kf"] = rng.integers(-32768, 32767, (n, 3))
    r["quat"] = rng.integers(-16384, 16384, (n, 4))
    return r


def make_log(
    records,
    *,
    sample_index=None,
    header: Optional[bytes] = None,
    rate_hz: float = 250.0,
    t0_us: int = 0,
    run_number: int = 1,
    end: bool = True,
    lost_samples=None,
    header_kwargs: Optional[dict] = None,
    run_id: Optional[int] = None,
    status=None,
) -> bytes:
    """A whole log: header block + data blocks (10 records each; a sample-index gap starts a new
    block, as the firmware does). mcu_time_us of a block = t0_us + index * 1e6 / rate_hz (mod 2^32).
    `lost_samples` (per record) defaults to the firmware's count: every sample index
    skipped since the first record. `end`: the last block is an END block ("stopped cleanly"). `run_id`: format 1.2 with
    that identity. `status`: per-record block status (a block takes the OR of its records')."""
    records = np.asarray(records, lf.RECORD_DTYPE).reshape(-1)
    n = len(records)
    idx = np.arange(n, dtype=np.int64) if sample_index is None else np.asarray(sample_index, np.int64)
    if header is None:
        kw = dict(run_number=run_number, sample_rate_hz=int(rate_hz))
        if run_id is not None:
            kw.update(version=(lf.VERSION_MAJOR, lf.MINOR_RUN_ID), run_id=run_id)
        kw.update(header_kwargs or {})
        header = header_block(**kw)
    out = [header]
    starts = []
    i = 0
    while i < n:
        j = i + 1
        while j < n and j - i < lf.RECORDS_PER_BLOCK and idx[j] == idx[j - 1] + 1:
            j += 1
        starts.append((i, j))
        i = j
    if not starts and end:
        starts.append((0, 0))
    for seq, (a, b) in enumerate(starts):
        first = int(idx[a]) if b > a else (int(idx[-1]) + 1 if n else 0)
        if lost_samples is None:  # as the firmware counts: every index skipped is lost
            lost = int(idx[min(a, n - 1)] - idx[0] - min(a, n - 1)) if n else 0
        else:
            lost = int(lost_samples[min(a, n - 1)]) if n else 0
        out.append(
            data_block(
                records[a:b],
                seq=seq,
                first_sample_index=first,
                mcu_time_us=int(round(t0_us + first * 1e6 / rate_hz)) & 0xFFFFFFFF,
                run_number=run_number,
                lost_samples=lost,
                run_id=run_id,
                status=int(np.bitwise_or.reduce(np.asarray(status)[a:b]))
                if status is not None and b > a
                else 0,
                block_type=lf.BLOCK_END if (end and seq == len(starts) - 1) else lf.BLOCK_DATA,
            )
        )
    return b"".join(out)
