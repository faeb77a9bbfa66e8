"""An accelerometer at its full scale: which samples were clipped, as they arrive.

A phone's accelerometer reports at most its full scale (Android phones commonly ±8 g,
some ±16 g; the Android CDD asks for at least ±8 g: SIMULATION_FACTS.md §4). A phone on
a scooter's handlebar can be shaken beyond it: on the simulated ``scooter`` the vertical
axis clips on up to 12 % of the samples of a stretch of sidewalk at 7 m/s. A clipped
sample loses the part of its peak beyond the full scale, and the loss is one-signed (the
axis that carries gravity clips first on the side gravity adds to), so the mean specific
force of the stretch is wrong: the magnitude of the mean on those stretches was 9.30-9.56
m/s² instead of 9.86, and the dead reckoning's forward force ran 0.3-0.7 m/s² off for
10-15 s at a constant speed, the speed 7 m/s too high with a sigma of 1.7 m/s (simulated
test drive d031). The part lost cannot be recovered from the samples (a quadratic
through each clipped run's neighbours, tried on the eight scooter test drives, made the
speed better on three and worse on two); what can be said is that the force is not known
there, and the speed filter then widens the speed's uncertainty by the share of clipped
samples of each axis, as much as that axis points forward
(:class:`strapdown.speed_filter.SpeedFilter`, ``saturated``; :func:`forward_share`).

Nothing tells the full scale (a phyphox export does not give the sensor's range), so it is
read from the data: a sample is clipped where an axis reads within :data:`REL_TOL` of the
largest magnitude read so far on any axis, once that magnitude has been read twice and is
at least :data:`MIN_FULL_SCALE_MPS2` (the real Győr cars' phones read at most 1.5 g). The
rule is causal: any chunking of the same samples flags the same ones.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SaturationDetector", "saturated_samples", "forward_share", "MIN_FULL_SCALE_MPS2", "REL_TOL"]

#: the smallest full scale believed, m/s² (4 g; phones' accelerometers are ±8 g or more)
MIN_FULL_SCALE_MPS2 = 4.0 * 9.80665
#: how close to the largest magnitude a reading must be to count as clipped (relative): a
#: 16-bit chip at ±8 g resolves 2.4 mg, and a clipped axis repeats its full scale exactly
REL_TOL = 2e-3


class SaturationDetector:
    """Flags clipped accelerometer samples, chunk by chunk.

    The full scale is a plateau: the largest magnitude read so far (at least
    :data:`MIN_FULL_SCALE_MPS2`) once it has been read twice, within :data:`REL_TOL` (a
    peak that only grows is no full scale; the first sample of a plateau is not flagged).
    """

    def __init__(self):
        self.level = 0.0         #: the largest magnitude read so far on any axis, m/s²
        self.hits = 0            #: how many samples have read it

    def push(self, accel_b) -> np.ndarray:
        """Boolean per sample and axis of ``accel_b`` (shape (n, 3)): that axis at the full
        scale."""
        a = np.abs(np.asarray(accel_b, float))
        out = np.zeros(a.shape, bool)
        if a.shape[0] == 0:
            return out
        m = a.max(axis=1)
        run = np.maximum.accumulate(np.concatenate([[self.level], m]))[1:]
        # (only samples at the running largest can start or extend a plateau)
        for i in np.flatnonzero((run >= MIN_FULL_SCALE_MPS2) & (m >= (1.0 - REL_TOL) * run)):
            if m[i] > (1.0 + REL_TOL) * self.level:
                self.level, self.hits = float(m[i]), 1
            else:
                self.level, self.hits = max(self.level, float(m[i])), self.hits + 1
            if self.hits >= 2:
                out[i] = a[i] >= (1.0 - REL_TOL) * self.level
        self.level = max(self.level, float(run[-1]))
        return out


def saturated_samples(accel_b) -> np.ndarray:
    """:class:`SaturationDetector` over a whole recording: shape (n, 3)."""
    return SaturationDetector().push(accel_b)


def forward_share(saturated_b, mat_vb) -> np.ndarray:
    """How much of the clipping reaches the vehicle's forward axis: the (low-passed) share
    of clipped samples of each phone axis, weighted by that axis's part of the forward
    direction (``|mat_vb[0]|``): a phone lying flat whose vertical axis clips loses nothing
    forward."""
    return np.asarray(saturated_b, float) @ np.abs(np.asarray(mat_vb, float)[0])
