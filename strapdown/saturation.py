"""An accelerometer at its full scale: which samples were clipped, as they arrive.

A phone's accelerometer reports at most its full scale (Android phones commonly ±8 g, some
±16 g; the Android CDD asks at least ±8 g of a high-fidelity accelerometer:
SIMULATION_FACTS.md §4). A phone on a scooter's handlebar can be shaken beyond it: on the
simulated ``scooter`` the phone's axis nearest the vertical clips on up to 12 % of the
samples of a stretch of sidewalk at 7 m/s. A clipped sample loses the part of its peak
beyond the full scale, and the loss is one-signed (the axis that carries gravity clips first
on the side gravity adds to), so the mean specific force of the stretch is wrong: the
magnitude of the mean on those stretches was 9.30-9.56 m/s² instead of 9.86, and the dead
reckoning's forward force ran 0.3-0.7 m/s² off for 10-15 s at a constant speed, the speed
7 m/s too high with a sigma of 1.7 m/s (simulated test drive d031). The part lost cannot be
recovered from the samples (a quadratic through each clipped run's neighbours, tried on the
eight scooter test drives, made the speed better on three and worse on two); what can be
said is that the force is not known there, and the speed filter then widens the speed's
uncertainty by the share of clipped samples of each axis, as much as that axis points
forward (:class:`strapdown.speed_filter.SpeedFilter`, ``saturated``; :func:`forward_share`).

Nothing tells the full scale (a phyphox export does not give the sensor's range), so it is
read from the data, for each axis and sign apart (a calibrated phone's offsets, up to
±40 mg, move each side's full scale by as much): a clipped axis repeats its full scale
exactly (the chip's last code, through the phone's fixed calibration), so a sample is
clipped where an axis reads, within :data:`REL_TOL` (less than one code of a 16-bit chip),
the largest value that side has read so far, once that value has been read at least twice
and is at least :data:`MIN_FULL_SCALE_MPS2` (the real Győr cars' phones read at most
1.5 g). A peak that only grows is no full scale, and the first sample of a plateau is not
flagged. The rule is causal: any chunking of the same samples flags the same ones. A dead
reckoning started again (a phone that moved in its holder) learns the full scale again.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SaturationDetector", "saturated_samples", "forward_share", "MIN_FULL_SCALE_MPS2", "REL_TOL"]

#: the smallest full scale believed, m/s² (4 g; phones' accelerometers are ±8 g or more)
MIN_FULL_SCALE_MPS2 = 4.0 * 9.80665
#: how close to a side's largest value a reading must be to repeat it (relative): one code
#: of a 16-bit chip at ±8 g is 16 g / 65536 = 2.4e-3 m/s², 3e-5 of the full scale
REL_TOL = 1e-5


class SaturationDetector:
    """Flags clipped accelerometer samples, chunk by chunk (see the module docstring)."""

    def __init__(self):
        #: the largest value read so far on each axis (columns) and side (rows: +, -), m/s²
        self.level = np.zeros((2, 3))

    def push(self, accel_b) -> np.ndarray:
        """Boolean per sample and axis of ``accel_b`` (shape (n, 3), m/s², finite): that axis
        at its full scale."""
        a = np.asarray(accel_b, float)
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"accel_b must have shape (n, 3) (got {a.shape})")
        if not np.all(np.isfinite(a)):
            raise ValueError("the accelerometer samples hold NaN or inf")
        out = np.zeros(a.shape, bool)
        if a.shape[0] == 0:
            return out
        for side, x in enumerate((a, -a)):
            for k in range(3):
                v = x[:, k]
                run = np.maximum.accumulate(np.concatenate([[self.level[side, k]], v]))[1:]
                # only samples at their side's running largest start or extend a plateau
                for i in np.flatnonzero((run >= MIN_FULL_SCALE_MPS2) & (v >= (1.0 - REL_TOL) * run)):
                    if v[i] > (1.0 + REL_TOL) * self.level[side, k]:
                        self.level[side, k] = v[i]          # a new largest: a plateau's first sample
                    else:
                        out[i, k] = True                    # a repeat of it
                self.level[side, k] = max(self.level[side, k], float(run[-1]))
        return out


def saturated_samples(accel_b) -> np.ndarray:
    """:class:`SaturationDetector` over a whole recording ``accel_b`` (shape (n, 3), m/s²):
    boolean, shape (n, 3)."""
    return SaturationDetector().push(accel_b)


def forward_share(saturated_b, mat_vb) -> np.ndarray:
    """How much of the clipping reaches the vehicle's forward axis: each phone axis's
    clipped flags (or their share over a span), shape (n, 3), weighted by that axis's part
    of the forward direction (``|mat_vb[0]|``, ``mat_vb`` phone -> vehicle); shape (n,), at
    most sqrt(3). A phone lying flat whose vertical axis clips loses nothing forward."""
    return np.asarray(saturated_b, float) @ np.abs(np.asarray(mat_vb, float)[0])
