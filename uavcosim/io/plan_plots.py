"""Figures of one plan (paper Fig. 7b and 7c): obstacles, optimal actions at layer 0, the path, intruder tracks.

Matplotlib with the Agg backend; x to the right and y up, as the paper's figures draw them; metres. The builders
(:func:`policy_figure`, :func:`path_figure`) return the figure; :func:`plot_plan` writes both. They raise on
failure.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Polygon, Rectangle  # noqa: E402

from uavcosim.io.plots import (  # noqa: E402
    FIGURE_FORMATS,
    draw_time_ticks,
    escape_mathtext,
    inflated_outline,
    planner_margin_m,
    save_figure,
    tick_interval_s,
)
from uavcosim.planner.mdp import DI, DJ  # noqa: E402

__all__ = ["policy_figure", "path_figure", "plot_plan"]

_CELL_COLOURS = ("white", "#f4c7c3", "#9e9e9e")
_PRIM_COLOURS = ("tab:orange", "tab:olive", "tab:blue", "tab:cyan", "tab:purple")   # R, SR, S, SL, L


def _margin(sc, result) -> float:
    m = result.settings.get("forbidden_margin_m")
    return float(m) if m is not None else planner_margin_m(sc)


def _background(ax, sc, result) -> list:
    """Blocked cells at layer 0 (inflated rectangles dark, intruder zones light), the true rectangles and their
    inflated outline; returns the legend proxies of the cell colours."""
    nx, ny = sc.grid.size
    c = sc.grid.cell_m
    layer0 = np.asarray(result.blocked[0], dtype=bool)
    static = np.asarray(result.static_blocked, dtype=bool)
    img = np.zeros((nx, ny))
    img[layer0 & ~static] = 1.0
    img[static] = 2.0
    ax.imshow(img.T, origin="lower", extent=(0, nx * c, 0, ny * c), interpolation="nearest",
              cmap=ListedColormap(list(_CELL_COLOURS)), vmin=0, vmax=2)
    margin = _margin(sc, result)
    proxies = [Patch(fc=_CELL_COLOURS[2], ec="none", label="blocked cells (inflated forbidden)")]
    if (layer0 & ~static).any():
        proxies.append(Patch(fc=_CELL_COLOURS[1], ec="none", label="blocked cells (intruders, layer 0)"))
    for n, r in enumerate(sc.forbidden):
        ax.add_patch(Rectangle(r.min_m, r.max_m[0] - r.min_m[0], r.max_m[1] - r.min_m[1], fill=False, ec="k",
                               lw=1.0, label="forbidden" if n == 0 else None))
        if margin > 0.0:
            ax.add_patch(Polygon(inflated_outline(r, margin), closed=True, fill=False, ls="--", lw=0.8, ec="0.15",
                                 label=f"inflated (planner margin {margin:.0f} m)" if n == 0 else None))
    ax.set_xlim(0, nx * c)
    ax.set_ylim(0, ny * c)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, north)")
    ax.set_ylabel("y (m, east)")
    return proxies


def _endpoints(ax, result) -> None:
    wp = np.asarray(result.waypoints_m)
    if len(wp):
        ax.plot(*wp[0], "go", ms=7, label="start", zorder=5)
    tt = np.asarray(result.target_track_m)
    ax.plot(*tt[0], "r*", ms=12, label="target", zorder=5)
    if np.any(tt[-1] != tt[0]):
        ax.plot(tt[:, 0], tt[:, 1], "r:", lw=1.0, label="target (predicted)")


def _legend(ax, proxies: list) -> None:
    handles, labels = ax.get_legend_handles_labels()
    handles += proxies
    labels += [p.get_label() for p in proxies]
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


def _size(sc) -> tuple[float, float]:
    nx, ny = sc.grid.size
    return min(16.0, 5 + 0.16 * nx), min(10.0, 2 + 0.16 * ny)


@functools.lru_cache(maxsize=64)
def _primitive_ends(h0: int, cell_m: float, r_min_m: float) -> tuple[tuple[int, int], ...]:
    """End cell offsets (di, dj) of the five primitives from heading ``h0``, in ``PRIM_NAMES`` order (R, SR, S, SL,
    L), as :func:`~uavcosim.planner.primitives.build_primitives` makes them; for one heading only (the whole set,
    with its dense samples, takes seconds)."""
    from uavcosim.planner.primitives import sidestep_primitive, turn_primitive

    a = math.radians(45.0 * h0)
    step = (round(math.cos(a)), round(math.sin(a)))   # the lattice step of heading h0
    lat = (-step[1], step[0])                           # turned by +90 deg: the +psi side
    n = sidestep_primitive(h0, cell_m, r_min_m)[0]
    right = turn_primitive(h0, +1, cell_m, r_min_m)[:2]
    left = turn_primitive(h0, -1, cell_m, r_min_m)[:2]
    side = [(n * step[0] + s * lat[0], n * step[1] + s * lat[1]) for s in (+1, -1)]
    return (tuple(right), side[0], step, side[1], tuple(left))


def policy_figure(sc, result) -> Figure:
    """The optimal action of every free cell at layer 0 (paper Fig. 7b).

    The paper model's actions are the eight grid moves; the kinematic model's are motion primitives at the start
    heading, drawn toward the primitive's end cell and coloured by primitive.

    Args:
        sc: the scenario.
        result: the :class:`~uavcosim.planner.api.PlanResult`.

    Returns:
        The figure (not written, not closed).
    """
    nx, ny = sc.grid.size
    c = sc.grid.cell_m
    fig, ax = plt.subplots(figsize=_size(sc))
    proxies = _background(ax, sc, result)
    pol = np.asarray(result.policy0).astype(int)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    free = ~np.asarray(result.blocked[0], dtype=bool)
    kinematic = result.settings.get("model") == "kinematic"
    if kinematic and free.any():
        from uavcosim.planner.primitives import PRIM_NAMES

        h0 = int(result.start_action)
        ends = np.array(_primitive_ends(h0, c, float(result.settings["r_min_m"])), dtype=float)   # (5, 2)
        b = np.clip(pol, 0, len(PRIM_NAMES) - 1)
        di, dj = ends[b, 0], ends[b, 1]
        norm = np.hypot(di, dj)
        u, v = di / norm, dj / norm
        colours = np.array(_PRIM_COLOURS, dtype=object)[b[free]]
        ax.quiver((ii[free] + 0.5) * c, (jj[free] + 0.5) * c, u[free], v[free], angles="xy", scale_units="xy",
                  scale=1.0 / (0.7 * c), width=0.002, color=list(colours))
        for k, name in enumerate(PRIM_NAMES):
            if np.any(b[free] == k):
                ax.add_line(Line2D([], [], color=_PRIM_COLOURS[k], lw=2, label=f"primitive {name}"))
        what = f"optimal primitive per cell at heading {45 * h0} deg"
    else:
        u = DI[pol] / np.hypot(DI[pol], DJ[pol])
        v = DJ[pol] / np.hypot(DI[pol], DJ[pol])
        ax.quiver((ii[free] + 0.5) * c, (jj[free] + 0.5) * c, u[free], v[free], angles="xy", scale_units="xy",
                  scale=1.0 / (0.7 * c), width=0.002, color="tab:blue")
        ax.add_line(Line2D([], [], color="tab:blue", lw=2, label="optimal action"))
        what = "optimal action per cell at layer 0"
    _endpoints(ax, result)
    ax.set_title(f"{escape_mathtext(sc.name)}: {what} ({escape_mathtext(result.settings.get('solver', ''))}, "
                 f"terminal {escape_mathtext(result.settings.get('terminal_value', ''))})", fontsize=10)
    _legend(ax, proxies)
    return fig


def path_figure(sc, result) -> Figure:
    """The planned path with the predicted intruder tracks (paper Fig. 7c).

    Time ticks run along the path and each predicted track; safety rings (``planner.safety_distance_m``) mark
    where the intruder is every few layers, linked to where the path is then, and a solid ring its planned
    closest approach.

    Args:
        sc: the scenario.
        result: the :class:`~uavcosim.planner.api.PlanResult`.

    Returns:
        The figure (not written, not closed).
    """
    fig, ax = plt.subplots(figsize=_size(sc))
    proxies = _background(ax, sc, result)
    safety = sc.planner.safety_distance_m
    wp = np.asarray(result.waypoints_m, dtype=float).reshape(-1, 2)
    times = np.asarray(result.times_s, dtype=float)
    ax.plot(wp[:, 0], wp[:, 1], "-", color="tab:blue", lw=1.6, marker=".", ms=3,
            label=f"path ({escape_mathtext(result.status)}, {len(result.grid_path) - 1} steps)")
    tracks = np.asarray(result.intruder_tracks_m, dtype=float)
    step = sc.planner.step_s
    t_layers = result.t_s + step * np.arange(tracks.shape[0])
    span = float(max(times[-1] if len(times) else 0.0, t_layers[-1]) - result.t_s)
    every = tick_interval_s(max(span, 1e-9))
    if len(wp):
        draw_time_ticks(ax, times - result.t_s, wp[:, 0], wp[:, 1], every, "k",
                        label=f"time ticks every {every:.0f} s (labelled every {2 * every:.0f} s)")
    ring_labelled = False
    for k in range(tracks.shape[1]):
        ax.plot(tracks[:, k, 0], tracks[:, k, 1], "--", color="tab:red", lw=1.0,
                label="intruder (predicted)" if k == 0 else None)
        ax.plot(*tracks[0, k], "r>", ms=6)
        draw_time_ticks(ax, t_layers - result.t_s, tracks[:, k, 0], tracks[:, k, 1], every, "tab:red")
        if len(wp) < 2:
            continue
        # where the path is at each layer's time (within the path's time span)
        inside = (t_layers >= times[0]) & (t_layers <= times[-1])
        if not inside.any():
            continue
        px = np.interp(t_layers, times, wp[:, 0])
        py = np.interp(t_layers, times, wp[:, 1])
        layers = np.flatnonzero(inside)
        for n in layers[:: max(1, int(round(5.0 / step)))]:
            ax.add_patch(Circle(tracks[n, k], safety, fill=False, ec="tab:red", lw=0.5, alpha=0.5))
            ax.plot([px[n], tracks[n, k, 0]], [py[n], tracks[n, k, 1]], ":", color="0.6", lw=0.5)
        sep = np.hypot(tracks[layers, k, 0] - px[layers], tracks[layers, k, 1] - py[layers])
        n = layers[int(np.argmin(sep))]
        ax.add_patch(Circle(tracks[n, k], safety, fill=False, ec="tab:red", lw=1.2,
                            label=None if ring_labelled else f"safety ring ({safety:g} m) at closest approach"))
        ring_labelled = True
        ax.plot([px[n], tracks[n, k, 0]], [py[n], tracks[n, k, 1]], "-", color="tab:red", lw=0.6)
        ax.annotate(f"{float(sep.min()):.0f} m at {t_layers[n]:.0f} s", tracks[n, k], xytext=(6, -12),
                    textcoords="offset points", fontsize=7, color="tab:red")
    _endpoints(ax, result)
    ax.set_title(f"{escape_mathtext(sc.name)}: planned path, {'reached' if result.reached_target else 'not reached'} "
                 f"(solve {result.solve_ms:.2f} ms)", fontsize=10)
    _legend(ax, proxies)
    return fig


def plot_plan(sc, result, out_dir: str | Path, figure_format: str = "png") -> list[Path]:
    """Write ``policy`` (Fig. 7b) and ``path`` (Fig. 7c) into ``out_dir``.

    Args:
        sc: the scenario.
        result: the :class:`~uavcosim.planner.api.PlanResult`.
        out_dir: the directory (created).
        figure_format: one of :data:`~uavcosim.io.plots.FIGURE_FORMATS`.

    Returns:
        The paths written.

    Raises:
        ValueError: an unknown format.
    """
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, build in (("policy", policy_figure), ("path", path_figure)):
        before = set(plt.get_fignums())
        try:
            fig = build(sc, result)
        except Exception:
            for num in set(plt.get_fignums()) - before:
                plt.close(num)
            raise
        paths.append(save_figure(fig, out / f"{stem}.{figure_format}", figure_format))
    return paths

