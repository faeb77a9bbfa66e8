"""strapdown: the inertial core of the project.

Everything above this package (segmentors, fusion, the simulator) follows the
conventions written here once.

Frames
------
- ``b`` body: the phone. x to the right of the screen, y to its top, z out of the screen
  (the accelerometer reads about +9.81 m/s² on z when the phone lies flat, face up).
- ``v`` vehicle: x forward, y left, z up.
- ``l`` level: the body frame turned by roll and pitch only, so that its z axis points up
  along gravity; its heading is the phone's (unknown) one. Preprocessing P works here.
- ``n`` navigation: local level East-North-Up (ENU) at the current position.
- ``e`` Earth-centred Earth-fixed (ECEF), WGS-84.

Naming
------
A vector resolved in frame ``a`` is ``name_a`` (``accel_b``, ``vel_n``). A rotation that
takes coordinates from frame ``b`` to frame ``n`` is ``mat_nb`` (a 3x3 matrix, ``x_n =
mat_nb @ x_b``) or ``quat_nb`` (scalar-first unit quaternion ``[w, x, y, z]``). Euler
angles are roll about x, pitch about y, yaw about z, applied as ``mat_nb = Rz(yaw) @
Ry(pitch) @ Rx(roll)``; ``yaw`` is counter-clockwise from east. ``heading`` is clockwise
from north (``heading = pi/2 - yaw``).

Units
-----
SI and radians inside: s, m, m/s, m/s², rad, rad/s. Degrees only at the edges, flagged by
a ``_deg`` suffix (``lat_deg``); conversions use :data:`DEG` and :data:`RAD`, never a bare
``pi / 180``. Accelerometers measure specific force (gravity included); gyroscopes the
angular rate of the body with respect to inertial space.

Modules
-------
- :mod:`strapdown.earth` — WGS-84 constants, normal gravity, radii, Earth rate.
- :mod:`strapdown.rotations` — quaternions and rotation helpers.
- :mod:`strapdown.preprocess` — the paper's preprocessing P, batch and streaming.
- :mod:`strapdown.mechanization` — strapdown integration in the ENU frame.
- :mod:`strapdown.inverse` — the ideal IMU along a given trajectory.
- :mod:`strapdown.stationary` — the zero-velocity detector, calibrated on the recording.
- :mod:`strapdown.saturation` — samples clipped at the accelerometer's full scale.
- :mod:`strapdown.dead_reckoning` — the free-inertial and along-route baselines.
- :mod:`strapdown.streaming_dr` — the along-route dead reckoning as samples arrive.

This package imports nothing else of the project.
"""
from .earth import DEG, RAD, normal_gravity
from .preprocess import (PreprocessConfig, Preprocessed, StreamingPreprocessor, estimate_gravity,
                         preprocess, preprocess_uniform)
from .rotations import level_rotation, nearest_axis
from .mechanization import Trajectory, mechanize
from .inverse import IdealImu, imu_from_trajectory
from .dead_reckoning import (AlongRouteResult, LevelFrameResult, MountingEstimate,
                             along_route_dead_reckoning, detect_remounts, estimate_mounting_yaw,
                             free_inertial, level_frame_dead_reckoning)
from .stationary import StillnessModel, calibrate_stillness, detect_stationary
from .streaming_dr import SpeedSamples, StreamingAlongRouteDR

__all__ = [
    "DEG", "RAD", "normal_gravity",
    "PreprocessConfig", "Preprocessed", "StreamingPreprocessor", "estimate_gravity", "preprocess",
    "preprocess_uniform", "level_rotation", "nearest_axis",
    "Trajectory", "mechanize",
    "IdealImu", "imu_from_trajectory",
    "AlongRouteResult", "MountingEstimate", "along_route_dead_reckoning", "detect_remounts", "detect_stationary",
    "StillnessModel", "calibrate_stillness",
    "estimate_mounting_yaw", "free_inertial", "level_frame_dead_reckoning", "LevelFrameResult",
    "SpeedSamples", "StreamingAlongRouteDR",
]
