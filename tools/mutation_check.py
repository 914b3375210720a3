#!/usr/bin/env python3
"""Mutation check: plant known bugs, one at a time, in a temporary copy of the repository, and require that the
tests catch every one.

    python tools/mutation_check.py                 # every bug in MUTATIONS
    python tools/mutation_check.py --no-baseline   # what .ci/run runs, right after the suite passed
    python tools/mutation_check.py --only pbc-aileron-sign summary-collision-free-always-true
    python tools/mutation_check.py --list          # the list, without running anything
    python tools/mutation_check.py --all-failures  # list every failing test of each bug (slower: no -x)

For each bug the repository tree (without ``.git`` and run outputs) is copied once into a temporary directory; the
bug's exact source-text replacement is applied to the copy, the bug's test files are run there
(``python -m pytest`` with the copy as working directory and first on ``PYTHONPATH``; the tool first checks that
``import uavcosim`` resolves into the copy, so an editable install of the original cannot shadow it), and the
file is restored (with its ``__pycache__``, so that numba's on-disk caches stay valid for the next bug). The
working tree is never written. A bug is *caught* when pytest fails; it *survives* when the tests pass.

The tool prints a table (bug id, file, description, the tests that caught it, seconds) and exits non-zero if a
bug survives, if a mutation is *broken* (its ``old`` text does not occur exactly once in the file: the code
changed and the list must be updated), or if the unmutated copy does not pass the tests in the first place
(skip that baseline with ``--no-baseline`` when the suite has just passed on the same tree, as in CI).

How to add a bug: append a :class:`Mutation` to ``MUTATIONS`` with

- ``id``: a short unique kebab-case name;
- ``file``: the path of the source file, relative to the repository root;
- ``description``: what the bug does, in a few words;
- ``old`` / ``new``: the exact source text to replace and its replacement. ``old`` must occur exactly once in
  ``file`` (copy it from the source, with its indentation; include enough context to make it unique);
- ``tests``: the test files (or ``file::test`` node ids) that must catch it, most specific (fastest) first.

Then run ``python tools/mutation_check.py --only <id>`` and check that it is caught, and by the test you meant.
Prefer code that is not about to be rewritten, so that the list stays maintained.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".git", ".venv", "runs", ".pytest_cache", ".hypothesis", ".ruff_cache", "*.egg-info",
                                "build", "dist")
TIMEOUT_S = 900


@dataclass(frozen=True)
class Mutation:
    id: str
    file: str
    description: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS: tuple[Mutation, ...] = (
    # --- the MAVLink link (issue 12)
    Mutation("mavlink-any-url-opened", "uavcosim/mavlink/shim.py",
             "the MAVLink URL is handed to pymavlink unchecked (a file path is truncated, a /bin/ path run)",
             "        self.link = check_link(url, allow_remote=allow_remote)",
             "        self.link = check_link('udpout:127.0.0.1:1', allow_remote=True).__class__(url, 'any')",
             ("tests/test_mavlink.py::test_the_shim_itself_refuses_a_file_or_program_path_and_touches_nothing",)),
    Mutation("mavlink-v1-frames", "uavcosim/mavlink/shim.py",
             "frames are packed by pymavlink's default dialect (MAVLink 1 unless MAVLINK20 is set)",
             "        self._mav = mav2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)",
             "        self._mav = mavutil.mavlink.MAVLink(self, srcSystem=source_system, "
             "srcComponent=source_component)",
             ("tests/test_mavlink.py::test_frames_are_mavlink2_whatever_pymavlinks_default",)),
    Mutation("mavlink-tlog-not-written", "uavcosim/mavlink/shim.py",
             "the frames sent are not recorded in the tlog",
             "        if self._send(buf) and self._tlog is not None:",
             "        if self._send(buf) and self._tlog is not None and False:",
             ("tests/test_mavlink.py::test_the_tlog_reads_back_with_pymavlink_and_holds_the_commands_of_the_timeseries",)),
    Mutation("mavlink-unsigned-out", "uavcosim/mavlink/shim.py",
             "with a signing key, outgoing frames go out unsigned",
             "            sg.secret_key, sg.link_id, sg.sign_outgoing = bytes(signing_key), 0, True",
             "            sg.secret_key, sg.link_id, sg.sign_outgoing = bytes(signing_key), 0, False",
             ("tests/test_mavlink.py::test_signing_both_ways_and_injections_rejected_and_counted",)),
    Mutation("mavlink-default-target-ids", "uavcosim/mavlink/shim.py",
             "the commands keep targeting system 1 after the autopilot's heartbeat named another",
             "        self.target = self.autopilot\n",
             "        self.target = self.target\n",
             ("tests/test_mavlink.py::test_the_run_waits_for_the_autopilots_heartbeat_and_targets_its_ids",)),
    Mutation("mavlink-plant-yaw-rate-from-body-r", "uavcosim/plants/mavlink.py",
             "the MAVLink plant takes the body yaw rate r for the Euler rate psi' (wrong in a banked turn)",
             "    return p_rps + math.tan(pitch_rad) * qr, q_rps * cp - r_rps * sp, qr / ct",
             "    return p_rps + math.tan(pitch_rad) * qr, q_rps * cp - r_rps * sp, r_rps",
             ("tests/test_mavlink_plant.py::test_euler_rates_invert_the_body_rates_of_known_euler_rates",)),
    Mutation("mavlink-plant-east-north-swapped", "uavcosim/plants/mavlink.py",
             "the MAVLink plant reads GLOBAL_POSITION_INT's north and east velocities swapped",
             "    vn, ve, vd = gpi.vx * 0.01, gpi.vy * 0.01, gpi.vz * 0.01",
             "    ve, vn, vd = gpi.vx * 0.01, gpi.vy * 0.01, gpi.vz * 0.01",
             ("tests/test_mavlink_plant.py::test_telemetry_maps_through_the_scenarios_tangent_plane_to_within_its_"
              "quantisation",)),
    Mutation("mavlink-plant-no-start-check", "uavcosim/plants/mavlink.py",
             "the MAVLink plant flies from wherever the vehicle is, without checking the scenario's start",
             "        if off_m > self.start_tolerance_m or off_rad > self.start_heading_tolerance_rad:",
             "        if False:",
             ("tests/test_mavlink_plant.py::test_a_vehicle_away_from_the_start_is_refused_with_the_sitl_location",)),
    Mutation("mavlink-rc-undriven-released", "uavcosim/mavlink/shim.py",
             "the undriven RC channels are sent as 0, which releases them to the radio instead of ignoring them",
             "        out = [RC_IGNORE] * 8",
             "        out = [0] * 8",
             ("tests/test_mavlink_plant.py::test_the_rc_map_round_trips_within_one_microsecond_and_ignores_the_"
              "undriven_channels",)),
    Mutation("mavlink-rate-not-applied", "uavcosim/mavlink/shim.py",
             "--mavlink-rate-hz is ignored: every tick's command goes out",
             "        if self.rate_hz is not None:\n            if sp.t_s",
             "        if self.rate_hz is None:\n            if sp.t_s",
             ("tests/test_mavlink_plant.py::test_the_command_rate_decimates_the_ticks_on_simulated_time",)),
    Mutation("mavlink-heartbeat-thread-silent", "uavcosim/mavlink/shim.py",
             "the GCS heartbeat thread sends nothing (none while the plant is set up, a replan runs, or at all)",
             "            wait_s = shim._heartbeat_if_due()",
             "            wait_s = HEARTBEAT_PERIOD_S",
             ("tests/test_mavlink.py::test_our_heartbeat_keeps_its_rate_while_the_loop_is_busy_elsewhere",)),
    Mutation("mavlink-arduplane-standard-mask", "uavcosim/mavlink/shim.py",
             "ArduPlane gets the standard attitude mask, which forces pitch 0 and the trim throttle over its TECS",
             "    return ATTITUDE_MASK_ARDUPLANE_ROLL if autopilot == 3 else ATTITUDE_MASK_STANDARD",
             "    return ATTITUDE_MASK_STANDARD",
             ("tests/test_mavlink.py::test_the_attitude_type_mask_suits_the_autopilot_heard",)),
    Mutation("mavlink-plant-zero-position-taken", "uavcosim/plants/mavlink.py",
             "GLOBAL_POSITION_INT at latitude and longitude 0 (no GPS fix yet) is taken as a position",
             "    return not (gpi.lat == 0 and gpi.lon == 0)",
             "    return True",
             ("tests/test_mavlink_plant.py::test_before_a_position_fix_the_plant_waits_and_without_one_it_says_so",)),
    Mutation("mavlink-link-loss-not-counted", "uavcosim/mavlink/shim.py",
             "a lost heartbeat is not counted",
             "                self.link_lost_s += now - silent_from",
             "                self.link_lost_s += 0.0",
             ("tests/test_mavlink.py::test_link_loss_mid_run_is_reported",)),
    Mutation("mavlink-offboard-without-setpoints", "uavcosim/mavlink/shim.py",
             "PX4 is asked for OFFBOARD before any setpoint has streamed (it would refuse)",
             "            for _ in range(10):\n                self.send(first)",
             "            for _ in range(0):\n                self.send(first)",
             ("tests/test_mavlink.py::test_the_mode_is_set_and_acknowledged_before_flying",)),
    # --- campaigns (issue 13)
    Mutation("campaign-risk-ratio-arms-swapped", "uavcosim/campaign/report.py",
             "the risk ratio divides the avoidance-off rate by the avoidance-on rate",
             'doc["risk_ratio"] = _ratio([r["on"]["nmac"] for r in paired], [r["off"]["nmac"] for r in paired])',
             'doc["risk_ratio"] = _ratio([r["off"]["nmac"] for r in paired], [r["on"]["nmac"] for r in paired])',
             ("tests/test_campaign.py::test_the_aggregate_counts_rates_and_pairs_from_the_records",)),
    Mutation("campaign-nmac-at-the-safety-distance", "uavcosim/campaign/fly.py",
             "an NMAC is counted at the safety distance instead of campaign.nmac_m",
             "    m = flight_metrics(doc, ch, nmac_m=nmac_m)",
             '    m = flight_metrics(doc, ch, nmac_m=float(doc.get("planner", {}).get("safety_distance_m", 50.0)))',
             ("tests/test_campaign.py::test_metrics_of_encounters_with_known_answers",)),
    Mutation("campaign-surprise-not-checked", "uavcosim/campaign/model.py",
             "a manoeuvring intruder may already be in conflict before its manoeuvre",
             '        if g["maneuver"] and e.surprise:',
             '        if g["maneuver"] and e.surprise and False:',
             ("tests/test_campaign.py::test_every_encounter_keeps_the_model_guarantees",)),
    Mutation("campaign-unavoidable-block", "uavcosim/campaign/model.py",
             "a rectangle the start flies into whichever way it turns is admitted",
             " or not _can_turn_away(blo - start, bhi - start, own_v, roll_deg, e.reaction_s):",
             " or False:",
             ("tests/test_campaign.py::test_no_block_is_unavoidable_from_the_start",)),
    Mutation("campaign-moving-target-leaves-the-grid", "uavcosim/campaign/model.py",
             "a moving target's track is not kept in the grid until the time limit",
             "    pts = [np.zeros(2), meet, target0, target0 + duration_s * v_t]",
             "    pts = [np.zeros(2), meet, target0]",
             ("tests/test_campaign.py::test_a_moving_target_stays_in_the_grid_until_the_time_limit",)),
    Mutation("reference-cycle-through-the-planner", "uavcosim/planner/api.py",
             "the tail solver's closure captures the planner (a reference cycle per planner)",
             "            self._solver = lambda model, buffers: tail.solve(model)",
             "            self._solver = lambda model, buffers: self._tail.solve(model)",
             ("tests/test_reference_cycles.py",)),
    Mutation("kinematic-step-reward-undiscounted", "uavcosim/planner/kinematic.py",
             "a primitive's step reward is r_step d at its start, not discounted as its layers elapse",
             "    return r_step * (1.0 - gamma ** dur_layers) / (1.0 - gamma)",
             "    return r_step * dur_layers",
             ("tests/test_planner_kinematic.py::test_a_target_behind_the_vehicle_is_reached_by_turning_round",)),
    Mutation("search-in-flight-dropped-for-a-non-loop", "uavcosim/planner/lattice_replanner.py",
             "a searched path in flight gives way to any plan under the loop threshold, however much longer",
             "    if got is None and not looping:",
             "    if not looping:",
             ("tests/test_pose_search.py::test_plans_that_loop_round_narrow_gaps_give_way_to_the_search",
              "tests/test_near_pass.py")),
    Mutation("campaign-torn-line-kept", "uavcosim/campaign/execute.py",
             "a torn last line of encounters.jsonl is not removed before appending",
             "            fh.truncate(end)",
             "            pass",
             ("tests/test_campaign.py::test_a_torn_last_line_is_repaired_and_another_campaign_refused",)),
    Mutation("swallowed-interrupt-ignored", "uavcosim/sim.py",
             "a SIGINT whose KeyboardInterrupt Python swallowed (a weakref callback) no longer ends the run",
             "                stop.check()   # a signal whose KeyboardInterrupt",
             "                pass   # a signal whose KeyboardInterrupt",
             ("tests/test_outputs.py::test_an_interrupt_python_swallows_still_stops_the_run",)),
    # --- the three bugs of issue 8
    Mutation("summary-collision-free-always-true", "uavcosim/metrics.py",
             "the summary reports collision_free = true whatever the run did",
             "collision_free=bool(collision_free),", "collision_free=True,",
             ("tests/test_verdict.py",)),
    Mutation("validate-negative-speed", "uavcosim/scenario.py",
             "validation rejects a zero speed (any open lower bound) but accepts a negative one",
             'if lo is not None and not (v > lo if meta["lo_open"] else v >= lo):',
             'if lo is not None and not (abs(v) > lo if meta["lo_open"] else v >= lo):',
             ("tests/test_scenario_bounds.py",)),
    Mutation("pbc-aileron-sign", "uavcosim/control/laws.py",
             "the PBC's aileron command has the wrong sign (caught by the closed-loop tests alone)",
             "return PBC_OK, u0, u1, u0, u1, False",
             "return PBC_OK, -u0, u1, u0, u1, False",
             ("tests/test_sim_simplified.py", "tests/test_sim_jsbsim.py")),
    Mutation("pbc-rudder-sign", "uavcosim/control/laws.py",
             "the PBC's rudder command has the wrong sign (caught by the closed-loop tests alone)",
             "return PBC_OK, u0, u1, u0, u1, False",
             "return PBC_OK, u0, -u1, u0, u1, False",
             ("tests/test_sim_simplified.py", "tests/test_sim_jsbsim.py")),
    # --- one in each component
    Mutation("predict-past-cpa-conflict", "uavcosim/planner/predict.py",
             "a closest approach in the past counts as a conflict (few-intruder path)",
             "conf.append(m <= r_safe_m and 0.0 <= t <= lookahead_s)",
             "conf.append(m <= r_safe_m and t <= lookahead_s)",
             ("tests/test_predict.py",)),
    Mutation("occupancy-no-cell-margin", "uavcosim/planner/occupancy.py",
             "intruder discs lose the half-diagonal cell margin (radius = safety distance only)",
             "    return safety_m + 0.5 * math.sqrt(2.0) * cell_m", "    return safety_m",
             ("tests/test_planner_occupancy.py",)),
    Mutation("mdp-fast-wrong-side-slip", "uavcosim/planner/mdp.py",
             "the fast solver's action 4 (west) slips twice to the same side instead of one each way",
             "v = p * r4 + q * (r3 + r5)", "v = p * r4 + q * (r3 + r3)",
             ("tests/test_planner_mdp.py",)),
    Mutation("backtrack-revisits-cells", "uavcosim/planner/backtrack.py",
             "backtracking may revisit a cell already on the path (the no-revisit check dropped)",
             "if blocked[tn, ci, cj] or (on_path[ci, cj] and not is_target) or tried[ci, cj, a]:",
             "if blocked[tn, ci, cj] or tried[ci, cj, a]:",
             ("tests/test_planner_backtrack.py",)),
    Mutation("flatness-roll-limit-doubled", "uavcosim/planner/flatness.py",
             "the flatness reference clamps the commanded roll at twice the limit",
             "acc = 2.0 * v * v * se / max(l1, 1e-6)\n        phic = math.atan(acc / g)\n"
             "        phic = min(max(phic, -phi_max), phi_max)",
             "acc = 2.0 * v * v * se / max(l1, 1e-6)\n        phic = math.atan(acc / g)\n"
             "        phic = min(max(phic, -2.0 * phi_max), 2.0 * phi_max)",
             ("tests/test_flatness.py",)),
    Mutation("flatness-feedforward-curvature-sign", "uavcosim/planner/flatness.py",
             "the kinematic plans' reference feeds the plan's curvature forward with the wrong sign",
             "acc = v * v * kap - omega_c * omega_c * e_y", "acc = -v * v * kap - omega_c * omega_c * e_y",
             ("tests/test_flatness.py",
              "tests/test_sim_simplified.py::test_every_plan_of_cases_1_to_3_is_flown_on_its_clock")),
    Mutation("connector-no-lead-straight", "uavcosim/planner/connector.py",
             "connectors turn from the vehicle's position at once, though their points claim a lead straight",
             "px, py = x0 + lead_m * math.cos(yaw_rad), y0 + lead_m * math.sin(yaw_rad)", "px, py = x0, y0",
             ("tests/test_connector.py",)),
    Mutation("sim-no-connectors", "uavcosim/planner/lattice_replanner.py",
             "replans from the measured pose start at the vehicle's cell centre (no connector onto the lattice)",
             "CONNECTOR_TRIES = 24\n", "CONNECTOR_TRIES = 0\n",
             ("tests/test_sim_simplified.py::test_every_plan_of_cases_1_to_3_is_flown_on_its_clock",
              "tests/test_sim_simplified.py::test_case3_first_replans_agree_and_the_roll_reference_does_not_dither")),
    Mutation("pbc-no-saturation", "uavcosim/control/laws.py",
             "the PBC never saturates (demands beyond Eq. 6 are sent as they are)",
             "if ratio > 1.0:", "if ratio > 1e9:",
             ("tests/test_sim_simplified.py::test_saturation_scenario_drives_both_surfaces_to_their_limits",
              "tests/test_pbc.py")),
    Mutation("simplified-roll-damping-sign", "uavcosim/plants/lateral.py",
             "the simplified plant adds the dissipative roll moment instead of subtracting it",
             "phi_dd = (m00 * da + m01 * dr - df0) / ix", "phi_dd = (m00 * da + m01 * dr + df0) / ix",
             ("tests/test_simplified.py", "tests/test_sim_simplified.py")),
    Mutation("jsbsim-rudder-sign", "uavcosim/plants/jsbsim.py",
             "the JSBSim plant sends the rudder to JSBSim with the wrong sign",
             "        RUDDER_SIGN * dr / scale.rudder_rad,", "        -RUDDER_SIGN * dr / scale.rudder_rad,",
             ("tests/test_jsbsim_signs.py", "tests/test_sim_jsbsim.py")),
    Mutation("validate-infinity-accepted", "uavcosim/scenario.py",
             "validation lets infinity through (only NaN is refused)",
             "    f = float(v)\n    if not math.isfinite(f):", "    f = float(v)\n    if math.isnan(f):",
             ("tests/test_scenario_bounds.py",)),
    Mutation("validate-intruder-at-safety-distance", "uavcosim/scenario.py",
             "an intruder starting exactly at the safety distance is accepted",
             "if d <= sc.planner.safety_distance_m:", "if d < sc.planner.safety_distance_m:",
             ("tests/test_scenario_bounds.py",)),
    Mutation("summary-separation-vs-zero", "uavcosim/metrics.py",
             "the summary counts only a zero separation as a loss of separation (not the safety distance)",
             "min_sep >= sc.planner.safety_distance_m", "min_sep > 0.0",
             ("tests/test_verdict.py",)),
    Mutation("clearance-inside-positive", "uavcosim/world.py",
             "the clearance to a rectangle is positive inside it (a run through a block looks clear)",
             "signed = np.where(outside > 0, outside, -inside)", "signed = np.where(outside > 0, outside, inside)",
             ("tests/test_verdict.py",)),
    Mutation("noise-no-y-position", "uavcosim/control/noise.py",
             "no position noise on y (the golden traces with noise must see it)",
             "spec.position_std_m, spec.position_std_m])", "spec.position_std_m, 0.0])",
             ("tests/test_regression_plants.py::test_closed_loop_golden_trace",)),
    Mutation("kinematic-side-landing-ignores-blocks", "uavcosim/planner/kinematic.py",
             "the kinematic solver's landing terms take one sideward neighbour as free even when it is blocked",
             "            xa = zero if ba else Va[k]",
             "            xa = Va[k]",
             ("tests/test_planner_kinematic.py",)),
    Mutation("kinematic-masks-forget-beyond-horizon", "uavcosim/planner/kinematic.py",
             "an intruder cell at the last layer no longer stands for the layers beyond it in the move masks",
             "    top = L if L < T else T + max_dl", "    top = L",
             ("tests/test_planner_kinematic.py::test_move_masks_are_their_definition",)),
    Mutation("kinematic-extraction-ignores-occupancy", "uavcosim/planner/kinematic.py",
             "the time-true extraction no longer checks a primitive's curve against the occupied cells",
             "        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or blocked[lay, ci, cj]:\n            return 1",
             "        if ci < 0 or ci >= nx or cj < 0 or cj >= ny:\n            return 1",
             ("tests/test_planner_kinematic.py",)),
    Mutation("kinematic-no-search-rescue", "uavcosim/planner/lattice_replanner.py",
             "the kinematic planner's last-resort path search is never tried (the cell-centre plan is flown)",
             "    if rescued is None:\n        rescued = _search_rescue(",
             "    if rescued is None and False:\n        rescued = _search_rescue(",
             ("tests/test_pose_search.py",)),
    Mutation("kinematic-search-no-emergency-roll", "uavcosim/planner/lattice_replanner.py",
             "the last-resort search never tries the emergency roll limit",
             "    if c.max_roll_deg > c.reference_max_roll_deg:\n        emergency",
             "    if False:\n        emergency",
             ("tests/test_pose_search.py",)),
    Mutation("kinematic-search-escape-inside-the-grid", "uavcosim/planner/lattice_replanner.py",
             "the last-resort search's escape may not leave the grid",
             "            tries.append((radius, escape, settle, radius))",
             "            tries.append((radius, escape, settle, 0.0))",
             ("tests/test_pose_search.py::test_a_start_only_an_escape_clears_is_flown_within_the_roll_limit",)),
    Mutation("kinematic-search-escape-slow-roll-in", "uavcosim/planner/lattice_replanner.py",
             "the escape's reference keeps the default roll shaping (2.5 s) although its path assumes a 1 s one",
             "    return dataclasses.replace(res, waypoints_m=points_m, times_s=times_s, reached_target=True,",
             "    settling_s = None\n    return dataclasses.replace(res, waypoints_m=points_m, times_s=times_s, "
             "reached_target=True,",
             ("tests/test_pose_search.py::test_a_start_only_an_escape_clears_is_flown_within_the_roll_limit",)),
    Mutation("kinematic-search-escape-anywhere", "uavcosim/planner/lattice_replanner.py",
             "the escape is tried whenever the emergency limit fails, boxed in or not",
             "        if not out.any():\n            return False",
             "        if False:\n            return False",
             ("tests/test_pose_search.py::test_a_sharp_capture_is_not_flown_at_the_escapes_limit",)),
    Mutation("kinematic-terminal-keeps-a-missing-curve", "uavcosim/planner/api.py",
             "a reaching plan keeps its curve whenever it passes within the capture radius (no terminal search)",
             "TERMINAL_CAPTURE_FRACTION = 0.5", "TERMINAL_CAPTURE_FRACTION = 1.0",
             ("tests/test_pose_search.py::test_a_reaching_plan_that_misses_the_capture_disc_is_searched_into_it",)),
    Mutation("fallback-overridden-off-grid", "uavcosim/planner/lattice_replanner.py",
             "off the grid, the way back onto it always overrides the least-risk fallback, intruder or not",
             "            least_risk = not off_grid or _fallback_beats_recovery(",
             "            least_risk = not off_grid and _fallback_beats_recovery(",
             ("tests/test_fallback.py::test_off_the_grid_the_way_back_gives_way_to_the_fallback_only_when_it_would_lose_separation",
              "tests/test_sim_kinematic.py::test_off_the_grid_the_fallback_is_not_overridden_by_a_way_back_into_the_intruder")),
    Mutation("fallback-ignores-measured-roll", "uavcosim/planner/fallback.py",
             "the least-risk candidates start wings level whatever the measured roll",
             "    phi[:, 0] = roll_rad", "    phi[:, 0] = 0.0",
             ("tests/test_fallback.py",)),
    Mutation("fallback-turn-sign", "uavcosim/planner/fallback.py",
             "the least-risk candidates turn the wrong way for their roll",
             "    yaw_rate = G_MPS2 * np.tan(phi) / speed_mps", "    yaw_rate = -G_MPS2 * np.tan(phi) / speed_mps",
             ("tests/test_fallback.py",)),
    Mutation("fallback-never-kept", "uavcosim/planner/lattice_replanner.py",
             "the least-risk path in flight is dropped for any new candidate that scores higher",
             "kept[2] >= score - FALLBACK_SWITCH_MARGIN_M", "kept[2] >= score + FALLBACK_SWITCH_MARGIN_M",
             ("tests/test_fallback.py",)),
    Mutation("fallback-kept-after-success", "uavcosim/planner/lattice_replanner.py",
             "a least-risk path flown before a free path is kept again at the next failure",
             "            self._fallback = None\n", "            pass\n",
             ("tests/test_fallback.py",)),
    Mutation("cell-plan-always-flown", "uavcosim/planner/lattice_replanner.py",
             "an unflyable plan from the vehicle's cell is flown with an intruder near, whatever the fallback offers",
             "CELL_PLAN_MAX_HEADING_ERROR_RAD = math.radians(22.5)", "CELL_PLAN_MAX_HEADING_ERROR_RAD = math.inf",
             ("tests/test_late_manoeuvre_losses.py",)),
    Mutation("cell-plan-fails-for-any-fallback", "uavcosim/planner/lattice_replanner.py",
             "an unflyable plan from the cell gives way to the fallback however badly the fallback scores",
             "            and least_risk()[2] >= CELL_PLAN_FALLBACK_MIN_SCORE_M):", "            and True):",
             ("tests/test_late_manoeuvre_losses.py::test_an_unflyable_cell_plan_gives_way_only_to_a_fallback_that_keeps_clear",)),
    Mutation("cell-plan-fails-without-a-fallback", "uavcosim/planner/lattice_replanner.py",
             "with the hold fallback an unflyable cell plan is still failed for a least-risk manoeuvre nobody flies",
             "fallback_path if with_least_risk else None)", "fallback_path)",
             ("tests/test_fallback.py::test_with_the_hold_fallback_no_plan_is_failed_for_a_least_risk_manoeuvre_that_will_not_fly",)),
    Mutation("flown-check-off", "uavcosim/planner/lattice_replanner.py",
             "a plan whose reference, flown from the aircraft's state, loses separation is flown anyway",
             "        if flown >= 0.0 or flown >= self._own_score(plan, reference, world) - FLOWN_CHECK_MARGIN_M:",
             "        if True:",
             ("tests/test_fallback.py", "tests/test_late_manoeuvre_losses.py")),
    Mutation("flown-check-ignores-own-clock", "uavcosim/planner/lattice_replanner.py",
             "the flown check replaces plans that come as close to an intruder on their own clock as flown",
             "        if flown >= 0.0 or flown >= self._own_score(plan, reference, world) - FLOWN_CHECK_MARGIN_M:",
             "        if flown >= 0.0:",
             ("tests/test_fallback.py",)),
    Mutation("flown-check-fallback-not-dominating", "uavcosim/planner/lattice_replanner.py",
             "the flown check flies a manoeuvre that comes nearer than the plan to an intruder hypothesis",
             " or not self._dominates(candidate, reference, plan.t_s, world):", ":",
             ("tests/test_sim_kinematic.py::test_the_flown_check_flies_no_fallback_that_comes_nearer_to_another_hypothesis",)),
    Mutation("dominance-ignores-hypotheses", "uavcosim/planner/lattice_replanner.py",
             "a manoeuvre dominates the reference whatever it does to each hypothesis",
             "        return bool(np.all(gaps[1] >= gaps[0]))", "        return True",
             ("tests/test_fallback.py",)),
    Mutation("flown-check-without-margin", "uavcosim/planner/lattice_replanner.py",
             "the flown check flies a least-risk manoeuvre that is not clearly better than the plan",
             "        if candidate[2] < score + FLOWN_CHECK_MARGIN_M or not", "        if candidate[2] < score or not",
             ("tests/test_fallback.py",)),
    Mutation("failures-counted-before-review", "uavcosim/sim.py",
             "a plan the planner's review fails is not counted in summary.planner_failures",
             "            plan, self.reference = self.make_reference(plan, sensed, world)\n"
             "        self.failures += bool(plan.failed)",
             "            self.reference = self.make_reference(plan, sensed, world)[1]\n"
             "        self.failures += bool(plan.failed)",
             ("tests/test_late_manoeuvre_losses.py",)),
    Mutation("chord-target-point-thinned", "uavcosim/planner/api.py",
             "the thinning of a plan's curve may drop the target point of its closing chord",
             "        if chord_at is not None:\n            keep[chord_at] = True",
             "        if False:\n            keep[chord_at] = True",
             ("tests/test_near_pass.py",)),
    Mutation("emergency-reference-at-its-own-limit", "uavcosim/planner/lattice_replanner.py",
             "the emergency path's reference is bounded at the emergency roll itself, with no roll left to track",
             "SEARCH_EMERGENCY_TRACKING_DEG = 1.5", "SEARCH_EMERGENCY_TRACKING_DEG = 0.0",
             ("tests/test_pose_search.py",)),
    Mutation("float32-kernel-on-double-scalars", "uavcosim/planner/kinematic.py",
             "the float32 solve's probabilities and rewards stay float64, so its arithmetic is double precision",
             "    if Vp.dtype != np.float64:\n        p, q, r_tgt, r_obs", "    if False:\n        p, q, r_tgt, r_obs",
             ("tests/test_value_dtype.py",)),
    Mutation("tail-solver-keeps-the-other-precision", "uavcosim/planner/kinematic.py",
             "the tail solver keeps its value table when the model's precision changes",
             "        if (self._V is None or self._V.dtype != model.value_dtype\n",
             "        if (self._V is None\n",
             ("tests/test_value_dtype.py",)),
    Mutation("value-dtype-not-passed-to-the-model", "uavcosim/planner/api.py",
             "the planner's choice of precision never reaches the kinematic model (auto solves in float64)",
             "                                             static_mask=smask, value_dtype=dtype)",
             "                                             static_mask=smask)",
             ("tests/test_value_dtype.py",)),
    Mutation("cli-value-dtype-ignored", "uavcosim/cli.py",
             "--value-dtype is parsed but never reaches the scenario",
             '        changes["planner.value_dtype"] = ValueDtype(args.value_dtype).value',
             "        ValueDtype(args.value_dtype)",
             ("tests/test_cli_commands.py::test_plan_flags_override_the_scenario",)),
    Mutation("random-sweep-flies-unflyable", "tools/random_sweep.py",
             "--flyable-only flies an unflyable scenario instead of drawing another",
             "        if args.flyable_only and not can.reachable:", "        if False:",
             ("tests/test_random_sweep_tool.py",)),
    Mutation("kinematic-target-cell-needs-margin", "uavcosim/planner/api.py",
             "a target inside a block's margin keeps its cell blocked (the MDP can never reach it)",
             "        if float(np.min(rect_clearance(scenario.forbidden, np.array([[tx, ty]])))) <= 0.0:",
             "        if float(np.min(rect_clearance(scenario.forbidden, np.array([[tx, ty]])))) < self.margin_m:",
             ("tests/test_pose_search.py::test_a_target_inside_a_blocks_margin_is_still_reached",)),
    Mutation("kinematic-looping-plan-kept", "uavcosim/planner/lattice_replanner.py",
             "a reaching plan that loops is never replaced by the searched path",
             "LOOP_LENGTH_FACTOR = 2.0", "LOOP_LENGTH_FACTOR = 1e9",
             ("tests/test_pose_search.py::test_plans_that_loop_round_narrow_gaps_give_way_to_the_search",)),
    Mutation("kinematic-loop-a-lap-longer-kept", "uavcosim/planner/lattice_replanner.py",
             "a looping plan a turn circle longer than the searched path is kept unless it is twice as long",
             "    limit = max(LOOP_SHORTER_FRACTION * length, length - LOOP_SHORTER_BY_TURNS * 2.0 * math.pi"
             " * planner.r_min_m)",
             "    limit = LOOP_SHORTER_FRACTION * length",
             ("tests/test_near_pass.py::test_a_loop_a_turn_circle_longer_than_the_searched_path_gives_way_to_it",)),
    Mutation("threaded-kernel-shared-scratch", "uavcosim/planner/kinematic.py",
             "the threaded kernel's headings share one scratch row for their policy (a race between threads)",
             "                           n1, t, h, args[h])",
             "                           n1, t, h, args[0])",
             ("tests/test_solver_threads.py",)),
    Mutation("parallel-slot-not-exclusive", "uavcosim/planner/threads.py",
             "two Python threads may enter numba's parallel kernel at once (workqueue aborts the process)",
             "_lock = threading.Lock()",
             "_lock = threading.Semaphore(8)",
             ("tests/test_solver_threads.py",)),
    Mutation("solver-pace-ignored", "uavcosim/planner/threads.py",
             "the threaded kernel is kept though it is measured slower than the serial one (a busy core)",
             "    faster = _pace[True] < _pace[False]",
             "    faster = True",
             ("tests/test_solver_threads.py",)),
    Mutation("interrupt-in-compiled-code-fails-the-encounter", "uavcosim/campaign/fly.py",
             "a Ctrl-C that lands in a numba call (a SystemError caused by it) is recorded as a failed encounter",
             "            raise KeyboardInterrupt from e",
             "            pass",
             ("tests/test_campaign.py",)),
    Mutation("interrupt-in-compiled-code-tracebacks-the-run", "uavcosim/cli.py",
             "a Ctrl-C that lands in a numba call ends a run with a traceback instead of exit 130",
             "        if not (isinstance(e, KeyboardInterrupt) or stop.interrupted(e)):",
             "        if not isinstance(e, KeyboardInterrupt):",
             ("tests/test_outputs.py",)),
    Mutation("solver-pace-short-solves-counted", "uavcosim/planner/threads.py",
             "solves of a few layers enter the kernels' paces (their fixed set-up cost makes the kernel that ran them "
             "look slow)",
             "    if layers < PACE_MIN_LAYERS or states <= 0",
             "    if states <= 0",
             ("tests/test_solver_threads.py",)),
    Mutation("threaded-kernel-warmed-unasked", "uavcosim/planner/kinematic.py",
             "every planner warms the threaded kernel up, starting numba's threading layer (GNU OpenMP kills a "
             "process forked afterwards)",
             "    if solve_threads(PARALLEL_MIN_STATES) <= 1:\n        return\n    sm, dm, tm = model.masks()",
             "    sm, dm, tm = model.masks()",
             ("tests/test_solver_threads.py",)),
    Mutation("solver-threads-by-default", "uavcosim/planner/threads.py",
             "a solve uses numba's threads without being asked",
             "    if not raw:\n        return 1",
             "    if not raw:\n        return int(numba.config.NUMBA_NUM_THREADS)",
             ("tests/test_solver_threads.py",)),
    Mutation("campaign-solves-on-all-threads", "uavcosim/campaign/fly.py",
             "a campaign's encounters solve on numba's threads, competing with the other worker processes",
             "        with solver_threads(1):   # the campaign's workers already use the cores",
             "        if True:",
             ("tests/test_solver_threads.py",)),
    Mutation("roll-out-fan-dropped", "uavcosim/planner/intruders.py",
             "a turning intruder is predicted by its line and its arc only, not the roll-outs in between",
             "    if n_fan and fanned.size:",
             "    if False:",
             ("tests/test_rollout_fan.py",)),
    Mutation("roll-out-fan-over-the-whole-horizon", "uavcosim/planner/intruders.py",
             "the roll-out fan is kept beyond its window (a wall the width of the intruder's turn)",
             "        fan[late] = np.repeat(tracks[late][:, arcs], n_fan, axis=1)",
             "        pass",
             ("tests/test_rollout_fan.py",)),
    Mutation("kinematic-near-pass-ignored", "uavcosim/planner/lattice_replanner.py",
             "a plan that passes near the target before it reaches it is never searched into the capture disc",
             "    if dist[m] <= capture_m or dist[m] <= float(np.min(dist[i1 + 1:], initial=math.inf)):",
             "    if True:",
             ("tests/test_near_pass.py",)),
    Mutation("kinematic-near-pass-path-dropped", "uavcosim/planner/lattice_replanner.py",
             "a searched path begun for a near pass gives way to any plan under twice its length",
             "        near, limit = True, max(limit, length)",
             "        near = True",
             ("tests/test_near_pass.py::test_a_target_passed_inside_the_turn_circle_is_captured_on_the_first_pass",)),
    Mutation("pose-search-intruders-frozen", "uavcosim/planner/pose_search.py",
             "the path search checks every point against the intruders where they are now, not when it passes",
             "    k = int(t / dt + 0.5)",
             "    k = 0",
             ("tests/test_pose_search.py",)),
    Mutation("pose-search-turns-too-tight", "uavcosim/planner/pose_search.py",
             "the path search turns on half the radius it is given",
             "            k = (a - 1.0) / radius",
             "            k = 2.0 * (a - 1.0) / radius",
             ("tests/test_pose_search.py",)),
    Mutation("pose-search-float32-ties-repushed", "uavcosim/planner/pose_search.py",
             "the path search re-pushes poses of equal length when a float32 bin rounds up (it never ends)",
             "                if ge > best[i, j, ke % n_head] - 1e-2:",
             "                if ge >= best[i, j, ke % n_head]:",
             ("tests/test_pose_search.py",)),
    # --- issue 9 (the loop as parts) and issue 11 (outputs)
    Mutation("sim-attitude-plant-gets-pbc", "uavcosim/sim.py",
             "the loop runs the PBC for every plant, attitude plants included (no command levels)",
             "else _CONTROLLERS[CommandLevel(plant.command_level)](sc))", "else SurfaceController(sc))",
             ("tests/test_plugins.py",)),
    Mutation("sim-run-failure-escapes", "uavcosim/sim.py",
             "a reference or controller failure mid-run escapes the loop and loses the outputs",
             "                except RunFailure as e:", "                except PlantDiverged as e:",
             ("tests/test_plugins.py",)),
    Mutation("atomic-drops-user-files", "uavcosim/io/atomic.py",
             "a new run's output set drops the user's own files from the directory",
             "                if p.name not in owned and not (tmp / p.name).exists():",
             "                if False:",
             ("tests/test_outputs.py::test_a_new_run_replaces_the_previous_set_and_keeps_the_users_files",)),
    # --- issue 14
    Mutation("detection-range-ignored", "uavcosim/sim.py",
             "planner.detection_range_m is ignored: every intruder is known from t = 0",
             "        if rng is None:\n            return np.ones(len(intr_pos), dtype=bool)",
             "        if True:\n            return np.ones(len(intr_pos), dtype=bool)",
             ("tests/test_detection_range.py",)),
    Mutation("paper-reference-settling-below-eq35", "uavcosim/planner/paper_reference.py",
             "the paper reference's corner transitions settle in 0.9 x Eq. 35's t_s (roll peaks beyond the limit)",
             "        return np.maximum(eq35, self.floor), eq35",
             "        return np.maximum(0.9 * eq35, self.floor), eq35",
             ("tests/test_paper_reference.py",)),
    Mutation("plan-check-tests-the-polynomial", "uavcosim/planner/grid_replanner.py",
             "the paper model's plan-check tests the reference's Eq. 37 positions instead of where the aircraft flies",
             "xy = reference.flown_xy_many(", "xy = reference.xy_many(",
             ("tests/test_paper_reference.py::test_the_paper_models_plan_check_tests_where_the_aircraft_flies",)),
    # --- issue 10 (speed)
    Mutation("tail-solver-reuses-a-dynamic-layer", "uavcosim/planner/kinematic.py",
             "the tail solver takes the static world's values one layer too low (the last intruder mask's layer)",
             "max(a, last_mark + 1,", "max(a, last_mark,",
             ("tests/test_planner_kinematic.py::test_tail_solver_equals_the_full_solve_bit_for_bit",)),
    Mutation("fused-kernel-drops-the-last-primitive", "uavcosim/planner/kinematic.py",
             "the fused kinematic sweep keeps the first primitive of the tie order whatever the others are worth",
             "    return (v if better else best), (k if better else arg)",
             "    return best, arg",
             ("tests/test_planner_kinematic.py",)),
    Mutation("tail-solver-misses-intruder-cells", "uavcosim/planner/kinematic.py",
             "the marking scan reports the last layer an intruder blocks one layer too low",
             "                    last_cell = L\n", "                    last_cell = L - 1\n",
             ("tests/test_planner_kinematic.py",)),
    Mutation("holds-throttle-always-integrates", "uavcosim/control/laws.py",
             "the airspeed integrator winds up while the throttle is saturated (conditional integration dropped)",
             "    if not (t_raw != throttle and (t_raw > throttle) == (e_v > 0.0)):", "    if True:",
             ("tests/test_control_chain.py",)),
    Mutation("chain-ignores-pbc-failure", "uavcosim/sim.py",
             "the surface controller flies on when the compiled PBC reports a non-finite input or a singular M",
             "        if status:\n            raise PBCController.failure(",
             "        if False:\n            raise PBCController.failure(",
             ("tests/test_control_chain.py",)),
    Mutation("export-name-as-path", "uavcosim/campaign/__init__.py",
             "an exported encounter's file is named by the campaign's name as given (../ leaves --out)",
             '        path = out / f"{file_stem(sc.name)}.toml"', '        path = out / f"{sc.name}.toml"',
             ("tests/test_cli_outputs_refused.py",)),
    Mutation("campaign-arm-avoidance-settable", "uavcosim/campaign/spec.py",
             "a campaign may set planner.avoid_intruders, which turns the avoidance-on arm off too",
             '    if "avoid_intruders" in (c.scenario or {}).get("planner", {}):',
             '    if False:',
             ("tests/test_cli_outputs_refused.py",)),
    Mutation("cli-overrides-after-validation", "uavcosim/scenario.py",
             "the command line's --model is applied after the file is validated as written",
             "    return parse_scenario(apply_overrides(doc, overrides), source=str(path))",
             "    sc = parse_scenario(doc, source=str(path))\n    return replace(sc, **(overrides or {}))",
             ("tests/test_cli_outputs_refused.py",)),
    Mutation("clearance-allowance-dropped", "uavcosim/planner/lattice_replanner.py",
             "connectors, the continuation and the kept side are checked at the bare safety distance",
             "CLEARANCE_ALLOWANCE_M = 10.0\n", "CLEARANCE_ALLOWANCE_M = 0.0\n",
             ("tests/test_late_manoeuvre_losses.py",)),
    Mutation("no-replan-on-detected-turn", "uavcosim/sim.py",
             "an intruder's newly detected turn waits for the next periodic replan",
             "                news = bool((turning & ~self.turning).any())",
             "                news = False",
             ("tests/test_late_manoeuvre_losses.py",)),
    Mutation("turn-replan-for-every-planner", "uavcosim/sim.py",
             "the paper model (straight-line predictions) also replans on every detected intruder turn",
             '        self.replan_on_turn = bool(getattr(self.planner, "predicts_turns", False))',
             "        self.replan_on_turn = True",
             ("tests/test_late_manoeuvre_losses.py::test_the_paper_model_does_not_replan_on_a_detected_turn",)),
    Mutation("engine-wall-time-not-reset", "uavcosim/plants/jsbsim.py",
             "the JSBSim plant's engine wall time runs on across resets",
             "        self._max_speed_mps = self.max_speed_factor * ic.speed_mps\n        self.engine_wall_s = 0.0\n",
             "        self._max_speed_mps = self.max_speed_factor * ic.speed_mps\n",
             ("tests/test_jsbsim_plant.py::test_engine_wall_time_counts_jsbsims_steps_since_the_reset",)),
    Mutation("cost-to-go-diagonal-as-axis", "uavcosim/planner/kinematic.py",
             "the cost-to-go field's Dijkstra charges a diagonal cell the axis time",
             "                w = diag if a != 0 and b != 0 else axis", "                w = axis",
             ("tests/test_planner_kinematic.py::test_shortest_times_are_octile_distances_and_detour_round_a_wall",)),
    Mutation("path-curve-lags-a-sample", "uavcosim/planner/kinematic.py",
             "the kinematic path's timed curve gives each sample the previous sample's time",
             "            tms[r] = t0 + st[s]", "            tms[r] = t0 + st[s - 1]",
             ("tests/test_planner_kinematic.py", "tests/test_sim_kinematic.py")),
    Mutation("compiled-ticks-reference-not-interpolated", "uavcosim/compiled_ticks.py",
             "the compiled ticks hold the reference at its last grid row instead of interpolating",
             "                f = u - i\n", "                f = 0.0\n",
             ("tests/test_compiled_ticks.py",)),
    Mutation("compiled-ticks-measured-roll-noiseless", "uavcosim/compiled_ticks.py",
             "the compiled ticks control on the true roll, without its measurement noise",
             "        m_roll = roll + d_roll\n", "        m_roll = roll\n",
             ("tests/test_compiled_ticks.py",)),
    Mutation("noise-drawn-ahead-skips-a-row", "uavcosim/control/noise.py",
             "the noise drawn ahead skips one row of the generator's stream when it extends its buffer",
             "            more = rng.standard_normal((hi - self._b1 + 1 + _AHEAD, 4)) * self._std\n",
             "            more = rng.standard_normal((hi - self._b1 + 2 + _AHEAD, 4))[1:] * self._std\n",
             ("tests/test_noise.py",)),
)

@dataclass
class Outcome:
    mutation: Mutation
    status: str              # caught | SURVIVED | BROKEN | ERROR
    caught_by: list[str]
    seconds: float
    detail: str = ""


def _env(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    env["PYTHONDONTWRITEBYTECODE"] = "1"   # the copy's own .pyc files stay those of the original sources
    return env


def _check_import(copy: Path) -> None:
    """The copy's package, not the working tree's (an editable install would resolve there), is imported."""
    r = subprocess.run([sys.executable, "-c", "import uavcosim; print(uavcosim.__file__)"], cwd=copy, env=_env(copy),
                       capture_output=True, text=True, timeout=120)
    where = Path(r.stdout.strip() or "?").resolve()
    if r.returncode != 0 or copy.resolve() not in where.parents:
        raise SystemExit(f"mutation_check: the copy's package is not the one imported ({where}; {r.stderr.strip()})")


def _pytest(copy: Path, tests: tuple[str, ...], first_failure: bool = True) -> tuple[int, str]:
    cmd = [sys.executable, "-m", "pytest", "-q", *(["-x"] if first_failure else []), "-p", "no:cacheprovider",
           "-rf", *tests]
    try:
        r = subprocess.run(cmd, cwd=copy, env=_env(copy), capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return -1, "timeout"
    return r.returncode, r.stdout + r.stderr


def _failed_tests(output: str) -> list[str]:
    return sorted({m.group(1) for m in re.finditer(r"^(?:FAILED|ERROR) (\S+)", output, re.MULTILINE)})


def run_one(copy: Path, m: Mutation, first_failure: bool = True) -> Outcome:
    t0 = time.perf_counter()
    path = copy / m.file
    if not path.is_file():
        return Outcome(m, "BROKEN", [], 0.0, f"{m.file} does not exist")
    original = path.read_text()
    n = original.count(m.old)
    if n != 1:
        return Outcome(m, "BROKEN", [], 0.0, f"the text to replace occurs {n} times in {m.file}, not once")
    cache = path.parent / "__pycache__"
    saved = Path(tempfile.mkdtemp(prefix="pycache-")) if cache.is_dir() else None
    if saved is not None:
        shutil.copytree(cache, saved / "c")
    stat = path.stat()
    try:
        path.write_text(original.replace(m.old, m.new))
        rc, out = _pytest(copy, m.tests, first_failure)
    finally:
        path.write_text(original)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        if saved is not None:
            shutil.rmtree(cache, ignore_errors=True)
            shutil.copytree(saved / "c", cache)
            shutil.rmtree(saved, ignore_errors=True)
    dt = time.perf_counter() - t0
    if rc == 0:
        return Outcome(m, "SURVIVED", [], dt)
    if rc == 1:
        return Outcome(m, "caught", _failed_tests(out), dt)
    # 2 interrupted/collection error, 3 internal, 4 usage, 5 nothing collected, -1 timeout: not a test verdict
    tail = " | ".join(out.strip().splitlines()[-3:])
    return Outcome(m, "ERROR", _failed_tests(out), dt, f"pytest exit {rc}: {tail}")


def _table(results: list[Outcome]) -> str:
    rows = [("bug", "file", "description", "status", "caught by", "s")]
    for r in results:
        shown = [t.removeprefix("tests/") for t in r.caught_by[:3]]
        more = f" (+{len(r.caught_by) - 3} more)" if len(r.caught_by) > 3 else ""
        by = ", ".join(shown) + more if shown else r.detail or "-"
        rows.append((r.mutation.id, r.mutation.file, r.mutation.description, r.status, by, f"{r.seconds:.1f}"))
    widths = [max(len(row[k]) for row in rows) for k in range(5)]
    lines = []
    for n, row in enumerate(rows):
        lines.append(" | ".join(c.ljust(w) for c, w in zip(row[:5], widths, strict=True)) + " | " + row[5])
        if n == 0:
            lines.append("-+-".join("-" * w for w in widths) + "-+----")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="ID", help="run only these bugs")
    ap.add_argument("--list", action="store_true", help="list the bugs and exit")
    ap.add_argument("--no-baseline", action="store_true", help="do not first run the tests on the unmutated copy")
    ap.add_argument("--all-failures", action="store_true",
                    help="run each bug's tests to the end and list every failing test (default: stop at the first)")
    args = ap.parse_args(argv)

    ids = [m.id for m in MUTATIONS]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise SystemExit(f"mutation_check: duplicate ids {sorted(dup)}")
    chosen = list(MUTATIONS)
    wanted = args.only
    if wanted:
        unknown = sorted(set(wanted) - set(ids))
        if unknown:
            raise SystemExit(f"mutation_check: unknown bug ids {unknown}; known: {', '.join(ids)}")
        chosen = [m for m in MUTATIONS if m.id in wanted]
    if args.list:
        for m in chosen:
            print(f"{m.id:<40} {m.file:<32} {m.description}")
        return 0

    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="uavcosim-mutation-") as tmp:
        copy = Path(tmp) / "repo"
        shutil.copytree(ROOT, copy, ignore=IGNORE)
        _check_import(copy)
        print(f"mutation_check: {len(chosen)} bugs in a copy at {copy}", flush=True)
        if not args.no_baseline:
            tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
            rc, out = _pytest(copy, tests)
            if rc != 0:
                print(out[-3000:])
                print("mutation_check: the unmutated copy fails its tests; fix that first")
                return 1
            print(f"baseline: the unmutated copy passes ({len(tests)} test targets)", flush=True)
        results = []
        for m in chosen:
            r = run_one(copy, m, first_failure=not args.all_failures)
            results.append(r)
            print(f"  {r.status:<8} {m.id} ({r.seconds:.1f} s)", flush=True)
    print()
    print(_table(results))
    bad = [r for r in results if r.status != "caught"]
    print(f"\n{len(results) - len(bad)} of {len(results)} bugs caught in {time.perf_counter() - t_start:.0f} s")
    for r in bad:
        print(f"  {r.status}: {r.mutation.id} ({r.mutation.file}) {r.detail}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
