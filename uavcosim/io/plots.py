"""Figures of a closed-loop run, as the paper's Figures 10, 11, 14 and 15 show them (x right, y up)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

__all__ = ["plot_run", "draw_world", "save_figure"]


def save_figure(fig, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close ``fig``; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_world(ax, sc, *, label: bool = True) -> None:
    """Forbidden rectangles, grid extent, start and target on ``ax`` (metres)."""
    w, h = sc.grid.extent_m
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, ls=":", lw=0.8, ec="0.5"))
    for n, r in enumerate(sc.forbidden):
        ax.add_patch(Rectangle(r.min_m, r.max_m[0] - r.min_m[0], r.max_m[1] - r.min_m[1], fc="0.55", ec="k",
                               lw=0.6, label="forbidden" if (label and n == 0) else None))
    ax.plot(*sc.uav.position_m, "go", ms=6, label="start" if label else None)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, north)")
    ax.set_ylabel("y (m, east)")


def plot_run(result, out_dir: str | Path) -> list[Path]:
    """Write trajectory.png, separation.png, attitude.png, deflections.png; returns their paths."""
    out = Path(out_dir)
    sc, ch, s = result.scenario, result.channels, result.summary
    t = ch["t_s"]
    paths: list[Path] = []
    n_intr = len(sc.intruders)

    # Fig. 10: trajectory, obstacles, intruders, raw grid path vs smoothed path (inset)
    fig, (ax, ins) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [3, 1]})
    draw_world(ax, sc)
    for j in range(n_intr):
        ax.plot(ch[f"intruder{j}_x_m"], ch[f"intruder{j}_y_m"], "m--", lw=1, label="intruder" if j == 0 else None)
        ax.plot(ch[f"intruder{j}_x_m"][-1], ch[f"intruder{j}_y_m"][-1], "m>", ms=6)
    ax.plot(ch["target_x_m"], ch["target_y_m"], "c-", lw=1)
    ax.plot(ch["target_x_m"][-1], ch["target_y_m"][-1], "r*", ms=12, label="target")
    if result.plans:
        wp = np.asarray(result.plans[0].waypoints_m)
        ax.plot(wp[:, 0], wp[:, 1], "k.-", lw=0.8, ms=3, label="grid path (first plan)")
    ax.plot(ch["x_ref_m"], ch["y_ref_m"], "b-", lw=0.8, alpha=0.6, label="reference (flatness)")
    ax.plot(ch["x_m"], ch["y_m"], "r-", lw=1.5, label=f"flown ({s.plant})")
    ax.set_title(f"{sc.name}: {s.outcome}, min separation "
                 f"{'-' if s.min_intruder_separation_m is None else f'{s.min_intruder_separation_m:.0f} m'}")
    ax.legend(loc="best", fontsize=8)
    if result.plans:  # the paper's inset: the first seconds, grid path against the smoothed path
        wp = np.asarray(result.plans[0].waypoints_m)
        k = min(len(wp) - 1, 12)
        draw_world(ins, sc, label=False)
        ins.plot(wp[: k + 1, 0], wp[: k + 1, 1], "k.-", lw=0.8, ms=4, label="grid path")
        ins.plot(ch["x_ref_m"], ch["y_ref_m"], "b-", lw=0.8, label="reference")
        ins.plot(ch["x_m"], ch["y_m"], "r-", lw=1.2, label="flown")
        lo, hi = wp[: k + 1].min(axis=0) - 60, wp[: k + 1].max(axis=0) + 60
        span = max(hi - lo) / 2
        mid = (lo + hi) / 2
        ins.set_xlim(mid[0] - span, mid[0] + span)
        ins.set_ylim(mid[1] - span, mid[1] + span)
        ins.set_title("first plan: grid vs smoothed", fontsize=9)
        ins.legend(fontsize=7)
    else:
        ins.set_axis_off()
    paths.append(save_figure(fig, out / "trajectory.png"))

    # Fig. 11: separation to intruders and distance to target
    fig, ax = plt.subplots(figsize=(8, 4))
    for j in range(n_intr):
        sep = np.hypot(ch[f"intruder{j}_x_m"] - ch["x_m"], ch[f"intruder{j}_y_m"] - ch["y_m"])
        ax.plot(t, sep, label=f"separation to intruder {j}")
    ax.plot(t, np.hypot(ch["target_x_m"] - ch["x_m"], ch["target_y_m"] - ch["y_m"]), label="distance to target")
    ax.axhline(sc.planner.safety_distance_m, color="r", ls="--", lw=0.8, label="safety distance")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    paths.append(save_figure(fig, out / "separation.png"))

    # Fig. 14: roll and yaw, reference and actual
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axs[0].plot(t, ch["roll_ref_deg"], "b--", label="roll reference")
    axs[0].plot(t, ch["roll_deg"], "r-", lw=1, label="roll")
    axs[0].axhline(sc.controller.max_roll_deg, color="k", ls=":", lw=0.8)
    axs[0].axhline(-sc.controller.max_roll_deg, color="k", ls=":", lw=0.8)
    axs[0].set_ylabel("roll (deg)")
    axs[1].plot(t, np.unwrap(np.radians(ch["yaw_ref_deg"])) * 180 / np.pi, "b--", label="yaw reference")
    axs[1].plot(t, np.unwrap(np.radians(ch["yaw_deg"])) * 180 / np.pi, "r-", lw=1, label="yaw")
    axs[1].set_ylabel("yaw (deg)")
    axs[1].set_xlabel("t (s)")
    for a in axs:
        a.legend(fontsize=8)
        a.grid(True, alpha=0.3)
    paths.append(save_figure(fig, out / "attitude.png"))

    # Fig. 15: aileron and rudder with their limits
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for a, name, lim in ((axs[0], "aileron", sc.controller.max_aileron_deg),
                         (axs[1], "rudder", sc.controller.max_rudder_deg)):
        a.plot(t, ch[f"{name}_deg"], lw=1)
        a.axhline(lim, color="r", ls="--", lw=0.8)
        a.axhline(-lim, color="r", ls="--", lw=0.8)
        a.set_ylabel(f"{name} (deg)")
        a.grid(True, alpha=0.3)
    axs[1].set_xlabel("t (s)")
    paths.append(save_figure(fig, out / "deflections.png"))
    return paths
