"""``python -m fusion.benchmark recovery``: off the route, gaps and wrong windows, and coming back.

Three disturbances, each on a trained and tuned model of the scenario (labels from GNSS, as
in the pipeline, or a saved model with ``--model``):

- **detours**: drives that leave the route round a block of streets of their own surface
  and rejoin it further on (:mod:`fusion.sim.detour`), on straight stretches spread over
  the route (with at least :data:`RECOVERY_ROOM_M` of it left after), by each vehicle in turn. Per window the model's chance of being on the route
  (filtered and smoothed) against the truth: its mean on and off the route, the area under
  the ROC curve (1: it always ranks an off-route window below an on-route one; 0.5: no
  better than chance), and the share of windows on the wrong side of 0.5. Then the error:
  on the route before leaving, and the windows after rejoining until it stays within
  30 m (or twice the drive's error before leaving, if larger) for five windows;
- **a 60 s gap**: the windows of a minute in the middle of each test drive are dropped
  (time jumps), and
- **20 wrong windows**: twenty windows in a row where the segmentor is sure (0.97) of the
  segment farthest from its own choice;

for the last two, the windows after the disturbance until the error stays within 15 m of
the undisturbed run's for five windows.
"""
from __future__ import annotations

import numpy as np

__all__ = ["run", "format_table", "recovery_windows", "roc_auc"]

#: the stay that counts as recovered, windows
STAY = 5
#: the route a detour leaves after it, m
RECOVERY_ROOM_M = 500.0


def roc_auc(score_pos, score_neg) -> float:
    """P(a positive scores above a negative), ties counting half (Mann-Whitney)."""
    a, b = np.asarray(score_pos, float), np.asarray(score_neg, float)
    if not a.size or not b.size:
        return float("nan")
    allv = np.concatenate([a, b])
    from scipy.stats import rankdata

    r = rankdata(allv)
    return float((r[:a.size].sum() - a.size * (a.size + 1) / 2) / (a.size * b.size))


def recovery_windows(err, start: int, limit) -> int | None:
    """Windows from ``start`` until ``err`` stays within ``limit`` (a number or an array
    like ``err``) for :data:`STAY` windows; None if it never does."""
    err = np.asarray(err, float)
    lim = np.broadcast_to(np.asarray(limit, float), err.shape)
    ok = err <= lim
    for k in range(start, err.size - STAY + 1):
        if ok[k:k + STAY].all():
            return k - start
    return None


def run(scenario: str = "car-quick", *, model=None, cache=".cache/sim", seed: int = 0, n_detours: int = 6,
        across_m: float = 150.0, side_m: float = 100.0, progress: bool = True) -> dict:
    from ..metrics import distance_errors
    from ..pipeline import train_from_gnss, truth_on_route
    from ..positioner import RoutePositioner
    from ..sim import SCENARIOS, make_campaign
    from ..sim.campaign import campaign_world
    from ..sim.detour import CORNER_R_M, simulate_detour, straight_stretches

    if model is not None:
        camp = make_campaign(scenario, cache, seed=seed, n_jobs=-1, progress=progress)
        pos = RoutePositioner.load(model)
    else:
        camp, pos = train_from_gnss(scenario, cache, seed, progress=progress)
    route = pos.route
    world = campaign_world(scenario, seed=seed)
    need = across_m + 4 * CORNER_R_M
    starts = straight_stretches(world.route, need)
    # room to come back: at least RECOVERY_ROOM_M of route after rejoining
    starts = starts[starts + need <= world.route.length_m - RECOVERY_ROOM_M]
    if starts.size == 0:
        raise ValueError(f"{scenario}: the route has no straight stretch of {need:.0f} m for a detour")
    picks = starts[np.linspace(0, starts.size - 1, n_detours).round().astype(int)]
    detours = []
    p_on, p_off, ps_on, ps_off = [], [], [], []
    for i, leave in enumerate(picks):
        veh = i % len(world.vehicles)
        sc = SCENARIOS[scenario]
        dd = simulate_detour(world, veh, np.random.default_rng([seed, 7, i]), leave_m=float(leave),
                             across_m=across_m, side_m=side_m, phone=sc.phone_of_vehicle[veh])
        tk = pos.locate(dd.recording, smooth=True)
        on = np.interp(tk.time_s, dd.truth.time_s, dd.on_route.astype(float)) > 0.5
        # the truth along the model's route (from GNSS): each stretch on the route projected
        # on its own (a continuous projection does not survive the block)
        s_true = np.full(dd.truth.time_s.size, np.nan)
        edges = np.flatnonzero(np.diff(np.r_[0, dd.on_route.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            s_true[a:b] = route.project(dd.truth.lat_deg[a:b], dd.truth.lon_deg[a:b], continuous=True, dt_s=0.1).s_m
        ok = np.isfinite(s_true)
        s_t = np.interp(tk.time_s, dd.truth.time_s[ok], s_true[ok])
        err = distance_errors(route, tk.s_m, s_t)
        off_idx = np.flatnonzero(~on)
        i0, i1 = int(off_idx[0]), int(off_idx[-1]) + 1
        before = float(err[:i0].mean())
        back = recovery_windows(err, i1, max(30.0, 2.0 * before))
        p_on.append(tk.on_route_prob[on]); p_off.append(tk.on_route_prob[~on])
        ps_on.append(tk.on_route_prob_smooth[on]); ps_off.append(tk.on_route_prob_smooth[~on])
        detours.append({"vehicle": world.vehicles[veh].name, "leave_m": float(dd.leave_m), "rejoin_m": float(dd.rejoin_m),
                        "detour_m": float(dd.detour_m), "off_windows": int((~on).sum()),
                        "p_on_on": float(tk.on_route_prob[on].mean()), "p_on_off": float(tk.on_route_prob[~on].mean()),
                        "error_before_m": before, "recovery_windows": back,
                        "error_after_recovery_m": (None if back is None else float(err[i1 + back:].mean()))})
        if progress:
            print(f"  detour {i}: {dd.detour_m:.0f} m off at {dd.leave_m:.0f} m, p_on {detours[-1]['p_on_on']:.2f} on / "
                  f"{detours[-1]['p_on_off']:.2f} off, back within {back} windows", flush=True)
    a_on, a_off = np.concatenate(p_on), np.concatenate(p_off)
    s_on, s_off = np.concatenate(ps_on), np.concatenate(ps_off)
    onroute = {"filtered": {"mean_on": float(a_on.mean()), "mean_off": float(a_off.mean()), "auc": roc_auc(a_on, a_off),
                            "off_called_on": float(np.mean(a_off >= 0.5)), "on_called_off": float(np.mean(a_on < 0.5))},
               "smoothed": {"mean_on": float(s_on.mean()), "mean_off": float(s_off.mean()), "auc": roc_auc(s_on, s_off),
                            "off_called_on": float(np.mean(s_off >= 0.5)), "on_called_off": float(np.mean(s_on < 0.5))}}
    # a 60 s gap and 20 confidently wrong windows on the test drives
    stride = pos.config.preprocess.stride_s
    n_gap = int(round(60.0 / stride))
    gaps, wrongs = [], []
    for d in camp.split("test"):
        rec = camp.recording(d)
        truth = truth_on_route(camp.truth(d), route)
        t, proba, v, vsd, env = pos._inputs(rec)
        s_true = np.interp(t, truth.time_s, truth.s_m)
        base = distance_errors(route, pos._run(t, proba, v, vsd, env).s_m, s_true)
        k = t.size // 3
        if t.size < k + n_gap + 30:
            continue
        keep = np.ones(t.size, bool)
        keep[k:k + n_gap] = False
        e_gap = distance_errors(route, pos._run(t[keep], proba[keep], v[keep], vsd[keep], env[keep]).s_m, s_true[keep])
        gaps.append(recovery_windows(e_gap, k, base[keep] + 15.0))
        bad = proba.copy()
        n = proba.shape[1]
        own = np.argmax(proba[k:k + 20], axis=1)
        wrong = np.where(own >= n / 2, 0, n - 1)             # the segment farthest from its own choice
        far = np.where(np.arange(n)[None, :] == wrong[:, None], 0.97, 0.03 / (n - 1))
        bad[k:k + 20] = far
        e_bad = distance_errors(route, pos._run(t, bad, v, vsd, env).s_m, s_true)
        wrongs.append({"recovery_windows": recovery_windows(e_bad, k + 20, base + 15.0),
                       "max_error_m": float(e_bad[k:k + 20].max())})
        if progress:
            print(f"  {d.drive_id}: after a 60 s gap back within {gaps[-1]} windows; after 20 wrong windows "
                  f"within {wrongs[-1]['recovery_windows']}", flush=True)
    return {"scenario": scenario, "model": None if model is None else str(model), "n_detours": len(detours),
            "across_m": across_m, "side_m": side_m, "detours": detours, "on_route_prob": onroute,
            "gap_s": n_gap * stride, "gap_recovery_windows": gaps, "wrong_windows": wrongs,
            "stride_s": stride, "tuning": getattr(pos, "tuning_", None)}


def format_table(res: dict) -> str:
    o = res["on_route_prob"]
    lines = [f"{res['scenario']}: {res['n_detours']} detours round a block ({res['side_m']:.0f} m deep, "
             f"{res['across_m']:.0f} m along; {res['stride_s']:g} s windows)", "",
             "| on-route chance | mean on the route | mean off it | ROC area | off windows called on | on windows called off |",
             "|---|---|---|---|---|---|"]
    for k in ("filtered", "smoothed"):
        r = o[k]
        lines.append(f"| {k} | {r['mean_on']:.2f} | {r['mean_off']:.2f} | {r['auc']:.2f} | {100 * r['off_called_on']:.0f} % "
                     f"| {100 * r['on_called_off']:.0f} % |")
    lines += ["", "| detour | vehicle | off the route m | error before m | windows to recover | error after m |",
              "|---|---|---|---|---|---|"]
    for d in res["detours"]:
        rw = "never" if d["recovery_windows"] is None else str(d["recovery_windows"])
        ea = "-" if d["error_after_recovery_m"] is None else f"{d['error_after_recovery_m']:.1f}"
        lines.append(f"| {d['leave_m']:.0f}-{d['rejoin_m']:.0f} m | {d['vehicle']} | {d['detour_m']:.0f} | "
                     f"{d['error_before_m']:.1f} | {rw} | {ea} |")
    g = ["never" if x is None else str(x) for x in res["gap_recovery_windows"]]
    w = ["never" if x["recovery_windows"] is None else str(x["recovery_windows"]) for x in res["wrong_windows"]]
    lines += ["", f"After a {res['gap_s']:.0f} s gap, windows until within 15 m of the undisturbed run (per test drive): "
              + ", ".join(g) + ".",
              "After 20 confidently wrong windows: " + ", ".join(w) + " (largest error during them: "
              + ", ".join(f"{x['max_error_m']:.0f}" for x in res["wrong_windows"]) + " m)."]
    return "\n".join(lines)
