#!/usr/bin/env python3
"""Regenerate the golden traces in tests/data/ for both plants (run after a deliberate model change).

    python tools/regen_golden.py            # all cases, both plants
    python tools/regen_golden.py case1      # one case (also: replan, the closed-loop case)
"""

from __future__ import annotations

import sys
from pathlib import Path

from uavcosim import load_scenario
from uavcosim.golden import CLOSED_LOOP_CASES, GOLDEN_CASES, closed_loop_golden_run, golden_run, write_trace

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    cases = argv or [*GOLDEN_CASES, *CLOSED_LOOP_CASES]
    for case in cases:
        closed = case in CLOSED_LOOP_CASES
        sc = load_scenario(ROOT / (CLOSED_LOOP_CASES[case] if closed else GOLDEN_CASES[case]))
        for plant in ("simplified", "jsbsim"):
            out = ROOT / "tests" / "data" / f"golden_{case}_{plant}.csv"
            ch = closed_loop_golden_run(sc, plant)[0] if closed else golden_run(sc, plant)
            write_trace(out, ch)
            print(f"{out.relative_to(ROOT)}: {len(ch['t_s'])} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
