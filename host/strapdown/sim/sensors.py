"""Environment (gravity, magnetic field, air) and sensor error models of the GY-87.

Sources (datasheet facts, see docs/scenarios.md for the full table):
* MPU-6050: InvenSense PS-MPU-6000A-00 rev 3.4, §6.1 (gyroscope) and §6.2 (accelerometer):
  gyro rate noise spectral density 0.005 deg/s/rtHz, total RMS noise 0.05 deg/s at
  DLPFCFG=2 (100 Hz); initial ZRO tolerance +-20 deg/s; scale-factor tolerance +-3 %;
  cross-axis sensitivity +-2 %. Accel noise PSD 400 ug/rtHz; initial zero-g tolerance
  +-50 mg (X, Y), +-80 mg (Z); sensitivity tolerance +-3 %; cross-axis +-2 %.
  The datasheet gives no bias instability: the Gauss-Markov defaults are typical MEMS
  values (labelled as such in meta_json).
* HMC5883L: Honeywell datasheet (Form #900405 rev E), Specifications table: noise floor
  2 mG (standard deviation, 100 samples); gain tolerance +-5 %. Hard and soft iron come
  from the board, not the chip: defaults are of the order seen on GY-87 boards (paper §4.1,
  Fig. 3 shows a clear hard-iron offset and no visible soft-iron ellipse).
* BMP180: Bosch BST-BMP180-DS000-09, Table 3: RMS pressure noise 0.06 hPa (oss 0,
  ultra low power) ... 0.03 hPa (oss 3, ultra high resolution: the firmware's setting).
Quantization and range saturation are NOT applied here: the rig's parts do them with the
ranges the firmware programmed (docs/architecture.md §3).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Optional, Sequence

import numpy as np

GRAVITY_MPS2 = 9.80665  # standard gravity (CGPM 1901), used for g <-> m/s^2


@dataclass
class Environment:
    """Site: gravity, geomagnetic field and air.

    Default magnetic field: Joinville, SC, Brazil (26.30 S, 48.85 W), the paper's site.
    Declination -0.34 rad = -19.48 deg is the paper's value (§4.2); inclination -37 deg
    and total intensity 0.229 G (22 900 nT) are approximations of the World Magnetic
    Model 2020 for that site in 2021 (rounded; not from the paper).
    """

    gravity_mps2: float = GRAVITY_MPS2
    field_total_gauss: float = 0.229
    inclination_deg: float = -37.0  # positive = field points below the horizon (down)
    declination_deg: float = -19.48  # magnetic north east of true north is positive
    temperature_c: float = 25.0
    temperature_slope_c_per_s: float = 0.0  # linear warm-up/cool-down (gyro drift test)
    site_altitude_m: float = 4.0  # Joinville is near sea level
    sea_level_pa: float = 101325.0

    def field_ned_gauss(self) -> np.ndarray:
        """Earth field in NED: H = F cos I split by declination D, Z = F sin I (down)."""
        f = self.field_total_gauss
        inc = np.radians(self.inclination_deg)
        dec = np.radians(self.declination_deg)
        h = f * np.cos(inc)
        return np.array([h * np.cos(dec), h * np.sin(dec), f * np.sin(inc)])

    def gravity_ned_mps2(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.gravity_mps2])

    def pressure_pa(self, altitude_m: np.ndarray) -> np.ndarray:
        """ISA troposphere (as in the BMP180 datasheet §3.6 altitude formula, inverted):
        p = p0 (1 - h / 44330)^5.255."""
        return self.sea_level_pa * np.power(1.0 - np.asarray(altitude_m) / 44330.0, 5.255)

    def temperature(self, t_s: np.ndarray) -> np.ndarray:
        return self.temperature_c + self.temperature_slope_c_per_s * np.asarray(t_s, dtype=float)


# GY-87 mounting: body (x forward, y right, z down) -> chip axes. The board lies component
# side up with its X silk arrow forward; the MPU-6050 and HMC5883L axes are right-handed
# with Z up out of the chip, so chip = (x, -y, -z) of body (a 180 deg turn about x).
# The firmware maps chip -> body with the inverse (the same matrix), docs/filters.md.
MOUNT_GY87 = np.diag([1.0, -1.0, -1.0])
MOUNTS = {"gy87": MOUNT_GY87, "identity": np.eye(3)}


@dataclass
class SensorErrors:
    """Error-model parameters. `None` for a bias/matrix means "draw from the sigma"."""

    # MPU-6050 gyroscope (§6.1)
    gyro_noise_density_dps_rthz: float = 0.005
    noise_bandwidth_hz: float = 100.0  # DLPFCFG=2: the datasheet's total-RMS condition
    gyro_bias_sigma_dps: float = 1.0  # turn-on bias draw (spec bound +-20 deg/s)
    gyro_bias_dps: Optional[Sequence[float]] = None
    gyro_bias_instability_dps: float = 0.01  # Gauss-Markov sigma (typical, not in datasheet)
    gyro_bias_tau_s: float = 100.0
    gyro_bias_tempco_dps_per_c: float = 0.02  # per axis sign drawn; spec: +-20 deg/s over 125 C
    gyro_scale_sigma: float = 0.01  # spec +-3 %
    gyro_cross_axis_sigma: float = 0.005  # spec +-2 %
    # MPU-6050 accelerometer (§6.2)
    accel_noise_density_g_rthz: float = 400e-6
    accel_bias_sigma_g: float = 0.02  # spec +-50 mg X/Y, +-80 mg Z
    accel_bias_g: Optional[Sequence[float]] = None
    accel_bias_instability_g: float = 0.0005  # typical, not in datasheet
    accel_bias_tau_s: float = 100.0
    accel_scale_sigma: float = 0.01  # spec +-3 %
    accel_cross_axis_sigma: float = 0.005  # spec +-2 %
    # HMC5883L + board iron
    mag_noise_gauss: float = 0.002  # noise floor 2 mG
    mag_hard_iron_sigma_gauss: float = 0.05
    mag_hard_iron_gauss: Optional[Sequence[float]] = None
    mag_soft_iron_sigma: float = 0.02  # symmetric perturbation of identity
    mag_soft_iron: Optional[Sequence[Sequence[float]]] = None
    mag_scale_sigma: float = 0.02  # gain tolerance +-5 %
    # BMP180 (Table 3) and temperatures
    baro_noise_pa: float = 3.0  # 0.03 hPa RMS at oss 3 (the firmware's setting)
    # The temperature column is the board temperature both chips convert: noise on it would
    # reach the BMP180 pressure through its compensation (0.05 degC -> ~12 Pa, measured in
    # the rig) on top of the datasheet's total pressure noise, so the default is 0.
    temp_noise_c: float = 0.0

    @classmethod
    def ideal(cls) -> SensorErrors:
        """Every error zero: rows carry the true physical values."""
        kw = {}
        for f in fields(cls):
            if f.name == "noise_bandwidth_hz":
                continue
            if f.name.endswith("_tau_s"):
                continue
            kw[f.name] = None if f.default is None else 0.0
        return cls(**kw)

    @classmethod
    def from_spec(cls, spec) -> SensorErrors:
        if isinstance(spec, SensorErrors):
            return spec
        if spec is None or spec == "datasheet":
            return cls()
        if spec in ("none", "ideal"):
            return cls.ideal()
        if isinstance(spec, dict):
            base = cls.ideal() if spec.get("base") in ("none", "ideal") else cls()
            names = {f.name for f in fields(cls)}
            bad = [k for k in spec if k not in names and k != "base"]
            if bad:
                raise ValueError(f"unknown error-model parameter(s): {', '.join(sorted(bad))}")
            for k, v in spec.items():
                if k != "base":
                    setattr(base, k, v)
            return base
        raise ValueError(f"unknown error model {spec!r} (use 'datasheet', 'none' or a dict)")

    def to_dict(self) -> dict:
        d = asdict(self)
        return {
            k: (np.asarray(v).tolist() if v is not None and not np.isscalar(v) else v) for k, v in d.items()
        }


def _rng_streams(seed: int):
    """Independent streams so that a longer run keeps the same biases and noise prefix."""
    ss = np.random.SeedSequence(int(seed))
    names = ["params", "gyro", "accel", "mag", "baro", "temp", "gm_gyro", "gm_accel", "scenario"]
    return dict(zip(names, (np.random.default_rng(s) for s in ss.spawn(len(names)))))


def _misalignment(rng, scale_sigma, cross_sigma):
    m = np.eye(3) + np.diag(rng.normal(0.0, 1.0, 3) * scale_sigma)
    off = rng.normal(0.0, 1.0, (3, 3)) * cross_sigma
    np.fill_diagonal(off, 0.0)
    return m + off


def _gauss_markov(rng, n, dt, sigma, tau):
    """First-order Gauss-Markov process, stationary, per axis (n, 3)."""
    if sigma <= 0 or n == 0:
        return np.zeros((n, 3))
    a = np.exp(-dt / tau)
    x0 = rng.normal(0.0, sigma, 3)  # drawn first: same prefix for any n
    w = rng.normal(0.0, sigma * np.sqrt(1 - a * a), (n, 3))
    w[0] = x0
    # x_k = a x_{k-1} + w_k, done blockwise by a vectorised recursion (powers of a)
    out = np.empty((n, 3))
    block = int(max(1, min(4096, 30.0 * tau / dt)))  # keeps a**-k well inside float range
    x = np.zeros(3)
    for s in range(0, n, block):
        e = min(n, s + block)
        pw = a ** np.arange(e - s)
        out[s:e] = pw[:, None] * (a * x[None, :] + np.cumsum(w[s:e] / pw[:, None], axis=0))
        x = out[e - 1]
    return out


def _iir1(x: np.ndarray, a: float) -> np.ndarray:
    """y_k = a y_(k-1) + (1 - a) x_k along axis 0, vectorised in blocks (no Python loop per row)."""
    n = len(x)
    out = np.empty_like(x, dtype=float)
    if n == 0:
        return out
    block = int(max(1, min(4096, 500.0 / max(1e-12, -np.log(a)))))  # a**-block < 1e217
    y = np.zeros(x.shape[1:])
    for s in range(0, n, block):
        e = min(n, s + block)
        pw = (a ** np.arange(1, e - s + 1)).reshape((-1,) + (1,) * (x.ndim - 1))
        out[s:e] = pw * (y + np.cumsum((1 - a) * x[s:e] / pw, axis=0))
        y = out[e - 1]
    return out


def band_limited_noise(
    rng: np.random.Generator, shape, sigma: float, bandwidth_hz: float, row_rate_hz: float
) -> np.ndarray:
    """Gaussian noise of RMS `sigma` and equivalent noise bandwidth `bandwidth_hz`:
    white noise through two identical one-pole low-passes (the MPU's DLPF stands behind
    the datasheet's RMS figure), f_c = 4 B / pi so that B = pi f_c / 4. Smooth between
    1 kHz rows, so the rig's linear interpolation keeps (almost all of) the RMS. Causal:
    a longer run keeps the same noise prefix."""
    shape = tuple(shape)
    n = shape[0]
    fc = min(4.0 * bandwidth_hz / np.pi, 0.45 * row_rate_hz)
    a = float(np.exp(-2.0 * np.pi * fc / row_rate_hz))
    warm = int(np.ceil(20.0 / (1.0 - a)))  # start in the stationary state
    w = rng.normal(0.0, 1.0, (warm + n,) + shape[1:])
    if sigma == 0 or n == 0:
        return np.zeros(shape)
    y = _iir1(_iir1(w, a), a)[warm:]
    gain = (1 - a) ** 4 * (1 + a * a) / (1 - a * a) ** 3  # sum of h_k^2 of the cascade
    return y * (sigma / np.sqrt(gain))


@dataclass
class RealizedErrors:
    """One draw of the error model (true values recorded in truth meta_json)."""

    gyro_bias_dps: np.ndarray
    gyro_matrix: np.ndarray
    gyro_tempco_dps_per_c: np.ndarray
    accel_bias_g: np.ndarray
    accel_matrix: np.ndarray
    mag_hard_iron_gauss: np.ndarray
    mag_matrix: np.ndarray
    temp_ref_c: float

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}


def realize(errors: SensorErrors, rng: np.random.Generator, temp_ref_c: float) -> RealizedErrors:
    e = errors

    def vec(fixed, sigma):
        draw = rng.normal(0.0, 1.0, 3) * sigma  # always draw: keeps the stream aligned
        return np.asarray(fixed, dtype=float) if fixed is not None else draw

    gb = vec(e.gyro_bias_dps, e.gyro_bias_sigma_dps)
    gm = _misalignment(rng, e.gyro_scale_sigma, e.gyro_cross_axis_sigma)
    tc = rng.choice([-1.0, 1.0], 3) * e.gyro_bias_tempco_dps_per_c
    ab = vec(e.accel_bias_g, e.accel_bias_sigma_g)
    am = _misalignment(rng, e.accel_scale_sigma, e.accel_cross_axis_sigma)
    hi = vec(e.mag_hard_iron_gauss, e.mag_hard_iron_sigma_gauss)
    p = rng.normal(0.0, 1.0, (3, 3)) * e.mag_soft_iron_sigma
    soft = np.eye(3) + 0.5 * (p + p.T) + np.diag(rng.normal(0.0, 1.0, 3) * e.mag_scale_sigma)
    if e.mag_soft_iron is not None:
        soft = np.asarray(e.mag_soft_iron, dtype=float).reshape(3, 3)
    return RealizedErrors(gb, gm, tc, ab, am, hi, soft, float(temp_ref_c))


def apply_errors(
    errors: SensorErrors,
    real: RealizedErrors,
    streams: dict,
    dt_s: float,
    gyro_dps: np.ndarray,
    accel_g: np.ndarray,
    mag_gauss: np.ndarray,
    temp_c: np.ndarray,
    pressure_pa: np.ndarray,
):
    """Measured = matrix * true + bias (+ drift) + white noise, per sensor (paper eqs. 1, 3, 6).

    Noise has the RMS the datasheet gives for the DLPF noise bandwidth
    (sigma = density * sqrt(noise_bandwidth_hz)) and is band-limited to that bandwidth
    (`band_limited_noise`), so the rig's interpolation between rows and any decimation its
    sample clocks apply see (almost all of) that RMS.
    """
    n = len(gyro_dps)
    e = errors
    bw = np.sqrt(e.noise_bandwidth_hz)
    g_drift = _gauss_markov(streams["gm_gyro"], n, dt_s, e.gyro_bias_instability_dps, e.gyro_bias_tau_s)
    a_drift = _gauss_markov(streams["gm_accel"], n, dt_s, e.accel_bias_instability_g, e.accel_bias_tau_s)
    dtemp = (np.asarray(temp_c) - real.temp_ref_c)[:, None]
    fs = 1.0 / dt_s
    B = e.noise_bandwidth_hz

    def noise(name, shape, sigma):
        return band_limited_noise(streams[name], shape, sigma, B, fs)

    gyro = (
        gyro_dps @ real.gyro_matrix.T
        + real.gyro_bias_dps
        + g_drift
        + dtemp * real.gyro_tempco_dps_per_c
        + noise("gyro", (n, 3), e.gyro_noise_density_dps_rthz * bw)
    )
    accel = (
        accel_g @ real.accel_matrix.T
        + real.accel_bias_g
        + a_drift
        + noise("accel", (n, 3), e.accel_noise_density_g_rthz * bw)
    )
    mag = mag_gauss @ real.mag_matrix.T + real.mag_hard_iron_gauss + noise("mag", (n, 3), e.mag_noise_gauss)
    temp = np.asarray(temp_c) + noise("temp", (n,), e.temp_noise_c)
    pres = np.asarray(pressure_pa) + noise("baro", (n,), e.baro_noise_pa)
    return gyro, accel, mag, temp, pres, g_drift, a_drift
