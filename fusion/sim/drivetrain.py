"""Engine, wheel and motor vibration that follows speed.

- Car: the inline-4's firing order (2nd engine order, ``f = 2 rpm / 60``) dominates
  (SIMULATION_FACTS.md §6). Warm idle is 650–850 rpm (22–28 Hz); in gear, rpm follows
  speed through the gear ratios and the wheel radius. A wheel's residual imbalance adds a
  once-per-revolution tone.
- E-scooter: the hub motor's electrical frequency (pole pairs per wheel turn).

Amplitudes at the phone were not found in a source (marked ✘ in the facts file); they are
drawn per vehicle from 0.01–0.05 m/s² and checked against the real recordings' 10–30 Hz
band by the realism report.
"""
from __future__ import annotations

import numpy as np

__all__ = ["car_vibration", "scooter_vibration"]


def car_vibration(t, speed, params, rng: np.random.Generator):
    """(vertical, lateral, fore-aft) cabin accelerations, m/s², shape (n,) each."""
    v = np.asarray(speed, float)
    gear = np.searchsorted(np.asarray(params.gear_speeds), v)
    rpm_per = np.asarray(params.rpm_per_mps)[np.clip(gear, 0, len(params.rpm_per_mps) - 1)]
    # idle wanders by a few percent (idle control, accessories switching)
    wander = np.cumsum(rng.normal(0, 1, t.size)) * np.sqrt(np.diff(t, prepend=t[0]))
    wander = 0.03 * (wander - np.convolve(wander, np.ones(101) / 101, mode="same")) / max(np.std(wander), 1e-9)
    rpm = np.maximum(params.idle_rpm * (1 + 0.03 * np.sin(2 * np.pi * 0.2 * t) + wander), v * rpm_per)
    f = 2.0 * rpm / 60.0
    dt = np.diff(t, prepend=t[0])
    phase = 2 * np.pi * np.cumsum(f * dt) + rng.uniform(0, 2 * np.pi)
    amp = params.engine_amp * np.sqrt(rpm / params.idle_rpm)
    # combustion is not perfectly periodic: a slow random amplitude modulation
    mod = 1.0 + 0.2 * np.sin(2 * np.pi * rng.uniform(0.1, 0.5) * t + rng.uniform(0, 6.3))
    vert = amp * mod * np.sin(phase)
    lat = 0.5 * amp * mod * np.sin(phase + rng.uniform(0, 2 * np.pi))
    fwd = 0.3 * amp * mod * np.sin(phase + rng.uniform(0, 2 * np.pi))
    # wheel imbalance, once per revolution (r ~ 0.31 m)
    fw = v / (2 * np.pi * 0.31)
    ph_w = 2 * np.pi * np.cumsum(fw * dt) + rng.uniform(0, 2 * np.pi)
    vert = vert + 0.02 * (v / 14.0) ** 2 * np.sin(ph_w)
    return vert, lat, fwd


def scooter_vibration(t, speed, params, rng: np.random.Generator):
    v = np.asarray(speed, float)
    dt = np.diff(t, prepend=t[0])
    f = v / (2 * np.pi * params.wheel_radius) * params.motor_poles
    phase = 2 * np.pi * np.cumsum(f * dt) + rng.uniform(0, 2 * np.pi)
    amp = params.motor_amp * np.clip(v / 5.0, 0.0, 1.5)
    vert = amp * np.sin(phase)
    lat = 0.6 * amp * np.sin(phase + 1.3)
    fwd = 0.4 * amp * np.sin(phase + 2.1)
    return vert, lat, fwd
