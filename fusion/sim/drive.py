"""One simulated drive: road + vehicle + driver + phone -> a Recording and its truth."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d
from scipy import signal
from scipy.spatial.transform import Rotation

from strapdown import imu_from_trajectory

from ..io.recording import GnssTrack, Recording
from .driver import DriverParams, TrafficPlan, plan_drive
from .drivetrain import car_vibration, scooter_vibration
from .geometry import RouteGeometry
from .phone import Mounting, PhoneModel, sample_imu, simulate_gnss
from .road import RoadSurface
from .vehicle import simulate_ride

__all__ = ["DriveTruth", "SimulatedDrive", "simulate_drive"]

G = 9.80665


@dataclass
class DriveTruth:
    """The truth of a drive at 10 Hz."""

    time_s: np.ndarray
    s_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    speed_mps: np.ndarray


@dataclass
class SimulatedDrive:
    recording: Recording
    truth: DriveTruth
    meta: dict


#: the points and weights of a tyre's contact patch (along the track, in patch lengths): the
#: parabolic pressure distribution of the brush tyre model (Pacejka, Tyre and Vehicle
#: Dynamics, 2nd ed. 2006, §3.2), by the midpoint rule on five points
_PATCH_X = (np.arange(5) - 2.0) / 5.0
_PATCH_W = (1.0 - (2.0 * _PATCH_X) ** 2) / np.sum(1.0 - (2.0 * _PATCH_X) ** 2)


def _wheel_height(road: RoadSurface, s, y, patch, sidewalk):
    """Road height under a tyre: the pressure-weighted mean over its contact patch (``patch``
    long) and over its width (three lines over ±8 cm).

    The tyre envelops what is shorter than its patch. Weighted by the parabolic pressure,
    a 0.19 m patch passes a 0.33 m wavelength with a gain of 0.71; the quarter car's 2-20 Hz
    acceleration then grows with speed as about v^0.6 between 5 and 10 m/s (v^0.5 for a
    point contact on an ISO 8608 road), against v^0.3-0.6 measured on the five real Győr
    exports. Three points at the patch's ends and centre, as before, took most of the
    wheel-hop input away at town speeds (v^0.8-1.1 in the simulated drives).
    """
    acc = 0.0
    for x, w in zip(_PATCH_X * patch, _PATCH_W):
        for dy in (-0.08, 0.0, 0.08):
            acc = acc + (w / 3.0) * road.height(s + x, y + dy, sidewalk=sidewalk)
    return acc


#: how long the phone takes to move in its holder in a simulated remount, s
REMOUNT_MOVE_S = 1.0
#: the bandwidth of a scooter rider's steering and lean, Hz
RIDER_HZ = 1.0


def _smooth(x, fs_hz: float, cutoff_hz: float):
    """Zero-phase low-pass (Butterworth, order 2): the planned motion, not a measurement."""
    sos = signal.butter(2, cutoff_hz, fs=fs_hz, output="sos")
    return signal.sosfiltfilt(sos, x)


def simulate_drive(geom: RouteGeometry, road: RoadSurface, traffic: TrafficPlan, vehicle,
                   driver: DriverParams, phone: PhoneModel, mounting: Mounting,
                   rng: np.random.Generator, *, start_unix_s: float = 1.7e9,
                   device_model: str = "SM-A217F",
                   remount: tuple[float, Rotation] | None = None) -> SimulatedDrive:
    """Simulate one drive of the whole route.

    Parameters
    ----------
    geom, road, traffic : the route's geometry, surface and traffic furniture (fixed).
    vehicle : CarParams or ScooterParams
    driver : DriverParams
    phone : PhoneModel
    mounting : Mounting
    rng : numpy.random.Generator
        Everything that differs from drive to drive is drawn from it.
    remount : (time_s, rotation) or None
        The phone moves in its holder: from ``time_s``, over ``REMOUNT_MOVE_S``, it turns by
        ``rotation`` (about a fixed phone axis, at a smooth rate that the gyroscope sees),
        and stays so. A rigid-holder car only (not a handlebar).
    """
    ideal = phone.errors_off and not np.isfinite(phone.bandwidth_frac)
    # the internal clock runs at twice the ODR (the chip's filter then decimates); an ideal
    # phone samples the internal clock itself, so its readings are exact
    fs = phone.rate_hz if ideal else max(400.0, 2.0 * phone.rate_hz)
    bumps = [f.s_m for f in road.features if f.kind == "bump"]
    motion = plan_drive(geom, traffic, driver, rng, rate_hz=fs, bumps_m=bumps,
                        sidewalk=road.sidewalk if vehicle.kind == "scooter" else None)
    t, s, v, ax = motion.time_s, motion.s_m, motion.speed_mps, motion.accel_mps2
    lat_off = motion.lateral_m
    # path in the plane: route centre line + lateral offset along the left normal
    yaw_r = np.interp(s, geom.s_m, geom.yaw)
    e = np.interp(s, geom.s_m, geom.east_m) - np.sin(yaw_r) * lat_off
    n = np.interp(s, geom.s_m, geom.north_m) + np.cos(yaw_r) * lat_off
    dlat_ds = np.gradient(lat_off) / np.maximum(np.gradient(s), 1e-6)
    dlat_ds = np.where(v > 0.3, np.clip(dlat_ds, -0.2, 0.2), 0.0)
    yaw_off = np.arctan(dlat_ds)
    if vehicle.kind == "scooter":
        # a scooter's line weaves across the sidewalk at walking speed, where the slope of
        # the line per metre is noisy from sample to sample; a rider steers it smoothly
        yaw_off = _smooth(yaw_off, fs, RIDER_HZ)
    yaw = yaw_r + yaw_off
    yaw_rate = np.gradient(yaw, t)
    ay = v * yaw_rate
    # road under each wheel
    if vehicle.kind == "car":
        a, b, hw = vehicle.cg_to_front, vehicle.wheelbase - vehicle.cg_to_front, vehicle.track / 2
        corners = [(a, hw), (a, -hw), (-b, hw), (-b, -hw)]
        sw = None
    else:
        a, b = vehicle.cg_to_front, vehicle.wheelbase - vehicle.cg_to_front
        corners = [(a, 0.0), (-b, 0.0)]
        sw = motion.on_sidewalk
    road_in = np.column_stack([_wheel_height(road, s + cx, lat_off + cy, vehicle.tyre_patch_m, sw)
                               for cx, cy in corners])
    ride = simulate_ride(vehicle, t, road_in, ax, ay)
    if vehicle.kind == "car":
        vib_z, vib_y, vib_x = car_vibration(t, v, vehicle, rng)
        roll = ride.roll
        roll_rate = ride.roll_rate
    else:
        vib_z, vib_y, vib_x = scooter_vibration(t, v, vehicle, rng)
        # the rider leans into turns and sways a little
        f_sway = rng.uniform(0.4, 1.0)
        sway = rng.uniform(0.005, 0.02) * np.sin(2 * np.pi * f_sway * t + rng.uniform(0, 6.3))
        # the rider leans into turns, within the bandwidth a rider can follow
        roll = _smooth(-np.arctan(ay / G), fs, RIDER_HZ) + sway
        roll_rate = np.gradient(roll, t)
    pitch, pitch_rate = ride.pitch, ride.pitch_rate
    elev = np.zeros_like(s)
    if road.vertical is not None:
        # the road's grade pitches the whole vehicle (nose up on a climb: pitch < 0) and
        # lifts it; gravity then leaks into the forward specific force by g sin(grade)
        elev = road.vertical.elevation(s)
        slope = np.arctan(road.vertical.grade(s))
        pitch = pitch - slope
        pitch_rate = pitch_rate - np.gradient(slope, t)
    # body angular rate from ZYX Euler rates (yaw, pitch, roll)
    sp, cp, sr, cr = np.sin(pitch), np.cos(pitch), np.sin(roll), np.cos(roll)
    omega_v = np.column_stack([roll_rate - yaw_rate * sp,
                               pitch_rate * cr + yaw_rate * sr * cp,
                               -pitch_rate * sr + yaw_rate * cr * cp])
    rot_nv = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]))
    if mounting.handlebar:
        L = vehicle.wheelbase
        kappa = np.interp(s, geom.s_m, geom.curvature)
        wob_f = rng.uniform(0.5, 2.0)
        steer = np.arctan(L * kappa) + rng.uniform(0.005, 0.03) * np.sin(2 * np.pi * wob_f * t)
        steer = np.where(v > 0.3, steer, steer * np.clip(v / 0.3, 0, 1))
        rot_vb = Rotation.from_euler("z", steer[:, None]) * mounting.rot_vb
        omega_v = omega_v + np.column_stack([np.zeros_like(t), np.zeros_like(t), np.gradient(steer, t)])
    else:
        rot_vb = mounting.rot_vb
    move_b = np.zeros((t.size, 3))
    if remount is not None:
        if mounting.handlebar:
            raise ValueError("remount is for a phone in a holder, not on a handlebar")
        t_r, turn = float(remount[0]), remount[1]
        rv = turn.as_rotvec()
        # a raised-cosine angle from 0 to |rv| about the fixed axis rv / |rv|
        x = np.clip((t - t_r) / REMOUNT_MOVE_S, 0.0, 1.0)
        frac = 0.5 - 0.5 * np.cos(np.pi * x)
        dfrac = np.where((x > 0) & (x < 1), 0.5 * np.pi / REMOUNT_MOVE_S * np.sin(np.pi * x), 0.0)
        rot_vb = rot_vb * Rotation.from_rotvec(frac[:, None] * rv[None, :])
        move_b = dfrac[:, None] * rv[None, :]   # the axis is its own in both frames
    rot_nb = rot_nv * rot_vb
    omega_b = rot_vb.apply(omega_v, inverse=True) + move_b
    origin = geom.route.origin_deg
    h = 1.0 + elev + ride.heave_m
    lat, lon, hh = pymap3d.enu2geodetic(e, n, h, *origin)
    imu = imu_from_trajectory(t, np.radians(lat), np.radians(lon), hh, rot_nb, omega_nb_b=omega_b)
    extra_v = np.column_stack([ride.surge_acc + vib_x, ride.sway_acc + vib_y, vib_z])
    accel_b = imu.accel_b + rot_vb.apply(extra_v, inverse=True)
    accel_b = mounting.holder_filter(accel_b, fs)
    gyro_b = mounting.holder_filter(imu.gyro_b, fs)
    ta, acc, tg, gyr, biases = sample_imu(t, accel_b, gyro_b, phone, rng)
    gn = simulate_gnss(t, e, n, v, np.pi / 2 - yaw, rng)
    g_up = 1.0 + np.interp(gn["time_s"], t, elev) + rng.normal(0, 3.0, gn["east_m"].size)
    glat, glon, gh = pymap3d.enu2geodetic(gn["east_m"], gn["north_m"], g_up, *origin)
    nan = np.full(gn["time_s"].size, np.nan)
    gnss = GnssTrack(gn["time_s"], glat, glon, gh, gn["speed_mps"], gn["heading_deg"],
                     gn["h_accuracy_m"], gn["h_accuracy_m"] * 1.5 + 0 * nan)
    rec = Recording(ta, acc, tg, gyr, gnss, {"deviceModel": device_model, "simulated": "vibroloc"},
                    start_unix_s, ())
    k = np.arange(0, t.size, int(round(fs / 10.0)))
    truth = DriveTruth(t[k], s[k], np.asarray(lat)[k], np.asarray(lon)[k], v[k])
    meta = {"vehicle": vehicle.name, "driver": driver.name, "phone": phone.name,
            "rate_hz": phone.rate_hz, "duration_s": float(t[-1]),
            "accel_bias": biases[0][0].tolist(), "gyro_bias": biases[1][0].tolist(),
            "on_sidewalk_fraction": float(np.mean(motion.on_sidewalk)),
            "quat_nb0": rot_nb[0].as_quat().tolist() if len(rot_nb) > 1 else rot_nb.as_quat().tolist(),
            "remount_s": None if remount is None else float(remount[0])}
    return SimulatedDrive(rec, truth, meta)
