"""``python -m fusion.benchmark one-drive``: a model trained on one drive, untuned.

The smallest thing a user can do: drive the route once with GNSS, train on that drive, and
locate later drives with nothing else (no second drive to tune on, no leave-one-out for the
road-profile map, a speed profile of one drive). This is how the held-out real pair is run
(one pass to train, the other to locate; ../shared/HELD_OUT.md). Here on a simulated scenario:
for each of a few training drives in turn, the route is built from that drive's GNSS, the
forest is trained on its windows (labels from GNSS), and every test drive is located with the
defaults. The reference is the simulator's truth projected on that route.
"""
from __future__ import annotations

import numpy as np

__all__ = ["run", "format_table", "ESTIMATORS"]

#: (key of the track, label) of the estimators reported
ESTIMATORS = (("paper", "paper's logic L"), ("hmm", "segment HMM"), ("fused", "hmm+kf: joint filter (ours)"),
              ("smoothed", "ours, smoothed"))


def run(scenario: str = "car-one", *, n_segments: int = 20, drives=(0, 1, 5), cache=".cache/sim",
        seed: int = 0, progress: bool = True) -> dict:
    """For each index in ``drives`` (of the scenario's training split), train on that drive
    alone and locate the test drives: the mean error of each estimator, and the joint
    filter's ±2σ coverage."""
    from segmentors import ForestSegmentor

    from ..evaluate import evaluate_drives, summarise
    from ..pipeline import truth_on_route
    from ..positioner import RoutePositioner
    from ..route import Route
    from ..sim import make_campaign

    camp = make_campaign(scenario, cache, seed=seed, n_jobs=-1, progress=progress)
    train, tests = camp.split("train"), camp.split("test")
    if not tests:
        raise ValueError(f"scenario {scenario!r} has no test drives")
    bad = [i for i in drives if not 0 <= int(i) < len(train)]
    if bad:
        raise ValueError(f"training drive indices {bad} are outside 0..{len(train) - 1} of {scenario!r}")
    if len(set(map(int, drives))) != len(drives):
        raise ValueError(f"training drive indices {list(drives)} repeat one")
    rows = []
    for i in drives:
        d = train[int(i)]
        rec = camp.recording(d)
        route = Route.from_gnss([rec], name=f"{scenario} (from {d.drive_id}'s GNSS)")
        pos = RoutePositioner(route, ForestSegmentor(n_jobs=-1, random_state=seed), n_segments=n_segments)
        pos.fit([rec])
        # the pipeline's evaluation (every window against the truth on this drive's route)
        summary = summarise(evaluate_drives(pos, [(t.drive_id, camp.recording(t), truth_on_route(camp.truth(t), route))
                                                  for t in tests], baselines=False, online=False))
        row = {"train_drive": d.drive_id, "route_length_m": float(route.length_m),
               "mean_m": {k: summary[k]["mean_m"] for k, _ in ESTIMATORS},
               "max_m": {k: summary[k]["max_m"] for k, _ in ESTIMATORS},
               "within_2sd": summary["fused"]["within_2sd"],
               "r_off": (None if pos.vibration_map_ is None else [float(x) for x in pos.vibration_map_.r_off])}
        rows.append(row)
        if progress:
            print(f"  trained on {d.drive_id}: ours {row['mean_m']['fused']:.1f} m, "
                  f"HMM {row['mean_m']['hmm']:.1f} m", flush=True)
    return {"scenario": scenario, "n_segments": int(n_segments), "n_test": len(tests),
            "test_drives": [t.drive_id for t in tests], "rows": rows}


def format_table(res: dict) -> str:
    lines = [f"one training drive, untuned, on {res['scenario']} ({res['n_segments']} segments, "
             f"{res['n_test']} test drives; mean error, m, against the truth on the drive's own route)", "",
             "| trained on | route m | " + " | ".join(lab for _, lab in ESTIMATORS) + " | ours max m | ours ±2σ |",
             "|---|---|" + "---|" * len(ESTIMATORS) + "---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['train_drive']} | {r['route_length_m']:.0f} | "
                     + " | ".join(f"{r['mean_m'][k]:.1f}" for k, _ in ESTIMATORS)
                     + f" | {r['max_m']['fused']:.0f} | {100 * r['within_2sd']:.1f} % |")
    if len(res["rows"]) > 1:
        lines.append("| mean | - | " + " | ".join(f"{np.mean([r['mean_m'][k] for r in res['rows']]):.1f}"
                                                 for k, _ in ESTIMATORS) + " | - | - |")
    return "\n".join(lines)
