"""How much the front end's dead reckoning over- or under-states distance, learned in
:meth:`fusion.RoutePositioner.fit` from the training drives' labels."""
from __future__ import annotations

import numpy as np

from strapdown.speed_filter import UNKNOWN_SPEED_SD

from .frontend import front_end_speed

__all__ = ["SPEED_SCALE_RANGE", "MIN_SCALE_SPREAD", "ONE_DRIVE_SPREAD", "SCALE_PRIOR_SD", "shrunk_scale", "ONE_VEHICLE_SD_M", "MIN_ECHO_READINGS", "dead_reckoning_scale", "learn_wheelbase",
           "wheelbase_estimates", "wheelbase_of", "not_one_vehicle", "axle_echo_summary"]

#: the dead-reckoned distance over the labelled distance is believed within these bounds
SPEED_SCALE_RANGE = (0.6, 1.6)
#: the least relative spread of that scale from drive to drive
MIN_SCALE_SPREAD = 0.03
#: the relative spread from drive to drive taken where a single drive leaves none to measure:
#: that of a drive of 1 km, falling as one over the square root of the drive's length (its
#: errors are those of stretches: warm-up, crawls, stretches without turns). The simulated
#: ``car-quick``'s 16 drives of 1.5 km spread 0.017-0.067 within each of its four cars (0.047
#: pooled; 0.049 by this rule), ``car``'s of 5.9 km by less than 0.03 (0.025 by the rule, under
#: the floor :data:`MIN_SCALE_SPREAD`). Several drives' own spread is not believed below the
#: rule at their mean length (two drives that happen to agree say little)
ONE_DRIVE_SPREAD = 0.06
#: how far one vehicle's own scale lies from 1 before any drive is seen, relative, 1 sigma
#: (the prior of :func:`dead_reckoning_scale`'s shrinkage): the simulated car fleet reads
#: 1.046 (its 39 training drives of 10 cars agree to 0.03), the simulated scooter 1.076, the
#: five real Győr exports of one car 0.98-1.07 with the axle echo (``python -m fusion.benchmark
#: real-dr``)
SCALE_PRIOR_SD = 0.05


def dead_reckoning_scale(recordings, s, t, lengths, *, warmup_s: float = 60.0,
                         min_distance_m: float = 200.0, preprocess=None,
                         wheelbase_prior: tuple | None = None) -> tuple[float, float]:
    """How much the front end's dead reckoning (:func:`fusion.frontend.front_end_speed`, the
    speed the filters see) over- or under-states distance on these drives, and how much a new
    drive's may differ from it, relative: (scale, spread); (1.0, 0.1) without any drive.
    ``preprocess``: the positioner's P settings (they find the remounts the front end
    restarts at).

    Part of the error is physical and the same drive after drive in one car: the body pitches
    back when it accelerates and rolls out in turns, so gravity leaks into the forward and
    lateral specific forces in proportion to them, and the integrated speed and the turn speed
    (lateral acceleration over yaw rate) come out too large alike. Zero-velocity updates
    cannot see a scale error (the integral of acceleration between two stops is zero either
    way); the training drives' labels can. The rest is the drive's own (its mounting's
    warm-up, a crawl, a stretch without turns), and one drive cannot tell the two apart.

    So each drive that covers ``min_distance_m`` gives a ratio ``r_i`` (its dead-reckoned
    distance over its labelled one: windows ``s`` at times ``t``, ``lengths`` per drive),
    taken for the vehicle's scale ``k`` plus the drive's error, ``r_i = k + e_i``,
    ``e_i ~ N(0, sd²)``, with ``k ~ N(1, p²)`` before any drive (``p`` =
    :data:`SCALE_PRIOR_SD`): the normal hierarchical model (Gelman et al., *Bayesian Data
    Analysis*, 3rd ed., ch. 5) with the vehicles' spread ``p`` set, not estimated. Its
    posterior mean is shrunk towards 1 by as much as the drives leave it uncertain::

        scale = 1 + (r - 1) n p² / (n p² + sd²),    spread² = sd² + 1 / (n / sd² + 1 / p²)

    ``r`` is the sum of the distances over the sum of the labelled ones, ``n`` the drives'
    effective number (their labelled lengths the weights), ``sd`` the ratios' spread about
    ``r`` (for one drive, :data:`ONE_DRIVE_SPREAD` over the square root of its length in km;
    never below that rule at the drives' mean length, nor below :data:`MIN_SCALE_SPREAD`), and
    the spread that of a new drive's ratio about the scale, relative (:func:`shrunk_scale`).
    A drive whose ratio lies outside :data:`SPEED_SCALE_RANGE` failed and is left out. Taken whole, one drive's ratio went to every later drive.
    Trained on one drive each of the simulated ``car-quick`` (1.5 km; ``python -m
    fusion.benchmark one-drive --scenario car-quick --drives 0,1,2``), models learned 1.033,
    0.989 and 0.943, shrunk 1.017, 0.994 and 0.971: their test drives' mean error 18.6 / 14.0 /
    35.9 -> 18.3 / 14.4 / 33.3 m. On ``car-one``'s one car, whose drives agree, 22.4 / 16.5 /
    15.6 -> 23.4 / 16.5 / 15.9 m (``--scenario car-one``; commits 7df68c7 -> a3ce5be).
    """
    ratios, weights = [], []
    i = 0
    for rec, n in zip(recordings, lengths):
        si, ti = s[i:i + n], t[i:i + n]
        i += n
        if n < 2 or si[-1] - si[0] < min_distance_m:
            continue
        sp = front_end_speed(rec, warmup_s, preprocess, wheelbase_prior)
        if sp is None or sp.time_s.size < 2:
            continue        # no mounting: nothing to learn from
        # the steps between two samples whose speed is known (its sign, and a reading of its
        # level: a drive that sets off rolling has none until its first turn), against the
        # labelled distance over the same steps
        k = (sp.time_s >= ti[0]) & (sp.time_s <= ti[-1]) & (sp.speed_sd_mps < UNKNOWN_SPEED_SD)
        both = k[1:] & k[:-1]
        v = sp.speed_mps
        d_dr = float(np.sum((0.5 * (v[1:] + v[:-1]) * np.diff(sp.time_s))[both]))
        d_lab = float(np.sum(np.diff(np.interp(sp.time_s, ti, si))[both]))
        if d_lab < min_distance_m:
            continue
        ratios.append(d_dr / d_lab)
        weights.append(d_lab)
    if not ratios:
        return 1.0, 0.1
    return shrunk_scale(ratios, weights)


def shrunk_scale(ratios, lengths_m) -> tuple[float, float]:
    """(scale, spread) of :func:`dead_reckoning_scale` from the drives' ratios (dead-reckoned
    over labelled distance) and their labelled lengths, m (the weights)."""
    r, w = np.asarray(ratios, float), np.asarray(lengths_m, float)
    if r.size == 0 or r.shape != w.shape or not np.all(w > 0):
        raise ValueError(f"need one positive length per ratio (got {r.size} ratios, {w.size} lengths)")
    # a ratio outside the believed range is a dead reckoning that failed, not a scale
    ok = (r >= SPEED_SCALE_RANGE[0]) & (r <= SPEED_SCALE_RANGE[1])
    r, w = r[ok], w[ok]
    if r.size == 0:
        return 1.0, 0.1
    pooled = float(np.sum(w * r) / np.sum(w))
    rule = ONE_DRIVE_SPREAD / np.sqrt(float(np.mean(w)) / 1000.0)
    if r.size >= 2:      # the weighted spread, unbiased (reliability weights), not below the rule
        var = float(np.sum(w * (r - pooled) ** 2) / (np.sum(w) - np.sum(w ** 2) / np.sum(w)))
        rule = max(rule, np.sqrt(var))
    sd = float(np.clip(rule, MIN_SCALE_SPREAD, 0.5))
    n = float(np.sum(w) ** 2 / np.sum(w ** 2))
    p2 = SCALE_PRIOR_SD ** 2
    scale = float(np.clip(1.0 + (pooled - 1.0) * n * p2 / (n * p2 + sd ** 2), *SPEED_SCALE_RANGE))
    spread = float(np.sqrt(sd ** 2 + 1.0 / (n / sd ** 2 + 1.0 / p2))) / scale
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
