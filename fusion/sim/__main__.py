"""``python -m fusion.sim --scenario car --out DIR [--drives N] [--seed S] [--route FILE]``."""
from __future__ import annotations

import argparse

from .campaign import SCENARIOS, make_campaign


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion.sim", description=__doc__)
    ap.add_argument("--scenario", default="car-quick", choices=sorted(SCENARIOS))
    ap.add_argument("--out", required=True, help="folder for the campaign (a sub-folder is made)")
    ap.add_argument("--drives", type=int, default=None, help="simulate only the first N drives")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--route", default=None,
                    help="your own route: a CSV of latitude,longitude points or a GeoJSON LineString")
    ap.add_argument("--no-reuse", action="store_true", help="simulate again even if cached")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    route = None
    if a.route:
        from ..route import Route

        route = Route.from_file(a.route)
    c = make_campaign(a.scenario, a.out, seed=a.seed, n_drives=a.drives, route=route,
                      progress=not a.quiet, reuse=not a.no_reuse)
    print(f"{c.root}: {len(c.drives)} drives of {c.route.length_m:.0f} m "
          f"({len(c.split('train'))} train, {len(c.split('val'))} val, {len(c.split('test'))} test)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
