import numpy as np
import pymap3d
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

import strapdown as sd
from strapdown import earth

DEG = sd.DEG
LAT0, LON0, H0 = 47.68 * DEG, 17.65 * DEG, 120.0


def _static_imu(t, rot=None, bias=(0.0, 0.0, 0.0)):
    lat = np.full(t.size, LAT0)
    rot = rot or Rotation.identity(t.size)
    imu = sd.imu_from_trajectory(t, lat, np.full(t.size, LON0), np.full(t.size, H0), rot)
    return imu.gyro_b, imu.accel_b + np.asarray(bias)


def _enu_err(tr, lat, lon, h):
    e, n, u = pymap3d.geodetic2enu(tr.lat_rad, tr.lon_rad, tr.h_m, lat, lon, h, deg=False)
    return np.hypot(e, n), u


def test_stationary_imu_stays_put():
    t = np.arange(0.0, 120.0, 0.01)
    gyro, accel = _static_imu(t)
    # the ideal still IMU senses Earth rate and the reaction to normal gravity
    np.testing.assert_allclose(np.linalg.norm(gyro, axis=1), earth.OMEGA_IE, rtol=1e-9)
    np.testing.assert_allclose(accel[:, 2], earth.normal_gravity(LAT0, H0), rtol=1e-12)
    tr = sd.mechanize(t, gyro, accel, lat0_rad=LAT0, lon0_rad=LON0, h0_m=H0, rpy0=(0, 0, 0))
    horiz, up = _enu_err(tr, LAT0, LON0, H0)
    assert horiz.max() < 1e-3 and np.abs(up).max() < 1e-3
    assert np.abs(tr.vel_n).max() < 1e-4


def test_constant_acceleration_closed_form():
    t = np.arange(0.0, 30.0, 0.005)
    a = 0.8  # m/s² east, starting at rest, flat Earth frame terms off
    gyro = np.zeros((t.size, 3))
    accel = np.zeros((t.size, 3))
    accel[:, 0] = a
    accel[:, 2] = earth.normal_gravity(LAT0, H0)
    tr = sd.mechanize(t, gyro, accel, lat0_rad=LAT0, lon0_rad=LON0, h0_m=H0, rpy0=(0, 0, 0),
                      rotate_earth=False, with_height=False)
    enu = tr.enu(LAT0, LON0, H0)
    # With the gyros at zero the body stays inertially fixed while the local vertical turns by
    # x / R_E as the vehicle moves east: gravity leaks in at g * 360 m / 6.4e6 m = 5.5e-4 m/s²
    # at the end, worth under 0.01 m/s and 0.1 m over 30 s.
    np.testing.assert_allclose(enu[:, 0], 0.5 * a * (t - t[0]) ** 2, rtol=0, atol=0.1)
    np.testing.assert_allclose(tr.vel_n[:, 0], a * t, atol=0.01)


def test_constant_rate_turn():
    # a car on a 100 m circle at 10 m/s: yaw rate 0.1 rad/s, centripetal 1 m/s²
    R, v = 100.0, 10.0
    t = np.arange(0.0, 2 * np.pi * R / v, 0.01)
    psi = v / R * t
    e, n = R * np.sin(psi), R * (1 - np.cos(psi))
    lat, lon, h = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, H0, deg=False)
    rot = Rotation.from_euler("z", psi[:, None])
    imu = sd.imu_from_trajectory(t, lat, lon, h, rot, rotate_earth=False)
    np.testing.assert_allclose(imu.gyro_b[:, 2], v / R, atol=2e-5)  # transport rate ~ 1e-6
    np.testing.assert_allclose(imu.accel_b[5:-5, 1], v * v / R, atol=2e-3)
    tr = sd.mechanize(t, imu.gyro_b, imu.accel_b, lat0_rad=lat[0], lon0_rad=lon[0], h0_m=h[0],
                      vel0_n=imu.vel_n[0], attitude0=rot[0], rotate_earth=False)
    horiz, _ = _enu_err(tr, lat, lon, h)
    assert horiz.max() < 0.05
    yaw = tr.rpy()[:, 2]
    assert np.abs(np.angle(np.exp(1j * (yaw - psi)))).max() < 1e-5


def test_accelerometer_bias_drift_is_half_b_t_squared():
    t = np.arange(0.0, 60.0 + 1e-9, 0.01)
    b = 0.01
    gyro, accel = _static_imu(t, bias=(b, 0.0, 0.0))
    tr = sd.mechanize(t, gyro, accel, lat0_rad=LAT0, lon0_rad=LON0, h0_m=H0, rpy0=(0, 0, 0),
                      with_height=False)
    horiz, _ = _enu_err(tr, LAT0, LON0, H0)
    # 0.5 b t² = 18 m; Schuler (84 min period) and Coriolis shave off well under 1 %
    assert horiz[-1] == pytest.approx(0.5 * b * 60.0 ** 2, rel=0.01)


def _car_like(T=600.0, dt=0.01):
    t = np.arange(0.0, T + dt / 2, dt)
    v = np.clip(12 + 6 * np.sin(2 * np.pi * t / 97) + 3 * np.sin(2 * np.pi * t / 31), 0, None)
    v = gaussian_filter1d(np.where((t % 150) < 15, 0.0, v), 300)
    yaw_rate = 0.15 * np.sin(2 * np.pi * t / 45) * np.tanh(v / 3)
    heading = 45 * DEG - np.cumsum(yaw_rate) * dt
    roll_deg = 1.0 * np.sin(2 * np.pi * t / 23)
    pitch_deg = 0.5 * np.sin(2 * np.pi * t / 60)
    return t, v, heading, roll_deg, pitch_deg


def test_against_pyins_reference():
    """Integrate python-ins's error-free IMU for a car-like drive (10 min, 100 Hz)."""
    sim = pytest.importorskip("pyins.sim")
    pstrap = pytest.importorskip("pyins.strapdown")
    ptrans = pytest.importorskip("pyins.transform")
    t, v, heading, roll_deg, pitch_deg = _car_like()
    vn_ned = np.column_stack([v * np.cos(heading), v * np.sin(heading), np.zeros_like(t)])
    rph = np.column_stack([roll_deg, pitch_deg, heading / DEG])
    traj, imu = sim.generate_imu(t, [LAT0 / DEG, LON0 / DEG, H0], rph, vn_ned, "rate")
    gyro = imu[["gyro_x", "gyro_y", "gyro_z"]].to_numpy()
    accel = imu[["accel_x", "accel_y", "accel_z"]].to_numpy()
    # pyins resolves navigation in NED; our n frame is ENU. The body frame is pyins's.
    c_enu_ned = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    rot0 = Rotation.from_matrix(c_enu_ned @ ptrans.mat_from_rph(rph[0]))
    tr = sd.mechanize(t, gyro, accel, lat0_rad=LAT0, lon0_rad=LON0, h0_m=H0,
                      vel0_n=c_enu_ned @ vn_ned[0], attitude0=rot0)
    lat_t, lon_t, alt_t = (traj[c].to_numpy() for c in ("lat", "lon", "alt"))
    horiz, _ = _enu_err(tr, lat_t * DEG, lon_t * DEG, alt_t)
    assert horiz.max() < 1.0
    mat_ned = np.einsum("ij,njk->nik", c_enu_ned, tr.rotation().as_matrix())
    heading_err = (ptrans.mat_to_rph(mat_ned)[:, 2] - rph[:, 2] + 180) % 360 - 180
    assert np.abs(heading_err).max() < 0.01
    # and against pyins's own integrator on the same increments
    ref = pstrap.Integrator(traj.iloc[0]).integrate(pstrap.compute_increments_from_imu(imu, "rate"))
    d, _ = _enu_err(tr, ref.lat.to_numpy() * DEG, ref.lon.to_numpy() * DEG, ref.alt.to_numpy())
    assert d.max() < 0.1


def test_inverse_then_mechanize_round_trip():
    t, v, heading, roll_deg, pitch_deg = _car_like(T=300.0, dt=0.005)
    yaw = np.pi / 2 - heading
    e = np.cumsum(v * np.cos(yaw)) * 0.005
    n = np.cumsum(v * np.sin(yaw)) * 0.005
    lat, lon, h = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, H0, deg=False)
    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch_deg * DEG, roll_deg * DEG]))
    imu = sd.imu_from_trajectory(t, lat, lon, h, rot)
    tr = sd.mechanize(t, imu.gyro_b, imu.accel_b, lat0_rad=lat[0], lon0_rad=lon[0], h0_m=h[0],
                      vel0_n=imu.vel_n[0], attitude0=rot[0])
    horiz, up = _enu_err(tr, lat, lon, h)
    assert horiz.max() < 0.5 and np.abs(up).max() < 0.5


def test_mechanize_rejects_bad_input():
    t = np.arange(5) * 0.01
    z = np.zeros((5, 3))
    with pytest.raises(ValueError, match="strictly increasing"):
        sd.mechanize(t[::-1], z, z, lat0_rad=0.8, lon0_rad=0.3, rpy0=(0, 0, 0))
    with pytest.raises(ValueError, match=r"gyro_b must have shape \(5, 3\)"):
        sd.mechanize(t, z[:4], z, lat0_rad=0.8, lon0_rad=0.3, rpy0=(0, 0, 0))
    bad = z.copy(); bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="accel_b holds NaN"):
        sd.mechanize(t, z, bad, lat0_rad=0.8, lon0_rad=0.3, rpy0=(0, 0, 0))
