"""Figures of a closed-loop run, as the paper's Figures 10, 11, 14 and 15 show them (x right, y up).

Each figure has a builder that returns the :class:`~matplotlib.figure.Figure` (``trajectory_figure``,
``separation_figure``, ``attitude_figure``, ``deflections_figure``), so that tests and notebooks can inspect it;
:func:`plot_run` builds and writes them all. Every title carries the scenario name through :func:`escape_mathtext`
(names may hold ``$``). The builders raise on failure; the writer of a run (``SimResult.write``) decides what a
failed figure costs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

__all__ = ["FIGURE_FORMATS", "escape_mathtext", "planner_margin_m", "inflated_outline", "intruder_separation_m",
           "forbidden_clearance_m", "target_distance_m", "tick_interval_s", "draw_world", "draw_time_ticks",
           "save_figure", "trajectory_figure", "separation_figure", "attitude_figure", "deflections_figure",
           "RUN_FIGURES", "plot_run"]

FIGURE_FORMATS = ("png", "svg", "pdf")
"""The formats figures are written in (``--figure-format``); png is the default."""

_PNG_DPI = 110
_INTRUDER_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
_LIMIT_SCALE = 3.0   # a limit is drawn when it is within this factor of the signal's largest magnitude


def escape_mathtext(text: Any) -> str:
    """``text`` as matplotlib draws it literally: every ``$`` escaped, so no mathtext is parsed.

    Matplotlib parses text between unescaped ``$`` as mathtext (and fails on an invalid expression); with each
    ``$`` written ``\\$`` the string has no math and matplotlib shows the original characters (``_``, ``^``,
    ``{``, ``}`` and ``\\`` outside math are plain). Use it for every user-given string in a figure.

    Args:
        text: a scenario name or any other user text (converted with ``str``).

    Returns:
        The escaped string.
    """
    return str(text).replace("$", r"\$")


def planner_margin_m(sc) -> float:
    """The margin by which the planner inflates the forbidden rectangles (as ``Planner.__init__`` does).

    Args:
        sc: the scenario.

    Returns:
        :data:`~uavcosim.planner.occupancy.TRACKING_ALLOWANCE_M` for the kinematic model,
        :func:`~uavcosim.planner.occupancy.forbidden_margin_m` for the paper model (m).
    """
    from uavcosim.planner.occupancy import TRACKING_ALLOWANCE_M, forbidden_margin_m
    from uavcosim.scenario import PlannerModel

    return TRACKING_ALLOWANCE_M if sc.planner.model is PlannerModel.KINEMATIC else forbidden_margin_m(sc)


def inflated_outline(rect, margin_m: float, n_arc: int = 8) -> np.ndarray:
    """The boundary of a rectangle inflated by ``margin_m``: the points within the margin of it.

    Args:
        rect: a :class:`~uavcosim.scenario.Rect`.
        margin_m: the margin (m); 0 gives the rectangle itself.
        n_arc: points per rounded corner.

    Returns:
        (N, 2) closed polygon (the first point repeated last), counter-clockwise, metres.
    """
    (x0, y0), (x1, y1) = rect.min_m, rect.max_m
    if margin_m <= 0.0:
        return np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)], dtype=float)
    pts = []
    for (cx, cy), a0 in (((x1, y0), -90.0), ((x1, y1), 0.0), ((x0, y1), 90.0), ((x0, y0), 180.0)):
        a = np.radians(a0 + np.linspace(0.0, 90.0, n_arc))
        pts.append(np.column_stack([cx + margin_m * np.cos(a), cy + margin_m * np.sin(a)]))
    ring = np.vstack(pts)
    return np.vstack([ring, ring[:1]])


def intruder_separation_m(channels, j: int) -> np.ndarray:
    """Horizontal distance from the UAV to intruder ``j`` per tick.

    Args:
        channels: the run's channels (``SimResult.channels`` or a read ``timeseries.csv``).
        j: the intruder index.

    Returns:
        The ``intruder{j}_separation_m`` channel when the run recorded it, else computed from the positions (m).
    """
    name = f"intruder{j}_separation_m"
    if name in channels:
        return np.asarray(channels[name], dtype=float)
    return np.hypot(np.asarray(channels[f"intruder{j}_x_m"]) - channels["x_m"],
                    np.asarray(channels[f"intruder{j}_y_m"]) - channels["y_m"])


def forbidden_clearance_m(channels, sc) -> np.ndarray:
    """Signed distance from the UAV to the nearest forbidden rectangle per tick (negative inside).

    Args:
        channels: the run's channels.
        sc: the scenario (its rectangles).

    Returns:
        The ``forbidden_clearance_m`` channel when recorded, else computed (m; +inf without rectangles).
    """
    if "forbidden_clearance_m" in channels:
        return np.asarray(channels["forbidden_clearance_m"], dtype=float)
    from uavcosim.world import rect_clearance

    return rect_clearance(sc.forbidden, np.column_stack([channels["x_m"], channels["y_m"]]))


def tick_interval_s(duration_s: float) -> float:
    """The spacing of the time ticks along tracks: 10 s up to 200 s of flight, then coarser (at most ~20 dots).

    Args:
        duration_s: the time the tracks span (s).

    Returns:
        The interval between dots (s); every second dot is labelled.
    """
    for step in (10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0):
        if duration_s / step <= 20.0:
            return step
    return 10.0 ** math.ceil(math.log10(duration_s / 20.0))


def draw_world(ax, sc, *, label: bool = True, margin_m: float | None = None) -> None:
    """Forbidden rectangles (and their inflated outline), grid extent and start on ``ax`` (metres).

    Args:
        ax: the axes.
        sc: the scenario.
        label: give the artists legend labels.
        margin_m: draw each rectangle inflated by this margin as a dashed outline (None: no outline).
    """
    w, h = sc.grid.extent_m
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, ls=":", lw=0.8, ec="0.5"))
    for n, r in enumerate(sc.forbidden):
        ax.add_patch(Rectangle(r.min_m, r.max_m[0] - r.min_m[0], r.max_m[1] - r.min_m[1], fc="0.55", ec="k",
                               lw=0.6, label="forbidden" if (label and n == 0) else None))
        if margin_m is not None and margin_m > 0.0:
            ax.add_patch(Polygon(inflated_outline(r, margin_m), closed=True, fill=False, ls="--", lw=0.8, ec="0.25",
                                 label=f"inflated (planner margin {margin_m:.0f} m)" if (label and n == 0) else None))
    ax.plot(*sc.uav.position_m, "go", ms=6, label="start" if label else None, zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, north)")
    ax.set_ylabel("y (m, east)")


def draw_time_ticks(ax, t_s, x, y, interval_s: float, colour, *, label_every: int = 2, label: str | None = None):
    """Dots every ``interval_s`` along a track, every ``label_every``-th labelled with its time.

    Args:
        ax: the axes.
        t_s: the track's times (s).
        x: its x (m).
        y: its y (m).
        interval_s: time between dots (s).
        colour: the dots' colour.
        label_every: label one dot in this many (the first, at t = 0, is not labelled).
        label: the legend label of the dots (None: none).

    Returns:
        The dots' artist (a :class:`~matplotlib.lines.Line2D`), or None when the track has no tick.
    """
    t_s, x, y = (np.asarray(v, dtype=float) for v in (t_s, x, y))
    if len(t_s) == 0:
        return None
    marks = np.arange(0.0, t_s[-1] + 1e-9, interval_s)
    idx = np.clip(np.searchsorted(t_s, marks - 1e-9), 0, len(t_s) - 1)
    keep = np.isfinite(x[idx]) & np.isfinite(y[idx])
    idx, marks = idx[keep], marks[keep]
    if len(idx) == 0:
        return None
    (dots,) = ax.plot(x[idx], y[idx], "o", ms=2.5, color=colour, ls="none", zorder=4, label=label)
    for n, (k, tm) in enumerate(zip(idx, marks, strict=True)):
        if n and n % label_every == 0:
            ax.annotate(f"{tm:.0f} s", (x[k], y[k]), xytext=(3, 3), textcoords="offset points", fontsize=6,
                        color=colour)
    return dots


def save_figure(fig, path: str | Path, figure_format: str | None = None) -> Path:
    """Lay out, write and close ``fig``.

    Args:
        fig: the figure (closed also when writing fails).
        path: the file; its suffix is replaced by ``figure_format`` when one is given.
        figure_format: one of :data:`FIGURE_FORMATS` (None: the suffix of ``path``).

    Returns:
        The path written.

    Raises:
        ValueError: the format is not one of :data:`FIGURE_FORMATS`.
    """
    path = Path(path)
    fmt = figure_format if figure_format is not None else path.suffix.lstrip(".").lower()
    try:
        if fmt not in FIGURE_FORMATS:
            raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FIGURE_FORMATS)}")
        path = path.with_suffix("." + fmt)
        fig.tight_layout()
        # no creation dates: the same run writes the same vector files
        meta = {"png": None, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
        fig.savefig(path, format=fmt, dpi=_PNG_DPI, metadata=meta, bbox_inches="tight", pad_inches=0.1)
    finally:
        plt.close(fig)
    return path


def _title(sc, what: str) -> str:
    return f"{escape_mathtext(sc.name)}: {what}"


def _fmt_m(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.0f} m"


def trajectory_figure(result) -> Figure:
    """The flown path over the world (paper Fig. 10), with an inset of the first plan (grid against smoothed).

    Shows the forbidden rectangles and their inflated outline (the planner's margin), the reference, the flown
    path, the target, each intruder's track with the safety ring (``planner.safety_distance_m``) around it at the
    UAV's closest approach, time ticks along the UAV's and the intruders' tracks, and the start.

    Args:
        result: a :class:`~uavcosim.io.results.SimResult`.

    Returns:
        The figure (not written, not closed).
    """
    sc, ch, s = result.scenario, result.channels, result.summary
    t = np.asarray(ch["t_s"], dtype=float)
    n_intr = len(sc.intruders)
    span = float(t[-1]) if len(t) else 0.0
    every = tick_interval_s(max(span, 1e-9))
    safety = sc.planner.safety_distance_m

    fig = plt.figure(figsize=(14, 7))
    gs = fig.add_gridspec(2, 2, width_ratios=[3, 1], height_ratios=[1, 1])
    ax = fig.add_subplot(gs[:, 0])
    lax, ins = fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])
    margin = planner_margin_m(sc)
    draw_world(ax, sc, margin_m=margin)
    ax.plot(ch["target_x_m"], ch["target_y_m"], "-", color="tab:red", lw=0.8, alpha=0.6)
    ax.plot(ch["target_x_m"][-1], ch["target_y_m"][-1], "r*", ms=12, label="target", zorder=5)
    if result.plans:
        wp = np.asarray(result.plans[0].waypoints_m)
        ax.plot(wp[:, 0], wp[:, 1], ".-", color="0.6", lw=0.7, ms=2, zorder=1, label="grid path (first plan)")
    ax.plot(ch["x_ref_m"], ch["y_ref_m"], "b-", lw=0.8, alpha=0.7, label="reference")
    ax.plot(ch["x_m"], ch["y_m"], "r-", lw=1.5, label=f"UAV (flown, {escape_mathtext(s.plant)})")
    draw_time_ticks(ax, t, ch["x_m"], ch["y_m"], every, "k",
                    label=f"time ticks every {every:.0f} s (labelled every {2 * every:.0f} s)")
    ring_labelled = False
    for j in range(n_intr):
        c = _INTRUDER_COLOURS[j % len(_INTRUDER_COLOURS)]
        ix, iy = np.asarray(ch[f"intruder{j}_x_m"]), np.asarray(ch[f"intruder{j}_y_m"])
        ax.plot(ix, iy, "--", color=c, lw=1, label=f"intruder {j}")
        if len(ix) > 1:   # an arrow head at the end, along the track
            ax.annotate("", xy=(ix[-1], iy[-1]), xytext=(ix[-2], iy[-2]),
                        arrowprops={"arrowstyle": "-|>", "color": c, "lw": 1.0, "mutation_scale": 14})
        draw_time_ticks(ax, t, ix, iy, every, c)
        sep = intruder_separation_m(ch, j)
        if not np.isfinite(sep).any():
            continue
        k = int(np.nanargmin(sep))
        bad = sep[k] < safety
        ax.add_patch(Circle((ix[k], iy[k]), safety, fill=False, ec="r" if bad else c, lw=1.0,
                            label=None if ring_labelled else f"safety ring ({safety:g} m) at closest approach"))
        ring_labelled = True
        ax.plot([ch["x_m"][k], ix[k]], [ch["y_m"][k], iy[k]], ":", color=c, lw=0.8)
        ax.annotate(f"{sep[k]:.0f} m at {t[k]:.1f} s", (ix[k], iy[k]), xytext=(6, -12), textcoords="offset points",
                    fontsize=7, color="r" if bad else c)
    ax.set_title(f"{escape_mathtext(s.outcome)}, min separation {_fmt_m(s.min_intruder_separation_m)}, "
                 f"min clearance {_fmt_m(s.min_forbidden_clearance_m)}", fontsize=9)
    lax.set_axis_off()
    lax.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize=8, frameon=False)
    if result.plans:  # the paper's inset: the first few hundred metres, grid path against the smoothed path
        wp = np.asarray(result.plans[0].waypoints_m)
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
        k = max(min(len(wp) - 1, 12), int(np.searchsorted(along, 400.0)))
        k = min(k, len(wp) - 1)
        draw_world(ins, sc, label=False, margin_m=margin)
        ins.plot(wp[: k + 1, 0], wp[: k + 1, 1], "k.-", lw=0.8, ms=4, label="grid path")
        ins.plot(ch["x_ref_m"], ch["y_ref_m"], "b-", lw=0.8, label="reference")
        ins.plot(ch["x_m"], ch["y_m"], "r-", lw=1.2, label="UAV")
        lo, hi = wp[: k + 1].min(axis=0) - 60, wp[: k + 1].max(axis=0) + 60
        half = max(hi - lo) / 2
        mid = (lo + hi) / 2
        ins.set_xlim(mid[0] - half, mid[0] + half)
        ins.set_ylim(mid[1] - half, mid[1] + half)
        ins.set_title("first plan: grid vs smoothed", fontsize=9)
        ins.legend(fontsize=7)
    else:
        ins.set_axis_off()
    fig.suptitle(_title(sc, "trajectory"), fontsize=11)
    return fig


def _safety_line(ax, value: float, text: str, colour: str = "r", above: bool = True) -> None:
    ax.axhline(value, color=colour, ls="--", lw=0.9, label=text)
    ax.annotate(text, (1.0, value), xycoords=("axes fraction", "data"), xytext=(-4, 3 if above else -3),
                textcoords="offset points", ha="right", va="bottom" if above else "top", fontsize=7, color=colour)


def target_distance_m(channels) -> np.ndarray:
    """Horizontal distance from the UAV to the target per tick (the target may move).

    Args:
        channels: the run's channels (``target_x_m``, ``target_y_m``, ``x_m``, ``y_m``).

    Returns:
        The distance (m).
    """
    return np.hypot(np.asarray(channels["target_x_m"], dtype=float) - channels["x_m"],
                    np.asarray(channels["target_y_m"], dtype=float) - channels["y_m"])


def separation_figure(result) -> Figure:
    """Separation to each intruder and distance to the target against time (paper Fig. 11), and the clearance to
    the forbidden regions, each with its limit drawn and labelled.

    Each intruder's minimum separation is marked (a dot, a dotted vertical line at its time, and the distance and
    time in the legend and beside the dot); the target's distance is drawn for every run (labelled "moving target"
    when the target moves), with the capture time marked when the run reached it.

    Args:
        result: a :class:`~uavcosim.io.results.SimResult`.

    Returns:
        The figure (two panels sharing the time axis).
    """
    sc, ch = result.scenario, result.channels
    t = np.asarray(ch["t_s"], dtype=float)
    safety = sc.planner.safety_distance_m
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    floor = 0.1   # m: the log axis' floor, so that a contact still shows
    for j in range(len(sc.intruders)):
        c = _INTRUDER_COLOURS[j % len(_INTRUDER_COLOURS)]
        sep = intruder_separation_m(ch, j)
        ax.plot(t, np.maximum(sep, floor), color=c, label=f"separation to intruder {j}")
        if np.isfinite(sep).any():
            k = int(np.nanargmin(sep))
            text = f"min separation {sep[k]:.1f} m at {t[k]:.1f} s"
            ax.plot([t[k]], [max(sep[k], floor)], "o", color="r" if sep[k] < safety else c, ms=6, zorder=5,
                    label=text + (f" (intruder {j})" if len(sc.intruders) > 1 else ""))
            ax.axvline(t[k], color=c, ls=":", lw=0.8)
            ax.annotate(f"{sep[k]:.0f} m at {t[k]:.1f} s", (t[k], max(sep[k], floor)), xytext=(5, -12),
                        textcoords="offset points", fontsize=7, color=c)
    moving = any(v != 0.0 for v in sc.target.velocity_mps)
    dist = target_distance_m(ch)
    ax.plot(t, np.maximum(dist, floor), "k:", lw=1.2,
            label="distance to moving target" if moving else "distance to target")
    if result.summary.time_to_target_s is not None and len(t):
        k = int(np.argmin(np.abs(t - result.summary.time_to_target_s)))
        ax.plot([t[k]], [max(dist[k], floor)], "k*", ms=8, zorder=5,
                label=f"target reached at {t[k]:.1f} s ({dist[k]:.0f} m)")
    _safety_line(ax, safety, f"safety distance {safety:g} m")
    ax.set_ylabel("distance (m)")
    ax.set_yscale("log")
    if not sc.intruders:
        ax.text(0.02, 0.05, "no intruders", transform=ax.transAxes, fontsize=8, color="0.4")
    ax.legend(fontsize=7, loc="best")
    ax.grid(True, alpha=0.3, which="both")
    ax.set_title(_title(sc, "separation, distance to target and clearance"), fontsize=10)

    if sc.forbidden:
        clear = forbidden_clearance_m(ch, sc)
        bx.plot(t, clear, "tab:green", lw=1.2, label="clearance to forbidden regions")
        _safety_line(bx, 0.0, "forbidden boundary", "k", above=False)
        margin = planner_margin_m(sc)
        _safety_line(bx, margin, f"planner margin {margin:.0f} m", "0.4")
        finite = clear[np.isfinite(clear)]
        if len(finite):
            k = int(np.nanargmin(clear))
            bx.plot(t[k], clear[k], "v", color="tab:green", ms=6, label=f"min {clear[k]:.0f} m at {t[k]:.1f} s")
            top = float(np.percentile(finite, 95))
            bx.set_ylim(min(float(finite.min()), 0.0) - 0.05 * max(top, margin), 1.15 * max(top, 2 * margin, 1.0))
        bx.legend(fontsize=7, loc="upper right")
    else:
        bx.text(0.02, 0.5, "no forbidden regions", transform=bx.transAxes, fontsize=8, color="0.4")
    bx.set_ylabel("clearance (m)")
    bx.set_xlabel("t (s)")
    bx.grid(True, alpha=0.3)
    return fig


def attitude_figure(result) -> Figure:
    """Roll and yaw, reference and actual (paper Fig. 14), and pitch when the run recorded it.

    Args:
        result: a :class:`~uavcosim.io.results.SimResult`.

    Returns:
        The figure.
    """
    sc, ch = result.scenario, result.channels
    t = ch["t_s"]
    pitch = "pitch_deg" in ch
    fig, axs = plt.subplots(3 if pitch else 2, 1, figsize=(8, 8 if pitch else 6), sharex=True)
    lim = sc.controller.max_roll_deg
    axs[0].plot(t, ch["roll_ref_deg"], "b--", label="roll reference")
    axs[0].plot(t, ch["roll_deg"], "r-", lw=1, label="roll")
    axs[0].axhline(lim, color="k", ls=":", lw=0.8, label=f"roll limit \u00b1{lim:g} deg")
    axs[0].axhline(-lim, color="k", ls=":", lw=0.8)
    axs[0].set_ylabel("roll (deg)")
    axs[1].plot(t, np.unwrap(np.radians(ch["yaw_ref_deg"])) * 180 / np.pi, "b--", label="yaw reference")
    axs[1].plot(t, np.unwrap(np.radians(ch["yaw_deg"])) * 180 / np.pi, "r-", lw=1, label="yaw")
    axs[1].set_ylabel("yaw (deg, unwrapped)")
    if pitch:
        axs[2].plot(t, ch["pitch_deg"], "r-", lw=1, label="pitch")
        axs[2].set_ylabel("pitch (deg)")
    axs[-1].set_xlabel("t (s)")
    for a in axs:
        a.legend(fontsize=8)
        a.grid(True, alpha=0.3)
    axs[0].set_title(_title(sc, "attitude"), fontsize=10)
    return fig


def deflections_figure(result) -> Figure:
    """Aileron and rudder commands (paper Fig. 15) on a scale that shows the signal, with their limits.

    A limit (``controller.max_aileron_deg``, ``max_rudder_deg``) is drawn and labelled when it is within
    3x of the signal's largest magnitude; otherwise the legend notes it as off scale.

    Args:
        result: a :class:`~uavcosim.io.results.SimResult`.

    Returns:
        The figure.
    """
    sc, ch = result.scenario, result.channels
    t = ch["t_s"]
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for a, name, lim in ((axs[0], "aileron", sc.controller.max_aileron_deg),
                         (axs[1], "rudder", sc.controller.max_rudder_deg)):
        sig = np.asarray(ch[f"{name}_deg"], dtype=float)
        peak = float(np.nanmax(np.abs(sig))) if np.isfinite(sig).any() else math.nan
        a.plot(t, sig, "tab:blue", lw=1, label=f"{name} command" + ("" if math.isfinite(peak) else
                                                                    " (not recorded: attitude plant)"))
        if math.isfinite(peak) and lim <= _LIMIT_SCALE * max(peak, 1e-9):
            a.axhline(lim, color="r", ls="--", lw=0.8, label=f"limit \u00b1{lim:g} deg")
            a.axhline(-lim, color="r", ls="--", lw=0.8)
            a.annotate(f"+{lim:g} deg", (1.0, lim), xycoords=("axes fraction", "data"), xytext=(-4, -10),
                       textcoords="offset points", ha="right", fontsize=7, color="r")
            a.annotate(f"\u2212{lim:g} deg", (1.0, -lim), xycoords=("axes fraction", "data"), xytext=(-4, 3),
                       textcoords="offset points", ha="right", fontsize=7, color="r")
            a.set_ylim(-1.12 * lim, 1.12 * lim)
        else:
            a.plot([], [], " ", label=f"limit \u00b1{lim:g} deg (off scale)")
            half = 1.2 * peak if math.isfinite(peak) and peak > 0 else 1.0
            a.set_ylim(-half, half)
        a.set_ylabel(f"{name} (deg)")
        a.legend(fontsize=7, loc="upper right")
        a.grid(True, alpha=0.3)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(_title(sc, "control deflections"), fontsize=10)
    return fig


RUN_FIGURES: dict[str, Callable[[Any], Figure]] = {
    "trajectory": trajectory_figure,
    "separation": separation_figure,
    "attitude": attitude_figure,
    "deflections": deflections_figure,
}
"""File stem -> builder of each figure :func:`plot_run` writes."""


def plot_run(result, out_dir: str | Path, figure_format: str = "png") -> list[Path]:
    """Write trajectory, separation, attitude and deflections figures into ``out_dir``.

    Args:
        result: a :class:`~uavcosim.io.results.SimResult`.
        out_dir: the directory (it exists).
        figure_format: one of :data:`FIGURE_FORMATS`.

    Returns:
        The paths written, in the order of :data:`RUN_FIGURES`.

    Raises:
        ValueError: an unknown format (before anything is drawn).
        Exception: whatever a builder or matplotlib raises; the figures before it are written.
    """
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    out = Path(out_dir)
    paths = []
    for stem, build in RUN_FIGURES.items():
        before = set(plt.get_fignums())
        try:
            fig = build(result)
        except Exception:
            for num in set(plt.get_fignums()) - before:   # a half-built figure is not left open
                plt.close(num)
            raise
        paths.append(save_figure(fig, out / f"{stem}.{figure_format}", figure_format))
    return paths
