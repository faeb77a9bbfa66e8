"""The main job: ``python -m fusion.pipeline`` (what ``bash scripts/main.sh`` runs).

Stages are added as they are built; the job reports what it ran and stops honestly
where the pipeline ends.
"""
from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion.pipeline", description=__doc__)
    ap.parse_args(argv)
    print("vibroloc: the simulator, segmentors and fusion stages are not built yet; "
          "nothing to run beyond the test suite.", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
