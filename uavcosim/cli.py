"""The ``uavcosim`` command line.

Bad input (a scenario, a flag) prints one line on stderr and exits 2, with no traceback and nothing
written; a run that flew but did not reach its target collision-free exits 1; success exits 0.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from uavcosim import __version__, stop
from uavcosim.errors import InputError, PlantSetupError, ScenarioError, UsageError
from uavcosim.mavlink.link_options import add_link_flags, link_flags_given, open_link
from uavcosim.planner import planner_models
from uavcosim.plants import plant_kinds, plant_spec
from uavcosim.scenario import Solver, TerminalValue, ValueDtype, load_scenario

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

EPILOG = """examples:
  uavcosim scenarios                                       # the shipped scenarios, by name
  uavcosim validate case1_static my_scenario.toml
  uavcosim plan local_minimum --out runs/lm --no-backtracking
  uavcosim run case3_cluttered --out runs/case3            # JSBSim plant
  uavcosim run case2_tracking --plant simplified --out runs/case2 --seed 7
  uavcosim run my_scenario.toml --out runs/mine --aircraft-dir ./my_aircraft
  uavcosim compare case1_static --out runs/cmp1
  uavcosim export runs/case3 --geojson --kml                 # tracks for QGIS / Google Earth
  uavcosim bench planner --out runs/bench_planner.json
"""


def _err(msg: str) -> None:
    print(f"uavcosim: error: {' '.join(str(msg).split())}", file=sys.stderr)


def _written(out: Path, write) -> bool:
    """Run ``write()``; a failure to write the outputs (after the work was done) is one line and False.

    The previous outputs in ``out`` are then as they were (:mod:`uavcosim.io.atomic`); the exit code is 1, as for a
    run that did not succeed, not 2 (the input was good: the flight happened)."""
    try:
        write()
    except (OSError, ValueError) as e:   # a full disk, a directory removed meanwhile, an unencodable name
        _err(f"the outputs could not be written to {out} ({type(e).__name__}: {e}); the previous ones, if any, "
             f"are as they were")
        return False
    return True


def _say(text: str) -> None:
    """Print ``text`` on stdout; a closed or full stdout is not an error (the outputs are already written)."""
    try:
        try:
            print(text, flush=True)
        except UnicodeEncodeError:   # a terminal that cannot show the name: shown with replacements
            enc = sys.stdout.encoding or "ascii"
            print(text.encode(enc, "replace").decode(enc), flush=True)
    except (BrokenPipeError, OSError):
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # and no error again at exit
        except (OSError, ValueError):
            pass


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line, pointing to ``--help`` (exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        _err(f"{message} (see '{self.prog} --help')")
        raise SystemExit(EXIT_BAD_INPUT)


def _out_dir(value: str) -> Path:
    """``--out``: a directory path; an empty one is refused (it would write into the current directory)."""
    if not value.strip():
        raise argparse.ArgumentTypeError("an output directory is required (got an empty path)")
    return Path(value)


SCENARIO_HELP = "a scenario file, or the name of a shipped scenario (uavcosim scenarios); an existing file wins"


def _scenario_file(arg: str | Path) -> Path:
    """A scenario argument: an existing file (it always wins), else the name of a shipped scenario."""
    p = Path(arg)
    if p.exists():
        return p
    from uavcosim.resources import scenario_names, scenario_path

    if len(p.parts) == 1:
        return scenario_path(str(p))   # an unknown name: ScenarioError listing the shipped names
    raise ScenarioError(f"{arg}: no such file (a shipped scenario is given by its name alone: "
                        f"{', '.join(scenario_names())})")


def _one_line(text: str, width: int = 72) -> str:
    """The first clause of a description, cut at a word boundary to ``width`` characters."""
    import re

    text = re.split(r";\s|\.\s+(?=[A-Z])", " ".join(text.split()), maxsplit=1)[0]   # not at "Sec. 5.2"
    return text if len(text) <= width else text[: width - 3].rsplit(" ", 1)[0] + "..."


def cmd_scenarios(args: argparse.Namespace) -> int:
    from uavcosim.resources import SHIPPED_SCENARIO_DIR, scenario_names, scenario_path

    _say(f"{'name':<18}{'grid (cells, cell)':<20}{'forbidden':>9}{'intruders':>10}  description")
    for name in scenario_names():
        sc = load_scenario(scenario_path(name))
        grid = f"{sc.grid.size[0]}x{sc.grid.size[1]}, {sc.grid.cell_m:g} m"
        _say(f"{name:<18}{grid:<20}{len(sc.forbidden):>9}{len(sc.intruders):>10}  "
              f"{_one_line(sc.description or sc.name)}")
    _say(f"(fly one with: uavcosim run NAME --out DIR; the files are in {SHIPPED_SCENARIO_DIR})")
    return EXIT_OK


def _compile_notice(sc, plants: Sequence[str] = (), fly: bool = True) -> None:
    """One line on stderr when numba is about to compile the kernels (its on-disk cache is cold)."""
    from uavcosim.jitcache import COMPILE_NOTICE, kernels_cold

    model = sc.planner.model
    if kernels_cold(str(getattr(model, "value", model)), plants, fly):
        print(COMPILE_NOTICE, file=sys.stderr, flush=True)


def _aircraft_dirs(args: argparse.Namespace) -> list[Path] | None:
    """``--aircraft-dir`` entries, each an existing directory; None when none was given."""
    dirs = list(getattr(args, "aircraft_dir", None) or [])
    for d in dirs:
        if not d.is_dir():
            raise UsageError(f"--aircraft-dir {d}: not a directory")
    return dirs or None


def _plant_options(args: argparse.Namespace, fg: str | None) -> dict[str, object]:
    """The plant options the flags give (``--flightgear``, ``--aircraft-dir``), None where not given."""
    return {"flightgear": fg, "aircraft_dirs": _aircraft_dirs(args)}


def cmd_validate(args: argparse.Namespace) -> int:
    worst = EXIT_OK
    for f in args.files:
        try:
            sc = load_scenario(_scenario_file(f))
        except ScenarioError as e:
            _say(f"{f}: error: {' '.join(str(e).removeprefix(f'{f}: ').split())}")
            worst = EXIT_BAD_INPUT
        else:
            _say(f"{f}: ok ({sc.name}: grid {sc.grid.size[0]}x{sc.grid.size[1]}, {len(sc.forbidden)} forbidden, "
                  f"{len(sc.intruders)} intruders)")
    return worst


def _load_with_overrides(args: argparse.Namespace):
    """Load the scenario with the planner flags common to ``plan`` and ``run`` set in it before it is validated
    (the file is checked as it will be flown: ``--model paper`` admits a speed the kinematic model refuses)."""
    changes: dict[str, object] = {}
    if getattr(args, "no_backtracking", False):
        changes["planner.backtracking"] = False
    if getattr(args, "solver", None):
        changes["planner.solver"] = Solver(args.solver).value
    if getattr(args, "terminal", None):
        changes["planner.terminal_value"] = TerminalValue(args.terminal).value
    if getattr(args, "model", None):
        changes["planner.model"] = args.model
    if getattr(args, "value_dtype", None):
        changes["planner.value_dtype"] = ValueDtype(args.value_dtype).value
    if getattr(args, "seed", None) is not None:
        changes["seed"] = args.seed
    return load_scenario(_scenario_file(args.scenario), overrides=changes)


def _check_out(out: Path) -> None:
    """``--out`` can receive the outputs: checked before anything is flown (exit 2, one line)."""
    from uavcosim.io.atomic import check_output_dir

    check_output_dir(out)


def cmd_plan(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.io.plan_output import write_plan
    from uavcosim.planner.api import plan_scenario

    _compile_notice(sc, fly=False)
    result = plan_scenario(sc)
    if not _written(args.out, lambda: write_plan(sc, result, args.out, plots=not args.no_plots,
                                                 figure_format=args.figure_format)):
        return EXIT_FAILED
    _say(f"{sc.name}: plan {result.status} ({len(result.grid_path)} steps, reached_target="
          f"{str(result.reached_target).lower()}, solve {result.solve_ms:.2f} ms) -> {args.out / 'plan.json'}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.sim import simulate

    fg = _flightgear(args.flightgear)
    options = _plant_options(args, fg)
    spec = plant_spec(args.plant)
    try:
        spec.refuse_others(options)   # --plant simplified --flightgear: a usage error, before anything flies
    except InputError as e:
        raise UsageError(str(e)) from None
    if args.speed is not None:
        if not (args.realtime or args.mavlink is not None or fg is not None):
            raise UsageError("--speed paces a run: give it with --mavlink or --realtime")
        if not (0.0 < args.speed <= 1000.0):   # nan fails both comparisons
            raise UsageError(f"--speed {args.speed:g}: must be in (0, 1000] simulated seconds per wall second")
    as_plant = not spec.standalone   # the autopilot is the plant (--plant mavlink): the link is its state
    if args.mavlink is None:
        if as_plant:
            raise UsageError(f"--plant {args.plant} flies the autopilot behind a link: give --mavlink URL")
        given = link_flags_given(args)
        if given:
            raise UsageError(f"{given[0]} is an option of the MAVLink link: give it with --mavlink")
    if as_plant and args.mavlink_wait_s is None:
        args.mavlink_wait_s = 10.0   # the autopilot is the plant: its heartbeat is needed to target it
    speed = 1.0 if args.speed is None else args.speed
    with contextlib.ExitStack() as stack:
        link = None
        if args.mavlink is not None:
            from uavcosim.mavlink.shim import Setpoint
            from uavcosim.plants.registry import limits_of

            lim = limits_of(sc)
            first = Setpoint(0.0, 0.0, 0.0, 0.0, 0.5, lim.max_aileron_rad, lim.max_rudder_rad, lim.max_aileron_rad,
                             0.0, sc.uav.heading_rad)
            link = stack.enter_context(open_link(args, args.mavlink, flag="--mavlink",
                                                 control_rate_hz=sc.controller.rate_hz, first=first,
                                                 temporary_tlog=True))
            if link.tlog_tmp is not None:
                stack.callback(link.tlog_tmp.unlink, missing_ok=True)
        if not args.quiet:
            _compile_notice(sc, (args.plant,))
        shim = link.shim if link is not None else None
        if as_plant:   # the plant paces itself and sends the commands; the stream is not sent a second time
            options = {**options, "mavlink_link": shim, "speed": speed}
        with contextlib.ExitStack() as flying:
            if link is not None:   # closed (the tlog complete) before the outputs are written
                flying.callback(link.close)
            result = simulate(sc, plant=args.plant, plant_options=spec.options_for(options),
                              mavlink=None if as_plant else shim,
                              progress=None if args.quiet else sys.stderr.isatty(),
                              realtime=(args.realtime or fg is not None or shim is not None) and not as_plant,
                              speed=speed)
        extra = {"mavlink.tlog": link.tlog_tmp} if link is not None and link.tlog_tmp is not None else None
        if not _written(args.out, lambda: result.write(args.out, plots=not args.no_plots,
                                                       figure_format=args.figure_format, extra=extra)):
            return EXIT_FAILED
    s = result.summary
    _say(f"{sc.name} on {s.plant}: {s.outcome}{' (' + s.reason + ')' if s.reason else ''}, collision_free="
          f"{str(s.collision_free).lower()}, {s.sim_time_s:.1f} s simulated in {s.wall_time_s:.2f} s "
          f"of plant set-up and flight loop ({s.realtime_factor:.0f}x real time; compiling, writing outputs and "
          f"figures not counted) -> {args.out}")
    return EXIT_OK if result.success else EXIT_FAILED


def cmd_mavlink_replay(args: argparse.Namespace) -> int:
    from uavcosim.mavlink.replay import load_commands, replay
    from uavcosim.mavlink.shim import MavlinkFormat

    if args.speed is not None and not (0.0 < args.speed <= 1000.0):
        raise UsageError(f"--speed {args.speed:g}: must be in (0, 1000] simulated seconds per wall second")
    sc, setpoints = load_commands(args.run_dir, MavlinkFormat(args.mavlink_format).value)
    speed = 1.0 if args.speed is None else args.speed
    with open_link(args, args.to, flag="--to", control_rate_hz=sc.controller.rate_hz, first=setpoints[0],
                   temporary_tlog=False) as link:
        st = replay(link.shim, setpoints, speed)
    _say(f"{args.run_dir}: {st.commands} {args.mavlink_format} commands ({st.span_s:.1f} s of the run) sent to "
         f"{args.to} in {st.wall_s:.1f} s at --speed {speed:g}; frames sent {st.sent}, dropped {st.dropped}, received "
         f"{st.received}")
    return EXIT_OK


def cmd_mavlink_location(args: argparse.Namespace) -> int:
    from uavcosim.plants.base import InitialCondition
    from uavcosim.plants.geo import LocalTangentPlane
    from uavcosim.plants.mavlink import sitl_location

    sc = load_scenario(_scenario_file(args.scenario))
    ic = InitialCondition.of_scenario(sc)
    loc = sitl_location(LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg), ic)
    print(loc)   # stdout: the location alone, for a script; stderr: what it is
    print(f"{sc.name} starts at x={ic.x_m:g} m, y={ic.y_m:g} m, {ic.altitude_m:g} m, heading "
          f"{math.degrees(ic.heading_rad) % 360.0:g} deg, {ic.speed_mps:g} m/s: sim_vehicle.py -v ArduPlane -l {loc} "
          f"(PX4: PX4_HOME_LAT, PX4_HOME_LON, PX4_HOME_ALT from the same numbers)", file=sys.stderr)
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args)
    _check_out(args.out)
    from uavcosim.compare import compare_plants

    given = _plant_options(args, None)
    plants = ("simplified", "jsbsim")
    _compile_notice(sc, plants)
    report = compare_plants(sc, plants, plant_options={k: plant_spec(k).options_for(given) for k in plants})
    if not _written(args.out, lambda: report.write(args.out, plots=not args.no_plots,
                                                   figure_format=args.figure_format)):
        return EXIT_FAILED
    _say(report.to_markdown())
    return EXIT_OK if report.all_success else EXIT_FAILED


def cmd_export(args: argparse.Namespace) -> int:
    from uavcosim.io.atomic import check_output_file
    from uavcosim.io.export import write_geojson, write_kml

    if args.every is not None and not (math.isfinite(args.every) and args.every > 0):
        raise UsageError(f"--every {args.every:g}: must be a positive number of seconds")
    both = args.geojson is None and args.kml is None   # neither flag: both files, at their default paths
    for flag, path in (("--geojson", args.geojson), ("--kml", args.kml)):
        if path:
            check_output_file(path, flag)
    written = []
    try:
        if both or args.geojson is not None:
            written.append(write_geojson(args.run_dir, args.geojson or None, every_s=args.every))
        if both or args.kml is not None:
            written.append(write_kml(args.run_dir, args.kml or None, every_s=args.every))
    except OSError as e:
        raise UsageError(f"{e.filename or args.run_dir}: cannot be written ({e.strerror or e})") from None
    _say(f"{args.run_dir}: exported -> {', '.join(str(p) for p in written)}")
    return EXIT_OK


def _campaign_file(arg: str) -> Path:
    """A campaign argument: an existing file, else the name of a shipped campaign."""
    p = Path(arg)
    if p.exists():
        return p
    from uavcosim.resources import SHIPPED_SCENARIO_DIR

    shipped = SHIPPED_SCENARIO_DIR / "campaigns" / f"{p.name}.toml"
    if len(p.parts) == 1 and shipped.is_file():
        return shipped
    names = sorted(q.stem for q in (SHIPPED_SCENARIO_DIR / "campaigns").glob("*.toml"))
    raise UsageError(f"{arg}: no such file (shipped campaigns: {', '.join(names)})")


def _campaign_interrupted(c: Any, out: Path, only: list[int] | None) -> str:
    """The one line an interrupted campaign ends with: how many of its encounters are recorded in ``out``, and
    what a rerun does (nothing recorded: nothing to resume)."""
    from uavcosim.campaign.execute import JSONL, read_records
    from uavcosim.errors import UavcosimError

    path = Path(out) / JSONL
    try:
        have = {r["k"] for r in read_records(path, c)} if path.exists() else set()
    except (OSError, ValueError, UavcosimError):
        return f"interrupted: run the same command again to resume from {path}"
    wanted = set(only) if only is not None else set(range(c.campaign.n))
    n = len(have & wanted)
    if not n:
        return "interrupted before any encounter was recorded: nothing to resume"
    if n == len(wanted):
        return (f"interrupted: every encounter asked for ({n}) is recorded in {path}; run the same command again "
                "to write campaign.json and the figures")
    return (f"interrupted: {n} of {len(wanted)} encounters are recorded in {path}; run the same command again to "
            "resume (only the rest is flown)")


def cmd_campaign(args: argparse.Namespace) -> int:
    import dataclasses

    from uavcosim.campaign import export_encounter, load_campaign, run

    overrides = {key: v for key, v in (("scenario.planner.model", args.model), ("campaign.plant", args.plant))
                 if v is not None}
    c = load_campaign(_campaign_file(args.campaign), overrides=overrides or None)
    if args.n is not None:
        if not 1 <= args.n <= c.campaign.n:
            raise UsageError(f"-n {args.n}: must be in 1..{c.campaign.n} (campaign.n)")
        c = dataclasses.replace(c, campaign=dataclasses.replace(c.campaign, n=args.n))
    if args.export is not None:
        if not 0 <= args.export < c.campaign.n:
            raise UsageError(f"--export {args.export}: must be in 0..{c.campaign.n - 1}")
        from uavcosim.io.atomic import check_target_dir

        check_target_dir(args.out)
        try:
            written = export_encounter(c, args.export, args.out)
        except OSError as e:
            raise UsageError(f"--out {args.out}: {e.filename2 or e.filename or args.out} cannot be written "
                             f"({e.strerror or e})"
                             ) from None
        for p in written:
            _say(f"wrote {p}")
        return EXIT_OK
    if args.workers is not None and args.dask:
        raise UsageError("--workers and --dask: the Dask cluster has its own workers; give one of them")
    try:
        doc = run(c, args.out, workers=args.workers, dask=args.dask, progress=args.progress,
                  plots=not args.no_plots, figure_format=args.figure_format, only=args.only)
    except KeyboardInterrupt:
        args.interrupted = _campaign_interrupted(c, args.out, args.only)
        raise

    def iv(d: dict | None) -> str:
        if not d or d.get("estimate") is None:
            return "undefined (no event without avoidance)"
        hi = d["high"] if d["high"] is not None else float("inf")
        return f"{d['estimate']:.3f} [{d['low']:.3f}, {hi:.3f}]"

    per_min = doc["encounters_per_min"]
    _say(f"{c.campaign.name}: {doc['ok']} of {c.campaign.n} encounters flown ({doc['n_failed']} failed) on "
         f"{c.campaign.plant}; loss of separation {iv(doc['loss_of_separation_rate'])}, NMAC "
         f"{iv(doc['nmac_rate'])}, reached {iv(doc['reached_rate'])}; risk ratio (NMAC) {iv(doc['risk_ratio'])}, "
         f"(loss of separation) {iv(doc['risk_ratio_loss_of_separation'])}"
         + (f"; {per_min:.1f} encounters/min" if per_min else "") + f" -> {args.out / 'campaign.json'}")
    return EXIT_OK if doc["complete"] and not doc["n_failed"] else EXIT_FAILED


def cmd_bench(args: argparse.Namespace) -> int:
    from uavcosim.io.atomic import check_output_file

    check_output_file(args.out)   # before the benchmark runs: its rows must not be lost at the end
    if args.what == "planner":
        from uavcosim.bench.planner import run_planner_bench

        run_planner_bench(args.out, quick=args.quick)
    elif args.what == "campaign":
        from uavcosim.bench.campaign import run_campaign_bench

        run_campaign_bench(args.out, quick=args.quick)
    else:
        from uavcosim.bench.loop import run_loop_bench

        run_loop_bench(args.out, quick=args.quick)
    return EXIT_OK


def _flightgear(value: str | None) -> str | None:
    """``--flightgear HOST:PORT`` checked and normalised (the plant's own parser; the CLI also needs the port)."""
    if value is None:
        return None
    from uavcosim.plants.jsbsim import parse_flightgear

    if ":" not in value:
        raise UsageError(f"--flightgear {value!r}: expected HOST:PORT with a port in 1..65535")
    try:
        host, port = parse_flightgear(value)
    except PlantSetupError as e:
        raise UsageError(f"--flightgear: {e}; expected HOST:PORT with a port in 1..65535") from None
    return f"{host}:{port}"


LOG_LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}


def _configure_logging(args: argparse.Namespace):
    """``-v`` / ``--log-level``: a stderr handler on the ``uavcosim`` logger for this command; returns the function
    that restores the logger as it was (``main`` calls it at the end, so in-process calls do not stack)."""
    import logging

    class _Stderr(logging.StreamHandler):
        """Writes to the current ``sys.stderr`` (a test's capture, or the real one)."""

        @property
        def stream(self):  # type: ignore[override]
            return sys.stderr

        @stream.setter
        def stream(self, value) -> None:
            pass

    name = args.log_level or ("debug" if args.verbose >= 2 else "info" if args.verbose == 1 else "warning")
    log = logging.getLogger("uavcosim")
    level, handler = log.level, _Stderr()
    handler.setFormatter(logging.Formatter("uavcosim: %(levelname)s: %(name)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(LOG_LEVELS[name])

    def restore() -> None:
        log.removeHandler(handler)
        log.setLevel(level)

    return restore


def _add_figure_format(s: argparse.ArgumentParser) -> None:
    s.add_argument("--figure-format", choices=["png", "svg", "pdf"], default="png",
                   help="the figures' file format (default png)")


def _add_planner_flags(s: argparse.ArgumentParser) -> None:
    s.add_argument("--no-backtracking", action="store_true", help="plain greedy rollout of the policy")
    s.add_argument("--solver", choices=[v.value for v in Solver], help="override planner.solver")
    s.add_argument("--terminal", choices=[v.value for v in TerminalValue],
                   help="override planner.terminal_value")
    s.add_argument("--model", choices=planner_models(),
                   help="override planner.model: the kinematic MDP (default) or the paper's grid MDP")
    _add_value_dtype(s)


def _add_value_dtype(s: argparse.ArgumentParser) -> None:
    s.add_argument("--value-dtype", choices=[v.value for v in ValueDtype],
                   help="override planner.value_dtype: the kinematic solver's values in float32 (faster), float64 "
                        "(policy iteration's values), or auto (the default: float32 while the target is within "
                        "float32's reach)")


AIRCRAFT_DIR_HELP = ("a directory of JSBSim models (NAME/NAME.xml) searched first for the scenario's uav.aircraft "
                     "(repeatable); then the directories of UAVCOSIM_AIRCRAFT_PATH, the shipped models, JSBSim's own")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="uavcosim",
        description="MDP collision avoidance for fixed-wing UAVs, flown on JSBSim (or the paper's simplified "
                    "lateral model) with a flatness reference and a passivity-based lateral controller.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"uavcosim {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0,
                   help="more log messages: -v info, -vv debug (default: warnings and errors)")
    p.add_argument("--log-level", choices=list(LOG_LEVELS), help="the level of the 'uavcosim' logger (wins over -v)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    v = sub.add_parser("validate", help="check scenario files (one line per file)")
    v.add_argument("files", nargs="+", metavar="SCENARIO", help=SCENARIO_HELP)
    v.set_defaults(func=cmd_validate)

    sl = sub.add_parser("scenarios", help="list the shipped scenarios (fly one by name: uavcosim run NAME ...)")
    sl.set_defaults(func=cmd_scenarios)

    pl = sub.add_parser("plan", help="plan once from the start state; write plan.json and figures")
    pl.add_argument("scenario", type=Path, help=SCENARIO_HELP)
    pl.add_argument("--out", type=_out_dir, required=True)
    pl.add_argument("--no-plots", action="store_true")
    _add_figure_format(pl)
    _add_planner_flags(pl)
    pl.set_defaults(func=cmd_plan)

    r = sub.add_parser("run", help="fly a scenario in closed loop; write summary.json, timeseries.csv, figures")
    r.add_argument("scenario", type=Path, help=SCENARIO_HELP)
    r.add_argument("--out", type=_out_dir, required=True)
    r.add_argument("--plant", choices=plant_kinds(), default="jsbsim",
                   help="the plant to fly (the plant registry): " + "; ".join(
                       f"{k}: {plant_spec(k).description}" for k in plant_kinds()))
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--aircraft-dir", type=Path, action="append", metavar="DIR", help=AIRCRAFT_DIR_HELP)
    r.add_argument("--no-plots", action="store_true")
    _add_figure_format(r)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--flightgear", nargs="?", const="127.0.0.1:5550", metavar="HOST:PORT",
                   help="live view: stream JSBSim's FlightGear native-FDM output over UDP (default 127.0.0.1:5550); "
                        "implies --realtime")
    r.add_argument("--realtime", action="store_true", help="pace the run to the wall clock (for SITL, live views)")
    r.add_argument("--mavlink", metavar="URL",
                   help="also stream the commands over MAVLink 2, paced to the wall clock x --speed: udpin:, udpout:, "
                        "udp:, tcp:, tcpin:HOST:PORT or a serial device (/dev/..., COM<n>); loopback only unless "
                        "--mavlink-allow-remote")
    add_link_flags(r, what="--mavlink")
    r.add_argument("--speed", type=float, default=None, metavar="X",
                   help="with --mavlink or --realtime: simulated seconds per wall-clock second (default 1)")
    _add_planner_flags(r)
    r.set_defaults(func=cmd_run)

    mv = sub.add_parser("mavlink", help="MAVLink tools: replay a finished run's commands to an autopilot; a "
                                            "scenario's start as a SITL location")
    mv_sub = mv.add_subparsers(dest="mavlink_command", metavar="ACTION", required=True)
    rp = mv_sub.add_parser("replay", help="stream a finished run's commands (its timeseries.csv) over MAVLink, on the "
                                          "run's own schedule")
    rp.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the output directory of a finished run")
    rp.add_argument("--to", required=True, metavar="URL",
                    help="udpin:, udpout:, udp:, tcp:, tcpin:HOST:PORT or a serial device (/dev/..., COM<n>); "
                         "loopback only unless --mavlink-allow-remote")
    rp.add_argument("--speed", type=float, default=None, metavar="X",
                    help="simulated seconds per wall-clock second (default 1)")
    add_link_flags(rp, what="--to")
    rp.set_defaults(func=cmd_mavlink_replay)
    lc = mv_sub.add_parser("location", help="print the scenario's start as sim_vehicle.py -l LAT,LON,ALT,HEADING "
                                            "(where SITL must fly from for --plant mavlink)")
    lc.add_argument("scenario", type=Path, metavar="SCENARIO", help=SCENARIO_HELP)
    lc.set_defaults(func=cmd_mavlink_location)

    c = sub.add_parser("compare", help="fly a scenario on both plants; write the gap table and overlays")
    c.add_argument("scenario", type=Path, help=SCENARIO_HELP)
    c.add_argument("--out", type=_out_dir, required=True)
    c.add_argument("--no-plots", action="store_true")
    _add_figure_format(c)
    c.add_argument("--aircraft-dir", type=Path, action="append", metavar="DIR", help=AIRCRAFT_DIR_HELP)
    c.add_argument("--model", choices=planner_models(),
                   help="override planner.model: the kinematic MDP (default) or the paper's grid MDP")
    _add_value_dtype(c)
    c.set_defaults(func=cmd_compare)

    b = sub.add_parser("bench", help="benchmarks: planner solvers, the closed loop against bare JSBSim, campaign "
                                     "throughput")
    b.add_argument("what", choices=["planner", "loop", "campaign"])
    b.add_argument("--out", type=_out_dir, required=True, help="JSON file for the rows")
    b.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    b.set_defaults(func=cmd_bench)

    ex = sub.add_parser("export", help="a run directory's tracks, target and forbidden regions as GeoJSON and/or KML")
    ex.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a directory written by 'uavcosim run'")
    ex.add_argument("--geojson", nargs="?", const="", metavar="FILE",
                    help="write GeoJSON (RFC 7946), to FILE or RUN_DIR/track.geojson")
    ex.add_argument("--kml", nargs="?", const="", metavar="FILE", help="write KML 2.2, to FILE or RUN_DIR/track.kml")
    ex.add_argument("--every", type=float, metavar="SECONDS",
                    help="keep one track sample per SECONDS (default: every control tick)")
    ex.set_defaults(func=cmd_export)

    cp = sub.add_parser("campaign", help="a Monte Carlo encounter campaign: rates, risk ratio, intervals",
                        description="Fly every encounter of a campaign file with avoidance on and off, streaming "
                                    "records to OUT/encounters.jsonl (a rerun resumes), then write "
                                    "OUT/campaign.json and figures. docs/campaigns.md.")
    cp.add_argument("campaign", metavar="FILE", help="a campaign file, or a shipped campaign's name "
                                                     "(campaign_smoke, campaign_standard)")
    cp.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    cp.add_argument("--workers", type=int, metavar="N", help="local processes (default: the usable CPUs)")
    cp.add_argument("--dask", metavar="ADDRESS", help="run on this Dask scheduler (tcp://host:8786) instead")
    cp.add_argument("--export", type=int, metavar="K", help="write encounter K as scenario files into --out "
                                                           "and exit")
    cp.add_argument("--only", type=int, nargs="+", metavar="K", help="fly only these encounters")
    cp.add_argument("-n", type=int, metavar="N", help="fly only the first N encounters (campaign.n = N)")
    cp.add_argument("--model", choices=planner_models(), help="planner.model of every encounter (a different "
                                                             "campaign: give it its own --out)")
    cp.add_argument("--plant", choices=plant_kinds(standalone=True),
                    help="campaign.plant: the plant every encounter is flown on (a different campaign: give it its "
                         "own --out)")
    cp.add_argument("--no-plots", action="store_true")
    cp.add_argument("--figure-format", choices=("png", "svg", "pdf"), default="png")
    cp.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                    help="a progress bar on stderr (default: when stderr is a terminal)")
    cp.set_defaults(func=cmd_campaign, interrupted="interrupted before any encounter was flown: nothing to resume")
    return p


def _interrupt(signum: int, frame: object) -> None:
    """SIGINT and SIGTERM: the plant closes, its temporary files go, no partial outputs. The stop is also kept
    (:mod:`uavcosim.stop`), so that one landing where Python swallows exceptions still ends the run."""
    stop.request()
    raise KeyboardInterrupt


def _quiet_swallowed_interrupt(previous_hook: Callable[[Any], None]) -> Callable[[Any], None]:
    """A ``sys.unraisablehook`` that stays silent on a KeyboardInterrupt from our handler (the stop is kept and
    honoured at the next safe point) and reports everything else as before."""
    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and stop.requested():
            return
        previous_hook(unraisable)
    return hook


_INTERRUPTED = "interrupted (outputs are written as one set: the directory holds the previous set or the new one)"


def main(argv: Sequence[str] | None = None) -> int:
    """The ``uavcosim`` command.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code: 0 success, 1 a run that did not reach its target collision-free, 2 bad input, 130
        interrupted (SIGINT or SIGTERM; the previous outputs are left as they were).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    restore_logging = _configure_logging(args)
    stop.clear()
    handled = [s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s is not None]
    previous = {s: signal.signal(s, _interrupt) for s in handled}
    previous_hook, sys.unraisablehook = sys.unraisablehook, _quiet_swallowed_interrupt(sys.unraisablehook)
    try:
        code = int(args.func(args))
        stop.check()   # an interrupt that was swallowed after the last safe point
    except InputError as e:   # scenario, usage and set-up errors (an unknown aircraft, an untrimmable condition)
        _err(e)
        code = EXIT_BAD_INPUT
    except (KeyboardInterrupt, Exception) as e:
        # a Ctrl-C that landed in compiled code surfaces as a SystemError caused by it (uavcosim.stop.interrupted)
        if not (isinstance(e, KeyboardInterrupt) or stop.interrupted(e)):
            raise
        _err(getattr(args, "interrupted", None) or _INTERRUPTED)
        code = 130
    finally:
        restore_logging()
        for s, handler in previous.items():
            signal.signal(s, handler)
        sys.unraisablehook = previous_hook
        stop.clear()
    try:
        sys.stdout.flush()
    except (BrokenPipeError, OSError):   # stdout closed or full: the outputs are written, the exit code stands
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
    return code


def console() -> None:
    """The ``uavcosim`` program: :func:`main`, then exit with its code. Once main has returned the outputs are
    written (or refused); a SIGINT or SIGTERM during the interpreter's shutdown is then ignored, instead of a
    traceback from whatever teardown code it lands in."""
    code = main()
    for sig in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)):
        if sig is not None:
            signal.signal(sig, signal.SIG_IGN)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
