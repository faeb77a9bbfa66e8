"""The phone: its mounting, its IMU's errors and clocks, and its GNSS receiver.

IMU figures (SIMULATION_FACTS.md §4; datasheet "typ" values are 1 sigma):

- accelerometer noise density 60–180 µg/√Hz (ST LSM6DSV 60, TDK ICM-42605 70,
  Bosch BMI270 160, BMI160 180); gyroscope 2.8–7 mdps/√Hz (LSM6DSV 2.8, ICM-42605 3.8,
  BMI270 7);
- gyroscope zero-rate offset of ±0.5 dps (BMI270, after soldering); phones further
  calibrate the gyro at rest, so we draw a residual of a tenth of that;
- accelerometer offset: the ST/TDK tolerances were not found; ±20–40 mg is marked
  unverified in the facts file and is used here as a guess (sigma 15 mg);
- bias instability of the MPU-6000 Allan analysis, 36 µg and 4.6 °/h (AirSim, Greenheck
  2009), modelled as a slow random walk;
- Android caps accel/gyro at 200 Hz without the high-rate permission; chips deliver their
  own ODR grid (104 Hz when 100 Hz is asked): the simulated rate is off the nominal by up
  to half a percent; timestamps jitter by a fraction of a millisecond, and a ~150 ms gap
  appears now and then (seen in 2 of the 5 real Győr files).

GNSS (SIMULATION_FACTS.md §5): 1 Hz fixes with a few metres of slowly varying error
(phones: 2DRMS 3–5 m open sky, 7–13 m in an urban campus), urban-canyon outliers of tens
of metres and dropouts of seconds to half a minute.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

__all__ = ["PhoneModel", "draw_phone", "Mounting", "draw_mounting", "sample_imu", "simulate_gnss",
           "ERROR_FREE"]

UG = 9.80665e-6      # m/s² per µg
MDPS = np.pi / 180e3  # rad/s per mdps
DPS = np.pi / 180.0


@dataclass(frozen=True)
class PhoneModel:
    """A phone's IMU: rates, noise, biases, scale factors, resolution, clock behaviour."""

    name: str
    rate_hz: float                 # delivered ODR (near the nominal one)
    accel_noise: float             # m/s²/√Hz
    gyro_noise: float              # rad/s/√Hz
    accel_bias_sd: float           # turn-on bias, m/s² (1 sigma)
    gyro_bias_sd: float            # rad/s
    accel_walk: float              # bias random walk, m/s²/√s
    gyro_walk: float               # rad/s/√s
    scale_sd: float                # scale-factor error, fraction (1 sigma)
    accel_lsb: float               # m/s²
    gyro_lsb: float                # rad/s
    jitter_s: float                # timestamp jitter, s (1 sigma)
    gap_per_min: float             # mean number of ~150 ms gaps per minute
    bandwidth_frac: float = 0.4    # the chip's digital low-pass, as a fraction of the ODR

    @property
    def errors_off(self) -> bool:
        return self.accel_noise == 0 and self.gyro_noise == 0 and self.accel_bias_sd == 0


#: An ideal phone (no errors, no filter, exact clock): for checks of exact kinematics.
ERROR_FREE = dict(accel_noise=0.0, gyro_noise=0.0, accel_bias_sd=0.0, gyro_bias_sd=0.0,
                  accel_walk=0.0, gyro_walk=0.0, scale_sd=0.0, accel_lsb=0.0, gyro_lsb=0.0,
                  jitter_s=0.0, gap_per_min=0.0, bandwidth_frac=np.inf)


def draw_phone(rng: np.random.Generator, nominal_hz: float, name: str = "phone") -> PhoneModel:
    """A consumer phone IMU with datasheet-range errors at about ``nominal_hz``."""
    return PhoneModel(
        name=name,
        rate_hz=nominal_hz * (1.0 + rng.uniform(-0.005, 0.005)),
        accel_noise=rng.uniform(60.0, 180.0) * UG,
        gyro_noise=rng.uniform(2.8, 7.0) * MDPS,
        accel_bias_sd=15e-3 * 9.80665,
        gyro_bias_sd=0.05 * DPS,
        accel_walk=36.0 * UG / np.sqrt(800.0),
        gyro_walk=4.6 * DPS / 3600.0 / np.sqrt(500.0),
        scale_sd=0.01,
        accel_lsb=16 * 9.80665 / 65536,   # ±8 g, 16 bit
        gyro_lsb=4000 * DPS / 65536,      # ±2000 dps, 16 bit
        jitter_s=rng.uniform(0.05e-3, 0.3e-3),
        gap_per_min=rng.uniform(0.0, 0.3),
    )


@dataclass(frozen=True)
class Mounting:
    """How the phone sits in the vehicle: ``rot_vb`` takes phone axes to vehicle axes."""

    rot_vb: Rotation
    handlebar: bool = False  # turns with the steering (scooters)
    holder_hz: float = np.inf  # resonance of the phone on its holder (inf: rigid)
    holder_zeta: float = 0.15

    def jittered(self, rng: np.random.Generator, sd_rad: float = 0.01) -> "Mounting":
        """The same holder, the phone put back a little differently for another drive."""
        return Mounting(Rotation.from_rotvec(rng.normal(0, sd_rad, 3)) * self.rot_vb, self.handlebar,
                        self.holder_hz, self.holder_zeta)

    def holder_filter(self, x, fs_hz: float):
        """Base-excitation transmissibility of the holder, applied along axis 0.

        ``H(s) = (2 ζ ω s + ω²) / (s² + 2 ζ ω s + ω²)``: unity at low frequency (gravity
        and driving pass unchanged), a peak of about ``1 / (2 ζ)`` at the holder's
        resonance, roll-off above. Phone holders are not rigid; this is what lifts the
        real recordings' 10–30 Hz band to the level of the body-bounce band.
        """
        if not np.isfinite(self.holder_hz):
            return x
        w = 2 * np.pi * self.holder_hz
        b, a = signal.bilinear([2 * self.holder_zeta * w, w * w], [1.0, 2 * self.holder_zeta * w, w * w],
                               fs=fs_hz)
        zi = signal.lfilter_zi(b, a)
        return signal.lfilter(b, a, x, axis=0, zi=zi[:, None] * x[:1])[0]


def draw_mounting(rng: np.random.Generator, kind: str = "car") -> Mounting:
    """A holder between the seats (car) or on the handlebar (scooter).

    The phone's screen faces the driver, tilted back from upright by 10-70 degrees, in
    portrait or landscape, with a few degrees of roll.
    """
    tilt = rng.uniform(10.0, 70.0) * DPS if kind == "car" else rng.uniform(20.0, 50.0) * DPS
    orient = rng.choice([0.0, np.pi / 2, -np.pi / 2]) if kind == "car" else 0.0
    roll = rng.normal(0.0, 3.0) * DPS
    # Start from a phone standing upright facing backwards (screen to the driver): phone z
    # (out of the screen) = vehicle -x, phone y (top) = vehicle z, phone x = vehicle -y ... then
    # tilt back about the vehicle's y axis and spin within the screen plane.
    upright = Rotation.from_matrix(np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    rot = Rotation.from_euler("y", -tilt) * Rotation.from_euler("x", roll) * upright * \
        Rotation.from_euler("z", orient)
    if kind == "car":
        holder_hz, zeta = rng.uniform(12.0, 25.0), rng.uniform(0.25, 0.45)
    else:  # handlebar clamps are stiffer
        holder_hz, zeta = rng.uniform(25.0, 45.0), rng.uniform(0.1, 0.3)
    return Mounting(rot, handlebar=(kind == "scooter"), holder_hz=holder_hz, holder_zeta=zeta)


def sample_imu(t_internal, accel_b, gyro_b, phone: PhoneModel, rng: np.random.Generator, *,
               t0_s: float = 0.0):
    """What the phone's IMU reports, from the ideal body-frame signals on a fine clock.

    The chip low-passes at ``bandwidth_frac`` of its ODR, samples on its own jittered clock
    (accelerometer and gyroscope separately), adds white noise, turn-on bias, bias random
    walk and scale-factor error, and quantises. Returns
    ``(t_accel, accel, t_gyro, gyro, truth_bias)``.
    """
    fs_int = 1.0 / (t_internal[1] - t_internal[0])
    if np.isfinite(phone.bandwidth_frac):
        fc = phone.bandwidth_frac * phone.rate_hz
        sos = signal.butter(4, min(fc, 0.45 * fs_int), fs=fs_int, output="sos")
        # begin from steady state on the first sample (no start transient)
        zi = signal.sosfilt_zi(sos)
        acc_f = signal.sosfilt(sos, accel_b, axis=0, zi=zi[:, :, None] * accel_b[0][None, None, :])[0]
        gyr_f = signal.sosfilt(sos, gyro_b, axis=0, zi=zi[:, :, None] * gyro_b[0][None, None, :])[0]
    else:  # an ideal chip: no filter
        acc_f, gyr_f = accel_b, gyro_b
    T = t_internal[-1]
    out = []
    for x, noise, b_sd, walk, lsb in ((acc_f, phone.accel_noise, phone.accel_bias_sd, phone.accel_walk,
                                       phone.accel_lsb),
                                      (gyr_f, phone.gyro_noise, phone.gyro_bias_sd, phone.gyro_walk,
                                       phone.gyro_lsb)):
        n = int(np.floor((T - t_internal[0]) * phone.rate_hz)) - 1
        exact = phone.jitter_s == 0 and not np.isfinite(phone.bandwidth_frac)
        t = t_internal[0] + (np.arange(n) + (0.0 if exact else rng.uniform(0, 1))) / phone.rate_hz
        t = t + rng.normal(0, phone.jitter_s, n) if phone.jitter_s > 0 else t
        t = np.sort(np.clip(t, t_internal[0], T))
        # occasional gaps of about 150 ms
        if phone.gap_per_min > 0:
            keep = np.ones(n, bool)
            for c in rng.uniform(t[0], t[-1], rng.poisson(phone.gap_per_min * T / 60.0)):
                keep &= ~((t > c) & (t < c + rng.uniform(0.1, 0.2)))
            t = t[keep]
        t = t[np.concatenate([[True], np.diff(t) > 1e-6])]
        y = np.column_stack([np.interp(t, t_internal, x[:, k]) for k in range(3)])
        scale = 1.0 + rng.normal(0, phone.scale_sd, 3) if phone.scale_sd > 0 else np.ones(3)
        bias = rng.normal(0, b_sd, 3) if b_sd > 0 else np.zeros(3)
        if walk > 0:
            dt = np.diff(t, prepend=t[0])
            bias = bias + np.cumsum(rng.normal(0, 1, (t.size, 3)) * (walk * np.sqrt(dt))[:, None], axis=0)
        y = y * scale + bias
        if noise > 0:
            y = y + rng.normal(0, noise * np.sqrt(phone.rate_hz / 2.0), y.shape)
        if lsb > 0:
            # a 16-bit chip saturates at its full scale (±8 g, ±2000 dps for the phones here)
            full = lsb * 32767.0
            y = np.clip(np.round(y / lsb) * lsb, -full, full)
        out.append((t + t0_s, y, bias))
    (ta, a, ba), (tg, g, bg) = out
    return ta, a, tg, g, (ba, bg)


def simulate_gnss(time_s, east_m, north_m, speed_mps, heading_rad, rng: np.random.Generator, *,
                  sd_m: float = 3.0, tau_s: float = 40.0, wander_m: float = 0.3, wander_tau_s: float = 6.0,
                  white_m: float = 0.25, outlier_rate: float = 0.01, outlier_m: tuple = (10.0, 40.0),
                  outlier_s: tuple = (3.0, 12.0), dropouts_per_h: float = 6.0, dropout_s: tuple = (5.0, 30.0),
                  t0_s: float = 0.0):
    """1 Hz fixes along a truth track in a local ENU plane, as a phone reports them.

    A phone's fixes come out of the chipset's own navigation filter, so their error is
    smooth in time: a slow bias (``sd_m``, correlation time ``tau_s``; SIMULATION_FACTS.md
    §5: 2DRMS 3-5 m open sky), a faster wander (``wander_m`` over ``wander_tau_s``, a
    second-order Gauss-Markov process, so the error's velocity is continuous), a little
    white noise, and multipath excursions that build up and decay over seconds
    (``outlier_m`` over ``outlier_s``) rather than single-fix jumps. The second difference
    of the positions then has the size seen on real iPhone exports (0.35-1.5 m/s², median
    per file, on the five Győr recordings; ``python -m fusion.benchmark realism``).

    Returns a dict of arrays: time_s, east_m, north_m, speed_mps, heading_deg, h_accuracy_m
    (NaN where the receiver reports none; fixes inside dropouts are removed).
    """
    t = np.arange(np.ceil(time_s[0]) + rng.uniform(0, 1), time_s[-1], 1.0)
    e = np.interp(t, time_s, east_m)
    n = np.interp(t, time_s, north_m)
    v = np.interp(t, time_s, speed_mps)
    hd = np.interp(t, time_s, np.unwrap(heading_rad))
    # slow bias: white noise through two first-order lags (tau_s, then 4 s), scaled to sd_m;
    # the second lag makes it smooth, as a receiver's filtered solution is
    a, c = np.exp(-1.0 / tau_s), np.exp(-1.0 / 4.0)
    warm = int(5 * tau_s)
    w = rng.normal(size=(t.size + warm, 2))
    slow = signal.lfilter([1.0 - c], [1.0, -c], signal.lfilter([1.0], [1.0, -a], w, axis=0), axis=0)[warm:]
    # stationary variance of the two cascaded lags driven by unit white noise
    var = (1 - c) ** 2 * (1 + a * c) / ((1 - a * a) * (1 - c * c) * (1 - a * c))
    slow *= sd_m / np.sqrt(var)
    err = slow.copy()
    # second-order Gauss-Markov wander: an OU velocity integrated, with a weak pull to zero
    b = np.exp(-1.0 / wander_tau_s)
    w_sd_v = wander_m * np.sqrt(2.0) / wander_tau_s
    wv, wp = rng.normal(0, w_sd_v, 2), rng.normal(0, wander_m, 2)
    for i in range(t.size):
        wv = b * wv + np.sqrt(1 - b * b) * w_sd_v * rng.normal(size=2) - (1 - b) * wp / wander_tau_s
        wp = wp + wv
        err[i] += wp
    err += rng.normal(0, white_m, err.shape)
    acc = np.full(t.size, np.hypot(sd_m, wander_m) * 1.5) * rng.uniform(0.8, 1.4, t.size)
    # urban canyon: multipath excursions that rise and fall over a few seconds
    i = 0
    while i < t.size:
        if rng.random() < outlier_rate / 3.0:
            k = int(np.ceil(rng.uniform(*outlier_s)))
            th = rng.uniform(0, 2 * np.pi)
            d = rng.uniform(*outlier_m) * np.array([np.cos(th), np.sin(th)])
            bump = np.sin(np.pi * (np.arange(k) + 0.5) / k) ** 2
            j = min(k, t.size - i)
            err[i:i + j] += bump[:j, None] * d
            acc[i:i + j] *= 1.0 + bump[:j] * rng.uniform(0.3, 2.0)   # the phone only partly notices
            i += k
        i += 1
    keep = np.ones(t.size, bool)
    for c in rng.uniform(t[0], t[-1], rng.poisson(dropouts_per_h * (t[-1] - t[0]) / 3600.0)):
        keep &= ~((t > c) & (t < c + rng.uniform(*dropout_s)))
    spd = np.where(v > 0.5, np.maximum(v + rng.normal(0, 0.3, t.size), 0.0), np.nan)
    head = np.where(v > 1.0, np.mod(np.degrees(hd) + rng.normal(0, 3.0, t.size), 360.0), np.nan)
    return {"time_s": t[keep] + t0_s, "east_m": (e + err[:, 0])[keep], "north_m": (n + err[:, 1])[keep],
            "speed_mps": spd[keep], "heading_deg": head[keep], "h_accuracy_m": acc[keep]}
