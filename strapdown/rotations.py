"""Rotations: scalar-first quaternions ``[w, x, y, z]`` and Euler helpers.

Conversions to and from matrices and Euler angles go through
:class:`scipy.spatial.transform.Rotation` (scalar-last internally; the helpers here
translate). The small kernels used inside integration loops are written out so that numba
can compile them.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation_from_rpy(roll, pitch, yaw) -> Rotation:
    """Rotation ``b -> n`` from roll, pitch, yaw (rad): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    return Rotation.from_euler("ZYX", np.column_stack(np.broadcast_arrays(yaw, pitch, roll))
                               if np.ndim(roll) or np.ndim(pitch) or np.ndim(yaw)
                               else [yaw, pitch, roll])


def rpy_from_rotation(rot: Rotation) -> np.ndarray:
    """(roll, pitch, yaw) in rad, shape (..., 3), of a rotation ``b -> n``."""
    zyx = rot.as_euler("ZYX")
    return zyx[..., ::-1]


def quat_from_rotation(rot: Rotation) -> np.ndarray:
    """Scalar-first quaternion(s) of a scipy rotation."""
    q = rot.as_quat()
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def rotation_from_quat(quat) -> Rotation:
    """A scipy rotation from scalar-first quaternion(s)."""
    q = np.asarray(quat, dtype=float)
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1))


def heading_from_yaw(yaw):
    """Heading clockwise from north (rad, in [0, 2 pi)) from yaw counter-clockwise from east."""
    return np.mod(np.pi / 2 - np.asarray(yaw), 2 * np.pi)


def yaw_from_heading(heading):
    """Yaw counter-clockwise from east from heading clockwise from north, rad."""
    return np.mod(np.pi / 2 - np.asarray(heading) + np.pi, 2 * np.pi) - np.pi


def skew(v) -> np.ndarray:
    """The cross-product matrix of a 3-vector: ``skew(a) @ b == cross(a, b)``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def level_rotation(gravity_b) -> np.ndarray:
    """``mat_lb``: the roll/pitch-only rotation that takes body coordinates to the level
    frame ``l``, whose z axis is along the (upward) reaction to gravity.

    ``gravity_b`` is what a still accelerometer reads (pointing up in the body frame).
    Roll and pitch follow the usual accelerometer levelling: roll = atan2(gy, gz),
    pitch = atan2(-gx, hypot(gy, gz)).
    """
    gx, gy, gz = np.asarray(gravity_b, dtype=float)
    roll = np.arctan2(gy, gz)
    pitch = np.arctan2(-gx, np.hypot(gy, gz))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return ry @ rx
