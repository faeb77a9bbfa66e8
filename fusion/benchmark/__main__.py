"""``python -m fusion.benchmark``: speed and accuracy, measured and written down."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .machine import describe


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion.benchmark", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("strapdown", help="speed of P and of the mechanization (1 h at 200 Hz)")
    p.add_argument("--duration-s", type=float, default=3600.0)
    for sp in sub.choices.values():
        sp.add_argument("--out", type=Path, help="write the results as JSON here")
    args = ap.parse_args(argv)
    machine = describe()
    print(f"machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}")
    if args.command == "strapdown":
        from . import strapdown_speed

        res = strapdown_speed.run(duration_s=args.duration_s)
        print(strapdown_speed.format_table(res))
    else:  # pragma: no cover - argparse refuses unknown commands
        return 2
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"machine": machine, "command": " ".join(sys.argv),
                                        "results": res}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
