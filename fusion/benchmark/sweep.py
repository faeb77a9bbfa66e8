"""``python -m fusion.benchmark sweep``: the number of segments N and the window length.

For each N (and each window length at the scenario's N), a forest is trained on the
training drives and the test drives are located with the paper's logic L, the segment HMM
and the joint filter (untuned defaults, the same for every N, so that only N changes). Beside
them, the limit of a perfect segmentor reporting segment midpoints at constant speed,
L_route / (4 N) (Or et al., section III-C). One plot shows them all against N.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

__all__ = ["run", "format_table", "plot"]


def run(scenario: str = "car-quick", *, n_values=(10, 20, 40, 80, 160), windows_s=(1.0, 2.0, 4.0),
        cache=".cache/sim", seed: int = 0, truth_labels: bool = False, progress: bool = True) -> dict:
    from segmentors import ForestSegmentor

    from ..evaluate import evaluate_drives, summarise
    from ..pipeline import N_SEGMENTS, truth_on_route
    from ..positioner import PositionerConfig, RoutePositioner
    from ..route import Route
    from ..sim import make_campaign
    from ..speed_profile import learn_speed_profile

    camp = make_campaign(scenario, cache, seed=seed, n_jobs=-1, progress=progress)
    train, test = camp.split("train"), camp.split("test")
    recs = [camp.recording(d) for d in train]
    truths = [camp.truth(d) for d in train] if truth_labels else None
    route = camp.route if truth_labels else Route.from_gnss(recs, name=f"{scenario} (from GNSS)")
    tests = [(d.drive_id, camp.recording(d), truth_on_route(camp.truth(d), route)) for d in test]
    n_default = N_SEGMENTS.get(scenario, 40)
    cases = [(n, 2.0) for n in n_values] + [(n_default, w) for w in windows_s if w != 2.0]
    rows = []
    datasets = {}
    for n, w in cases:
        n = int(min(n, route.length_m))
        base = PositionerConfig(n_segments=n)
        cfg = replace(base, preprocess=replace(base.preprocess, window_s=float(w), stride_s=float(w)))
        pos = RoutePositioner(route, ForestSegmentor(n_jobs=-1, random_state=seed), config=cfg)
        if w not in datasets:
            datasets[w] = pos._dataset(recs, truths, progress=False)
        X, _, s, t, lengths = datasets[w]
        pos.speed_profile_ = learn_speed_profile(s, t, lengths, route.length_m)
        moving = pos._moving(s, t, lengths)           # as fit trains: on the windows that move
        pos.fit_windows(X[moving], route.segment_of(s, n)[moving])
        summ = summarise(evaluate_drives(pos, tests, baselines=False, online=False, progress=False))
        row = {"n_segments": n, "window_s": w, "segment_m": route.length_m / n,
               "perfect_limit_m": route.length_m / (4 * n)}
        for k in ("paper", "hmm", "fused", "smoothed"):
            if k in summ:
                row[k + "_mean_m"] = summ[k]["mean_m"]
        rows.append(row)
        if progress:
            print(f"  N = {n:4d}, window {w:g} s: L {row['paper_mean_m']:.0f} m, HMM {row['hmm_mean_m']:.0f} m, "
                  f"ours {row['fused_mean_m']:.0f} m (perfect limit {row['perfect_limit_m']:.0f} m)", flush=True)
    return {"scenario": scenario, "route_length_m": route.length_m, "labels": "truth" if truth_labels else "gnss",
            "n_test": len(tests), "rows": rows}


def format_table(res: dict) -> str:
    lines = [f"sweep on {res['scenario']} ({res['n_test']} test drives, route {res['route_length_m']:.0f} m, "
             f"labels from {res['labels']}; untuned filters)", "",
             "| N | window s | segment m | perfect L/(4N) m | paper's L m | segment HMM m | ours m | smoothed m |",
             "|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['n_segments']} | {r['window_s']:g} | {r['segment_m']:.0f} | {r['perfect_limit_m']:.1f} | "
                     f"{r['paper_mean_m']:.1f} | {r['hmm_mean_m']:.1f} | {r['fused_mean_m']:.1f} | "
                     f"{r.get('smoothed_mean_m', float('nan')):.1f} |")
    return "\n".join(lines)


def plot(res: dict, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in res["rows"] if r["window_s"] == 2.0]
    n = np.array([r["n_segments"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(n, [r["perfect_limit_m"] for r in rows], "k--", label="perfect segmentor, L/(4N)")
    for k, lab, c in (("paper", "paper's logic L", "tab:green"), ("hmm", "segment HMM", "tab:orange"),
                      ("fused", "joint filter (ours)", "tab:blue"), ("smoothed", "ours, smoothed", "tab:purple")):
        ax.plot(n, [r.get(k + "_mean_m", np.nan) for r in rows], "o-", color=c, label=lab)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(n)
    ax.set_xticklabels([str(v) for v in n])
    ax.set_xlabel("number of segments N")
    ax.set_ylabel("mean position error [m]")
    ax.set_title(f"{res['scenario']}: error against N (2 s windows)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
