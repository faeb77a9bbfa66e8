"""Linear Kalman filter steps as pure functions: ``(x, P)`` in, ``(x, P)`` out.

Small and explicit, after the shape of pyins ``kalman.correct``; nothing is stored between
calls.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["predict", "correct", "Correction"]


class Correction(NamedTuple):
    x: np.ndarray           #: corrected state
    P: np.ndarray           #: corrected covariance
    innovation: np.ndarray  #: z - H x before correction
    S: np.ndarray           #: innovation covariance


def predict(x, P, F, Q, u=None):
    """``x <- F x (+ u)``, ``P <- F P F' + Q``."""
    x = F @ x if u is None else F @ x + u
    return x, F @ P @ F.T + Q


def correct(x, P, z, H, R) -> Correction:
    """Measurement update with ``z = H x + v``, ``v ~ N(0, R)`` (Joseph form)."""
    z = np.atleast_1d(np.asarray(z, float))
    H = np.atleast_2d(H)
    R = np.atleast_2d(R)
    y = z - H @ x
    S = H @ P @ H.T + R
    K = np.linalg.solve(S.T, (P @ H.T).T).T
    I_KH = np.eye(P.shape[0]) - K @ H
    P = I_KH @ P @ I_KH.T + K @ R @ K.T
    return Correction(x + K @ y, P, y, S)
