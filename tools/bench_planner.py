#!/usr/bin/env python3
"""Run the planner benchmark (same as ``uavcosim bench planner --out FILE.json``).

    python tools/bench_planner.py --out runs/bench_planner.json [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uavcosim.bench.planner import run_planner_bench


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench_planner.json"), help="JSON rows to write")
    ap.add_argument("--quick", action="store_true", help="tiny grids only (smoke test)")
    args = ap.parse_args()
    run_planner_bench(args.out, quick=args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
