from pathlib import Path

import numpy as np
import pytest

from fusion import GnssTrack, Recording

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
GYOR = SHARED / "data" / "phyphox-car-gyor"


def make_recording(rng: np.random.Generator, *, duration_s=5.0, rate_hz=100.0, gnss=True,
                   pauses=()) -> Recording:
    """A small recording with jittered, independent accelerometer and gyroscope clocks."""
    n = int(duration_s * rate_hz)
    ta = np.cumsum(np.full(n, 1.0 / rate_hz) + rng.uniform(-1e-4, 1e-4, n)) - 1.4e-3
    tg = np.cumsum(np.full(n - 3, 1.0 / rate_hz) + rng.uniform(-1e-4, 1e-4, n - 3)) + 2e-3
    acc = rng.normal(0, 0.3, (n, 3)) + [0.0, 0.0, 9.81]
    gyr = rng.normal(0, 0.02, (n - 3, 3))
    g = None
    if gnss:
        tf = np.arange(0.0, duration_s, 1.0)
        k = tf.size
        g = GnssTrack(tf, 47.68 + 1e-5 * np.arange(k), 17.65 + 2e-5 * np.arange(k),
                      np.full(k, 110.0), np.where(np.arange(k) == 0, np.nan, 5.0),
                      np.where(np.arange(k) == 0, np.nan, 45.0), np.full(k, 6.5), np.full(k, 6.5))
    return Recording(ta, acc, tg, gyr, g, {"deviceModel": "TestPhone"}, 1767437012.314, pauses)


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)


@pytest.fixture
def recording(rng):
    return make_recording(rng)


def require_gyor():
    if not GYOR.is_dir():
        pytest.skip(f"real phyphox recordings not found at {GYOR}")
    return GYOR


# ---------------------------------------------------------------------------- simulated data
TINY = None


def tiny_scenario():
    from fusion.sim.campaign import Scenario

    return Scenario("tiny", "car", 700.0, (3, 3, 3), (100.0,), (0, 0, 0))


@pytest.fixture(scope="session")
def tiny_campaign(tmp_path_factory):
    """9 drives of a 700 m route in 3 cars (1 train... see Scenario), simulated once per session."""
    from fusion.sim import make_campaign

    return make_campaign(tiny_scenario(), tmp_path_factory.mktemp("sim"), seed=3, progress=False, n_jobs=2)


@pytest.fixture(scope="module")
def trained(tiny_campaign):
    """A forest positioner fitted on the tiny campaign's training and validation drives (per module)."""
    from fusion import RoutePositioner
    from segmentors import ForestSegmentor

    c = tiny_campaign
    tr = c.split("train") + c.split("val")
    pos = RoutePositioner(c.route, ForestSegmentor(n_estimators=50, n_jobs=2, random_state=0), n_segments=7)
    pos.fit([c.recording(d) for d in tr], [c.truth(d) for d in tr])
    return c, pos
