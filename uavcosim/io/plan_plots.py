"""Figures of one plan (paper Fig. 7b and 7c): obstacles, optimal actions at layer 0, the path, intruder tracks.

Matplotlib with the Agg backend; x to the right and y up, as the paper's figures draw them; metres.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from uavcosim.io.plots import save_figure  # noqa: E402
from uavcosim.planner.mdp import DI, DJ  # noqa: E402

__all__ = ["plot_plan"]


def _background(ax, sc, result) -> None:
    """Blocked cells at layer 0 (inflated rectangles dark, intruder zones light) and the true rectangles."""
    nx, ny = sc.grid.size
    c = sc.grid.cell_m
    layer0 = np.asarray(result.blocked[0], dtype=bool)
    static = np.asarray(result.static_blocked, dtype=bool)
    img = np.zeros((nx, ny))
    img[layer0 & ~static] = 1.0
    img[static] = 2.0
    ax.imshow(img.T, origin="lower", extent=(0, nx * c, 0, ny * c), interpolation="nearest",
              cmap=ListedColormap(["white", "#f4c7c3", "#9e9e9e"]), vmin=0, vmax=2)
    for n, r in enumerate(sc.forbidden):
        ax.add_patch(Rectangle(r.min_m, r.max_m[0] - r.min_m[0], r.max_m[1] - r.min_m[1], fill=False, ec="k",
                               lw=1.0, label="forbidden (inflated cells grey)" if n == 0 else None))
    ax.set_xlim(0, nx * c)
    ax.set_ylim(0, ny * c)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, north)")
    ax.set_ylabel("y (m, east)")


def _endpoints(ax, result) -> None:
    wp = np.asarray(result.waypoints_m)
    ax.plot(*wp[0], "go", ms=7, label="start")
    tt = np.asarray(result.target_track_m)
    ax.plot(*tt[0], "r*", ms=12, label="target")
    if np.any(tt[-1] != tt[0]):
        ax.plot(tt[:, 0], tt[:, 1], "r:", lw=1.0, label="target (predicted)")


def plot_plan(sc, result, out_dir: str | Path) -> list[Path]:
    """Write ``policy.png`` (Fig. 7b) and ``path.png`` (Fig. 7c) into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    nx, ny = sc.grid.size
    c = sc.grid.cell_m
    paths: list[Path] = []
    size = (min(14.0, 3 + 0.16 * nx), min(10.0, 2 + 0.16 * ny))

    # Fig. 7b: the optimal action of every free cell at layer 0
    fig, ax = plt.subplots(figsize=size)
    _background(ax, sc, result)
    pol = np.asarray(result.policy0).astype(int)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    free = ~np.asarray(result.blocked[0], dtype=bool)
    u = DI[pol] / np.hypot(DI[pol], DJ[pol])
    v = DJ[pol] / np.hypot(DI[pol], DJ[pol])
    ax.quiver((ii[free] + 0.5) * c, (jj[free] + 0.5) * c, u[free], v[free], angles="xy", scale_units="xy",
              scale=1.0 / (0.7 * c), width=0.002, color="tab:blue")
    _endpoints(ax, result)
    ax.set_title(f"{sc.name}: optimal action per cell at layer 0 ({result.settings.get('solver', '')}, "
                 f"terminal {result.settings.get('terminal_value', '')})")
    ax.legend(loc="upper right", fontsize=7)
    paths.append(save_figure(fig, out / "policy.png"))

    # Fig. 7c: the path, with the predicted intruder tracks and their safety discs along it
    fig, ax = plt.subplots(figsize=size)
    _background(ax, sc, result)
    wp = np.asarray(result.waypoints_m)
    ax.plot(wp[:, 0], wp[:, 1], "-", color="tab:blue", lw=1.6, marker=".", ms=4,
            label=f"path ({result.status}, {len(wp) - 1} steps)")
    tracks = np.asarray(result.intruder_tracks_m)
    horizon = tracks.shape[0] - 1
    for k in range(tracks.shape[1]):
        ax.plot(tracks[:, k, 0], tracks[:, k, 1], "--", color="tab:red", lw=1.0,
                label="intruder (predicted)" if k == 0 else None)
        ax.plot(*tracks[0, k], "r>", ms=6)
        # where the intruder is when the UAV passes: the layers of the path within the horizon
        for n in range(0, min(len(wp), horizon + 1), 5):
            ax.add_patch(plt.Circle(tracks[n, k], sc.planner.safety_distance_m, fill=False, ec="tab:red",
                                    lw=0.5, alpha=0.6))
            ax.plot([wp[n, 0], tracks[n, k, 0]], [wp[n, 1], tracks[n, k, 1]], ":", color="0.6", lw=0.5)
    _endpoints(ax, result)
    ax.set_title(f"{sc.name}: planned path, {'reached' if result.reached_target else 'not reached'} "
                 f"(solve {result.solve_ms:.2f} ms)")
    ax.legend(loc="upper right", fontsize=7)
    paths.append(save_figure(fig, out / "path.png"))
    return paths
