"""Campaigns: named scenarios of many drives of one route, written as phyphox exports.

A campaign directory holds::

    manifest.json           scenario, seed, version, the drives and their split
    route.csv               the route as latitude, longitude
    drives/<id>/            one phyphox export per drive (dialects and platforms vary)
    drives/<id>_truth.csv   time, along-track distance, latitude, longitude, speed (10 Hz)

Campaigns are reproducible from (scenario, seed, route): every random draw comes from a
``numpy.random.SeedSequence`` spawned in a fixed order. A finished campaign is cached on
disk and reused when asked again with the same key.
"""
from __future__ import annotations

import csv
import hashlib
import json
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..io.phyphox import DIALECTS, read_phyphox, write_phyphox
from ..route import Route
from .drive import DriveTruth, simulate_drive
from .driver import draw_driver, draw_traffic
from .geometry import city_route, geometry_of, scooter_route
from .phone import draw_mounting, draw_phone
from .road import draw_vertical_profile, make_road
from .vehicle import draw_car, draw_scooter

__all__ = ["Scenario", "SCENARIOS", "Campaign", "DriveRecord", "make_campaign", "load_campaign",
           "read_truth", "SIM_VERSION", "World", "campaign_world"]

#: Bumped whenever the simulator's output changes, so that stale caches are not reused.
SIM_VERSION = "10"


@dataclass(frozen=True)
class Scenario:
    """A named campaign layout."""

    name: str
    kind: str                       # 'car' or 'scooter'
    route_length_m: float
    drives_per_vehicle: tuple       # one entry per vehicle
    rate_hz: tuple                  # nominal IMU rate per phone
    phone_of_vehicle: tuple         # which phone rides in each vehicle
    n_val_per_vehicle: int = 1
    n_test_per_vehicle: int = 1
    device_models: tuple = ("SM-A217F",)

    def __post_init__(self):
        if self.kind not in ("car", "scooter"):
            raise ValueError(f"Scenario.kind must be 'car' or 'scooter' (got {self.kind!r})")
        if len(self.phone_of_vehicle) != len(self.drives_per_vehicle):
            raise ValueError("phone_of_vehicle needs one entry per vehicle")

    @property
    def n_drives(self) -> int:
        return int(sum(self.drives_per_vehicle))


SCENARIOS: dict[str, Scenario] = {
    # the paper's car campaign: 49 drives in 10 cars, Galaxy A21s at 200 Hz, 5919 m
    "car": Scenario("car", "car", 5919.0, (5,) * 9 + (4,), (200.0,), (0,) * 10),
    # the paper's scooter campaign: 63 drives by 2 riders on 2 phones at 420 Hz, 917 m;
    # 8 validation and 8 test drives, 4 of each per rider
    "scooter": Scenario("scooter", "scooter", 917.0, (32, 31), (420.0, 420.0), (0, 1),
                        n_val_per_vehicle=4, n_test_per_vehicle=4,
                        device_models=("SM-S901B", "DN2103")),
    "car-quick": Scenario("car-quick", "car", 1500.0, (4, 4, 4, 4), (100.0,), (0,) * 4),
    # one car, as a user who trains on their own car's drives: 20 drives of the car route,
    # 14 to train, 2 to tune, 4 to test
    "car-one": Scenario("car-one", "car", 5919.0, (20,), (200.0,), (0,), n_val_per_vehicle=2,
                        n_test_per_vehicle=4),
    "scooter-quick": Scenario("scooter-quick", "scooter", 400.0, (4, 4), (200.0, 200.0), (0, 1),
                              device_models=("SM-S901B", "DN2103")),
}


@dataclass
class DriveRecord:
    drive_id: str
    vehicle: str
    split: str
    export: str          # path relative to the campaign directory
    truth: str
    dialect: str
    platform: str
    meta: dict = field(default_factory=dict)


@dataclass
class Campaign:
    """A campaign on disk."""

    root: Path
    scenario: str
    seed: int
    route: Route
    drives: list

    def split(self, name: str) -> list:
        return [d for d in self.drives if d.split == name]

    def recording(self, drive: DriveRecord):
        return read_phyphox(self.root / drive.export)

    def truth(self, drive: DriveRecord) -> DriveTruth:
        return read_truth(self.root / drive.truth)


def _source_digest() -> str:
    """A digest of the simulator's own source files: a changed constant (a feature's rate,
    say) makes a new cache key even where SIM_VERSION was not bumped, so that a cache never
    hands back drives of an older simulator."""
    d = hashlib.sha1()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        d.update(f.name.encode())
        d.update(f.read_bytes())
    return d.hexdigest()[:12]


def _key(scenario: Scenario, seed: int, n_drives: int | None, route_points) -> str:
    h = hashlib.sha1(json.dumps([asdict(scenario), seed, n_drives, SIM_VERSION, _source_digest(),
                                 None if route_points is None else np.round(route_points, 7).tolist()],
                                sort_keys=True).encode()).hexdigest()[:10]
    return f"{scenario.name}-s{seed}-{h}"


def write_truth(truth: DriveTruth, path: Path) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "s_m", "lat_deg", "lon_deg", "speed_mps"])
        for row in zip(truth.time_s, truth.s_m, truth.lat_deg, truth.lon_deg, truth.speed_mps):
            w.writerow([f"{row[0]:.3f}", f"{row[1]:.3f}", f"{row[2]:.8f}", f"{row[3]:.8f}", f"{row[4]:.3f}"])


def read_truth(path) -> DriveTruth:
    """Read a truth file written by the simulator."""
    path = Path(path)
    try:
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable truth file ({exc})") from None
    if a.shape[1] != 5:
        raise ValueError(f"{path}: expected 5 columns (time_s, s_m, lat_deg, lon_deg, speed_mps), "
                         f"got {a.shape[1]}")
    return DriveTruth(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])


def _simulate_one(shared, args):
    """Worker: simulate one drive (the caller writes it)."""
    (vehicle, driver, phone, mount, seed, start, model) = args
    geom, road, traffic = shared
    rng_d = np.random.default_rng(seed)
    return simulate_drive(geom, road, traffic, vehicle, driver, phone, mount.jittered(rng_d), rng_d,
                          start_unix_s=start, device_model=model)


class World(NamedTuple):
    """What a campaign's drives share: the route, its surface and traffic, the fleet."""

    route: Route
    geom: object
    road: object
    traffic: object
    phones: list
    vehicles: list
    drivers: list
    mounts: list
    drive_seeds: np.random.SeedSequence   #: spawns one seed per drive, in campaign order


def campaign_world(scenario: str | Scenario, *, seed: int = 0, route: Route | None = None) -> World:
    """The route, road, traffic and fleet of a campaign, drawn exactly as
    :func:`make_campaign` draws them (for drives of one's own on the same world, such as
    :func:`fusion.sim.detour.simulate_detour`)."""
    sc = SCENARIOS[scenario] if isinstance(scenario, str) else scenario
    ss = np.random.SeedSequence(seed)
    # (the grade has a stream of its own: the rest of the world is drawn as before it)
    s_route, s_road, s_fleet, s_drives, s_grade = ss.spawn(5)
    rng = np.random.default_rng(s_route)
    if route is None:
        if sc.kind == "car":
            route, inter = city_route(rng, sc.route_length_m)
        else:
            route, inter = scooter_route(rng, sc.route_length_m)
        geom = geometry_of(route, intersections_m=inter)
    else:
        geom = geometry_of(route)
    rng_road = np.random.default_rng(s_road)
    road = make_road(route.length_m, rng_road, kind="city" if sc.kind == "car" else "scooter",
                     sidewalk_fraction=0.0 if sc.kind == "car" else 0.6,
                     intersections_m=geom.intersections_m)
    traffic = draw_traffic(geom, rng_road, sc.kind)
    road = replace(road, vertical=draw_vertical_profile(route.length_m, np.random.default_rng(s_grade)))
    rng_fleet = np.random.default_rng(s_fleet)
    n_phones = max(sc.phone_of_vehicle) + 1
    phones = [draw_phone(rng_fleet, sc.rate_hz[i % len(sc.rate_hz)], name=f"phone{i}") for i in range(n_phones)]
    vehicles, drivers, mounts = [], [], []
    for v in range(len(sc.drives_per_vehicle)):
        vehicles.append(draw_car(rng_fleet, f"car{v}") if sc.kind == "car"
                        else draw_scooter(rng_fleet, f"scooter{v}"))
        drivers.append(draw_driver(rng_fleet, sc.kind, f"driver{v}"))
        mounts.append(draw_mounting(rng_fleet, sc.kind))
    return World(route, geom, road, traffic, phones, vehicles, drivers, mounts, s_drives)


def make_campaign(scenario: str | Scenario, out_dir, *, seed: int = 0, n_drives: int | None = None,
                  route: Route | None = None, progress: bool = True, reuse: bool = True,
                  n_jobs: int = 1, scheduler: str | None = None) -> Campaign:
    """Simulate a campaign into ``out_dir`` (or reuse a finished one there).

    Parameters
    ----------
    scenario : str or Scenario
        A name from :data:`SCENARIOS` or a Scenario.
    out_dir : path
        Parent folder; the campaign goes to a sub-folder named after its cache key.
    seed : int
    n_drives : int, optional
        Simulate only the first ``n_drives`` drives (in campaign order).
    route : Route, optional
        A route of the user's (default: the scenario's own, drawn from the seed).
    n_jobs : int
        Drives simulated in parallel processes (-1: one per CPU). The result does not depend
        on it: every drive has its own seed.
    scheduler : str, optional
        Simulate on a dask.distributed cluster instead (an address, or ``'local:N'``; see
        :mod:`fusion.parallel`); the drives come back here to be written.
    """
    sc = SCENARIOS[scenario] if isinstance(scenario, str) else scenario
    if isinstance(scenario, str) and scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose from {sorted(SCENARIOS)}")
    pts = None if route is None else np.column_stack([route.lat_deg, route.lon_deg])
    root = Path(out_dir) / _key(sc, seed, n_drives, pts)
    if reuse and (root / "manifest.json").is_file():
        c = load_campaign(root)
        if c.scenario == sc.name and c.seed == seed:
            return c
    if root.exists():
        shutil.rmtree(root)
    tmp = root.with_name(root.name + ".part")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "drives").mkdir(parents=True)
    w = campaign_world(sc, seed=seed, route=route)
    route, geom, road, traffic = w.route, w.geom, w.road, w.traffic
    phones, vehicles, drivers, mounts, s_drives = w.phones, w.vehicles, w.drivers, w.mounts, w.drive_seeds
    with open(tmp / "route.csv", "w", encoding="utf-8") as fh:
        fh.write("lat,lon\n" + "\n".join(f"{a:.8f},{b:.8f}" for a, b in zip(route.lat_deg, route.lon_deg)))
    plan = []
    for v, n in enumerate(sc.drives_per_vehicle):
        for k in range(n):
            split = ("test" if k >= n - sc.n_test_per_vehicle else
                     "val" if k >= n - sc.n_test_per_vehicle - sc.n_val_per_vehicle else "train")
            plan.append((v, k, split))
    drive_seeds = s_drives.spawn(len(plan))
    if n_drives is not None:
        plan = plan[:n_drives]
    dialects = sorted(DIALECTS)
    jobs, records = [], []
    for i, (v, k, split) in enumerate(plan):
        did = f"d{i:03d}-{vehicles[v].name}-{k}"
        dialect = dialects[i % len(dialects)]
        platform = "ios" if i % 2 == 0 else "android"
        pidx = sc.phone_of_vehicle[v]
        jobs.append((vehicles[v], drivers[v], phones[pidx], mounts[v],
                     drive_seeds[i], 1.7e9 + 86400.0 * i, sc.device_models[pidx % len(sc.device_models)]))
        records.append(DriveRecord(did, vehicles[v].name, split, f"drives/{did}", f"drives/{did}_truth.csv",
                                   dialect, platform, {}))
    from ..parallel import parallel_map

    def write(i, drive):      # as each drive arrives, so that they are not all held in memory
        rec = records[i]
        write_phyphox(drive.recording, tmp / rec.export, dialect=rec.dialect, platform=rec.platform)
        write_truth(drive.truth, tmp / rec.truth)
        rec.meta = drive.meta

    parallel_map(_simulate_one, jobs, shared=(geom, road, traffic), n_jobs=n_jobs, scheduler=scheduler,
                 progress=progress, desc=f"simulating {sc.name}", consume=write)
    manifest = {"scenario": sc.name, "seed": seed, "sim_version": SIM_VERSION, "n_drives": n_drives,
                "scenario_spec": asdict(sc), "route_length_m": route.length_m, "route_name": route.name,
                "vehicles": [asdict(x) for x in vehicles], "drivers": [asdict(x) for x in drivers],
                "phones": [asdict(x) for x in phones],
                "mountings": [{"rotvec_vb": m.rot_vb.as_rotvec().tolist(), "holder_hz": m.holder_hz,
                               "holder_zeta": m.holder_zeta, "handlebar": m.handlebar} for m in mounts],
                "road": {"stretch_class": road.stretch_class, "n_features": len(road.features)},
                "drives": [asdict(r) for r in records]}
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1, default=float), encoding="utf-8")
    tmp.rename(root)
    return load_campaign(root)


def load_campaign(root) -> Campaign:
    """Open a campaign directory written by :func:`make_campaign`."""
    root = Path(root)
    mf = root / "manifest.json"
    if not mf.is_file():
        raise FileNotFoundError(f"{root}: no manifest.json (not a finished campaign)")
    m = json.loads(mf.read_text(encoding="utf-8"))
    route = Route.from_file(root / "route.csv", name=m.get("route_name", "route"))
    drives = [DriveRecord(**d) for d in m["drives"]]
    return Campaign(root, m["scenario"], m["seed"], route, drives)
