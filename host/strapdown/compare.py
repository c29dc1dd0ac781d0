"""Orientation methods compared on the same raw samples.

Owns: running the on-board quaternion filter (fixed point, bit-exact with the UNO) and its
double reference through the core's binding (strapdown.core.qf_batch), VQF (Laidig & Seel
2023), Madgwick (2011, `ahrs`) and the paper's CF / KF (strapdown.methods) on one raw data
set; the raw data of a `strapdown.sim` scenario (`make_raw`) or of a log (`raw_from_log`);
the scenario's static calibration as `set` commands; total orientation error (angle of
q_est^-1 q_true) and its RMSE. Used by `strapdown evaluate` and the developer tools.
"""

from __future__ import annotations

import numpy as np

from . import core
from . import methods as M
from .sim import make_scenario

SETTINGS_SIZE = 32  # SD_QF_SETTINGS_SIZE (sd_qf.h)
MAG_HMC5883L = 1  # sd_mag_kind_t (sd_sensor.h)

# qf settings blob layout (sd_qf_settings_pack): name -> (offset, bytes)
BLOB_FIELDS = {
    "enabled": (0, 1),
    "options": (1, 1),
    "acc_tau_ms": (2, 2),
    "mag_tau_ms": (4, 2),
    "bias_forget_ms": (6, 2),
    "rest_th_mdps": (8, 2),
    "rest_time_ms": (10, 2),
    "rest_tau_ms": (12, 2),
    "bias_max_mdps": (14, 2),
    "mag_norm_th_pct": (16, 1),
    "mag_dip_th_deg": (17, 1),
    "mag_reject_max_s": (18, 2),
    "mag_ref_tau_s": (20, 2),
}


# The sensor scales of the core's one table (sd_sensor.h, through strapdown.core).
def gyro_lsb_per_dps(gyro_range: int) -> float:
    """MPU-6050 gyro LSB per deg/s for FS_SEL 0..3 (131 .. 16.4)."""
    return core.gyro_lsb_per_dps(gyro_range)


def accel_lsb_per_g(accel_range: int) -> float:
    """MPU-6050 accelerometer LSB per g for AFS_SEL 0..3 (16384 .. 2048)."""
    return core.accel_lsb_per_g(accel_range)


def mag_lsb_per_gauss(mag_gain: int, mag_kind: int = MAG_HMC5883L) -> float:
    """Magnetometer LSB per gauss (HMC5883L gain 0..7: 1370 .. 230; QMC5883L 0..1)."""
    return core.mag_lsb_per_gauss(mag_kind, mag_gain)


def default_blob(**overrides) -> bytes:
    """The core's default qf settings blob with fields of BLOB_FIELDS overridden."""
    b = bytearray(core.qf_default_blob())
    for k, v in overrides.items():
        off, size = BLOB_FIELDS[k]
        b[off : off + size] = int(v).to_bytes(size, "little")
    return bytes(b)


def run_qf(raw: dict, fixed: bool = True, blob: bytes = None, with_status: bool = False):
    """Runs sd_qf (strapdown.core.qf_batch) over raw LSB arrays; returns (n, 4) float
    quaternions (and status, quat_q14)."""
    q, st, q14 = core.qf_batch(raw, fixed=fixed, blob=default_blob() if blob is None else blob)
    return (q, st, q14) if with_status else q


# ---------------------------------------------------------------------------------------
# raw data from a scenario


def make_raw(
    sc,
    rate_hz: int = 250,
    mag_rate_hz: float = 75.0,
    gyro_range: int = 0,
    accel_range: int = 0,
    mag_gain: int = 1,
    calibrate_gyro: bool = True,
    calibrate_matrix: bool = False,
) -> dict:
    """Sample a Scenario (made with mount='identity': rows are body axes) like the firmware:
    MPU at rate_hz, HMC at mag_rate_hz held between readings; quantise and saturate; then
    apply the static calibration with the true turn-on errors (accelerometer offset,
    hard/soft iron; gyro turn-on bias when calibrate_gyro) as the core would from the
    paper's §3.1 calibration runs, rounded to LSB."""
    rows = sc.rows.astype(float)
    step = int(round(sc.row_rate_hz / rate_hz))
    idx = np.arange(0, len(rows), step)
    t = idx / float(sc.row_rate_hz)
    meta = sc.meta
    mount = np.asarray(meta["mount_body_to_chip"], float)
    chip = meta["true_errors_chip"]
    g_sens = gyro_lsb_per_dps(gyro_range)
    a_sens = accel_lsb_per_g(accel_range)
    m_sens = mag_lsb_per_gauss(mag_gain)
    gyro = np.clip(np.round(rows[idx, 0:3] @ mount * g_sens), -32768, 32767)
    accel = np.clip(np.round(rows[idx, 3:6] @ mount * a_sens), -32768, 32767)
    # magnetometer readings at its own instants, held (sample-and-hold) between them
    k_mag = np.floor(t * mag_rate_hz + 1e-9).astype(int)
    fresh = np.r_[1, np.diff(k_mag) > 0].astype(np.uint8)
    mrow = np.minimum(np.round(k_mag / mag_rate_hz * sc.row_rate_hz).astype(int), len(rows) - 1)
    mag = np.clip(np.round(rows[mrow, 6:9] @ mount * m_sens), -2048, 2047)
    # static calibration (body axes)
    ab = mount.T @ np.asarray(chip["accel_bias_g"], float)
    accel = accel - np.round(ab * a_sens)
    if calibrate_gyro:
        gb = mount.T @ np.asarray(chip["gyro_bias_dps"], float)
        gyro = gyro - np.round(gb * g_sens)
    if calibrate_matrix:  # 6-position / turntable calibration of scale and misalignment
        am = mount.T @ np.asarray(chip["accel_matrix"], float) @ mount
        gm = mount.T @ np.asarray(chip["gyro_matrix"], float) @ mount
        accel = np.round(accel @ np.linalg.inv(am).T)
        gyro = np.round(gyro @ np.linalg.inv(gm).T)
    hi = mount.T @ np.asarray(chip["mag_hard_iron_gauss"], float)
    soft = mount.T @ np.asarray(chip["mag_matrix"], float) @ mount
    mag = (mag - np.round(hi * m_sens)) @ np.linalg.inv(soft).T
    mag = np.round(mag)
    dec = float(meta["environment"]["declination_deg"])
    return {
        "rate_hz": rate_hz,
        "t_s": t,
        "gyro_lsb": np.clip(gyro, -32768, 32767).astype(np.int16),
        "accel_lsb": np.clip(accel, -32768, 32767).astype(np.int16),
        "mag_lsb": np.clip(mag, -32768, 32767).astype(np.int16),
        "mag_fresh": fresh,
        "gyro_range": gyro_range,
        "accel_range": accel_range,
        "mag_kind": MAG_HMC5883L,
        "mag_gain": mag_gain,
        "declination_deg": dec,
        "declination_bam16": int(round(dec / 180.0 * 32768)),
        "lsb_per_dps": g_sens,
        "lsb_per_g": a_sens,
        "lsb_per_gauss": m_sens,
        "truth_quat": sc.quat_wxyz[idx],
    }


def scenario_raw(name: str, seconds=None, seed: int = 0, **kw) -> dict:
    opts = {
        k: kw.pop(k)
        for k in list(kw)
        if k
        in (
            "peak_dps",
            "mag_disturbance",
            "taps",
            "errors",
            "environment",
            "heading_deg",
            "roll_deg",
            "pitch_deg",
        )
    }
    sc = make_scenario(name, seconds=seconds, seed=seed, mount="identity", **opts)
    return make_raw(sc, **kw)


# ---------------------------------------------------------------------------------------
# other filters on the same data


def _qz(angle_rad):
    return np.array([np.cos(angle_rad / 2), 0.0, 0.0, np.sin(angle_rad / 2)])


# VQF's earth frame is ENU (x east, y north, z up): NED = C ENU with this rotation.
_ENU_TO_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])  # 180 deg about (1,1,0)/sqrt2


def physical(raw):
    gyr = raw["gyro_lsb"].astype(float) / raw["lsb_per_dps"]
    acc = raw["accel_lsb"].astype(float) / raw["lsb_per_g"] * M.G_MPS2
    mag = raw["mag_lsb"].astype(float) / raw["lsb_per_gauss"]
    return gyr, acc, mag


def run_vqf(raw):
    import vqf  # analysis extra: the evaluation reports NaN for it when missing

    gyr, acc, mag = physical(raw)
    f = vqf.VQF(1.0 / raw["rate_hz"])
    out = f.updateBatch(
        np.ascontiguousarray(gyr * M.D2R), np.ascontiguousarray(acc), np.ascontiguousarray(mag * 100.0)
    )  # uT
    q = M.quat_mul(_ENU_TO_NED, out["quat9D"])
    return M.quat_mul(_qz(raw["declination_deg"] * M.D2R), q)


def run_madgwick(raw):
    import ahrs  # analysis extra: the evaluation reports NaN for it when missing

    gyr, acc, mag = physical(raw)
    # ahrs' Madgwick MARG takes the gravity direction (-specific force), NED earth frame
    # (the same sign convention strapdown.methods.external_methods checks in its tests)
    f = ahrs.filters.Madgwick(gyr=gyr * M.D2R, acc=-acc, mag=mag * 1e5, frequency=float(raw["rate_hz"]))
    return M.quat_mul(_qz(raw["declination_deg"] * M.D2R), f.Q)


def run_paper(raw):
    gyr, acc, mag = physical(raw)
    out = M.paper_methods(acc, gyr, mag, 1.0 / raw["rate_hz"], raw["declination_deg"], only={"cf", "kf"})
    return M.euler_to_quat(out["cf"]), M.euler_to_quat(out["kf"])


def angle_err_deg(q_est, q_true):
    q_est = np.asarray(q_est, float)
    n = np.linalg.norm(q_est, axis=1, keepdims=True)
    q_est = q_est / np.where(n > 0, n, 1)
    dot = np.abs(np.sum(q_est * q_true, axis=1))
    return np.degrees(2 * np.arccos(np.clip(dot, 0, 1)))


def rmse(err_deg, t_s, skip_s=5.0):
    m = t_s >= skip_s
    return float(np.sqrt(np.mean(err_deg[m] ** 2)))


def _other_filters(raw, qt, t, skip_s) -> dict:
    """RMSE of VQF, Madgwick (NaN when the package is missing) and the paper's CF / KF (host
    float) on the same raw data."""
    res = {}
    for name, fn in (("vqf", run_vqf), ("madgwick", run_madgwick)):
        try:
            res[name] = rmse(angle_err_deg(fn(raw), qt), t, skip_s)
        except ImportError:
            res[name] = float("nan")
    cf, kf = run_paper(raw)
    res["paper_cf"] = rmse(angle_err_deg(cf, qt), t, skip_s)
    res["paper_kf"] = rmse(angle_err_deg(kf, qt), t, skip_s)
    return res


def evaluate(raw, skip_s: float = 5.0, blob=None, others: bool = True) -> dict:
    """RMSE (deg) per method on one raw data set; first skip_s seconds excluded (start-up)."""
    t, qt = raw["t_s"], raw["truth_quat"]
    res = {}
    qfx = run_qf(raw, True, blob)
    qfr = run_qf(raw, False, blob)
    res["qf_fixed"] = rmse(angle_err_deg(qfx, qt), t, skip_s)
    res["qf_ref"] = rmse(angle_err_deg(qfr, qt), t, skip_s)
    res["qf_fixed_vs_ref"] = rmse(angle_err_deg(qfx, qfr), t, skip_s)
    if others:
        res.update(_other_filters(raw, qt, t, skip_s))
    return res


# ---------------------------------------------------------------------------------------
# on-board runs (virtual rig): calibration commands, raw data from a log, RMSE of a log

MAG_KIND_CODES = {"none": 0, "hmc5883l": 1, "qmc5883l": 2}  # sd_mag_kind_t (sd_fusion.h)


def calibration_commands(
    meta: dict,
    lsb_per_dps: float = None,
    lsb_per_g: float = None,
    lsb_per_gauss: float = None,
    soft_iron: bool = True,
) -> list:
    """`set ...` lines (docs/commands.md) giving the firmware the static calibration of a
    scenario's true turn-on errors (meta of strapdown.sim.make_scenario), as `make_raw` applies
    it on the host: gyro bias (eq. 1), accelerometer offset (eq. 3), hard iron (eq. 10) and the
    inverse soft-iron matrix, all in body axes, rounded to LSB / 4 decimals, and the site's
    magnetic declination. The defaults are
    the firmware's default ranges (+-250 deg/s, +-2 g, HMC5883L gain 0 = 1370 LSB/G)."""
    lsb_per_dps = gyro_lsb_per_dps(0) if lsb_per_dps is None else lsb_per_dps
    lsb_per_g = accel_lsb_per_g(0) if lsb_per_g is None else lsb_per_g
    lsb_per_gauss = mag_lsb_per_gauss(0) if lsb_per_gauss is None else lsb_per_gauss
    body = meta["true_errors_body"]
    lines = []
    for name, vals, scale in (
        ("gyro_bias", body["gyro_bias_dps"], lsb_per_dps),
        ("accel_offset", body["accel_bias_g"], lsb_per_g),
        ("mag_hard_iron", body["mag_hard_iron_gauss"], lsb_per_gauss),
    ):
        for axis, v in zip("xyz", vals):
            lines.append(f"set {name}_{axis} {int(round(float(v) * scale))}")
    if soft_iron:
        mount = np.asarray(meta.get("mount_body_to_mag_chip", meta["mount_body_to_chip"]), float)
        soft = mount.T @ np.asarray(meta["true_errors_chip"]["mag_matrix"], float) @ mount
        inv = np.linalg.inv(soft)
        for i, r in enumerate("xyz"):
            for j, c in enumerate("xyz"):
                lines.append(f"set mag_si_{r}{c} {inv[i, j]:.4f}")
        lines.append("set soft_iron on")
    dec = float(meta["environment"]["declination_deg"])
    lines.append(f"set declination_deg {dec:.3f}")
    return lines


def raw_from_log(log, truth_quat=None) -> dict:
    """The raw dict of `make_raw` from a Strapdown log: the logged raw samples with the
    calibration of the log header applied as the core's `calibrate` (sd_fusion.cpp) does it
    (offsets, HMC5883L overflow -4096 = not fresh, soft iron in Q14), so sd_qf_batch sees
    what the firmware's sd_qf_update saw; VQF / Madgwick / the paper's filters get the same
    values in physical units. The log must be gap-free (log.segments())."""
    h = log.header
    st = h.settings
    rec = log.records
    rate = int(h.sample_rate_hz)
    acc = rec["accel"].astype(np.int32) - np.asarray(st["accel_offset_lsb"], np.int32)
    gyr = rec["gyro"].astype(np.int32) - np.asarray(st["gyro_bias_lsb"], np.int32)
    mag_raw = rec["mag"].astype(np.int32)
    kind = MAG_KIND_CODES.get(str(h.mag_kind).lower(), int(st["mag_kind"]))
    fresh = np.asarray(log.mag_fresh, bool).copy()
    if kind == 1:
        fresh &= ~np.any(np.abs(mag_raw) == 4096, axis=1)  # chip -4096: +4096 on body y/z
    mag = mag_raw - np.asarray(st["mag_hard_iron_lsb"], np.int32)
    mag = np.clip(mag, -32768, 32767)
    if int(st["flags"]) & 1:  # SD_FUSION_FLAG_SOFT_IRON: Q14, round half up
        m = np.asarray(st["mag_soft_iron_q14"], np.int64).reshape(3, 3)
        mag = np.clip((mag.astype(np.int64) @ m.T + (1 << 13)) >> 14, -32768, 32767)
    fresh &= np.any(mag != 0, axis=1)
    sat16 = lambda x: np.clip(x, -32768, 32767).astype(np.int16)
    out = {
        "rate_hz": rate,
        "t_s": (log.sample_index - log.sample_index[0]) / float(rate),
        "gyro_lsb": sat16(gyr),
        "accel_lsb": sat16(acc),
        "mag_lsb": sat16(mag),
        "mag_fresh": fresh.astype(np.uint8),
        "gyro_range": int(st["gyro_range"]),
        "accel_range": int(st["accel_range"]),
        "mag_kind": kind,
        "mag_gain": int(st["mag_gain"]),
        "declination_deg": float(st["declination_deg"]),
        "declination_bam16": int(st["declination_bam16"]),
        "lsb_per_dps": float(h.lsb_per_dps),
        "lsb_per_g": float(h.lsb_per_g),
        "lsb_per_gauss": float(h.lsb_per_gauss),
        "qf_blob": qf_blob_of(log),
    }
    if truth_quat is not None:
        out["truth_quat"] = np.asarray(truth_quat, float)
    return out


def qf_blob_of(log) -> bytes:
    """The qf settings the firmware ran with (from the fusion settings blob in the header)."""
    blob = bytes(log.header.settings_blob)
    return blob[QF_BLOB_OFFSET : QF_BLOB_OFFSET + SETTINGS_SIZE]


QF_BLOB_OFFSET = 60  # SD_FUSION_BLOB_QF_OFFSET (sd_fusion.cpp, docs/log-format.md §6)


def evaluate_log(log, truth_quat, skip_s: float = 5.0, others: bool = True) -> dict:
    """RMSE (deg) of a log's on-board outputs against the truth at its records, plus the
    qf's double reference, VQF, Madgwick and the paper's host CF/KF on the same logged raw
    data (`raw_from_log`). Keys: qf_onboard (logged quaternion), qf_replay_equal (1 when
    sd_qf_batch on the calibrated log input reproduces the logged quaternion bit for bit),
    qf_ref, qf_onboard_vs_ref, vqf, madgwick, paper_cf, paper_kf (host float), onboard_cf,
    onboard_kf (the logged CF/KF angles)."""
    raw = raw_from_log(log, truth_quat)
    t, qt = raw["t_s"], raw["truth_quat"]
    q_on = log.records["quat"].astype(float) / 16384.0
    blob = raw["qf_blob"]
    _, _, q14 = run_qf(raw, True, blob, with_status=True)
    qfr = run_qf(raw, False, blob)
    res = {
        "qf_onboard": rmse(angle_err_deg(q_on, qt), t, skip_s),
        "qf_replay_equal": int(np.array_equal(q14, log.records["quat"])),
        "qf_ref": rmse(angle_err_deg(qfr, qt), t, skip_s),
        "qf_onboard_vs_ref": rmse(angle_err_deg(q_on, qfr), t, skip_s),
        "onboard_cf": rmse(angle_err_deg(M.euler_to_quat(log.cf_deg), qt), t, skip_s),
        "onboard_kf": rmse(angle_err_deg(M.euler_to_quat(log.kf_deg), qt), t, skip_s),
    }
    if others:
        res.update(_other_filters(raw, qt, t, skip_s))
    return res


# rig command timing of the on-board runs: after boot (the MPU set-up blocks the RX ring), paced
ONBOARD_CMD_T0_S, ONBOARD_CMD_DT_S = 0.30, 0.01


def write_command_schedule(path, cmds) -> str:
    """The rig's UART input (rig/README.md: `@<seconds> <line>`) that sends the console
    commands `cmds` one after the other from ONBOARD_CMD_T0_S, ONBOARD_CMD_DT_S apart."""
    with open(path, "w") as fh:
        fh.write("".join(f"@{ONBOARD_CMD_T0_S + ONBOARD_CMD_DT_S * i:.2f} {c}\n" for i, c in enumerate(cmds)))
    return str(path)
