#!/usr/bin/env python3
"""The paper's Fig. 10 (Sec. 5): roll and yaw rate of the raw grid path against the flatness references, for
Cases 1 and 2.

    python tools/fig10.py                  # writes fig10.png and prints the table of docs/flatness.md
    python tools/fig10.py --out /tmp/f.png

For each case (``planner.model = "paper"``), the first plan the loop flies (its waypoints: cell centres) is taken
from a 1-s run of the scenario, and three roll / yaw-rate histories are computed from the same plan and the
scenario's start (position, heading, level):

- the raw grid path, flown as a polyline at speed V: each corner's heading change is spread over one layer
  (``planner.step_s``, the paper's basic action) centred on the corner, i.e. a yaw rate of dpsi / step_s there and
  zero elsewhere, and the roll a pure grid path would need, atan(V yaw_rate / g) (Eq. 25);
- the paper reference (``controller.reference = "paper"``: Eq. 27 heading transitions timed by Eq. 35);
- the guidance reference (``controller.reference = "guidance"``, the default).

Both references are built at the loop's reference roll limit (``controller.reference_max_roll_deg``). The plots show
the roll limit (``controller.max_roll_deg``) and the yaw-rate limit g tan(phi_max) / V as horizontal lines.
"""

from __future__ import annotations

import argparse
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uavcosim import load_scenario, replace, simulate  # noqa: E402
from uavcosim.airframe import G_MPS2  # noqa: E402
from uavcosim.claims import fig10_histories  # noqa: E402
from uavcosim.resources import scenario_path  # noqa: E402

CASES = ("case1_static", "case2_tracking")
DT = 0.01


def first_plan(case: str):
    """(scenario with planner.model = "paper", the first plan's waypoints (N, 2) m)."""
    sc = replace(load_scenario(scenario_path(case)), **{"planner.model": "paper"})
    r = simulate(replace(sc, duration_s=1.0), plant="simplified", progress=False)
    return sc, np.asarray(r.plans[0].waypoints_m, dtype=float)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="fig10.png", help="the PNG to write (default fig10.png)")
    args = ap.parse_args(argv)
    fig, axes = plt.subplots(2, len(CASES), figsize=(7 * len(CASES), 7.5), sharex="col", squeeze=False)
    rows = ["| case | path | peak roll (°) | peak yaw rate (°/s) | roll ≤ limit | yaw rate ≤ limit |",
            "|---|---|---|---|---|---|"]
    style = {"raw grid path": dict(color="0.6", lw=0.9), "paper reference": dict(color="C3", lw=1.6),
             "guidance reference": dict(color="C0", lw=1.6)}
    for c, case in enumerate(CASES):
        sc, wp = first_plan(case)
        V = sc.uav.speed_mps
        roll_lim = math.radians(sc.controller.max_roll_deg)
        rate_lim = G_MPS2 * math.tan(roll_lim) / V
        ax_r, ax_y = axes[0, c], axes[1, c]
        for name, (t, roll, rate) in fig10_histories(sc, wp, DT).items():
            ax_r.plot(t, np.degrees(roll), label=name, **style[name])
            ax_y.plot(t, np.degrees(rate), label=name, **style[name])
            pr, py = float(np.max(np.abs(roll))), float(np.max(np.abs(rate)))
            ok_r, ok_y = pr <= roll_lim + 1e-9, py <= rate_lim * (1 + 1e-9)
            rows.append(f"| {case} | {name} | {math.degrees(pr):.1f} | {math.degrees(py):.1f} "
                        f"| {'yes' if ok_r else 'no'} | {'yes' if ok_y else 'no'} |")
        for ax, lim, unit in ((ax_r, math.degrees(roll_lim), "roll limit"),
                              (ax_y, math.degrees(rate_lim), "yaw-rate limit g tan(φ_max)/V")):
            ax.axhline(lim, color="k", ls="--", lw=0.8, label=unit)
            ax.axhline(-lim, color="k", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
        ax_r.set_title(f"{case} (planner.model = paper, first plan: {len(wp)} cells)")
        ax_r.set_ylabel("roll (°)")
        ax_y.set_ylabel("yaw rate (°/s)")
        ax_y.set_xlabel("time (s)")
        ax_r.set_ylim(-90, 90)
        ax_y.set_ylim(-100, 100)
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print("\n".join(rows))
    print(f"\n(figure: {args.out})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
