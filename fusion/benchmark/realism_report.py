"""Realism report: simulated drives beside the real phyphox car recordings, and the
difficulty figures of the simulator."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.phyphox import read_phyphox
from ..sim.realism import realism_figures

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "phyphox-car-gyor"
COLS = ("vertical RMS", "RMS 0.5-3 Hz", "RMS 3-10 Hz", "RMS 10-30 Hz", "PSD peak Hz", "roll rate RMS",
        "pitch rate RMS", "yaw rate RMS", "median speed", "slow fwd force")


def _row(f):
    return (f.vertical_rms, *f.band_rms, f.psd_peak_hz, *f.rate_rms_vehicle, f.median_speed_mps,
            f.slow_forward_mps2)


def run(campaign, *, real_dir: Path = REAL, out_dir: Path | None = None, max_sim: int = 10) -> dict:
    real = {}
    if real_dir.is_dir():
        for d in sorted(p for p in real_dir.iterdir() if p.is_dir()):
            real[d.name] = realism_figures(read_phyphox(d))
    sim = {}
    by_vehicle = {}
    for d in campaign.drives:
        by_vehicle.setdefault(d.vehicle, d)
    for v, d in list(by_vehicle.items())[:max_sim]:
        # measured as written, implausible or not: this report is where the simulator is judged
        sim[d.drive_id] = realism_figures(read_phyphox(campaign.root / d.export, check_plausible=False))
    res = {"real": {k: _row(v) for k, v in real.items()}, "sim": {k: _row(v) for k, v in sim.items()}}
    if real:
        lo = np.nanmin(list(res["real"].values()), axis=0)
        hi = np.nanmax(list(res["real"].values()), axis=0)
        inside = np.array([(np.asarray(r) >= lo) & (np.asarray(r) <= hi) for r in res["sim"].values()])
        res["real_range"] = (lo.tolist(), hi.tolist())
        res["sim_inside_share"] = inside.mean(axis=0).tolist()
    if out_dir is not None:
        _plot(real, sim, Path(out_dir) / "realism_psd.png")
    return res


def _plot(real, sim, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5))
    for k, f in real.items():
        ax.semilogy(f.psd_freq_hz, f.psd, color="k", lw=1.2, alpha=0.8, label=f"real {k}")
    for i, (k, f) in enumerate(sim.items()):
        ax.semilogy(f.psd_freq_hz, f.psd, color="tab:orange", lw=0.8, alpha=0.6, label="simulated" if i == 0 else None)
    ax.set_xlim(0, 50)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("vertical acceleration PSD [(m/s²)²/Hz]")
    ax.set_title("Vertical vibration: real phyphox car recordings (black) and simulated drives (orange)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def difficulty(campaign, n_segments: int = 40, seed: int = 0) -> dict:
    """Random forest on per-window mean and std of the six channels, trained on some cars and
    tested on the others; raw accuracy."""
    import strapdown as sd
    from sklearn.ensemble import RandomForestClassifier

    X, y, veh = [], [], []
    for d in campaign.drives:
        rec, tr = campaign.recording(d), campaign.truth(d)
        p = sd.preprocess(rec)
        s = np.interp(0.5 * (p.t_start_s + p.t_end_s), tr.time_s, tr.s_m)
        X.append(np.concatenate([p.windows.mean(1), p.windows.std(1)], axis=1))
        y.append(campaign.route.segment_of(s, n_segments))
        veh += [d.vehicle] * s.size
    X, y, veh = np.concatenate(X), np.concatenate(y), np.asarray(veh)
    cars = sorted(set(veh))
    test_cars = cars[-max(1, len(cars) * 3 // 10):]
    te = np.isin(veh, test_cars)
    rf = RandomForestClassifier(100, n_jobs=-1, random_state=seed).fit(X[~te], y[~te])
    return {"acc_unseen_cars": float(np.mean(rf.predict(X[te]) == y[te])), "test_cars": test_cars,
            "n_train": int((~te).sum()), "n_test": int(te.sum())}


def format_table(res: dict) -> str:
    head = f"{'recording':22s}" + "".join(f"{c:>15s}" for c in COLS)
    lines = [head]
    for group in ("real", "sim"):
        for k, r in res[group].items():
            lines.append(f"{(group + ' ' + k)[:22]:22s}" + "".join(f"{x:15.3f}" for x in r))
    if "real_range" in res:
        lo, hi = res["real_range"]
        lines.append(f"{'real range':22s}" + "".join(f"{f'{a:.2f}-{b:.2f}':>15s}" for a, b in zip(lo, hi)))
        lines.append(f"{'sim inside range':22s}" + "".join(f"{x:15.0%}" for x in res["sim_inside_share"]))
    return "\n".join(lines)
