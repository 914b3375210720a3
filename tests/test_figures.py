"""Figures of a run and of a plan (issue 11 item 7): what each shows, every format, any scenario name.

One short run on the simplified plant feeds every test; the figure builders return the Figure, so the tests inspect
the artists (legend entries, rings, limits, titles) before anything is saved.
"""

from __future__ import annotations

import dataclasses
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from uavcosim import simulate  # noqa: E402
from uavcosim.cli import main  # noqa: E402
from uavcosim.io import plots  # noqa: E402
from uavcosim.io.plan_plots import _primitive_ends, path_figure, plot_plan, policy_figure  # noqa: E402
from uavcosim.planner.api import Planner  # noqa: E402
from uavcosim.planner.occupancy import TRACKING_ALLOWANCE_M, forbidden_margin_m  # noqa: E402
from uavcosim.scenario import parse_scenario, replace  # noqa: E402
from uavcosim.world import rect_clearance  # noqa: E402

SHORT = {"name": "short", "duration_s": 12.0, "grid": {"size": [40, 20]},
         "uav": {"position_m": [100.0, 300.0], "heading_deg": 0.0}, "target": {"position_m": [1000.0, 420.0]},
         "forbidden": [{"min_m": [400.0, 400.0], "max_m": [500.0, 500.0]}],
         "intruders": [{"position_m": [700.0, 300.0], "velocity_mps": [-20.0, 0.0]}], "seed": 3}
WEIRD = r"case $x^2$ and _ { } $\bad{$ 50% #1 \ ok"   # unescaped, the second $...$ is invalid mathtext
MAGIC = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}


@pytest.fixture(scope="module")
def result():
    return simulate(parse_scenario(SHORT, "<short>"), plant="simplified", progress=False)


@pytest.fixture(scope="module")
def planned():
    """(scenario, planner, plan): ``plan_scenario``'s call, keeping the planner (its primitives)."""
    sc = parse_scenario(SHORT, "<short>")
    planner = Planner(sc)
    it = sc.intruders[0]
    res = planner.plan(0.0, np.asarray(sc.uav.position_m), math.radians(sc.uav.heading_deg),
                       np.array([it.position_m]), np.array([it.velocity_mps]), np.asarray(sc.target.position_m),
                       np.asarray(sc.target.velocity_mps))
    return sc, planner, res


@pytest.fixture(autouse=True)
def _no_open_figures():
    yield
    plt.close("all")


def _with(result, channels=None, **scenario_changes):
    """The run with changed channels or scenario fields (the figures only read them)."""
    sc = replace(result.scenario, **scenario_changes) if scenario_changes else result.scenario
    return dataclasses.replace(result, scenario=sc, channels=channels or result.channels)


def _titles(fig) -> list[str]:
    texts = [fig.get_suptitle()] + [a.get_title() for a in fig.axes]
    return [t for t in texts if t]


def _rendered(text_artist) -> tuple[str, bool]:
    """What matplotlib draws for a Text: (the string, whether it is parsed as mathtext)."""
    return text_artist._preprocess_math(text_artist.get_text())


@pytest.mark.parametrize("fmt", plots.FIGURE_FORMATS)
def test_plot_run_writes_every_figure_in_each_format(result, tmp_path, fmt):
    paths = plots.plot_run(result, tmp_path, figure_format=fmt)
    assert [p.name for p in paths] == [f"{k}.{fmt}" for k in ("trajectory", "separation", "attitude", "deflections")]
    for p in paths:
        assert p.read_bytes()[:5].startswith(MAGIC[fmt]), p
    assert plt.get_fignums() == []   # every figure closed


def test_unknown_format_is_refused_before_drawing(result, tmp_path):
    with pytest.raises(ValueError, match="png, svg, pdf"):
        plots.plot_run(result, tmp_path, figure_format="jpg")
    assert list(tmp_path.iterdir()) == []


def test_a_scenario_name_with_mathtext_characters_renders_literally(result, planned, tmp_path):
    # the name really is a hazard: drawn as is, matplotlib fails on it
    fig = plt.figure()
    fig.text(0.1, 0.5, WEIRD)
    with pytest.raises(ValueError):
        fig.canvas.draw()
    plt.close(fig)

    weird = _with(result, name=WEIRD)
    for build in plots.RUN_FIGURES.values():
        fig = build(weird)
        fig.canvas.draw()
        titled = [t for t in [fig._suptitle, *(a.title for a in fig.axes)] if t is not None and t.get_text()]
        assert all(_rendered(t)[1] is False for t in titled)           # no mathtext anywhere
        assert any(_rendered(t)[0].startswith(WEIRD + ": ") for t in titled)   # the name, character for character
        plt.close(fig)
    assert len(plots.plot_run(weird, tmp_path)) == 4
    sc, _, res = planned
    assert len(plot_plan(replace(sc, name=WEIRD), res, tmp_path / "plan", figure_format="svg")) == 2


def test_every_figure_is_titled_with_the_scenario_name(result):
    for build in plots.RUN_FIGURES.values():
        fig = build(result)
        assert any(t.startswith("short:") for t in _titles(fig)), _titles(fig)


def test_trajectory_legend_is_complete(result):
    fig = plots.trajectory_figure(result)
    main_ax = fig.axes[0]
    handles, labels = main_ax.get_legend_handles_labels()
    expected = ("UAV (flown, simplified)", "reference", "target", "intruder 0", "forbidden",
                "inflated (planner margin 5 m)", "safety ring (50 m) at closest approach", "start",
                "time ticks every 10 s")
    for e in expected:
        assert any(lab.startswith(e) for lab in labels), (e, labels)
    shown = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]   # the legend panel shows them all
    assert shown == labels


def test_safety_ring_sits_on_the_intruder_at_closest_approach(result):
    ch = result.channels
    sep = np.hypot(ch["intruder0_x_m"] - ch["x_m"], ch["intruder0_y_m"] - ch["y_m"])
    k = int(np.argmin(sep))
    fig = plots.trajectory_figure(result)
    rings = [p for p in fig.axes[0].patches if isinstance(p, Circle)]
    assert len(rings) == 1
    assert rings[0].radius == result.scenario.planner.safety_distance_m
    assert rings[0].center == pytest.approx((ch["intruder0_x_m"][k], ch["intruder0_y_m"][k]))


@pytest.mark.parametrize("model", ["kinematic", "paper"])
def test_inflated_outline_is_the_planners_margin(result, model):
    run = _with(result, **{"planner.model": model})
    margin = TRACKING_ALLOWANCE_M if model == "kinematic" else forbidden_margin_m(run.scenario)
    assert plots.planner_margin_m(run.scenario) == margin
    fig = plots.trajectory_figure(run)
    outlines = [p for p in fig.axes[0].patches if isinstance(p, Polygon) and p.get_linestyle() == "--"]
    assert len(outlines) == len(run.scenario.forbidden)
    xy = outlines[0].get_xy()
    r = run.scenario.forbidden[0]
    assert xy[:, 0].max() == pytest.approx(r.max_m[0] + margin)
    assert xy[:, 1].min() == pytest.approx(r.min_m[1] - margin)
    # every outline point is at the margin from the rectangle: the inflated region's boundary
    assert rect_clearance((r,), xy) == pytest.approx(np.full(len(xy), margin))
    assert any(f"planner margin {margin:.0f} m" in lab for lab in fig.axes[0].get_legend_handles_labels()[1])


def test_time_ticks_every_10_s_on_both_tracks(result):
    fig = plots.trajectory_figure(result)
    ax = fig.axes[0]
    ch = result.channels
    dots = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and ln.get_markersize() < 3]
    assert len(dots) == 2   # the UAV's and the intruder's
    t_ticks = np.arange(0.0, ch["t_s"][-1] + 1e-9, 10.0)
    idx = np.searchsorted(ch["t_s"], t_ticks - 1e-9)
    assert np.allclose(dots[0].get_xdata(), ch["x_m"][idx])
    assert np.allclose(dots[1].get_xdata(), ch["intruder0_x_m"][idx])
    assert plots.tick_interval_s(150.0) == 10.0 and plots.tick_interval_s(300.0) == 20.0
    # every second dot carries its time
    fig, ax = plt.subplots()
    t = np.arange(0.0, 45.0, 0.02)
    dots = plots.draw_time_ticks(ax, t, 2.0 * t, np.zeros_like(t), 10.0, "k")
    assert np.allclose(dots.get_xdata(), [0.0, 20.0, 40.0, 60.0, 80.0])
    assert [(a.get_text(), a.xy[0]) for a in ax.texts] == [("20 s", pytest.approx(40.0)), ("40 s", pytest.approx(80.0))]


def test_separation_shows_clearance_and_the_labelled_safety_distance(result):
    fig = plots.separation_figure(result)
    top, bottom = fig.axes
    safety = [ln for ln in top.get_lines() if ln.get_label() == "safety distance 50 m"]
    assert len(safety) == 1 and np.allclose(safety[0].get_ydata(), 50.0)
    assert any(t.get_text() == "safety distance 50 m" for t in top.texts)   # labelled on the axis too
    clear = [ln for ln in bottom.get_lines() if ln.get_label() == "clearance to forbidden regions"]
    ch = result.channels
    expected = rect_clearance(result.scenario.forbidden, np.column_stack([ch["x_m"], ch["y_m"]]))
    assert np.allclose(clear[0].get_ydata(), expected)
    # a recorded clearance channel is used as is
    fake = dict(ch, forbidden_clearance_m=np.full_like(ch["t_s"], 123.0))
    fig = plots.separation_figure(_with(result, channels=fake))
    clear = [ln for ln in fig.axes[1].get_lines() if ln.get_label() == "clearance to forbidden regions"]
    assert np.allclose(clear[0].get_ydata(), 123.0)


def _limit_labels(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts() if t.get_text().startswith("limit")]


def test_deflection_limits_are_labelled_and_the_scale_follows_the_signal(result):
    fig = plots.deflections_figure(result)
    ail, rud = fig.axes
    peak = float(np.max(np.abs(result["aileron_deg"])))
    assert any(lab.startswith("aileron command") for lab in ail.get_legend_handles_labels()[1])
    if 25.0 > 3.0 * peak:   # small deflections: limit noted, not drawn, the axis fits the signal
        assert _limit_labels(ail) == ["limit \u00b125 deg (off scale)"]
        assert ail.get_ylim()[1] == pytest.approx(1.2 * peak)
    # a signal within 3x of its limit: the limits drawn at +-25 and +-30 deg and labelled
    ch = dict(result.channels, aileron_deg=np.linspace(-20.0, 20.0, len(result["t_s"])),
              rudder_deg=np.linspace(12.0, -12.0, len(result["t_s"])))
    fig = plots.deflections_figure(_with(result, channels=ch))
    for ax, lim in zip(fig.axes, (25.0, 30.0), strict=True):
        assert _limit_labels(ax) == [f"limit \u00b1{lim:g} deg"]
        drawn = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln.get_linestyle() == "--")
        assert drawn == [-lim, lim]
        assert ax.get_ylim()[1] > lim
        assert {t.get_text() for t in ax.texts} == {f"+{lim:g} deg", f"\u2212{lim:g} deg"}
    # an attitude plant records no deflections: said so, no failure
    nan = dict(result.channels, aileron_deg=np.full(len(result["t_s"]), math.nan),
               rudder_deg=np.full(len(result["t_s"]), math.nan))
    fig = plots.deflections_figure(_with(result, channels=nan))
    assert "not recorded" in fig.axes[0].get_legend_handles_labels()[1][0]


def test_plan_figures_show_margin_rings_and_ticks(planned):
    sc, planner, res = planned
    labels = path_figure(sc, res).axes[0].get_legend().get_texts()
    labels = [t.get_text() for t in labels]
    for e in ("forbidden", "inflated (planner margin 5 m)", "path", "intruder (predicted)",
              "safety ring (50 m) at closest approach", "start", "target", "time ticks every 10 s"):
        assert any(lab.startswith(e) for lab in labels), (e, labels)
    assert policy_figure(sc, res).axes[0].get_title().startswith("short: optimal primitive per cell")
    # the policy's arrows point where the planner's primitives end
    for h in (0, 1, 5):   # an axis heading, a diagonal one, a heading that turns back
        assert _primitive_ends(h, sc.grid.cell_m, planner.r_min_m) == tuple(
            (int(planner.prims.di[h][b]), int(planner.prims.dj[h][b])) for b in range(5))


def test_cli_figure_format(tmp_path, capsys):
    assert main(["plan", "local_minimum", "--model", "paper", "--out", str(tmp_path / "p"),
                 "--figure-format", "svg"]) == 0
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [".uavcosim-outputs.json", "path.svg", "plan.json",
                                                                   "policy.svg"]
    with pytest.raises(SystemExit) as e:
        main(["plan", "local_minimum", "--out", str(tmp_path / "q"), "--figure-format", "jpg"])
    assert e.value.code == 2 and "invalid choice: 'jpg'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def case2():
    """Paper Case 2 (Fig. 11) on the simplified plant with the paper model (a fraction of a second)."""
    from uavcosim import load_scenario
    from uavcosim.resources import scenario_path

    sc = replace(load_scenario(scenario_path("case2_tracking")), **{"planner.model": "paper"})
    return simulate(sc, plant="simplified", progress=False)


def test_case2_separation_figure_has_the_fig11_curves_and_marks_the_minimum(case2):
    ch = case2.channels
    t = ch["t_s"]
    top = plots.separation_figure(case2).axes[0]
    lines = {ln.get_label(): ln for ln in top.get_lines()}
    # the distance to the moving target against time (Fig. 11's second curve)
    target = lines["distance to moving target"]
    assert np.allclose(target.get_xdata(), t)
    assert np.allclose(target.get_ydata(), np.hypot(ch["target_x_m"] - ch["x_m"], ch["target_y_m"] - ch["y_m"]))
    # the separation curve and its minimum, marked where and when it is
    sep = np.hypot(ch["intruder0_x_m"] - ch["x_m"], ch["intruder0_y_m"] - ch["y_m"])
    assert np.allclose(lines["separation to intruder 0"].get_ydata(), sep)
    k = int(np.argmin(sep))
    marks = [ln for label, ln in lines.items() if label.startswith("min separation")]
    assert len(marks) == 1
    assert marks[0].get_xdata()[0] == pytest.approx(t[k]) and marks[0].get_ydata()[0] == pytest.approx(sep[k])
    assert marks[0].get_label() == f"min separation {sep[k]:.1f} m at {t[k]:.1f} s"
    assert 10.0 < t[k] < 13.0   # the paper's "before the 13th second"
    vlines = [ln for ln in top.get_lines() if ln.get_linestyle() == ":" and np.allclose(ln.get_xdata(), t[k])]
    assert len(vlines) == 1
    # the capture is marked on the target curve
    reached = [ln for label, ln in lines.items() if label.startswith("target reached at")]
    assert len(reached) == 1 and reached[0].get_xdata()[0] == pytest.approx(case2.summary.time_to_target_s)
