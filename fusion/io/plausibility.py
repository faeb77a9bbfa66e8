"""Plausibility of one IMU stream as a phone in a vehicle records it: its clock, its units,
its magnitudes. Used by the phyphox reader; every refusal names the file and line."""
from __future__ import annotations

import warnings

import numpy as np

from ._format import PhyphoxFormatError, PhyphoxWarning

__all__ = ["check_sensor", "MAX_ACCEL_MPS2", "MAX_GYRO_RADPS", "MAX_OUTLIER_SHARE", "MAX_TIME_S",
           "MAX_MEDIAN_GYRO_RADPS"]

#: Beyond these no phone sensor reads (accelerometers saturate at 16 g, gyroscopes at
#: 2000 °/s in the widest ranges of BMI270, LSM6DSV and ICM-42605; with a quarter's margin).
MAX_ACCEL_MPS2 = 1.25 * 16 * 9.80665
MAX_GYRO_RADPS = 1.25 * 2000 * np.pi / 180.0
#: the largest share of impossible samples repaired (interpolated over) rather than refused
MAX_OUTLIER_SHARE = 1e-3
#: times beyond this are not seconds from the experiment start (115 days)
MAX_TIME_S = 1e7
#: a vehicle turns at well under this for most of a drive (the real Győr car exports: median
#: |angular rate| 0.02-0.15 rad/s); in deg/s the same drive reads 57 times more
MAX_MEDIAN_GYRO_RADPS = 0.8


def _gravity_magnitude(t, xyz, block_s: float = 1.0) -> float:
    """Median over blocks of ``block_s`` of the magnitude of the block's mean acceleration."""
    if t.size < 2:
        return float(np.linalg.norm(xyz.mean(axis=0))) if t.size else 0.0
    k = np.floor((t - t[0]) / block_s).astype(np.int64)
    n = np.bincount(k)
    means = np.column_stack([np.bincount(k, weights=xyz[:, j]) for j in range(3)])[n > 0] / n[n > 0, None]
    return float(np.median(np.linalg.norm(means, axis=1)))


def check_sensor(t, xyz, label, kind, pauses, max_gap_s):
    """Plausibility of one IMU stream: its clock, its units and its magnitudes."""
    if np.max(np.abs(t[[0, -1]])) > MAX_TIME_S:
        raise PhyphoxFormatError(f"{label}: times reach {np.max(np.abs(t)):.3g} s; phyphox writes seconds "
                                 f"from the experiment start (at most {MAX_TIME_S:.0g} s accepted)")
    d = np.diff(t)
    for i in np.flatnonzero(d > max_gap_s):
        a, b = t[i], t[i + 1]
        if not any(p0 - 1.0 <= a and b <= p1 + 1.0 for p0, p1 in pauses):
            raise PhyphoxFormatError(
                f"{label}: line {i + 3}: the clock jumps by {b - a:.3g} s (from {a:.3f} to {b:.3f} s) with no "
                f"pause in meta/time.csv; a gap longer than {max_gap_s:g} s is not interpolated across. "
                f"Split the recording there")
    if xyz.shape[0] >= 10 and np.all(np.ptp(xyz, axis=0) == 0):
        # a sensor whose every axis holds one value throughout: stuck, absent, or filled in
        raise PhyphoxFormatError(f"{label}: every sample reads {xyz[0].tolist()}: no "
                                 f"{'accelerometer' if kind == 'accel' else 'gyroscope'} reads one value "
                                 "throughout (a stuck or absent sensor, or a filled-in column)")
    mag = np.linalg.norm(xyz, axis=1)
    limit = MAX_ACCEL_MPS2 if kind == "accel" else MAX_GYRO_RADPS
    bad = ~(np.abs(xyz) <= limit).all(axis=1)
    unit = "m/s²" if kind == "accel" else "rad/s"
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        if bad.mean() > MAX_OUTLIER_SHARE or bad.all():
            raise PhyphoxFormatError(
                f"{label}: line {i + 2}: {int(bad.sum())} of {bad.size} samples exceed {limit:.0f} {unit}, "
                f"beyond any phone {'accelerometer' if kind == 'accel' else 'gyroscope'}")
        good = np.flatnonzero(~bad)
        xyz = xyz.copy()
        for k in range(3):
            xyz[bad, k] = np.interp(t[bad], t[good], xyz[good, k])
        warnings.warn(PhyphoxWarning(
            f"{label}: line {i + 2}: {int(bad.sum())} impossible sample(s) (beyond {limit:.0f} {unit}) replaced "
            f"by their neighbours' values"), stacklevel=4)
        mag = np.linalg.norm(xyz, axis=1)
    med = float(np.median(mag))
    if kind == "accel":
        # the unit is judged by the gravity the phone feels, the magnitude of one-second
        # means, not by the samples' magnitude, which a phone on a scooter's handlebar over
        # block paving lifts to twice g and more (its vibration is zero-mean, gravity is not)
        med = _gravity_magnitude(t, xyz)
        if 0.7 <= med <= 1.3:
            raise PhyphoxFormatError(
                f"{label}: the acceleration's gravity (the median magnitude of its one-second means) is "
                f"{med:.2f}: this looks like units of g. "
                f"Expected m/s² with gravity included (about 9.81); multiply by 9.80665")
        if not 6.0 <= med <= 14.0:
            raise PhyphoxFormatError(
                f"{label}: the acceleration's gravity (the median magnitude of its one-second means) is "
                f"{med:.3g} m/s²; with gravity included "
                f"(phyphox 'Acceleration with g') it is about 9.81. Is this the linear acceleration, or "
                f"another unit?")
    elif med > MAX_MEDIAN_GYRO_RADPS:
        raise PhyphoxFormatError(
            f"{label}: the angular rate's median magnitude is {med:.3g} rad/s ({np.degrees(med):.0f} °/s), "
            f"more than any vehicle turns for most of a drive: this looks like degrees per second")
    return xyz
