"""The planner benchmark in quick mode: schema of the rows and agreement of every solver with the fast one."""

from __future__ import annotations

import json

from uavcosim.bench.planner import layers_for, run_planner_bench


def test_quick_bench(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rows = run_planner_bench(out, quick=True)
    assert json.loads(out.read_text()) == rows
    solvers = {r["solver"] for r in rows}
    assert {"fast", "policy-iteration", "pymdptoolbox-vi", "pymdptoolbox-pi", "replan"} <= solvers
    for r in rows:
        assert {"solver", "nx", "ny", "layers", "median_ms", "ns_per_state_action", "peak_mb"} <= r.keys()
        if "max_rel_diff_vs_fast" in r:
            assert r["max_rel_diff_vs_fast"] <= 1e-9, r
    by = {r["solver"]: r for r in rows}
    # the kernel on kept arrays is the solver's, and its load floor is reported against it
    assert by["kinematic-kernel-warm"]["bit_identical"] is True
    for name in ("kinematic-load-floor", "kinematic-load-floor-resident"):
        assert by[name]["kernel_over_floor"] > 0 and by[name]["median_ms"] > 0, by[name]
    # the float32 rows: the same problem, values within float32 resolution of float64's (20 is the largest)
    for name in ("kinematic-float32", "kinematic-float32-1-thread"):
        r = by[name]
        assert r["speedup_vs_float64"] > 0 and r["max_abs_value_diff_vs_float64"] <= 4 * 20 * 1.2e-7, r
        assert 0 <= r["policy_differs_fraction"] < 0.02, r
    assert {"replan-kinematic-float32", "replan-kinematic-float32-1-thread"} <= solvers
    assert "fast" in capsys.readouterr().out
    assert [layers_for(s) for s in (25, 50, 100, 200)] == [60, 120, 240, 300]
