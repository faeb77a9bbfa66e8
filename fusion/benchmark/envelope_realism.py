"""How alike two drives of one road are, in their vibration envelope along the route.

Measured the way the road-profile issue measured two real passes of a 1.28 km road (iPhone
phyphox, 100 Hz, held out of this repository): the vertical specific force (the component
along the drive's gravity estimate), band-passed 2-20 Hz (below 0.45 x the rate where the
rate is lower), its RMS over 0.25 s, in log; laid on a 1 m grid of along-route distance by
the drive's own GNSS (:meth:`fusion.Route.distance_along`, as a user's drives would be) or by
the simulator's truth; then the correlation of two drives' grids, each smoothed over 1, 5,
10 and 20 m. The real figures of that issue are printed beside, for comparison; they are not
recomputed here (the recordings are not in this repository).
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy import signal
from scipy.ndimage import uniform_filter1d

#: the held-out real pair's correlations at 1, 5, 10 and 20 m (the road-profile issue)
REAL_PAIR = {1: 0.34, 5: 0.45, 10: 0.61, 20: 0.74}
SCALES_M = (1, 5, 10, 20)


def envelope_along(recording, s_of_t, length_m: float, *, min_speed_mps: float = 2.0) -> np.ndarray:
    """A drive's log envelope on the route's 1 m grid (NaN where it did not pass moving)."""
    import strapdown as sd

    fs = recording.accel_rate_hz
    imu = recording.aligned(fs)
    g = sd.estimate_gravity(imu.accel_b, imu.gyro_b, rate_hz=fs)
    z = imu.accel_b @ (g / np.linalg.norm(g))
    hi = min(20.0, 0.45 * fs)
    sos = signal.butter(4, [2.0, hi], btype="band", fs=fs, output="sos")
    zb = signal.sosfiltfilt(sos, z)
    env = np.log(np.sqrt(uniform_filter1d(zb * zb, max(1, int(round(0.25 * fs))))) + 1e-3)
    t = imu.time_s
    s = s_of_t(t)
    v = np.gradient(s, t)
    ok = np.isfinite(s) & (v >= min_speed_mps)
    n = int(np.ceil(length_m))
    k = np.clip(s[ok].astype(int), 0, n - 1)
    tot = np.bincount(k, weights=env[ok], minlength=n)
    cnt = np.bincount(k, minlength=n)
    with np.errstate(invalid="ignore"):
        grid = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    have = np.isfinite(grid)
    if have.sum() > 10:
        idx = np.arange(n)
        lo, hi_ = idx[have][0], idx[have][-1]
        inside = (idx >= lo) & (idx <= hi_)
        grid[inside] = np.interp(idx[inside], idx[have], grid[have])
    return grid


def _corr(a, b, w: int) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 100:
        return float("nan")
    # smooth within the common stretch only
    a, b = a[ok], b[ok]
    if w > 1:
        a, b = uniform_filter1d(a, w), uniform_filter1d(b, w)
    return float(np.corrcoef(a, b)[0, 1])


def pick_drives(drives, n_drives: int, per_vehicle: int = 2) -> list:
    """At most ``n_drives`` drives, ``per_vehicle`` from each vehicle in turn (campaign order),
    so that both kinds of pair have several members: the first drives of a campaign are mostly
    one vehicle's (the first six of ``car`` gave ten same-vehicle pairs and five with one other
    car). A campaign of fewer vehicles gives fewer drives (``car-quick``'s four: eight)."""
    by = {}
    for d in drives:
        by.setdefault(d.vehicle, []).append(d)
    out = []
    for ds in by.values():
        out += ds[:per_vehicle]
        if len(out) >= n_drives:
            break
    return out[:n_drives]


def run(scenario: str = "car-quick", *, cache=".cache/sim", seed: int = 0, n_drives: int = 10) -> dict:
    """Pairwise correlations of ``n_drives`` drives (:func:`pick_drives`), by GNSS and by truth."""
    from ..sim.campaign import make_campaign

    camp = make_campaign(scenario, cache, seed=seed, progress=False)
    route = camp.route
    drives = pick_drives(camp.drives, n_drives)
    grids = {"gnss": [], "truth": []}
    for d in drives:
        rec, tr = camp.recording(d), camp.truth(d)
        grids["gnss"].append(envelope_along(rec, lambda t, rec=rec: route.distance_along(rec, t), route.length_m))
        grids["truth"].append(envelope_along(rec, lambda t, tr=tr: np.interp(t, tr.time_s, tr.s_m), route.length_m))
    out = {"scenario": scenario, "drives": [d.drive_id for d in drives], "real_pair": REAL_PAIR}
    for how, gl in grids.items():
        rows = {"same_vehicle": {m: [] for m in SCALES_M}, "other_vehicle": {m: [] for m in SCALES_M}}
        for (i, a), (j, b) in itertools.combinations(enumerate(gl), 2):
            key = "same_vehicle" if drives[i].vehicle == drives[j].vehicle else "other_vehicle"
            for m in SCALES_M:
                rows[key][m].append(_corr(a, b, m))
        out[how] = {k: {m: (float(np.nanmedian(v)) if np.isfinite(v).any() else None) for m, v in r.items()}
                    for k, r in rows.items()}
        out["n_pairs"] = {k: int(np.isfinite(r[SCALES_M[0]]).sum()) for k, r in rows.items()}
    return out


def _by_m(d: dict) -> dict:
    """Keys back to ints (JSON writes them as strings)."""
    return {int(k): v for k, v in d.items()}


def format_table(res: dict) -> str:
    head = "| registered by | pairs | " + " | ".join(f"{m} m" for m in SCALES_M) + " |"
    lines = [head, "|" + "---|" * (2 + len(SCALES_M))]
    for how in ("gnss", "truth"):
        for k in ("same_vehicle", "other_vehicle"):
            vals = _by_m(res[how][k])
            cells = " | ".join("-" if vals[m] is None else f"{vals[m]:.2f}" for m in SCALES_M)
            n = res.get("n_pairs", {}).get(k)
            lines.append(f"| simulated, {how} | {k.replace('_', ' ')} (median{'' if n is None else f' of {n}'}) | {cells} |")
    lines.append("| real pair (held out; the road-profile issue), GNSS | one pair | "
                 + " | ".join(f"{REAL_PAIR[m]:.2f}" for m in SCALES_M) + " |")
    lines.append(f"correlation of two drives' log envelopes (2-20 Hz vertical, 0.25 s RMS) on the 1 m grid, "
                 f"smoothed over each length; simulated: {res['scenario']}, drives {', '.join(res['drives'])}")
    return "\n".join(lines)
