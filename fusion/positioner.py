"""RoutePositioner: where along a known route a vehicle is, from its phone's IMU.

It composes the pieces: :mod:`strapdown` (preprocessing P and the along-route dead
reckoning), a segmentor from :mod:`segmentors` (windows -> segment probabilities), the
forward HMM and the joint filter over position and speed of :mod:`fusion.estimators`.

Typical use::

    from fusion import RoutePositioner, Route, read_phyphox
    from segmentors import ForestSegmentor

    pos = RoutePositioner(route, ForestSegmentor(n_jobs=-1), n_segments=40)
    pos.fit(training_recordings)            # labels from their GNSS tracks
    track = pos.locate(read_phyphox("drive.zip"))
    pos.save("model/"); pos = RoutePositioner.load("model/", route=route)
"""
from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import strapdown as sd
from strapdown import PreprocessConfig

from .estimators.hmm import HMMConfig
from .estimators.joint import JointFilterConfig
from .frontend import StreamingFrontEnd
from .fuser import Fuser
from .gnss import time_to_nearest_fix
from .io.recording import Recording
from .model_file import FORMAT, MODEL_FILES, SEGMENTOR_FILES, check_class_prior, file_sha1, read_manifest
from .route import Route
from .speed_profile import SpeedProfile, learn_speed_profile
from .speed_scale import SPEED_SCALE_RANGE, dead_reckoning_scale, not_one_vehicle, wheelbase_estimates, wheelbase_of
from .vibration_map import VibrationMap, block_times, learn_vibration_map, window_envelopes
from .track import Track

__all__ = ["RoutePositioner", "PositionerConfig", "route_fingerprint", "RateWarning", "RATE_BAND_TOL"]


class RateWarning(UserWarning):
    """A recording keeps a narrower vibration band than the model's training drives did."""


#: how much narrower (as a share) a recording's vibration band may be than the training
#: drives' before :meth:`RoutePositioner.check_rate` warns: 50 Hz drives on a 100 Hz model
#: keep the whole 10 Hz band, 16 Hz ones keep 8 Hz (20 % less: no warning), 10 Hz ones 5 Hz
RATE_BAND_TOL = 0.2


#: the values of ``PositionerConfig.axle_echo``
AXLE_ECHO_MODES = ("auto", "on", "off")


@dataclass(frozen=True)
class PositionerConfig:
    n_segments: int = 40
    hmm: HMMConfig = field(default_factory=HMMConfig)
    joint: JointFilterConfig = field(default_factory=JointFilterConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    warmup_s: float = 60.0        # driving time the mounting is estimated from (both paths)
    start: str = "start"          # 'start': drives begin at the route's start; 'uniform': anywhere
    max_offroute_m: float = 300.0  # a recording whose GNSS runs farther from the route is refused
    max_label_offset_m: float = 40.0  # training windows whose GNSS lies farther off the route are dropped
    # the dead reckoning reads the axle echo, its wheelbase learned in fit: 'on', 'off', or
    # 'auto' (on where the training drives agree on one wheelbase: fusion.speed_scale.ONE_VEHICLE_SD_M);
    # True and False (models saved before 'auto') mean 'on' and 'off'
    axle_echo: str = "auto"
    # the segmentor learns from windows driven at this speed or more (by their labels): a
    # standing car's shake is its engine's, wherever it stands (see JointFilterConfig.still_speed_mps)
    min_train_speed_mps: float = 1.0

    def __post_init__(self):
        if isinstance(self.n_segments, bool) or not isinstance(self.n_segments, (int, np.integer)) \
                or self.n_segments < 2:
            raise ValueError(f"n_segments must be an integer >= 2 (got {self.n_segments!r})")
        if self.start not in ("start", "uniform"):
            raise ValueError(f"start must be 'start' or 'uniform' (got {self.start!r})")
        if isinstance(self.axle_echo, bool):
            object.__setattr__(self, "axle_echo", "on" if self.axle_echo else "off")
        if self.axle_echo not in AXLE_ECHO_MODES:
            raise ValueError(f"axle_echo must be one of {AXLE_ECHO_MODES} (got {self.axle_echo!r})")
        v = self.min_train_speed_mps
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 30:
            raise ValueError(f"min_train_speed_mps must lie in [0, 30] m/s (got {v!r})")


def _route_csv(route: Route) -> str:
    return "lat,lon\n" + "\n".join(f"{a:.8f},{b:.8f}" for a, b in zip(route.lat_deg, route.lon_deg))


def route_fingerprint(route: Route) -> str:
    """A hash of the route's vertices as ``route.csv`` stores them (8 decimals), so that a
    route read back from its file has the fingerprint it was saved with."""
    return hashlib.sha1(_route_csv(route).encode()).hexdigest()[:16]


def default_n_segments(length_m: float) -> int:
    """Segments for a route when none is asked: one per 100 m, at least 2 and at most 40
    (the paper's best for its 5.9 km car route)."""
    return max(2, min(40, int(length_m // 100)))


class RoutePositioner:
    """Train on drives of a route, then locate new drives along it.

    Parameters
    ----------
    route : Route
    segmentor : estimator
        Anything with ``fit(X, y)`` and ``predict_proba(X)`` (``segmentors.CNNSegmentor``,
        ``segmentors.ForestSegmentor``, or a scikit-learn pipeline on windows).
    n_segments : int, optional
        Overrides ``config.n_segments``.
    config : PositionerConfig
    """

    def __init__(self, route: Route, segmentor, n_segments: int | None = None,
                 config: PositionerConfig | None = None):
        if not isinstance(route, Route):
            raise TypeError(f"route must be a fusion.Route (got {type(route).__name__})")
        cfg = config or PositionerConfig()
        if n_segments is not None:
            from dataclasses import replace

            cfg = replace(cfg, n_segments=n_segments)
        if route.length_m / cfg.n_segments < 1.0:
            raise ValueError(f"n_segments = {cfg.n_segments} cuts the {route.length_m:.0f} m route {route.name!r} "
                             f"into segments shorter than 1 m; use at most {int(route.length_m)}")
        self.route = route
        self.segmentor = segmentor
        self.config = cfg
        self.segments = route.segments(cfg.n_segments)

    # ------------------------------------------------------------------ data
    def windows(self, recording: Recording) -> sd.Preprocessed:
        """The preprocessing P on a recording."""
        return sd.preprocess(recording, self.config.preprocess)

    def window_times(self, pre: sd.Preprocessed) -> np.ndarray:
        return 0.5 * (pre.t_start_s + pre.t_end_s)

    def labels(self, recording: Recording, pre: sd.Preprocessed, truth=None):
        """Along-track distance and segment at each window's centre: from ``truth`` (an
        object with ``time_s`` and ``s_m``, as the simulator writes) or from the GNSS."""
        t = self.window_times(pre)
        if truth is not None:
            s = np.interp(t, truth.time_s, truth.s_m)
        else:
            if recording.gnss is None:
                where = f" ({recording.source})" if recording.source else ""
                raise ValueError(f"a training recording needs GNSS or a truth file for labels{where}")
            s = self.route.distance_along(recording, t)
            seg = self.route.segment_of(s, self.config.n_segments)
            # a drive recorded from the garage, or on past the route's end, has windows
            # that are not on the route: they get no label (-1) rather than the end segment
            return s, np.where(self._on_route(recording, t), seg, -1)
        return s, self.route.segment_of(s, self.config.n_segments)

    def _on_route(self, recording: Recording, t) -> np.ndarray:
        """Windows (centre times ``t``) whose GNSS position lies on the route: within
        ``max_label_offset_m`` of it, not beyond its ends, and within 5 s of a fix."""
        g = recording.gnss
        ok = g.valid()
        tf = g.time_s[ok]
        proj = self.route.project(g.lat_deg[ok], g.lon_deg[ok], continuous=True)
        # distance from each fix to its matched route point: the cross-track offset, or
        # the distance past an end
        e_r, n_r = self.route.enu_at(proj.s_m)
        e_f, n_f = self.route.to_enu(g.lat_deg[ok], g.lon_deg[ok])
        off = np.interp(t, tf, np.hypot(e_f - e_r, n_f - n_r))
        return (off <= self.config.max_label_offset_m) & (time_to_nearest_fix(tf, t) <= 5.0)

    def dataset(self, recordings, truths=None, *, progress: bool = False):
        """Windows and labels of several drives: (X, y, s, lengths)."""
        X, y, s, _, lengths = self._dataset(recordings, truths, progress=progress)
        return X, y, s, lengths

    def _dataset(self, recordings, truths=None, *, progress: bool = False):
        """(X, y, s, window centre times, lengths)."""
        from tqdm.auto import tqdm

        recordings = list(recordings)
        if not recordings:
            raise ValueError("no recordings given: training needs at least one drive of the route")
        truths = [None] * len(recordings) if truths is None else list(truths)
        if len(truths) != len(recordings):
            raise ValueError(f"got {len(recordings)} recordings but {len(truths)} truths")
        X, y, s, tt, lengths = [], [], [], [], []
        for rec, tr in tqdm(list(zip(recordings, truths)), desc="preprocessing", disable=not progress):
            rec = _as_recording(rec)
            pre = self.windows(rec)
            si, yi = self.labels(rec, pre, tr)
            keep = yi >= 0
            if not keep.any():
                raise ValueError(f"{rec.source or 'a training recording'}: none of its {yi.size} windows lies on "
                                 f"the route {self.route.name!r} (GNSS farther than "
                                 f"{self.config.max_label_offset_m:.0f} m from it)")
            X.append(pre.windows[keep]); y.append(yi[keep]); s.append(si[keep]); lengths.append(int(keep.sum()))
            tt.append(self.window_times(pre)[keep])
        return (np.concatenate(X), np.concatenate(y), np.concatenate(s), np.concatenate(tt),
                np.asarray(lengths))

    # ------------------------------------------------------------------ training
    def fit(self, recordings, truths=None, *, val_recordings=None, val_truths=None,
            progress: bool = False) -> "RoutePositioner":
        """Train the segmentor on drives of the route (labels from GNSS or truth), and learn
        the route's speed profile from the same labels (``speed_profile_``) and the scale of
        the dead-reckoned distance against them (``speed_scale_``, see
        :func:`dead_reckoning_scale`)."""
        recordings = [_as_recording(r) for r in recordings]
        X, y, s, t, lengths = self._dataset(recordings, truths, progress=progress)
        # the slowest training rate: a drive to locate whose vibration band is narrower is
        # warned about (:meth:`check_rate`)
        self.train_rate_hz_ = float(min(r.accel_rate_hz for r in recordings))
        self.speed_profile_ = learn_speed_profile(s, t, lengths, self.route.length_m)
        # the wheelbase first: the scale is that of the dead reckoning the filters will see
        # (with 'auto', only where the drives agree on one: several vehicles have several);
        # each drive's own value is kept for the report
        mode = self.config.axle_echo
        self.wheelbase_drives_m_, readings = \
            (np.zeros(0), np.zeros(0, int)) if mode == "off" else wheelbase_estimates(recordings, counts=True)
        self.wheelbase_refused_ = not_one_vehicle(self.wheelbase_drives_m_, readings) if mode == "auto" else None
        self.wheelbase_ = None if mode == "off" or self.wheelbase_refused_ else wheelbase_of(self.wheelbase_drives_m_)
        self.speed_scale_, self.speed_scale_spread_ = dead_reckoning_scale(
            recordings, s, t, lengths, warmup_s=self.config.warmup_s, preprocess=self.config.preprocess,
            wheelbase_prior=self.wheelbase_prior())
        env = window_envelopes(X, self.config.preprocess.rate_out_hz)
        tb = block_times(t - 0.5 * self.config.preprocess.window_s, env.shape[1], self.config.preprocess.rate_out_hz)
        self.vibration_map_ = learn_vibration_map(env, tb, s, t, lengths, self.route.length_m,
                                                  stretch_m=self.config.joint.vibration_stretch_m)

        kw = {}
        if val_recordings is not None and _accepts_validation(self.segmentor):
            Xv, yv, sv, tv, nv = self._dataset(val_recordings, val_truths, progress=progress)
            mv = self._moving(sv, tv, nv)
            kw = {"X_val": Xv[mv], "y_val": yv[mv]}
        moving = self._moving(s, t, lengths)
        return self.fit_windows(X[moving], y[moving], **kw)

    def _moving(self, s, t, lengths) -> np.ndarray:
        """The windows whose labels move at ``config.min_train_speed_mps`` or more (all of
        them where that would leave none)."""
        keep = np.ones(s.size, bool)
        v_min = self.config.min_train_speed_mps
        if v_min <= 0:
            return keep
        for a, b in zip(np.cumsum(lengths) - lengths, np.cumsum(lengths)):
            if b - a >= 2:
                keep[a:b] = np.abs(np.gradient(s[a:b], t[a:b])) >= v_min
        return keep if keep.any() else np.ones(s.size, bool)

    def wheelbase_prior(self) -> tuple | None:
        """(mean, sd) of the wheelbase the dead reckoning's axle echo uses, m; None when
        ``config.axle_echo`` is 'off' or ``fit`` found none (or, with 'auto', no one wheelbase)."""
        wb = getattr(self, "wheelbase_", None)
        return tuple(wb) if (self.config.axle_echo != "off" and wb is not None) else None

    def fit_windows(self, X, y, **kw) -> "RoutePositioner":
        """Train on windows already made (X, y from :meth:`dataset`)."""
        n = self.config.n_segments
        counts = np.bincount(np.asarray(y, int), minlength=n).astype(float)
        self.class_prior_ = (counts + 1.0) / (counts.sum() + n)
        self.segmentor.fit(X, y, **kw)
        return self

    # ------------------------------------------------------------------ inference
    def segment_proba(self, windows) -> np.ndarray:
        """Segmentor probabilities laid out over all N segments, shape (n_windows, N)."""
        p = self.segmentor.predict_proba(windows)
        out = np.zeros((p.shape[0], self.config.n_segments))
        out[:, np.asarray(self.segmentor.classes_, int)] = p
        return out

    def locate(self, recording: Recording, *, mounting: str = "warmup", smooth: bool = False,
               progress: bool = False) -> Track:
        """Locate a drive along the route.

        The recording is replayed through the streaming path of :class:`fusion.OnlineLocator`
        (:mod:`fusion.frontend`, then the joint filter window by window), so that batch and
        real time give the same numbers.

        Parameters
        ----------
        recording : Recording or path
        mounting : {'warmup', 'whole'}
            How the phone's mounting in the vehicle is found: from the first
            ``config.warmup_s`` of the drive, as in real time (the default), or from the whole
            drive (a batch-only choice that looks ahead).
        smooth : bool
            Also run forward-backward on the same model: ``track.s_smooth_m`` (its
            posterior median), ``track.s_smooth_mean_m`` and ``track.s_smooth_sd_m`` (the
            'smoothed' estimator; it looks ahead).
        """
        if not hasattr(self, "class_prior_"):
            raise RuntimeError("this RoutePositioner is not trained: call fit() or load() first")
        recording = _as_recording(recording)
        self._check_on_route(recording)
        return self._run(*self._inputs(recording, mounting=mounting), source=recording.source, smooth=smooth)

    def vibration_band_hz(self, rate_hz: float) -> float:
        """The top of the vibration band that P keeps from a recording at ``rate_hz``: its
        low-pass, or the recording's own Nyquist frequency where that is lower, Hz."""
        pc = self.config.preprocess
        return float(min(pc.cutoff_hz, 0.5 * pc.rate_out_hz, 0.5 * rate_hz))

    def check_rate(self, rate_hz: float, source=None, *, stacklevel: int = 2) -> None:
        """Warn (:class:`RateWarning`) when a recording at ``rate_hz`` keeps a narrower
        vibration band than the slowest training drive did (by more than
        :data:`RATE_BAND_TOL`): its segmentor and road-profile map learned vibration that this
        recording cannot hold, and it will be located worse than the model's own figures say
        (a car-quick drive at 10 Hz on a model of 100 Hz drives: mean error 12 -> 40 m). A
        model saved before the training rate was recorded says nothing."""
        tr = getattr(self, "train_rate_hz_", None)
        if tr is None or not np.isfinite(rate_hz):
            return
        have, learned = self.vibration_band_hz(rate_hz), self.vibration_band_hz(tr)
        if have < (1.0 - RATE_BAND_TOL) * learned:
            warnings.warn(
                f"{source or 'the recording'}: sampled at {rate_hz:.1f} Hz, so its vibration stops at "
                f"{have:.1f} Hz, but the model's training drives were sampled at {tr:.1f} Hz or more and it "
                f"learned vibration up to {learned:.1f} Hz: expect larger errors. Train on drives recorded "
                f"at this rate (or resampled to it)", RateWarning, stacklevel=stacklevel)

    def _inputs(self, recording: Recording, *, mounting: str = "warmup"):
        """What the filters consume, from the streaming front end: window times, segment
        probabilities, and the dead-reckoned speed over each step (from the last window's
        centre to each window's) with its sd."""
        if mounting not in ("warmup", "whole"):
            raise ValueError(f"mounting must be 'warmup' or 'whole' (got {mounting!r})")
        rate = recording.accel_rate_hz
        imu = recording.aligned(rate)
        mount = still = None
        if mounting == "whole":
            still = sd.calibrate_stillness(imu.time_s, imu.accel_b, imu.gyro_b)
            try:
                mount = sd.estimate_mounting_yaw(imu.time_s, imu.accel_b, imu.gyro_b)
            except ValueError:
                mount = None
        fe = StreamingFrontEnd(self, rate, t0_s=float(imu.time_s[0]), mounting=mount, stillness=still,
                               warmup_s=self.config.warmup_s)
        self.check_rate(rate, recording.source, stacklevel=4)   # (after the front end refused a rate too low)
        ev = fe.push(imu.accel_b, imu.gyro_b) + fe.flush()
        if not ev:
            raise ValueError(f"{recording.source or 'the recording'}: {recording.duration_s:.1f} s of IMU data, "
                             f"shorter than one {self.config.preprocess.window_s:g} s window")
        t = np.array([e.time_s for e in ev])
        proba = np.array([e.proba for e in ev])
        v = np.array([e.speed_mps for e in ev])
        v_sd = np.array([e.speed_sd_mps for e in ev])
        env = np.array([e.envelope for e in ev])
        return t, proba, v, v_sd, env

    def tune(self, recordings, truths=None, *, powers=None, speed_floors=None, control_sds=None, cell_sizes=None,
             profile_rates=None, vibration_gains=None, still_speeds=None, relocate_probs=None,
             emission_floors=None, level_per_readings=None, progress: bool = False) -> dict:
        """Choose the filters' settings on held-out drives of the route (not the training
        drives), by the mean error of the fused estimate: :func:`fusion.tuning.tune`, which
        says what it tries and why. Returns {(power, speed floor): mean error m}; sets the chosen
        settings in ``config`` and keeps the tables in ``tuning_``."""
        from .tuning import tune

        return tune(self, recordings, truths, powers=powers, speed_floors=speed_floors, control_sds=control_sds,
                    cell_sizes=cell_sizes,
                    profile_rates=profile_rates, vibration_gains=vibration_gains, still_speeds=still_speeds,
                    relocate_probs=relocate_probs, emission_floors=emission_floors,
                    level_per_readings=level_per_readings, progress=progress)

    def _run(self, t, proba, v_win, v_sd, env=None, source=None, smooth: bool = False) -> Track:
        """Fuse a drive's evidence window by window (the same steps as real time); with
        ``smooth``, also forward-backward over the whole drive."""
        T = t.size
        fuser = Fuser(self, t_first=t[0] if T else 0.0, keep_history=smooth)
        steps = [fuser.step(t[k], proba[k], v_win[k], v_sd[k], window=k,
                            envelope=None if env is None else env[k]) for k in range(T)]
        track = Track.from_steps(t, steps, proba, self.segments.midpoints_m, source)
        if smooth:
            sm = fuser.jf.smoothed()
            track.s_smooth_m = np.array([e.s_m for e in sm])
            track.s_smooth_mean_m = np.array([e.s_mean_m for e in sm])
            track.s_smooth_sd_m = np.array([e.s_sd_m for e in sm])
            track.on_route_prob_smooth = np.array([e.on_route_prob for e in sm])
        return track

    def _check_on_route(self, recording: Recording) -> None:
        g = recording.gnss
        if g is None or not np.any(g.valid()):
            return
        ok = g.valid()
        off = np.abs(self.route.project(g.lat_deg[ok], g.lon_deg[ok]).offset_m)
        where = recording.source or "the recording"
        if np.median(off) <= self.config.max_offroute_m and self.route.travel_direction(g) < -0.5:
            raise ValueError(f"{where}: its GNSS track runs backwards along the model's route {self.route.name!r}; "
                             f"the positioner follows the route forward (train one on route.reversed())")
        if np.median(off) > self.config.max_offroute_m:
            raise ValueError(
                f"{where}: its GNSS track runs a median {np.median(off):.0f} m from the model's route "
                f"{self.route.name!r} ({self.route.length_m:.0f} m): this model was trained on another route")

    # ------------------------------------------------------------------ persistence
    def save(self, path, *, overwrite: bool = False) -> Path:
        """Save to a folder: the route, the configuration and the segmentor's own file.

        A folder that already holds a model's files is refused unless ``overwrite``."""
        if not hasattr(self, "class_prior_"):
            raise RuntimeError("nothing to save: the RoutePositioner is not trained")
        path = Path(path)
        kind = type(self.segmentor).__name__
        fname = SEGMENTOR_FILES.get(kind)
        if fname is None:
            raise TypeError(f"saving a {kind} is not supported (use CNNSegmentor or ForestSegmentor)")
        if path.exists() and not path.is_dir():
            raise FileExistsError(f"{path}: exists and is not a folder")
        present = [f for f in MODEL_FILES if (path / f).exists()]
        if present and not overwrite:
            raise FileExistsError(f"{path}: already holds a model ({', '.join(present)}); pass overwrite=True "
                                  f"(the CLI's --force) to replace it")
        path.mkdir(parents=True, exist_ok=True)
        self.segmentor.save(path / fname)
        cfg = asdict(self.config)
        seg_sha = file_sha1(path / fname)
        meta = {"format": FORMAT, "segmentor": kind, "segmentor_file": fname, "config": cfg,
                "class_prior": self.class_prior_.tolist(), "route_name": self.route.name,
                "route_length_m": self.route.length_m, "route_fingerprint": route_fingerprint(self.route),
                "tuning": getattr(self, "tuning_", None),
                "speed_profile": self.speed_profile_.to_dict() if getattr(self, "speed_profile_", None) else None,
                "speed_scale": float(getattr(self, "speed_scale_", 1.0)),
                "speed_scale_spread": float(getattr(self, "speed_scale_spread_", 0.0)),
                "wheelbase": (None if getattr(self, "wheelbase_", None) is None else list(self.wheelbase_)),
                "vibration_map": (self.vibration_map_.to_dict() if getattr(self, "vibration_map_", None) is not None
                                  else None),
                "segmentor_sha1": seg_sha,
                "train_rate_hz": getattr(self, "train_rate_hz_", None)}
        (path / "route.csv").write_text(_route_csv(self.route), encoding="utf-8")
        # the manifest last: a folder without it is not taken for a model
        (path / "positioner.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")
        return path

    @classmethod
    def load(cls, path, *, route: Route | None = None) -> "RoutePositioner":
        """Load a saved positioner, checking every file of the folder (see
        :mod:`fusion.model_file`). The saved route must match its fingerprint; with
        ``route``, a model trained on another route is refused."""
        path = Path(path)
        meta = read_manifest(path)
        mf = path / "positioner.json"
        rf = path / "route.csv"
        if not rf.is_file():
            raise FileNotFoundError(f"{rf}: missing (a model folder holds its route)")
        try:
            saved_route = Route.from_file(rf, name=meta["route_name"])
        except UnicodeDecodeError as exc:
            raise ValueError(f"{rf}: not a route file (not text: {exc.reason} at byte {exc.start})") from None
        if route_fingerprint(saved_route) != meta["route_fingerprint"]:
            raise ValueError(f"{rf}: does not match the route fingerprint in {mf.name} (modified or truncated: "
                             f"{saved_route.length_m:.0f} m against the {meta['route_length_m']:.0f} m saved)")
        if route is not None and route_fingerprint(route) != meta["route_fingerprint"]:
            raise ValueError(
                f"{path}: this model was trained on route {meta['route_name']!r} "
                f"({meta['route_length_m']:.0f} m), not on {route.name!r} ({route.length_m:.0f} m)")
        try:
            cfg = _config_from_dict(_older_formats(meta), mf)
            prior = check_class_prior(meta["class_prior"], cfg.n_segments, mf)
            profile = (SpeedProfile.from_dict(meta["speed_profile"], saved_route.length_m, mf)
                       if meta.get("speed_profile") is not None else None)
            vmap = (VibrationMap.from_dict(meta["vibration_map"], saved_route.length_m, mf)
                    if meta.get("vibration_map") is not None else None)
        except (TypeError, OverflowError, RecursionError) as exc:   # values of no sensible kind
            raise ValueError(f"{mf}: a value cannot be used ({type(exc).__name__}: {str(exc)[:120]})") from None
        from segmentors import CNNSegmentor, ForestSegmentor

        seg_cls = {"CNNSegmentor": CNNSegmentor, "ForestSegmentor": ForestSegmentor}[meta["segmentor"]]
        w = cfg.preprocess.window_samples
        sf = path / meta["segmentor_file"]
        if not sf.is_file():
            raise FileNotFoundError(f"{sf}: missing (the model's segmentor)")
        if meta.get("segmentor_sha1") and file_sha1(sf) != meta["segmentor_sha1"]:
            raise ValueError(f"{sf}: does not match the digest saved in {mf.name} (replaced or modified)")
        try:
            segm = seg_cls.load(sf, n_samples=w, n_channels=_P_CHANNELS)
        except (FileNotFoundError, ValueError):
            raise
        except Exception as exc:  # a damaged file: zip, pickle-free torch or skops errors of any type
            raise ValueError(f"{sf}: cannot be loaded as a {meta['segmentor']} "
                             f"({type(exc).__name__}: {str(exc)[:200]})") from None
        classes = np.asarray(segm.classes_)
        if (classes.ndim != 1 or classes.size == 0 or not np.issubdtype(classes.dtype, np.integer)
                or np.unique(classes).size != classes.size):
            raise ValueError(f"{sf}: the segmentor's classes must be distinct integers (got {classes[:10]!r})")
        if classes.min() < 0 or classes.max() >= cfg.n_segments:
            raise ValueError(f"{sf}: the segmentor's classes run {classes.min()}..{classes.max()} but "
                             f"{mf.name} has n_segments = {cfg.n_segments}")
        pos = cls(route or saved_route, segm, config=cfg)
        pos.class_prior_ = prior
        if profile is not None:
            pos.speed_profile_ = profile
        scale = meta.get("speed_scale", 1.0)
        if not (isinstance(scale, (int, float)) and SPEED_SCALE_RANGE[0] <= scale <= SPEED_SCALE_RANGE[1]):
            raise ValueError(f"{mf}: speed_scale must be a number in {SPEED_SCALE_RANGE} (got {scale!r})")
        pos.speed_scale_ = float(scale)
        spread = meta.get("speed_scale_spread", 0.0)
        if not (isinstance(spread, (int, float)) and 0.0 <= spread <= 0.5):
            raise ValueError(f"{mf}: speed_scale_spread must be a number in [0, 0.5] (got {spread!r})")
        pos.speed_scale_spread_ = float(spread)
        wb = meta.get("wheelbase")
        if wb is not None:
            if not (isinstance(wb, list) and len(wb) == 2
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) < 1e6 for x in wb)
                    and 0.3 <= wb[0] <= 6.0 and 0.0 < wb[1] <= 1.0):
                raise ValueError(f"{mf}: wheelbase must be [mean in 0.3..6 m, sd in (0, 1] m] or null (got {wb!r})")
            wb = (float(wb[0]), float(wb[1]))
        pos.wheelbase_ = wb
        pos.vibration_map_ = vmap
        rate = meta.get("train_rate_hz")
        if rate is not None and not (isinstance(rate, (int, float)) and 1.0 <= rate <= 10_000.0):
            raise ValueError(f"{mf}: train_rate_hz must be a rate in 1..10000 Hz or null (got {rate!r})")
        pos.train_rate_hz_ = None if rate is None else float(rate)
        if meta.get("tuning"):
            pos.tuning_ = meta["tuning"]
        return pos


def _older_formats(meta: dict):
    """The saved config, with the fields later formats added set as the older model was
    trained and tuned: before format 13 its filter heard the dead reckoning's level at every
    window; before format 12 its speed had no control input; before format 11 its filter pulled its speed towards the profile at
    the full rate, and its speed's random walk had no wide part; before format 7 its segmentor learned every window and its filter
    heard it at every speed; before format 8 its filter started at any speed up to 30 m/s;
    before format 6 it had no axle echo."""
    c = meta["config"]
    if not isinstance(c, dict):
        return c
    if meta["format"] < 10 and "axle_echo" not in c:
        c = {**c, "axle_echo": False}      # (format 5: no echo; 'auto' came with format 10)
    if meta["format"] < 13 and isinstance(c.get("joint", {}), dict):
        c = {**c, "joint": {"level_per_reading": False, **c.get("joint", {})}}
    if meta["format"] < 12 and isinstance(c.get("joint", {}), dict):
        c = {**c, "joint": {"control_sd_mps2": 0.0, **c.get("joint", {})}}
    if meta["format"] < 11 and isinstance(c.get("joint", {}), dict):
        c = {**c, "joint": {"profile_trust_sd_mps": 0.0, "accel_tail_prob": 0.0, "accel_sd_mps2": 1.0,
                            **c.get("joint", {})}}
    if meta["format"] >= 8:
        return c
    c = dict(c)
    joint = c.get("joint", {})
    if isinstance(joint, dict):
        joint = {"start_from_profile": False, **joint}
        if meta["format"] < 7:
            joint = {"still_speed_mps": 0.0, **joint}
        c["joint"] = joint
    if meta["format"] < 7:
        c.setdefault("min_train_speed_mps", 0.0)
    return c


def _config_from_dict(c: dict, where) -> PositionerConfig:
    """A PositionerConfig from its saved form; unknown or mistyped keys are named."""
    from dataclasses import fields

    def build(klass, d, key):
        if not isinstance(d, dict):
            raise ValueError(f"{where}: key {key!r} must be an object (got {type(d).__name__})")
        names = {f.name: f for f in fields(klass)}
        extra = sorted(set(d) - set(names))
        if extra:
            raise ValueError(f"{where}: unknown key(s) {[f'{key}.{k}' for k in extra]}")
        kw = {}
        for k, v in d.items():
            default = getattr(klass(), k) if k not in ("hmm", "joint", "preprocess") else None
            if klass is PositionerConfig and k == "axle_echo":
                ok = isinstance(v, bool) or v in AXLE_ECHO_MODES     # (a bool before 'auto')
            elif isinstance(default, bool):
                ok = isinstance(v, bool)
            elif isinstance(default, int):
                ok = isinstance(v, int) and not isinstance(v, bool) and abs(v) < 10 ** 9
            elif isinstance(default, float):
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1e15 and math.isfinite(v)
            elif isinstance(default, str):
                ok = isinstance(v, str)
            else:
                ok = True
            if not ok:
                raise ValueError(f"{where}: key '{key}.{k}' is {v!r}, expected a {type(default).__name__}")
            kw[k] = v
        try:
            return klass(**kw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: key {key!r}: {exc}") from None

    if not isinstance(c, dict):
        raise ValueError(f"{where}: key 'config' must be an object")
    sub = {"hmm": HMMConfig, "joint": JointFilterConfig, "preprocess": PreprocessConfig}
    kw = {k: build(kl, c[k], f"config.{k}") for k, kl in sub.items() if k in c}
    rest = {k: v for k, v in c.items() if k not in sub}
    base = build(PositionerConfig, rest, "config")
    from dataclasses import replace

    try:
        return replace(base, **kw)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: key 'config': {exc}") from None


#: P always gives three accelerometer and three gyroscope channels.
_P_CHANNELS = 6


def _as_recording(rec) -> Recording:
    if isinstance(rec, Recording):
        return rec
    from .io.phyphox import read_phyphox

    return read_phyphox(rec)


def _accepts_validation(segmentor) -> bool:
    import inspect

    try:
        return "X_val" in inspect.signature(segmentor.fit).parameters
    except (TypeError, ValueError):
        return False
