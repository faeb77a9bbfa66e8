"""How much the front end's dead reckoning over- or under-states distance, learned in
:meth:`fusion.RoutePositioner.fit` from the training drives' labels."""
from __future__ import annotations

import numpy as np

from .frontend import front_end_speed

__all__ = ["SPEED_SCALE_RANGE", "MIN_SCALE_SPREAD", "ONE_VEHICLE_SD_M", "MIN_ECHO_READINGS", "dead_reckoning_scale", "learn_wheelbase",
           "wheelbase_estimates", "wheelbase_of", "not_one_vehicle", "axle_echo_summary"]

#: the dead-reckoned distance over the labelled distance is believed within these bounds
SPEED_SCALE_RANGE = (0.6, 1.6)
#: the least relative spread of that scale from drive to drive
MIN_SCALE_SPREAD = 0.03


def dead_reckoning_scale(recordings, s, t, lengths, *, warmup_s: float = 60.0,
                         min_distance_m: float = 200.0, preprocess=None,
                         wheelbase_prior: tuple | None = None) -> tuple[float, float]:
    """How much the front end's dead reckoning (:func:`fusion.frontend.front_end_speed`, the
    speed the filters see) over- or under-states distance on these drives:
    the sum of its distances over the sum of the labelled ones (windows ``s`` at times ``t``,
    ``lengths`` per drive), for drives that cover ``min_distance_m``; and the spread of the
    drives' own ratios about it, relative (the scale a new drive may have: another car, another
    holder), at least ``MIN_SCALE_SPREAD``. (1.0, 0.1) without any drive. ``preprocess``:
    the positioner's P settings (they find the remounts the front end restarts at).

    The error is physical and the same drive after drive in one car: the body pitches back
    when it accelerates and rolls out in turns, so gravity leaks into the forward and lateral
    specific forces in proportion to them, and the integrated speed and the turn speed
    (lateral acceleration over yaw rate) come out too large alike. Zero-velocity updates
    cannot see a scale error (the integral of acceleration between two stops is zero either
    way); the training drives' labels can.
    """
    num = den = 0.0
    ratios, weights = [], []
    i = 0
    for rec, n in zip(recordings, lengths):
        si, ti = s[i:i + n], t[i:i + n]
        i += n
        if n < 2 or si[-1] - si[0] < min_distance_m:
            continue
        sp = front_end_speed(rec, warmup_s, preprocess, wheelbase_prior)
        if sp is None or sp.time_s.size < 2 or np.any(sp.speed_sd_mps >= 30.0):
            continue        # no mounting, or its sign unknown: nothing to learn from
        d = np.interp([ti[0], ti[-1]], sp.time_s, sp.distance_m())
        num += float(d[1] - d[0])
        den += float(si[-1] - si[0])
        ratios.append(float(d[1] - d[0]) / float(si[-1] - si[0]))
        weights.append(float(si[-1] - si[0]))
    if den <= 0:
        return 1.0, 0.1
    scale = float(np.clip(num / den, *SPEED_SCALE_RANGE))
    r, w = np.asarray(ratios), np.asarray(weights)
    spread = float(np.sqrt(np.sum(w * (r - scale) ** 2) / np.sum(w))) / scale if r.size >= 2 else 0.1
    return scale, float(np.clip(spread, MIN_SCALE_SPREAD, 0.5))


def wheelbase_estimates(recordings, *, counts: bool = False):
    """Each drive's wheelbase from its axle echo against its GNSS speed, m
    (:func:`strapdown.axle_echo.wheelbase_from_reference`), for the drives that give one (no
    GNSS speed, or a rate below :data:`strapdown.axle_echo.MIN_RATE_HZ`, gives none); with
    ``counts``, also how many echo readings each value came from."""
    import strapdown as sd
    from strapdown.axle_echo import MIN_RATE_HZ, wheelbase_from_reference

    values, n = [], []
    for rec in recordings:
        g = rec.gnss
        if g is None or rec.accel_rate_hz < MIN_RATE_HZ:
            continue
        fin = np.isfinite(g.speed_mps)
        if fin.sum() < 2:
            continue
        imu = rec.aligned(rec.accel_rate_hz)
        grav = sd.estimate_gravity(imu.accel_b, imu.gyro_b, rate_hz=rec.accel_rate_hz)
        z = imu.accel_b @ (grav / np.linalg.norm(grav))
        est = wheelbase_from_reference(imu.time_s, z, np.interp(imu.time_s, g.time_s[fin], g.speed_mps[fin]))
        if est is not None:
            values.append(est[0])
            n.append(est[2])
    v = np.asarray(values, float)
    return (v, np.asarray(n, int)) if counts else v


def learn_wheelbase(recordings, *, one_vehicle: bool = False) -> tuple | None:
    """The vehicle's wheelbase from its axle echo against the drives' GNSS speed
    (:func:`wheelbase_estimates`): the mean of the drives' values, with their spread (at least
    3 cm) as its sd; None when no drive gives one. Drives of one vehicle are assumed: the sd
    grows with the spread where several vehicles are mixed.

    ``one_vehicle``: None also where the drives' values have an sd above
    :data:`ONE_VEHICLE_SD_M`, which says that they are of several vehicles (or that what was
    read is not an echo), so that no one wheelbase holds, and where a single drive's value
    comes from fewer than :data:`MIN_ECHO_READINGS` readings (the choice of
    ``PositionerConfig(axle_echo='auto')``)."""
    return wheelbase_of(*wheelbase_estimates(recordings, counts=True), one_vehicle=one_vehicle)


def wheelbase_of(values, counts=None, *, one_vehicle: bool = False) -> tuple | None:
    """:func:`learn_wheelbase` from the drives' values and reading counts (:func:`wheelbase_estimates`)."""
    v = np.asarray(values, float)
    if v.size == 0 or (one_vehicle and not_one_vehicle(v, counts) is not None):
        return None
    return float(v.mean()), float(max(v.std(), 0.03))


def not_one_vehicle(values, counts=None) -> str | None:
    """Why the drives' wheelbases (:func:`wheelbase_estimates`) are not taken for one
    vehicle's, in words, or None where they are (or where there are none): an sd above
    :data:`ONE_VEHICLE_SD_M`, or a single drive's value from fewer than
    :data:`MIN_ECHO_READINGS` readings (one drive, whose spread says nothing)."""
    v = np.asarray(values, float)
    if v.size == 1 and counts is not None and np.asarray(counts).ravel()[0] < MIN_ECHO_READINGS:
        return f"from fewer than {MIN_ECHO_READINGS} echo readings"
    if v.size >= 2 and v.std() > ONE_VEHICLE_SD_M:
        return f"above one vehicle's sd of {ONE_VEHICLE_SD_M} m"
    return None


#: the largest sd of the drives' wheelbases, m, that is taken for one vehicle: five real
#: exports of one car gave 2.245-2.345 m (sd 0.04; ``python -m fusion.benchmark real-dr``); the
#: simulated ``car`` campaign's ten cars 2.50-2.89 m (training drives' sd 0.10), each car's own
#: drives within 2 cm of each other; an e-scooter's drives 1.7-2.9 m (its echo lies under
#: :data:`strapdown.axle_echo.MIN_LAG_S`, and what is read is not it)
ONE_VEHICLE_SD_M = 0.06
#: the fewest echo readings that a single training drive's wheelbase must come from (one drive
#: has no spread to say whether it read an echo): the five real exports' came from 93-277
#: readings, 10-minute simulated car drives' from 400-490, and the scooter's drives', which are
#: not its echo, from 22-36
MIN_ECHO_READINGS = 60


def axle_echo_summary(pos) -> dict:
    """What a positioner's fit chose for the axle echo, and why (``train`` and the pipeline's
    report say it): the mode, the wheelbase used (or None) and the training drives' own
    values, with one sentence."""
    fitted = hasattr(pos, "wheelbase_drives_m_")       # (a loaded model does not keep them)
    vals = np.asarray(getattr(pos, "wheelbase_drives_m_", np.zeros(0)), float)
    wb = pos.wheelbase_prior()
    mode = pos.config.axle_echo
    if mode == "off":
        text = "Axle echo: off."
    elif not fitted:
        text = (f"Axle echo ({mode}): read with the model's wheelbase of {wb[0]:.2f} +- {wb[1]:.2f} m."
                if wb is not None else f"Axle echo ({mode}): the model holds no wheelbase, so none is read.")
    elif vals.size == 0:
        text = f"Axle echo ({mode}): no training drive shows one (rate, GNSS speed or vehicle), so none is read."
    else:
        shown = (f"the one training drive shows {vals[0]:.2f} m" if vals.size == 1 else
                 f"{vals.size} training drives show {vals.min():.2f}-{vals.max():.2f} m (sd {vals.std():.3f} m)")
        text = (f"Axle echo ({mode}): {shown}; read with a wheelbase of {wb[0]:.2f} +- {wb[1]:.2f} m."
                if wb is not None else
                f"Axle echo ({mode}): {shown}, {getattr(pos, 'wheelbase_refused_', None)}, so none is read.")
    return {"mode": mode, "wheelbase_m": None if wb is None else list(wb), "drives_m": vals.tolist(),
            "sentence": text}
