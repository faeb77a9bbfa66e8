"""Is the vehicle standing still? A detector whose thresholds come from the recording.

The test statistic is the stance-hypothesis optimal detector (SHOE) of Skog, Händel,
Nilsson and Rantakokko, "Zero-velocity detection — an algorithm evaluation", IEEE Trans.
Biomedical Engineering 57(11), 2010: the generalised likelihood ratio of "the sensor is at
rest" against "it moves", over a window of ``W`` samples,

    T = 1/W sum_k ( |a_k - g u|² / σ_a²  +  |ω_k|² / σ_w² ),    u = mean(a) / |mean(a)|,

where ``a`` is the specific force, ``ω`` the angular rate, ``g`` the magnitude of gravity and
``σ_a``, ``σ_w`` the sensors' noise at rest. The window's mean acceleration is taken as the
direction of gravity, so a phone at rest on a slope is at rest. Two departures for vehicles:

- a car at a red light is not a foot on the ground: its engine shakes the phone. ``σ_a`` and
  ``σ_w`` are therefore not data-sheet values but the recording's own quietest windows
  (:func:`calibrate_stillness`: the ``floor_percentile`` of the per-window terms). A phone
  whose data were smoothed (a 10 Hz logger with a 1 Hz low-pass) gets a lower floor, and so a
  lower threshold, than a 400 Hz phone in a diesel;
- the thresholds are capped at absolute values that lie above idle vibration and below
  driving on any road at the usual phone rates (0.12 m/s², 0.03 rad/s rms), so that a
  recording without any stop cannot teach the detector that driving is rest.

A window passes when each term stays below ``ratio`` times its floor (the capped value).

A rider is not a phone in a holder either. On a scooter's handlebar the rider's sway turns
the phone at rest by 0.01-0.06 rad/s rms (the simulated scooter; at walking pace on the same
drives 0.05-0.07), above the gyroscope's cap, so that no window could ever pass and the speed
filter never saw a stop. Sway is slow (below about 2 Hz); what a rolling wheel adds is
vibration above it. Where the recording's quietest windows pass the accelerometer's cap but
rotate too much for the gyroscope's cap (``ratio * gyro_floor > GYRO_CAP_RPS`` with
``accel_floor < ACCEL_CAP_MPS2``: standing, and turning, which only a rider does; a floor
just under the cap leaves a threshold at the floor itself, which hardly any rest window
passes: the simulated scooter's d031 and d059, floors of 0.030 rad/s, saw none of their
stops while the switch waited for the floor to pass the cap), the
rotation term is taken from the angular rate high-passed at :data:`SWAY_HP_HZ`, with its own
floor (``gyro_hp_tol``), at :data:`SWAY_MIN_RATE_HZ` and above only (lower, the high-pass
would reach into the sway's own band). A car is not switched: at rest its gyroscope floor lies near
0.002 rad/s (16 simulated drives) and 0.003-0.04 on the five real Győr exports, whose
quietest windows of their first minute (0.11-0.40 m/s²) are driving, not standing: none of
them is switched, over its first minute or its whole length.

What this cannot know is kinematics: a smooth cruise on a low-passed signal looks like rest.
The speed filter that consumes the flags (:class:`strapdown.speed_filter.SpeedFilter`)
therefore believes a flag only where standing is plausible: its predicted speed is low and
the forward specific force has not changed between the last second and the one before.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["StillnessModel", "calibrate_stillness", "stillness_terms", "detect_stationary"]

#: never believe a noise floor above these rms values (idle vibration lies below them,
#: driving on any road at phone rates above; see the module docstring)
ACCEL_CAP_MPS2 = 0.12
GYRO_CAP_RPS = 0.03
#: nor below these: the quantisation and noise of any phone accelerometer and gyroscope
ACCEL_MIN_MPS2 = 0.004
GYRO_MIN_RPS = 0.0008
#: the high-pass of the angular rate where a rider's sway is seen at rest (module docstring),
#: Hz (at most 0.4 of the sampling rate); a causal Butterworth of order 2
SWAY_HP_HZ = 5.0
#: the lowest sampling rate at which the sway's test is made: its high-pass then lies at 4 Hz,
#: twice the sway's band; below, the plain test stays (and a swaying rider's stops go unseen)
SWAY_MIN_RATE_HZ = 10.0


def sway_highpass(rate_hz: float):
    """The causal high-pass (second-order sections) of :data:`SWAY_HP_HZ` at ``rate_hz``."""
    from scipy import signal

    return signal.butter(2, min(SWAY_HP_HZ, 0.4 * rate_hz), "highpass", fs=rate_hz, output="sos")


class StillnessModel(NamedTuple):
    """The thresholds of :func:`detect_stationary`, from one recording."""

    accel_tol: float   #: rms of ``a - g u`` over a window that counts as still, m/s²
    gyro_tol: float    #: rms of ``ω`` over a window that counts as still, rad/s
    window_s: float    #: window length, s
    accel_floor: float  #: the recording's quietest accelerometer windows, m/s² rms
    gyro_floor: float   #: the recording's quietest gyroscope windows, rad/s rms
    #: rms of the high-passed ``ω`` (:func:`sway_highpass`) over a still window, rad/s, where a
    #: rider's sway rules out the plain gyroscope test (module docstring); NaN: the plain test
    gyro_hp_tol: float = float("nan")

    @property
    def sway(self) -> bool:
        """Whether the rotation term is the high-passed angular rate (a rider's sway)."""
        return bool(np.isfinite(self.gyro_hp_tol))

    @classmethod
    def fixed(cls, window_s: float = 1.0) -> "StillnessModel":
        """The capped thresholds, for a recording too short to calibrate on."""
        return cls(ACCEL_CAP_MPS2, GYRO_CAP_RPS, window_s, np.nan, np.nan)


def _window_len(rate_hz: float, window_s: float) -> int:
    return max(3, int(round(window_s * rate_hz)))


def stillness_terms(accel_b, gyro_b, w: int):
    """Per centred window of ``w`` samples: mean ``|a - g u|²`` (m²/s⁴) and mean ``|ω|²``
    (rad²/s²), shape (n,) each (the first and last windows are shortened to the data).

    With ``g`` taken as the window's own ``|mean(a)|``, ``mean |a - g u|² = mean |a|² -
    |mean a|²``: the window's total variance over its three axes, first order in vibration
    in any direction (the variance of the norm alone misses horizontal shakes).
    """
    a = np.asarray(accel_b, float)
    wv = np.asarray(gyro_b, float)
    n = a.shape[0]
    half = (w - 1) // 2
    lo = np.clip(np.arange(n) - (w - 1 - half), 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    cnt = (hi - lo).astype(float)

    def csum(x):
        return np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])

    s1 = csum(a)
    s2 = csum(np.sum(a * a, axis=1))
    sw = csum(np.sum(wv * wv, axis=1))
    mean_a = (s1[hi] - s1[lo]) / cnt[:, None]
    var_a = np.maximum((s2[hi] - s2[lo]) / cnt - np.sum(mean_a ** 2, axis=1), 0.0)
    return var_a, (sw[hi] - sw[lo]) / cnt


def calibrate_stillness(time_s, accel_b, gyro_b, *, window_s: float = 1.0, ratio: float = 3.0,
                        floor_percentile: float = 1.0) -> StillnessModel:
    """The detector's thresholds from a recording's own quietest windows.

    ``floor_percentile`` of the per-window rms (of ``a - g u`` and of ``ω``) is taken as the
    noise at rest; a window is still when both stay below ``ratio`` times that, capped at
    :data:`ACCEL_CAP_MPS2` and :data:`GYRO_CAP_RPS`. Shorter than 10 windows: the caps.
    """
    t = np.asarray(time_s, float)
    if t.size < 2 or not t[-1] > t[0]:
        raise ValueError("at least 2 samples over a positive time span are needed")
    if not (np.all(np.isfinite(accel_b)) and np.all(np.isfinite(gyro_b))):
        raise ValueError("the accelerometer or gyroscope samples hold NaN or inf")
    rate = (t.size - 1) / (t[-1] - t[0])
    w = _window_len(rate, window_s)
    if t.size < 10 * w:
        return StillnessModel.fixed(window_s)
    va, vw = stillness_terms(accel_b, gyro_b, w)
    # whole windows only, as the detector counts them
    half = (w - 1) // 2
    whole = slice(w - 1 - half, va.size - half)
    va, vw = va[whole], vw[whole]
    fa = float(np.sqrt(np.percentile(va, floor_percentile)))
    fw = float(np.sqrt(np.percentile(vw, floor_percentile)))
    tol_a = float(np.clip(ratio * fa, ACCEL_MIN_MPS2 * ratio, ACCEL_CAP_MPS2))
    tol_w = float(np.clip(ratio * fw, GYRO_MIN_RPS * ratio, GYRO_CAP_RPS))
    tol_hp = float("nan")
    if ratio * fw > GYRO_CAP_RPS and fa < ACCEL_CAP_MPS2 and rate >= SWAY_MIN_RATE_HZ:
        # at rest, and turning: a rider's sway (module docstring); the floor of the high-passed
        # rate over the windows quiet in acceleration (those that could be rest)
        _, vh = stillness_terms(accel_b, _highpassed(gyro_b, rate), w)
        vh = vh[whole]
        quiet = va < tol_a ** 2
        fh = float(np.sqrt(np.percentile(vh[quiet] if quiet.any() else vh, floor_percentile)))
        tol_hp = float(np.clip(ratio * fh, GYRO_MIN_RPS * ratio, GYRO_CAP_RPS))
    return StillnessModel(tol_a, tol_w, float(window_s), fa, fw, tol_hp)


def sway_initial_state(sos, first_gyro) -> np.ndarray:
    """The high-pass's state as if ``first_gyro`` (shape (3,)) had always been its input, so that
    the gyroscope's bias does not enter as a step at the start; shape (n_sections, 2, 3)."""
    from scipy import signal

    return signal.sosfilt_zi(sos)[:, :, None] * np.asarray(first_gyro, float)[None, None, :]


def _highpassed(gyro_b, rate_hz: float) -> np.ndarray:
    from scipy import signal

    g = np.asarray(gyro_b, float)
    if g.shape[0] == 0:
        return g
    sos = sway_highpass(rate_hz)
    return signal.sosfilt(sos, g, axis=0, zi=sway_initial_state(sos, g[0]))[0]


def still_windows(accel_b, gyro_b, rate_hz: float, model: StillnessModel) -> np.ndarray:
    """The SHOE test per centred window, before the run-length rule, shape (n,) bool."""
    w = _window_len(rate_hz, model.window_s)
    if model.sway:
        va, vw = stillness_terms(accel_b, _highpassed(gyro_b, rate_hz), w)
        ok = (va < model.accel_tol ** 2) & (vw < model.gyro_hp_tol ** 2)
    else:
        va, vw = stillness_terms(accel_b, gyro_b, w)
        ok = (va < model.accel_tol ** 2) & (vw < model.gyro_tol ** 2)
    # only whole windows count, as in the streaming detector
    half = (w - 1) // 2
    ok[:w - 1 - half] = False
    if half:
        ok[-half:] = False
    return ok


def detect_stationary(time_s, accel_b, gyro_b, *, model: StillnessModel | None = None,
                      min_duration_s: float = 1.0, margin_s: float = 0.5) -> np.ndarray:
    """Samples at which the vehicle stands still, shape (n,) bool.

    A sample is stationary when its centred window passes the SHOE test with the thresholds
    of ``model`` (None: :func:`calibrate_stillness` on these samples) for at least
    ``min_duration_s`` in a row, less ``margin_s`` at both ends of each run. The margins
    matter: a car creeping off at walking pace barely vibrates, and a zero-velocity update
    there would teach the filter a false accelerometer bias.
    """
    t = np.asarray(time_s, float)
    if t.size < 2:
        raise ValueError("at least 2 samples are needed")
    fs = (t.size - 1) / (t[-1] - t[0])
    if model is None:
        model = calibrate_stillness(t, accel_b, gyro_b)
    still = still_windows(accel_b, gyro_b, fs, model)
    d = np.diff(np.concatenate([[0], still.astype(int), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    out = np.zeros_like(still)
    need = int(round(min_duration_s * fs))
    margin = int(round(margin_s * fs))
    for a, b in zip(starts, ends):
        if b - a >= need + 2 * margin:
            out[a + margin:b - margin] = True
    return out
