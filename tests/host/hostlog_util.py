"""Test fixtures of the host-command tests: logs of a known motion whose fused values come
from the core (strapdown_tools.bench.synthetic_motion / write_synthetic_log), with a truth.npz
in strapdown.sim's format and a rig-report.json stating the sample timing."""

import json
import os

import numpy as np

from strapdown.log import format as lf
from strapdown.log import writer
from strapdown_tools import bench


def write_truth(dirname, truth, rate_hz=250):
    meta = {"scenario": "synthetic", "seed": 0, "row_rate_hz": rate_hz}
    path = os.path.join(dirname, "truth.npz")
    np.savez_compressed(path, meta_json=np.array(json.dumps(meta)), **truth)
    with open(os.path.join(dirname, "rig-report.json"), "w") as fh:
        json.dump({"mpu": {"first_sample_s": 0.0, "sample_period_s": 1.0 / rate_hz}}, fh)
    return path


def motion_log(dirname, seconds=20.0, seed=5, name="log.bin", rate_hz=250, **kw):
    """Writes DIR/log.bin and DIR/truth.npz; returns (log_path, truth_path, arrays, truth)."""
    arrays, truth = bench.synthetic_motion(seconds, rate_hz, seed, **kw)
    path = os.path.join(dirname, name)
    bench.write_synthetic_log(path, arrays, rate_hz=rate_hz)
    return path, write_truth(dirname, truth, rate_hz), arrays, truth


def rest_log(
    dirname,
    seconds=30.0,
    gyro_bias_lsb=(120, -45, 30),
    accel_offset_lsb=(300, -200, 150),
    seed=7,
    name="rest.bin",
    move_after_s=None,
):
    """Board level at rest (FRD: accel reads -1 g on z) with known raw offsets; optionally
    moving after `move_after_s`."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 250)
    acc = rng.normal(0, 40, (n, 3)) + np.array([0, 0, -16384]) + np.asarray(accel_offset_lsb)
    gyr = rng.normal(0, 7, (n, 3)) + np.asarray(gyro_bias_lsb)
    if move_after_s is not None:
        k = int(move_after_s * 250)
        tt = np.arange(n - k) / 250.0
        gyr[k:] += 131 * 40 * np.sin(2 * np.pi * 0.5 * tt)[:, None]
        acc[k:] += 3000 * np.sin(2 * np.pi * 0.7 * tt)[:, None]
    mag = np.tile([250.0, 0.0, -189.0], (n, 1)) + rng.normal(0, 2, (n, 3))
    arrays = {
        "accel": np.round(acc).astype(np.int16),
        "gyro": np.round(gyr).astype(np.int16),
        "mag": np.round(mag).astype(np.int16),
        "mag_fresh": (np.arange(n) % 3 == 0).astype(np.uint8),
    }
    path = os.path.join(dirname, name)
    bench.write_synthetic_log(path, arrays)
    return path, arrays


def mag_rotation_log(dirname, hard_iron_lsb=(80, -120, 45), soft=None, seconds=60.0, seed=8, name="mag.bin"):
    """Board turned through all orientations (random smooth rotation) with known hard iron."""
    from strapdown import methods

    rng = np.random.default_rng(seed)
    k = int(seconds * 250) // 3
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    # the paper's procedure (§3.1): a full turn about z (level), then about x, then about y
    q = np.vstack(
        [
            methods.quat_from_axis_angle(np.tile(ax, (k, 1)), ang)
            for ax in ([0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0])
        ]
    )
    n = len(q)
    r = methods.quat_to_rotmat(q)
    m_b = np.einsum("nji,j->ni", r, np.array([0.183, 0.0, -0.138])) * 1370
    if soft is not None:
        m_b = m_b @ np.asarray(soft).T
    mag = m_b + np.asarray(hard_iron_lsb) + rng.normal(0, 2, (n, 3))
    f = np.einsum("nji,j->ni", r, np.array([0.0, 0.0, -16384.0]))
    arrays = {
        "accel": np.round(f).astype(np.int16),
        "gyro": np.zeros((n, 3), np.int16),
        "mag": np.round(mag).astype(np.int16),
        "mag_fresh": np.ones(n, np.uint8),
    }
    path = os.path.join(dirname, name)
    bench.write_synthetic_log(path, arrays)
    return path, arrays


# header fields of a golden file's expected JSON that the host writer takes as they are
GOLDEN_HEADER_FIELDS = (
    "firmware_version",
    "run_number",
    "reset_cause",
    "storage_backend",
    "start_mcu_time_us",
    "start_uptime_ms",
    "sample_rate_hz",
    "smplrt_div",
    "dlpf_cfg",
    "gyro_lsb_per_kdps",
    "accel_lsb_per_g",
    "mag_lsb_per_gauss",
    "temp_lsb_per_c100",
    "temp_offset_c100",
    "mpu_whoami",
    "baro_present",
    "baro_chip_id",
    "baro_oss",
    "bmp180_calib",
)


def golden_header_block(expected: dict, settings_blob: bytes, *extra_fields) -> bytes:
    """The header block the host writer builds from a golden file's expected header (its
    JSON "header"), with the settings blob and any further fields named in extra_fields."""
    e = expected
    fields = {k: e[k] for k in GOLDEN_HEADER_FIELDS + tuple(extra_fields)}
    return writer.header_block(
        settings_blob=settings_blob, mag_id=bytes(e["mag_id"]), version=tuple(e["format_version"]), **fields
    )


def golden_records(expected_records: list) -> np.ndarray:
    """The records of a golden file's expected JSON ("records") as the reader's dtype."""
    recs = np.zeros(len(expected_records), lf.RECORD_DTYPE)
    for i, r in enumerate(expected_records):
        for name in lf.RECORD_DTYPE.names:
            recs[name][i] = r[name]
    return recs


def golden_data_blocks(expected_blocks: list, recs: np.ndarray, status_key: str, *extra_fields) -> list:
    """The data blocks of a golden file, built by the host writer from its expected JSON
    ("blocks", each with record_count, seq, first_sample_index, mcu_time_us, block_type,
    lost_samples, fifo_overflows and the status under `status_key`; `extra_fields` are passed
    through by name, e.g. run_number or run_id) over `recs` in order."""
    out, k = [], 0
    for b in expected_blocks:
        n = b["record_count"]
        out.append(
            writer.data_block(
                recs[k : k + n],
                seq=b["seq"],
                first_sample_index=b["first_sample_index"],
                mcu_time_us=b["mcu_time_us"],
                block_type=b["block_type"],
                status=b[status_key],
                lost_samples=b["lost_samples"],
                fifo_overflows=b["fifo_overflows"],
                **{f: b[f] for f in extra_fields},
            )
        )
        k += n
    return out
