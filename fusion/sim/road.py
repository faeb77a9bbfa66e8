"""Road surface: elevation over along-track distance and lateral offset, fixed per route.

The surface is the sum of

- random roughness with the ISO 8608 displacement PSD ``Gd(n) = Gd(n0) (n / n0)^-2``
  (``n0 = 0.1`` cycles/m), whose class (A to E) changes from stretch to stretch. Class
  values (geometric means of the class limits, 10⁻⁶ m³) are those of ISO 8608 as coded by
  D. Cantero's VBI-2D tool and Project Chrono (see SIMULATION_FACTS.md §1). Real city
  asphalt sits at the low end (Múčka 2018): most stretches are A or B, so many look alike;
- discrete features at fixed places (manhole covers, expansion joints, speed bumps,
  potholes, rail crossings, kerb ramps), with the dimensions of SIMULATION_FACTS.md §3, and the
  small defects of aged city asphalt (transverse cracks, spalls; their rates assumed);
- for sidewalks (e-scooter routes), slab or block paving with periodic joints.

The lateral structure matters because no two drives follow the same line: the long
wavelengths are shared across the lane, shorter ones decorrelate over a lateral distance
in proportion to their wavelength (as on an isotropic surface), and local features (manholes, potholes) are
hit only by a wheel that passes over them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d

__all__ = ["ISO8608_GD_N0", "Feature", "RoadSurface", "VerticalProfile", "make_road", "draw_vertical_profile",
           "iso8608_profile", "GRADE_SD_RANGE", "GRADE_CORR_M", "MAX_GRADE"]

#: ISO 8608 class geometric means of Gd(n0), m³ (n0 = 0.1 cycles/m).
ISO8608_GD_N0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}
N0 = 0.1  # cycles/m
#: the standard deviation of the log gain of the short wavelengths, and its correlation
#: lengths along and across the road, m (see :func:`_lateral_field`)
PATCHINESS = 0.8
PATCH_ALONG_M = 1.0
PATCH_ACROSS_M = 0.15
#: small defects of aged city asphalt, per km of route (assumed; see :func:`make_road`)
CRACKS_PER_KM = 60.0
SPALLS_PER_KM = 110.0
#: how far a stretch sits from its class's geometric mean, as a share of the class's half
#: width (a factor 2 in Gd either way)
STRETCH_SPREAD = 0.5

#: the road's grade (its vertical alignment, the hills the roughness above 100 m leaves out):
#: a smooth random grade of this sd per route (drawn uniformly in the range), changing over
#: ``GRADE_CORR_M`` (the Gaussian kernel's sd), clipped at ``MAX_GRADE``. A flat simulated world
#: made dead reckoning easier than on real roads: the forward specific force less the GNSS
#: speed's derivative, low-passed at 0.1 Hz, spreads over 30 s blocks while moving by
#: 0.012-0.127 m/s² (median 0.044) on the five real Győr exports, a flat town, and by
#: 0.007-0.062 (median 0.014) on the ten simulated `car` test drives without grade; with the
#: `car` route's grade of 0.53 % sd, 0.041-0.063 on six of them (median 0.057; at 0.76 %,
#: 0.077). So the range is centred on a flat town's, as the real data are
#: (:func:`fusion.sim.realism.slow_forward_error`, ``python -m fusion.benchmark realism``);
#: hillier towns have more. The limit is that of steep city streets (assumed; no source in
#: SIMULATION_FACTS.md)
GRADE_SD_RANGE = (0.002, 0.007)
GRADE_CORR_M = 120.0
MAX_GRADE = 0.08

FeatureKind = Literal["manhole", "joint", "bump", "pothole", "rail", "kerb_ramp", "patch", "crack", "spall"]


@dataclass(frozen=True)
class Feature:
    """A discrete road feature centred at ``s_m`` (along track) and ``y_m`` (lateral)."""

    kind: str
    s_m: float
    y_m: float          # lateral centre, m (0 = centre of the ride line, + left)
    length_m: float     # extent along track, m
    width_m: float      # lateral extent, m (inf = full width)
    height_m: float     # + raised, - sunk


def iso8608_profile(n_points: int, dx_m: float, gd_n0: np.ndarray | float,
                    rng: np.random.Generator, *, n_min: float = 0.01, n_max: float = 10.0) -> np.ndarray:
    """A random profile with the ISO 8608 PSD (w = 2), by random-phase inverse FFT.

    ``gd_n0`` may be an array of shape (n_points,): the local class value. The profile is
    synthesised at unit class and scaled by ``sqrt(gd_n0 / unit)`` point by point, so the
    spectrum is locally the class's (with smooth transitions when ``gd_n0`` is smooth).
    """
    n_fft = int(2 ** np.ceil(np.log2(n_points)))
    freqs = np.fft.rfftfreq(n_fft, d=dx_m)  # cycles/m
    df = freqs[1] - freqs[0]
    band = (freqs >= n_min) & (freqs <= n_max)
    gd = np.zeros_like(freqs)
    gd[band] = 1e-6 * (freqs[band] / N0) ** -2.0  # unit class, one-sided, m³
    # one-sided PSD -> variance per bin gd*df; random phases, Rayleigh amplitudes
    # irfft(c) * N puts 2 Re(c e^{i..}) per bin: variance 4 E|c|²/2 = gd df when |c|² ~ gd df / 2
    amp = 0.5 * np.sqrt(gd * df) * (rng.normal(size=freqs.size) + 1j * rng.normal(size=freqs.size))
    z = np.fft.irfft(amp, n=n_fft) * n_fft
    z = z[:n_points]
    return z * np.sqrt(np.asarray(gd_n0, float) / 1e-6)


@dataclass(frozen=True)
class VerticalProfile:
    """The road's centre-line elevation over along-track distance (its grade), on a grid of
    ``dx_m``, linear between its points; beyond its ends the elevation and the grade hold
    their end values (drives stay within the route)."""

    dx_m: float
    elevation_m: np.ndarray         # (n,) m, 0 at the start

    def _at(self, x, s_m):
        return np.interp(np.asarray(s_m, float), np.arange(x.size) * self.dx_m, x)

    def elevation(self, s_m) -> np.ndarray:
        """Elevation at ``s_m``, m."""
        return self._at(self.elevation_m, s_m)

    def grade(self, s_m) -> np.ndarray:
        """Grade (rise over run) at ``s_m``."""
        return self._at(np.gradient(self.elevation_m, self.dx_m), s_m)


def draw_vertical_profile(length_m: float, rng: np.random.Generator, *, grade_sd: float | None = None,
                          corr_m: float = GRADE_CORR_M, dx_m: float = 1.0) -> VerticalProfile:
    """A route's vertical alignment: a smooth random grade of sd ``grade_sd`` (None: drawn
    from :data:`GRADE_SD_RANGE`) that changes over ``corr_m``, clipped at :data:`MAX_GRADE`."""
    if grade_sd is None:
        grade_sd = rng.uniform(*GRADE_SD_RANGE)
    n = int(np.ceil(length_m / dx_m)) + 2
    pad = int(4 * corr_m / dx_m)
    g = gaussian_filter1d(rng.normal(size=n + 2 * pad), corr_m / dx_m)[pad:pad + n]
    g = np.clip(grade_sd * g / max(np.std(g), 1e-12), -MAX_GRADE, MAX_GRADE)
    z = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * dx_m)])
    return VerticalProfile(float(dx_m), z)


@dataclass
class RoadSurface:
    """Elevation ``z(s, y)`` sampled on a grid: ``dx_m`` along track, lateral lines ``y_m``."""

    length_m: float
    dx_m: float
    y_m: np.ndarray                 # (n_lat,) lateral grid, m
    z_m: np.ndarray                 # (n_lat, n_s) elevation, m
    stretch_edges_m: np.ndarray     # edges of roughness stretches, m
    stretch_class: list             # class letter per stretch
    features: list = field(default_factory=list)
    sidewalk: np.ndarray | None = None  # (n_s,) bool: a sidewalk runs beside the road here
    sidewalk_z_m: np.ndarray | None = None  # (n_lat, n_s) sidewalk surface
    #: the grade the vehicle climbs and descends (None: a flat world); the roughness above
    #: rides on it
    vertical: VerticalProfile | None = None

    def height(self, s_m, y_m, *, sidewalk=None) -> np.ndarray:
        """Elevation at along-track ``s_m`` and lateral ``y_m`` (same shape), bilinear."""
        s = np.clip(np.asarray(s_m, float), 0.0, self.length_m - self.dx_m)
        y = np.clip(np.asarray(y_m, float), self.y_m[0], self.y_m[-1])
        fs = s / self.dx_m
        i = np.floor(fs).astype(int)
        u = fs - i
        dy = self.y_m[1] - self.y_m[0]
        fy = (y - self.y_m[0]) / dy
        j = np.clip(np.floor(fy).astype(int), 0, self.y_m.size - 2)
        w = fy - j
        out = _bilinear(self.z_m, i, u, j, w)
        if sidewalk is not None and self.sidewalk_z_m is not None:
            sw = np.asarray(sidewalk, bool)
            if np.any(sw):
                out = np.where(sw, _bilinear(self.sidewalk_z_m, i, u, j, w), out)
        return out

    def class_at(self, s_m) -> np.ndarray:
        k = np.clip(np.searchsorted(self.stretch_edges_m, s_m, side="right") - 1, 0,
                    len(self.stretch_class) - 1)
        return np.asarray(self.stretch_class)[k]


def _bilinear(z, i, u, j, w):
    i1 = np.minimum(i + 1, z.shape[1] - 1)
    return ((1 - w) * ((1 - u) * z[j, i] + u * z[j, i1])
            + w * ((1 - u) * z[j + 1, i] + u * z[j + 1, i1]))


def _lateral_field(n_lat, n_s, dx, dy, gd_n0, rng, width_per_wavelength, patchiness):
    """Roughness on ``n_lat`` lateral lines with a coherence that falls with wavenumber.

    Wavelengths over 10 m are shared by all lines. Shorter ones come in half-decade bands,
    each smoothed across the lines by a Gaussian whose width is ``width_per_wavelength``
    times the band's (geometric mean) wavelength: the coherence of two tracks then depends
    on the product of wavenumber and distance, as for an isotropic surface (Dodds and
    Robson 1973; Bogsjö 2007 measured left and right wheel tracks 1.5 m apart near zero
    coherence below about 2-3 m wavelength). With 0.15, two lines 0.25 wavelengths apart
    keep a coherence of one half.

    Real roughness is not stationary at metre scales either: cracks, ravelled patches and
    worn spots make the local variance vary (the Laplace moving-average model of Bogsjö,
    Podgórski and Rychlik, Vehicle System Dynamics 50 (2012) 725-747). Wavelengths under
    3.3 m are therefore scaled by a log-normal gain ``exp(p h - p²)`` (unit mean square),
    ``h`` a unit Gaussian field correlated over ``PATCH_ALONG_M`` along the road and
    ``PATCH_ACROSS_M`` across it, ``p = patchiness``. Whether a wheel runs through such a
    spot depends on its line within the lane, which is what makes two drives of one road
    differ at metre scales.
    """
    common = iso8608_profile(n_s, dx, gd_n0, rng, n_max=0.1)
    out = np.repeat(common[None, :], n_lat, axis=0)
    short = np.zeros_like(out)
    for lo, hi in ((0.1, 0.3), (0.3, 1.0), (1.0, 3.0), (3.0, 10.0)):
        own = np.stack([iso8608_profile(n_s, dx, gd_n0, rng, n_min=lo, n_max=hi)
                        for _ in range(n_lat)])
        sig = width_per_wavelength / np.sqrt(lo * hi) / dy
        if sig > 0.3:
            own = gaussian_filter1d(own, sig, axis=0, mode="nearest")
            # smoothing independent lines with a unit-sum Gaussian of width sig (in lines)
            # leaves sum(w²) = 1 / (2 sqrt(pi) sig) of the variance: restore it
            own *= np.sqrt(2.0 * np.sqrt(np.pi) * sig)
        if lo < 0.3:
            out += own
        else:
            short += own
    if patchiness > 0:
        h = gaussian_filter1d(rng.normal(size=out.shape), PATCH_ALONG_M / dx, axis=1, mode="wrap")
        h = gaussian_filter1d(h, PATCH_ACROSS_M / dy, axis=0, mode="nearest")
        h /= max(float(np.std(h)), 1e-12)
        short *= np.exp(patchiness * h - patchiness ** 2)
    return out + short


def _add_feature(z, y_grid, dx, f: Feature):
    n_s = z.shape[1]
    i0 = int(max(0, np.floor((f.s_m - f.length_m / 2) / dx)))
    i1 = int(min(n_s, np.ceil((f.s_m + f.length_m / 2) / dx) + 1))
    if i1 <= i0:
        return
    s = np.arange(i0, i1) * dx
    u = (s - (f.s_m - f.length_m / 2)) / f.length_m  # 0..1 across the feature
    inside = (u >= 0) & (u <= 1)
    if f.kind == "crack":
        # narrower than the grid: laid as its cross-section (length x depth) on the two grid
        # points beside its centre, as the sidewalk's joints are (see :func:`_sidewalk`)
        u0 = f.s_m / dx
        j = int(np.floor(u0))
        w = u0 - j
        area = f.length_m * f.height_m
        for jj, share in ((j, 1.0 - w), (j + 1, w)):
            if 0 <= jj < n_s:
                z[:, jj] += area / dx * share
        return
    if f.kind in ("bump", "kerb_ramp"):
        shape = np.where(inside, np.sin(np.pi * np.clip(u, 0, 1)) ** 2, 0.0)  # smooth hump
    elif f.kind == "rail":
        # two rails 1.435 m apart, flangeway gaps 7 cm wide
        shape = np.zeros_like(s)
        for c in (0.25, 0.75):
            shape += (np.abs(u - c) * f.length_m < 0.035)
    else:  # manhole, joint, pothole, patch, spall: a step edge at both ends
        shape = inside.astype(float)
    if np.isinf(f.width_m):
        lat = np.ones(y_grid.size)
    else:
        lat = (np.abs(y_grid - f.y_m) <= f.width_m / 2).astype(float)
    z[:, i0:i1] += f.height_m * lat[:, None] * shape[None, :]


def make_road(length_m: float, rng: np.random.Generator, *, kind: Literal["city", "scooter"] = "city",
              dx_m: float = 0.05, half_width_m: float = 2.0, dy_m: float = 0.1,
              class_probs: dict | None = None, stretch_m: tuple = (80.0, 500.0),
              feature_rate_per_km: dict | None = None, sidewalk_fraction: float = 0.0,
              intersections_m=()) -> RoadSurface:
    """Draw the surface of one route.

    Parameters
    ----------
    length_m : float
        Route length, m.
    rng : numpy.random.Generator
    kind : {'city', 'scooter'}
        Sets the default class mix and feature rates.
    class_probs : dict, optional
        Probability of each ISO class per stretch.
    stretch_m : (float, float)
        Range of stretch lengths, m; each stretch keeps one class.
    feature_rate_per_km : dict, optional
        Mean number of each discrete feature per km.
    sidewalk_fraction : float
        Share of the route with a paved sidewalk beside the road (scooter routes).
    intersections_m : sequence of float
        Places of intersections: rail crossings and joints cluster there.
    """
    if class_probs is None:
        class_probs = {"A": 0.5, "B": 0.38, "C": 0.1, "D": 0.02}
    if feature_rate_per_km is None:
        # cracks and spalls: no published density is in SIMULATION_FACTS.md; their rates are
        # set so that two simulated drives' envelopes correlate at 1-20 m as two real passes
        # of a road did (the envelope benchmark beside the held-out real pair)
        feature_rate_per_km = ({"manhole": 12.0, "joint": 1.5, "bump": 0.8, "pothole": 3.0,
                                "rail": 0.3, "patch": 4.0, "crack": CRACKS_PER_KM,
                                "spall": SPALLS_PER_KM} if kind == "city" else
                               {"manhole": 10.0, "pothole": 3.0, "kerb_ramp": 6.0, "patch": 4.0,
                                "joint": 1.0})
    n_s = int(np.ceil(length_m / dx_m)) + 2
    y = np.arange(-half_width_m, half_width_m + dy_m / 2, dy_m)
    # roughness class per stretch
    edges = [0.0]
    while edges[-1] < length_m:
        edges.append(edges[-1] + rng.uniform(*stretch_m))
    edges = np.minimum(np.asarray(edges), length_m + dx_m)
    letters = list(class_probs)
    p = np.asarray([class_probs[c] for c in letters], float)
    classes = [letters[k] for k in rng.choice(len(letters), size=len(edges) - 1, p=p / p.sum())]
    s_grid = np.arange(n_s) * dx_m
    k = np.clip(np.searchsorted(edges, s_grid, side="right") - 1, 0, len(classes) - 1)
    log_gd = np.log(np.asarray([ISO8608_GD_N0[c] for c in classes]))[k]
    # each stretch also sits at its own place within its class (limits are a factor 4 wide)
    log_gd += STRETCH_SPREAD * np.log(2.0) * rng.uniform(-1, 1, len(classes))[k]
    log_gd = gaussian_filter1d(log_gd, 2.0 / dx_m)  # 2 m transitions
    z = _lateral_field(y.size, n_s, dx_m, dy_m, np.exp(log_gd), rng, width_per_wavelength=0.15,
                       patchiness=PATCHINESS)
    feats = _draw_features(length_m, rng, feature_rate_per_km, half_width_m, intersections_m)
    for f in feats:
        _add_feature(z, y, dx_m, f)
    sidewalk = sidewalk_z = None
    if sidewalk_fraction > 0:
        sidewalk, sidewalk_z = _sidewalk(length_m, n_s, y, dx_m, rng, sidewalk_fraction)
    return RoadSurface(length_m, dx_m, y, z, edges, classes, feats, sidewalk, sidewalk_z)


def _draw_features(length_m, rng, rates, half_width, intersections):
    feats = []
    for kind, rate in rates.items():
        n = rng.poisson(rate * length_m / 1000.0)
        for s in rng.uniform(5.0, length_m - 5.0, n):
            if kind == "manhole":
                # covers sit proud or sunk by 5-25 mm (no published tolerance; see FACTS §3)
                f = Feature(kind, s, rng.uniform(-1.2, 1.2), 0.65, 0.65,
                            rng.choice([-1, 1]) * rng.uniform(0.005, 0.025))
            elif kind == "joint":
                f = Feature(kind, s, 0.0, rng.uniform(0.03, 0.08), np.inf, -rng.uniform(0.005, 0.02))
            elif kind == "bump":
                f = Feature(kind, s, 0.0, rng.choice([3.7, 6.7]), np.inf, rng.uniform(0.05, 0.09))
            elif kind == "pothole":
                f = Feature(kind, s, rng.uniform(-1.3, 1.3), rng.uniform(0.2, 0.6),
                            rng.uniform(0.2, 0.5), -rng.uniform(0.02, 0.06))
            elif kind == "rail":
                f = Feature(kind, s, 0.0, 1.435 + 0.07, np.inf, -0.02)
            elif kind == "crack":
                # a transverse (thermal or reflective) crack across the lane, 2-5 cm open with
                # its ravelled edges, 3-10 mm deep: every wheel crosses it
                f = Feature(kind, s, 0.0, rng.uniform(0.02, 0.05), np.inf, -rng.uniform(0.003, 0.01))
            elif kind == "spall":
                # a small spall or ravelled spot, 10-30 cm across, 1-3 cm deep: hit only by a
                # wheel whose line runs through it
                f = Feature(kind, s, rng.uniform(-1.3, 1.3), rng.uniform(0.1, 0.3),
                            rng.uniform(0.1, 0.3), -rng.uniform(0.01, 0.03))
            elif kind == "kerb_ramp":
                f = Feature(kind, s, 0.0, rng.uniform(0.8, 1.5), np.inf, rng.uniform(0.01, 0.03))
            elif kind == "patch":
                f = Feature(kind, s, rng.uniform(-1.0, 1.0), rng.uniform(1.0, 6.0),
                            rng.uniform(0.8, 2.5), rng.choice([-1, 1]) * rng.uniform(0.003, 0.01))
            else:
                raise ValueError(f"unknown feature kind {kind!r}")
            feats.append(f)
    for s in intersections:
        if rng.random() < 0.3:
            feats.append(Feature("joint", float(s) + rng.uniform(-8, 8), 0.0, 0.05, np.inf,
                                 -rng.uniform(0.005, 0.015)))
    return sorted(feats, key=lambda f: f.s_m)


def _sidewalk(length_m, n_s, y, dx, rng, fraction):
    """Paved sidewalk stretches beside the road: slabs or blocks with periodic joints."""
    sw = np.zeros(n_s, bool)
    s = 0.0
    on = rng.random() < fraction
    edges = []
    while s < length_m:
        L = rng.uniform(60.0, 200.0)
        if on:
            edges.append((s, min(s + L, length_m)))
        s += L
        on = rng.random() < fraction
    z = np.stack([iso8608_profile(n_s, dx, 64e-6, rng) for _ in range(2)])
    z = np.repeat(z[:1], y.size, axis=0) * 0.7 + np.repeat(z[1:], y.size, axis=0) * 0.3
    s_grid = np.arange(n_s) * dx
    for a, b in edges:
        m = (s_grid >= a) & (s_grid < b)
        sw[m] = True
        spacing = rng.choice([0.2, 0.3, 0.6, 1.5])  # blocks, squares, slabs, panels (FACTS §3)
        depth = rng.uniform(0.002, 0.005)
        width = rng.uniform(0.005, 0.015)   # the gap and the blocks' chamfers (2-4 mm gap, FACTS §3)
        phase = rng.uniform(0, spacing)
        # a joint is a V groove far narrower than the grid: what a tyre feels of it is its
        # cross-section (depth x width / 2), laid on the two grid points beside it so that
        # its place and area are kept (sampling the groove at the grid's points instead made
        # it 5-10 cm wide where it fell on one, and absent where it did not)
        sj = np.arange(a + phase, b, spacing)
        u = sj / dx
        i = np.floor(u).astype(int)
        f = u - i
        area = depth * width / 2.0
        ok = i + 1 < n_s
        np.subtract.at(z, (slice(None), i[ok]), (area / dx * (1.0 - f[ok]))[None, :])
        np.subtract.at(z, (slice(None), i[ok] + 1), (area / dx * f[ok])[None, :])
        # blocks and slabs also sit at their own small heights (lippage; sd assumed 1 mm,
        # within the few millimetres laying tolerances allow)
        slab = np.floor((s_grid[m] - a - phase) / spacing).astype(int)
        off = rng.normal(0, 0.001, slab.max() - slab.min() + 2)
        z[:, m] += off[slab - slab.min()][None, :]
    return sw, z
