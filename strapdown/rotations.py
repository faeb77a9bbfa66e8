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


#: the proper rotations that take each phone axis (+x, -x, +y, -y, +z, -z) to the level z axis
_AXIS_TO_Z = np.array([
    [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],    # +x: Ry(-90 deg)
    [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]],    # -x: Ry(+90 deg)
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],    # +y: Rx(+90 deg)
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],    # -y: Rx(-90 deg)
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],     # +z: identity
    [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],   # -z: Rx(180 deg)
])
_AXES = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])


def nearest_axis(gravity_b) -> int:
    """Index (0..5 for +x, -x, +y, -y, +z, -z) of the phone axis closest to ``gravity_b``."""
    return int(np.argmax(_AXES @ np.asarray(gravity_b, dtype=float)))


def level_rotation(gravity_b, axis: int | None = None) -> np.ndarray:
    """``mat_lb``: the rotation that takes phone coordinates to the level frame ``l``, whose
    z axis is along the (upward) reaction to gravity.

    ``gravity_b`` is what a still accelerometer reads (pointing up in the phone frame). The
    rotation is the smallest one that turns it onto a reference phone axis (``axis``, an
    index of :func:`nearest_axis`; by default the axis nearest to it), followed by the fixed
    quarter or half turn that takes that axis to z. The smallest rotation between two unit
    vectors ``u`` and ``e`` is ``I + [v]x + [v]x^2 / (1 + u.e)`` with ``v = u x e``
    (Rodrigues); it is singular only for ``u = -e``, and ``u`` is within 54.7 deg of its
    nearest axis, so no phone orientation is singular (roll-then-pitch levelling is, for
    gravity along x: an upright phone in landscape). With ``axis`` held fixed while the
    gravity estimate moves, the level frame turns continuously with it.

    ``gravity_b`` may be of shape (3,) or (n, 3) (then the result is (n, 3, 3)).
    """
    g = np.asarray(gravity_b, dtype=float)
    one = g.ndim == 1
    g = np.atleast_2d(g)
    k = np.argmax(g @ _AXES.T, axis=1) if axis is None else np.full(g.shape[0], int(axis))
    u = g / np.linalg.norm(g, axis=1, keepdims=True)
    e = _AXES[k]
    v = np.cross(u, e)
    c = np.einsum("ij,ij->i", u, e)
    kx = np.zeros((g.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    r = np.eye(3) + kx + (kx @ kx) / (1.0 + c)[:, None, None]
    out = _AXIS_TO_Z[k] @ r
    return out[0] if one else out
