"""How far P's causal gravity estimate strays from the gravity of a drive's stops.

On simulated drives, whose truth says when the vehicle stands: the angle between P's gravity
estimate (:attr:`strapdown.Preprocessed.gravity_b`, by which it levels) at each output sample
and the mean specific force of the samples where the vehicle stands (truth speed below
``STILL_MPS``). A phone fixed in a car on the simulator's roads (no slopes) keeps one gravity
in its own frame, so the angle is P's levelling error: a degree leaks 0.17 m/s² of gravity into
the horizontal channels. Per drive, its mean and largest; and the remounts P reports, of which
the simulated drives have none unless their manifest says so (``meta['remount_s']``). At the
drives' own rate and resampled to 10 Hz (:func:`fusion.io.recording.degrade`), as a lesser
logger gives them.

Drives on which the vehicle never stands are left out (no reference). A scooter's phone turns
with the handlebar, so its gravity in the phone's frame moves with the steering: there the angle
is not P's error alone.
"""
from __future__ import annotations

import numpy as np

__all__ = ["STILL_MPS", "drive_drift", "run", "format_table"]

#: truth speed below which the vehicle stands, m/s
STILL_MPS = 0.05


def drive_drift(rec, truth, rate_hz: float | None = None) -> dict | None:
    """Drift of P's gravity on one drive (degraded to ``rate_hz`` if given), or None when the
    vehicle never stands."""
    import strapdown as sd

    from ..io.recording import degrade

    r = degrade(rec, rate_hz, None)
    fs = r.accel_rate_hz
    imu = r.aligned(fs)
    pp = sd.StreamingPreprocessor(fs, float(imu.time_s[0])).push(imu.accel_b, imu.gyro_b)
    still = np.interp(imu.time_s, truth.time_s, truth.speed_mps) < STILL_MPS
    if still.sum() < max(10, int(fs)):
        return None
    ref = imu.accel_b[still].mean(axis=0)
    g = pp.gravity_b
    cos = g @ ref / (np.linalg.norm(g, axis=1) * np.linalg.norm(ref))
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return {"mean_deg": float(ang.mean()), "max_deg": float(ang.max()),
            "remounts_s": [float(x) for x in pp.remounts_s], "rate_hz": float(fs)}


def run(scenario: str = "car-quick", *, cache=".cache/sim", seed: int = 0, n_drives: int | None = None,
        rates=(None, 10.0), progress: bool = True) -> dict:
    """:func:`drive_drift` of the first ``n_drives`` drives of a campaign (all by default), at
    each of ``rates`` (None: the drive's own)."""
    from tqdm.auto import tqdm

    from ..sim.campaign import make_campaign

    camp = make_campaign(scenario, cache, seed=seed, progress=False)
    drives = camp.drives[:n_drives] if n_drives else camp.drives
    out = {"scenario": scenario, "seed": seed, "rates": {}}
    for rate in rates:
        rows = {}
        for d in tqdm(drives, desc=f"P's gravity at {'native' if rate is None else f'{rate:g} Hz'}",
                      disable=not progress):
            res = drive_drift(camp.recording(d), camp.truth(d), rate)
            if res is not None:
                res["simulated_remount_s"] = d.meta.get("remount_s")
                rows[d.drive_id] = res
        out["rates"]["native" if rate is None else f"{rate:g} Hz"] = rows
    return out


def format_table(res: dict) -> str:
    """One row per rate: drives, the mean and the worst of the per-drive mean drift, the
    largest drift, and remounts P found on drives the simulator moved no phone in."""
    lines = ["| rate | drives | mean drift, average over drives (deg) | worst drive's mean | largest | "
             "remounts found where none happened |", "|---|---|---|---|---|---|"]
    for name, rows in res["rates"].items():
        if not rows:
            continue
        means = np.array([r["mean_deg"] for r in rows.values()])
        mx = max(r["max_deg"] for r in rows.values())
        false = sum(len(r["remounts_s"]) for r in rows.values() if not r.get("simulated_remount_s"))
        with_false = sum(1 for r in rows.values() if r["remounts_s"] and not r.get("simulated_remount_s"))
        lines.append(f"| {name} | {len(rows)} | {means.mean():.2f} | {means.max():.2f} | {mx:.2f} | "
                     f"{false} on {with_false} drives |")
    worst = sorted(((r["mean_deg"], k, n) for n, rows in res["rates"].items() for k, r in rows.items()),
                   reverse=True)[:5]
    lines.append("")
    lines.append("worst drives (mean drift): " + ", ".join(f"{k} {m:.2f} deg ({n})" for m, k, n in worst))
    lines.append(f"the angle between P's gravity estimate and the mean specific force where the vehicle stands "
                 f"(truth speed < {STILL_MPS} m/s); {res['scenario']}, seed {res['seed']}")
    return "\n".join(lines)
