"""Tables and plots of an evaluation, readable by a person."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .evaluate import ESTIMATORS

__all__ = ["format_summary", "plot_drive", "plot_error_cdf", "plot_track"]


def format_summary(summary: dict, title: str = "") -> str:
    lines = [title] if title else []
    lines.append(f"{'estimator':44s} {'acc':>5s} {'2-acc':>6s} {'mean m':>8s} {'median':>8s} {'p95':>8s} {'max m':>9s}")
    for k, r in summary.items():
        acc = f"{r['acc']:.2f}" if "acc" in r else "  -"
        acc2 = f"{r['acc2']:.2f}" if "acc2" in r else "   -"
        lines.append(f"{r['label']:44s} {acc:>5s} {acc2:>6s} {r['mean_m']:8.1f} {r['median_m']:8.1f} "
                     f"{r['p95_m']:8.1f} {r['max_m']:9.1f}")
    return "\n".join(lines)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> Path:
    """Lay out, write (110 dpi) and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_drive(result, path, *, route_length_m: float | None = None) -> Path:
    """Along-track position over time (truth, segmentor, L, ours) and the errors."""
    plt = _plt()
    tk = result.track
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    t = result.time_s - result.time_s[0]
    ax[0].plot(t, result.s_true, "k-", lw=2, label="truth")
    ax[0].plot(t, tk.s_of("raw"), ".", ms=3, color="tab:orange", alpha=0.6, label="segmentor (raw)")
    ax[0].plot(t, tk.s_of("paper"), "-", color="tab:green", lw=1, label="paper's logic L")
    ax[0].plot(t, tk.s_m, "-", color="tab:blue", lw=1.5, label="joint filter (ours)")
    ax[0].fill_between(t, tk.s_mean_m - 2 * tk.s_sd_m, tk.s_mean_m + 2 * tk.s_sd_m, color="tab:blue", alpha=0.15,
                       label="ours ±2σ")
    ax[0].set_ylabel("distance along route [m]")
    if route_length_m:
        ax[0].set_ylim(-50, route_length_m + 50)
    ax[0].legend(loc="upper left", fontsize=8)
    ax[0].set_title(f"drive {result.drive_id}")
    for k, c in (("paper", "tab:green"), ("fused", "tab:blue"), ("along_dr", "tab:purple")):
        if k in result.errors:
            ax[1].plot(t, result.errors[k], color=c, lw=1, label=ESTIMATORS[k])
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel("position error [m]")
    ax[1].set_yscale("symlog", linthresh=10)
    ax[1].legend(loc="upper left", fontsize=8)
    ax[1].grid(alpha=0.3)
    return _save(fig, path)


def plot_vibration_map(vmap, path, *, title: str = "") -> Path:
    """The route's vibration map: its standardised envelope along the route (a 50 m running
    mean over it) and how many training drives cover each cell."""
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(11, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    s = (np.arange(vmap.n_cells) + 0.5) * vmap.cell_m
    ax[0].plot(s, vmap.values, lw=0.5, color="0.5", label=f"map, {vmap.cell_m:g} m cells")
    w = max(1, int(round(50.0 / vmap.cell_m)))
    v = np.where(np.isfinite(vmap.values), vmap.values, 0.0)
    ax[0].plot(s, np.convolve(v, np.ones(w) / w, mode="same"), lw=1.5, color="C0", label="50 m running mean")
    ax[0].set_ylabel("log envelope [sd]")
    ax[0].legend(fontsize=8, loc="upper right")
    ax[0].set_title(title or "vibration map of the route")
    ax[1].plot(s, vmap.n_drives, color="C1")
    ax[1].set_ylabel("drives")
    ax[1].set_xlabel("distance along route [m]")
    for a in ax:
        a.grid(alpha=0.3)
    return _save(fig, path)


def plot_error_cdf(results, path) -> Path:
    """Cumulative distribution of the 2-D error of every estimator."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    for k, label in ESTIMATORS.items():
        errs = [r.errors[k] for r in results if k in r.errors]
        if not errs:
            continue
        e = np.sort(np.concatenate(errs))
        ax.plot(e, np.arange(1, e.size + 1) / e.size, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("2-D position error [m]")
    ax.set_ylabel("share of windows")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_track(track, route, path, *, s_reference=None, title: str = "") -> Path:
    """A located drive without truth: distance along the route over time with its ±2σ band
    (and a reference such as the recording's own GNSS when there is one), and the estimated
    positions on the map of the route."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.6, 1]})
    t = track.time_s - track.time_s[0]
    ax[0].fill_between(t, track.s_mean_m - 2 * track.s_sd_m, track.s_mean_m + 2 * track.s_sd_m, color="tab:blue",
                       alpha=0.15, label="±2σ")
    ax[0].plot(t, track.s_of("paper"), "-", color="tab:green", lw=1, label="paper's logic L")
    ax[0].plot(t, track.s_m, "-", color="tab:blue", lw=1.5, label="joint filter (ours)")
    if s_reference is not None:
        ax[0].plot(t, s_reference, "k--", lw=1, label="reference (GNSS of the recording)")
    ax[0].set_xlabel("time since the first window [s]")
    ax[0].set_ylabel("distance along the route [m]")
    ax[0].set_ylim(-0.02 * route.length_m, 1.02 * route.length_m)
    ax[0].grid(alpha=0.3)
    ax[0].legend(loc="upper left", fontsize=8)
    e_r, n_r = route.enu()
    e, n = route.enu_at(track.s_m)
    ax[1].plot(e_r, n_r, "-", color="0.6", lw=3, label="route")
    sc = ax[1].scatter(e, n, c=t, s=8, cmap="viridis", label="estimate", zorder=3)
    ax[1].plot(e_r[0], n_r[0], "k^", ms=8, label="route start")
    fig.colorbar(sc, ax=ax[1], label="time [s]")
    ax[1].set_aspect("equal", adjustable="datalim")
    ax[1].set_xlabel("east [m]")
    ax[1].set_ylabel("north [m]")
    ax[1].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
