"""The ``uavcosim`` command line.

Bad input (a scenario, a flag) prints one line on stderr and exits 2, with no traceback and nothing
written; a run that flew but did not reach its target collision-free exits 1; success exits 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from uavcosim import __version__
from uavcosim.errors import InputError, PlantSetupError, ScenarioError, UsageError
from uavcosim.planner import planner_models
from uavcosim.plants import plant_kinds, plant_spec
from uavcosim.scenario import Solver, TerminalValue, load_scenario

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

EPILOG = """examples:
  uavcosim validate scenarios/*.toml
  uavcosim plan scenarios/local_minimum.toml --out runs/lm --no-backtracking
  uavcosim run scenarios/case3_cluttered.toml --out runs/case3            # JSBSim plant
  uavcosim run scenarios/case2_tracking.toml --plant simplified --out runs/case2 --seed 7
  uavcosim compare scenarios/case1_static.toml --out runs/cmp1
  uavcosim bench planner --out runs/bench_planner.json
"""


def _err(msg: str) -> None:
    print(f"uavcosim: error: {' '.join(str(msg).split())}", file=sys.stderr)


def cmd_validate(args: argparse.Namespace) -> int:
    worst = EXIT_OK
    for f in args.files:
        try:
            sc = load_scenario(f)
        except ScenarioError as e:
            print(f"{f}: error: {' '.join(str(e).removeprefix(f'{f}: ').split())}")
            worst = EXIT_BAD_INPUT
        else:
            print(f"{f}: ok ({sc.name}: grid {sc.grid.size[0]}x{sc.grid.size[1]}, {len(sc.forbidden)} forbidden, "
                  f"{len(sc.intruders)} intruders)")
    return worst


def _load_with_overrides(args: argparse.Namespace):
    """Load the scenario and apply the planner flags common to ``plan`` and ``run``."""
    from uavcosim.scenario import replace

    sc = load_scenario(args.scenario)
    changes: dict[str, object] = {}
    if getattr(args, "no_backtracking", False):
        changes["planner.backtracking"] = False
    if getattr(args, "solver", None):
        changes["planner.solver"] = Solver(args.solver)
    if getattr(args, "terminal", None):
        changes["planner.terminal_value"] = TerminalValue(args.terminal)
    if getattr(args, "model", None):
        changes["planner.model"] = args.model
    if getattr(args, "seed", None) is not None:
        changes["seed"] = args.seed
    return replace(sc, **changes) if changes else sc


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")


def cmd_plan(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.io.plan_output import write_plan
    from uavcosim.planner.api import plan_scenario

    result = plan_scenario(sc)
    write_plan(sc, result, args.out, plots=not args.no_plots)
    print(f"{sc.name}: plan {result.status} ({len(result.grid_path)} steps, reached_target="
          f"{str(result.reached_target).lower()}, solve {result.solve_ms:.2f} ms) -> {args.out / 'plan.json'}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.sim import simulate

    fg = _flightgear(args.flightgear)
    shim = None
    if args.mavlink:
        from uavcosim.mavlink import MavlinkShim

        try:
            shim = MavlinkShim(args.mavlink, args.mavlink_format)
        except ValueError as e:
            raise UsageError(f"--mavlink: {e}") from None
    try:
        result = simulate(sc, plant=args.plant, flightgear=fg, mavlink=shim,
                          progress=None if args.quiet else sys.stderr.isatty(),
                          realtime=args.realtime or fg is not None)
    finally:
        if shim is not None:
            shim.close()
    result.write(args.out, plots=not args.no_plots)
    s = result.summary
    print(f"{sc.name} on {s.plant}: {s.outcome}{' (' + s.reason + ')' if s.reason else ''}, collision_free="
          f"{str(s.collision_free).lower()}, {s.sim_time_s:.1f} s simulated in {s.wall_time_s:.2f} s "
          f"({s.realtime_factor:.0f}x real time) -> {args.out}")
    return EXIT_OK if result.success else EXIT_FAILED


def cmd_compare(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.compare import compare_plants

    report = compare_plants(sc)
    report.write(args.out, plots=not args.no_plots)
    print(report.to_markdown())
    return EXIT_OK if report.all_success else EXIT_FAILED


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "planner":
        from uavcosim.bench.planner import run_planner_bench

        run_planner_bench(args.out, quick=args.quick)
    else:
        from uavcosim.bench.loop import run_loop_bench

        run_loop_bench(args.out, quick=args.quick)
    return EXIT_OK


def _flightgear(value: str | None) -> str | None:
    """``--flightgear HOST:PORT`` checked and normalised (the plant's own parser; the CLI also needs the port)."""
    if value is None:
        return None
    from uavcosim.plants.jsbsim import parse_flightgear

    try:
        if ":" not in value:
            raise PlantSetupError("no port")
        host, port = parse_flightgear(value)
    except PlantSetupError:
        raise UsageError(f"--flightgear {value!r}: expected HOST:PORT with a port in 1..65535") from None
    return f"{host}:{port}"


def _add_planner_flags(s: argparse.ArgumentParser) -> None:
    s.add_argument("--no-backtracking", action="store_true", help="plain greedy rollout of the policy")
    s.add_argument("--solver", choices=[v.value for v in Solver], help="override planner.solver")
    s.add_argument("--terminal", choices=[v.value for v in TerminalValue],
                   help="override planner.terminal_value")
    s.add_argument("--model", choices=planner_models(),
                   help="override planner.model: the kinematic MDP (default) or the paper's grid MDP")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uavcosim",
        description="MDP collision avoidance for fixed-wing UAVs, flown on JSBSim (or the paper's simplified "
                    "lateral model) with a flatness reference and a passivity-based lateral controller.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"uavcosim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    v = sub.add_parser("validate", help="check scenario files (one line per file)")
    v.add_argument("files", nargs="+", metavar="FILE")
    v.set_defaults(func=cmd_validate)

    pl = sub.add_parser("plan", help="plan once from the start state; write plan.json and figures")
    pl.add_argument("scenario", type=Path)
    pl.add_argument("--out", type=Path, required=True)
    pl.add_argument("--no-plots", action="store_true")
    _add_planner_flags(pl)
    pl.set_defaults(func=cmd_plan)

    r = sub.add_parser("run", help="fly a scenario in closed loop; write summary.json, timeseries.csv, figures")
    r.add_argument("scenario", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--plant", choices=plant_kinds(), default="jsbsim",
                   help="the plant to fly (the plant registry): " + "; ".join(
                       f"{k}: {plant_spec(k).description}" for k in plant_kinds()))
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--flightgear", nargs="?", const="127.0.0.1:5550", metavar="HOST:PORT",
                   help="live view: stream JSBSim's FlightGear native-FDM output over UDP (default 127.0.0.1:5550); "
                        "implies --realtime")
    r.add_argument("--realtime", action="store_true", help="pace the run to the wall clock (for SITL, live views)")
    r.add_argument("--mavlink", metavar="URL",
                   help="also stream the commands over MAVLink, e.g. udpout:127.0.0.1:14550")
    r.add_argument("--mavlink-format", choices=["attitude", "actuators", "rc-override"], default="attitude",
                   help="SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET or RC_CHANNELS_OVERRIDE")
    _add_planner_flags(r)
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("compare", help="fly a scenario on both plants; write the gap table and overlays")
    c.add_argument("scenario", type=Path)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--no-plots", action="store_true")
    c.add_argument("--model", choices=planner_models(),
                   help="override planner.model: the kinematic MDP (default) or the paper's grid MDP")
    c.set_defaults(func=cmd_compare)

    b = sub.add_parser("bench", help="benchmarks: planner solvers, or the closed loop against bare JSBSim")
    b.add_argument("what", choices=["planner", "loop"])
    b.add_argument("--out", type=Path, required=True, help="JSON file for the rows")
    b.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    b.set_defaults(func=cmd_bench)

    cp = sub.add_parser("campaign", help="Monte Carlo encounter campaigns (not available yet)")
    cp.add_argument("rest", nargs=argparse.REMAINDER)
    cp.set_defaults(func=lambda a: (_err("'campaign' is not available yet (campaign issue)"), EXIT_BAD_INPUT)[1])
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as e:   # scenario, usage and set-up errors (an unknown aircraft, an untrimmable condition)
        _err(e)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
