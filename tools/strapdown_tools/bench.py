"""Host benchmarks (make bench-host): python -m strapdown_tools.bench --results FILE

Builds a 1-hour 250 Hz log (900,000 samples) with strapdown.log.writer whose fused values
come from the core replay (so the bit-exact check is real), then measures, in the same
run and on the same file:
  numpy_fromfile_mb_per_s   numpy.fromfile of the whole file (the practical limit)
  decode_mb_per_s           strapdown.read_log + touching every record field
  verify_1h_seconds         the whole `verify` (integrity checks + bit-exact replay + ref)
Wall-clock figures: a benchmark, never a test.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from strapdown import analyze, core, methods, read_log, sim
from strapdown.log import format as lf
from strapdown.log import writer as logwriter
from strapdown.log.verify import verify_log

from .benchresults import merge


def synthetic_motion(
    seconds, rate_hz=250, seed=5, amp_deg=(20.0, 10.0, 30.0), freq_hz=(0.05, 0.031, 0.02), noise=True
):
    """A known smooth motion (ZYX Euler angles, body FRD -> NED) and the ideal sensor values
    in raw LSB at the paper's ranges (+-250 deg/s, +-2 g, HMC5883L gain 0), plus noise.
    Returns (arrays for the core replay, truth dict with t_s, euler_deg, quat_wxyz, ...)."""
    n = int(round(seconds * rate_hz))
    rng = np.random.default_rng(seed)
    t = np.arange(n + 1) / rate_hz
    e = np.column_stack([amp_deg[i] * np.sin(2 * np.pi * freq_hz[i] * t + i) for i in range(3)])
    q = methods.euler_to_quat(e)
    r = methods.quat_to_rotmat(q)
    # body rate that turns q[k] into q[k+1] (sample k holds the rate over [k, k+1])
    dq = methods.quat_mul(methods.quat_conj(q[:-1]), q[1:])
    dq *= np.where(dq[:, :1] < 0, -1.0, 1.0)
    ang = 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), dq[:, 0])
    axis = dq[:, 1:] / np.maximum(np.linalg.norm(dq[:, 1:], axis=1, keepdims=True), 1e-15)
    w_dps = axis * (ang * rate_hz)[:, None] * methods.R2D
    f_g = np.einsum("nji,j->ni", r[:n], np.array([0.0, 0.0, -1.0]))
    m_ned = np.array([0.183, 0.0, -0.138])  # 0.229 G, inclination -37 deg
    m_g = np.einsum("nji,j->ni", r[:n], m_ned)
    lpm = lf.mag_lsb_per_gauss(1, 0)
    acc = f_g * 16384
    gyr = w_dps * 131.0
    mag = m_g * lpm
    if noise:
        acc = acc + rng.normal(0, 40, acc.shape)  # ~2.4 mg, MPU-6050 §6.2 order
        gyr = gyr + rng.normal(0, 7, gyr.shape)  # ~0.05 deg/s, §6.1
        mag = mag + rng.normal(0, 2, mag.shape)
    fresh = (np.arange(n) % 3 == 0).astype(np.uint8)  # ~83 Hz magnetometer
    # the magnetometer holds its value between fresh readings, as the firmware logs it
    hold = np.maximum.accumulate(np.where(fresh == 1, np.arange(n), 0))
    mag = mag[hold]
    arrays = {
        "accel": np.clip(np.round(acc), -32768, 32767).astype(np.int16),
        "gyro": np.clip(np.round(gyr), -32768, 32767).astype(np.int16),
        "mag": np.clip(np.round(mag), -32768, 32767).astype(np.int16),
        "mag_fresh": fresh,
    }
    truth = {
        "t_s": t[:n],
        "euler_deg": e[:n],
        "quat_wxyz": q[:n],
        "rate_dps": w_dps,
        "accel_ned_mps2": np.zeros((n, 3)),
        "specific_force_g": f_g,
        "mag_gauss": m_g,
    }
    return arrays, truth


def write_synthetic_log(
    path, arrays, settings_blob=None, rate_hz=250, sample_index=None, fused=None, t0_us=0
):
    """Records from raw arrays with fused values from the core (bit-exact as the firmware
    would log them), written with strapdown.log.writer. Returns the records array."""
    blob = settings_blob if settings_blob is not None else core.default_settings_blob()
    n = len(arrays["accel"])
    if fused is None:
        fused = core.replay_fixed(dict(arrays, settings_blob=blob))
    rec = np.zeros(n, lf.RECORD_DTYPE)
    rec["accel"], rec["gyro"], rec["mag"] = arrays["accel"], arrays["gyro"], arrays["mag"]
    rec["temp"] = -3000
    rec["baro_pa"] = 101325
    rec["baro_temp_c10"] = 250
    rec["flags"] = np.where(arrays["mag_fresh"] != 0, lf.REC_MAG_FRESH, 0) | lf.REC_BARO_VALID
    rec["cf"], rec["kf"], rec["quat"] = fused["cf_bam16"], fused["kf_bam16"], fused["quat_q14"]
    hdr = logwriter.header_block(settings_blob=blob, sample_rate_hz=int(rate_hz))
    data = logwriter.make_log(rec, sample_index=sample_index, header=hdr, rate_hz=rate_hz, t0_us=t0_us)
    with open(path, "wb") as fh:
        fh.write(data)
    return rec


def calibrated_blob(meta, base_blob=None, lsb_per_dps=131.0, lsb_per_g=16384.0, lsb_per_gauss=1370.0):
    """Settings blob with an ideal calibration (the scenario's true gyro bias, accel bias and
    hard iron in body axes, paper §3.1 / eq. 10) and the site's declination (§4.2)."""
    s = lf.decode_settings(base_blob if base_blob is not None else core.default_settings_blob())
    e = meta.get("true_errors_body", {})
    if "gyro_bias_dps" in e:
        s["gyro_bias_lsb"] = [int(round(v * lsb_per_dps)) for v in e["gyro_bias_dps"]]
    if "accel_bias_g" in e:
        s["accel_offset_lsb"] = [int(round(v * lsb_per_g)) for v in e["accel_bias_g"]]
    if "mag_hard_iron_gauss" in e:
        s["mag_hard_iron_lsb"] = [int(round(v * lsb_per_gauss)) for v in e["mag_hard_iron_gauss"]]
    dec = meta.get("environment", {}).get("declination_deg", 0.0)
    s["declination_bam16"] = int(round(dec / 180.0 * 32768))
    return lf.encode_settings(s)


def scenario_log(name, out_dir, seconds=None, seed=1, rate_hz=250, calibrate=True):
    """A log of a strapdown.sim scenario WITHOUT the rig: the scenario's host-side sample
    approximation (Scenario.imu_samples) replayed through the core, plus truth.npz and a
    rig-report.json stating the exact sample timing (sample j at j / rate_hz). For filter
    tuning and tests when the firmware/rig are not built; the rig is the reference."""
    sc = sim.make_scenario(name, seconds=seconds, seed=seed)
    imu = sc.imu_samples(rate_hz=rate_hz, mag_lsb_per_gauss=1370.0)
    arrays = {
        "accel": imu["accel_lsb"],
        "gyro": imu["gyro_lsb"],
        "mag": imu["mag_lsb"],
        "mag_fresh": imu["mag_fresh"].astype(np.uint8),
    }
    os.makedirs(out_dir, exist_ok=True)
    log_path = os.path.join(out_dir, "log.bin")
    blob = calibrated_blob(sc.meta) if calibrate else None
    write_synthetic_log(log_path, arrays, settings_blob=blob, rate_hz=rate_hz)
    _, truth_path = sc.write(out_dir)
    with open(os.path.join(out_dir, "rig-report.json"), "w") as fh:
        json.dump(
            {
                "mpu": {"first_sample_s": 0.0, "sample_period_s": 1.0 / rate_hz},
                "note": "no rig: strapdown_tools.bench.scenario_log",
            },
            fh,
        )
    return log_path, truth_path


def make_log(path, seconds=3600.0, rate_hz=250, seed=5):
    arrays, _ = synthetic_motion(seconds, rate_hz, seed)
    write_synthetic_log(path, arrays, rate_hz=rate_hz)
    return len(arrays["accel"])


TUNING_SCENARIOS = ("paper", "random", "riser", "taps")


def tuning_report(out_md, workdir, use_rig=False, scenarios=TUNING_SCENARIOS, seed=1):
    """RMSE of the float CF/KF over a grid of constants (analyze --sweep) on strapdown.sim
    scenarios; writes the Markdown tables of docs/tuning.md. use_rig: logs from the
    firmware in the virtual rig (strapdown.sim.run), else strapdown_tools.bench.scenario_log."""
    parts = []
    summary = {}
    for name in scenarios:
        d = os.path.join(workdir, name)
        if use_rig:
            res = sim.run(name, seed=seed, out_dir=d)
            log_path, truth_path = res.log_path, res.truth_path
            src = "firmware in the virtual rig (strapdown.sim.run)"
        else:
            log_path, truth_path = scenario_log(name, d, seed=seed)
            src = "strapdown_tools.bench.scenario_log (scenario samples replayed through the core; ideal calibration)"
        rep = analyze.compute(read_log(log_path), truth_path, external=False, sweep=True)
        parts.append(f"### `{name}` (seed {seed}; {src})\n\n" + analyze.sweep_markdown(rep["sweep"]) + "\n")
        summary[name] = {
            (r["filter"], r.get("alpha"), r.get("r_deg2"), r.get("q_angle_per_s")): r["mean"]
            for r in rep["sweep"]
        }
    keys = list(next(iter(summary.values())).keys())
    lines = [
        "| filter | constants | " + " | ".join(scenarios) + " | mean |",
        "|---|---|" + "---:|" * (len(scenarios) + 1),
    ]
    for k in keys:
        vals = [summary[s][k] for s in scenarios]
        c = f"alpha {k[1]}" if k[0].startswith("cf") else f"R {k[2]}, Q_angle {k[3]} dt"
        lines.append(
            f"| {k[0].upper()} | {c} | " + " | ".join(f"{v:.2f}" for v in vals) + f" | {np.mean(vals):.2f} |"
        )
    text = (
        "## Summary: mean of roll/pitch/heading RMSE (deg) per scenario\n\n"
        + "\n".join(lines)
        + "\n\n## Per scenario\n\n"
        + "\n".join(parts)
    )
    with open(out_md, "w") as fh:
        fh.write(text)
    return text


def _best(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="python -m strapdown_tools.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--results", help="merge figures into this flat JSON (build/bench/results.json)")
    ap.add_argument("--seconds", type=float, default=3600.0, help="log length (default 1 h)")
    ap.add_argument("--workdir", default=None, help="where to put the log (default build/bench)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tuning", metavar="MD", help="instead: write the CF/KF constant sweep tables to MD")
    ap.add_argument("--tuning-rig", action="store_true", help="sweep on logs from the virtual rig")
    args = ap.parse_args(argv)
    if args.tuning:
        print(tuning_report(args.tuning, args.workdir or "build/tuning", use_rig=args.tuning_rig))
        return 0
    wd = args.workdir or os.path.join(os.path.dirname(os.path.abspath(args.results or "build/bench/x")))
    os.makedirs(wd, exist_ok=True)
    path = os.path.join(wd, f"bench-{int(args.seconds)}s.bin")
    t0 = time.perf_counter()
    n = make_log(path, args.seconds)
    t_make = time.perf_counter() - t0
    size_mb = os.path.getsize(path) / 1e6
    # warm the page cache once so every reader sees the same conditions
    np.fromfile(path, dtype=np.uint8)
    t_np = _best(lambda: np.fromfile(path, dtype=np.uint8), args.repeat)

    def decode():
        # read_log decodes every valid block into the in-memory records array (and the
        # sample index); taking one record makes sure nothing is left lazy
        log = read_log(path)
        log.records[-1], log.sample_index[-1]
        return log

    t_dec = _best(decode, args.repeat)
    rep = {}

    def verify():
        rep["r"] = verify_log(read_log(path))

    t_ver = _best(verify, args.repeat)
    replay = [c for c in rep["r"]["checks"] if c["name"] == "replay"][0]
    res = {
        "verify_1h_seconds": round(t_ver * 3600.0 / args.seconds, 3),
        "decode_mb_per_s": round(size_mb / t_dec, 1),
        "numpy_fromfile_mb_per_s": round(size_mb / t_np, 1),
        "verify_1h_samples": n,
        "verify_1h_bit_exact": bool(replay["ok"]),
        "bench_log_mb": round(size_mb, 2),
    }
    print(f"bench log: {n} samples, {size_mb:.1f} MB (made in {t_make:.1f} s)")
    print(f"numpy.fromfile  {res['numpy_fromfile_mb_per_s']:8.1f} MB/s")
    print(f"read_log decode {res['decode_mb_per_s']:8.1f} MB/s")
    print(f"verify (1 h)    {res['verify_1h_seconds']:8.3f} s   replay: {replay['detail']}")
    if args.results:
        merge(args.results, res)
    os.remove(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
