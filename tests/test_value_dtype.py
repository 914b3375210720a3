"""``planner.value_dtype``: the kinematic solver in single precision (``"float32"``), double (``"float64"``), or
float32 while the target is well within float32's reach and float64 beyond (``"auto"``, the default;
docs/kinematic-planner.md, "Single-precision values").

float32 is exact backward induction in single precision, not an approximation of the float64 solve: its values are
within a few float32 ulps of policy iteration's (float64), and its policy differs only where two primitives' Q
values are closer than float32 can tell apart. The planner's machinery (the tail solver, the threaded kernel) keeps
its bit-for-bit guarantees in float32 as in float64.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numba import types
from test_planner_kinematic import _random_model, _tail_model, _tail_world

from uavcosim.planner import kinematic as K
from uavcosim.planner.api import Planner, plan_scenario
from uavcosim.planner.primitives import build_primitives, min_turn_radius_m
from uavcosim.scenario import ScenarioError, TerminalValue, ValueDtype, memory_estimate, parse_scenario

EPS32 = float(np.finfo(np.float32).eps)


def _as32(m: K.KinematicModel) -> K.KinematicModel:
    return dataclasses.replace(m, value_dtype=np.float32, _masks=[])


@pytest.mark.parametrize("seed", range(6))
def test_the_float32_solve_agrees_with_policy_iteration_within_float32_resolution(seed):
    m = _random_model(np.random.default_rng(seed), moving=seed % 2 == 1)
    a, b = K.solve_kinematic(_as32(m)), K.solve_kinematic_pi(m)
    assert a.value.dtype == np.float32 and b.value.dtype == np.float64
    scale = max(1.0, float(np.abs(b.value).max()))
    # measured 1.30e-6 to 1.49e-6 on 20, under one float32 ulp of the largest value (1.9e-6)
    assert np.max(np.abs(a.value - b.value)) <= 4 * EPS32 * scale
    # where the policies differ, the float32 choice is within float32 resolution of the best in float64's Q
    # (measured: 7 to 180 of 18816 states differ, by at most 3.6e-12 in Q)
    differ = np.argwhere(a.policy != b.policy)
    assert len(differ) < 0.02 * a.policy.size
    for t, h, i, j in differ:
        q = K.q_kinematic(m, b.value, t, h, i, j)
        assert q.max() - q[a.policy[t, h, i, j]] <= 4 * EPS32 * scale


def test_the_float32_kernel_computes_in_single_precision():
    """Its scalars are cast to float32, so numba compiles a kernel whose arithmetic is float32: with a float64
    probability or reward the products would be float64 (a float32 table filled by double arithmetic, no faster)."""
    m = _as32(_random_model(np.random.default_rng(3)))
    K.solve_kinematic(m)
    sigs = [s for s in K._backward_kin.signatures if s[19].dtype == types.float32]
    assert sigs, K._backward_kin.signatures
    assert all(s[i] == types.float32 for s in sigs for i in (13, 14, 15, 16)), sigs


@pytest.mark.parametrize("seed", range(2))
def test_the_tail_solver_in_float32_equals_the_full_float32_solve_bit_for_bit(seed):
    rng = np.random.default_rng(200 + seed)
    world = _tail_world(rng)
    ts = K.TailSolver()
    tails = []
    for first, last, moving in ((2, 6, False), (0, 9, False), (1, 3, False), (0, -1, False), (0, 5, True),
                                (4, 12, False)):
        m = _as32(_tail_model(rng, world, first, last, moving))
        full, tail = K.solve_kinematic(m), ts.solve(m)
        assert tail.value.dtype == np.float32
        assert np.array_equal(full.value, tail.value) and np.array_equal(full.policy, tail.policy), (first, last)
        tails.append(ts.last_tail_layer)
    assert len(set(tails)) > 2     # the kept layers were reused, and at several depths


def test_a_tail_solver_that_changes_precision_solves_afresh():
    rng = np.random.default_rng(5)
    world = _tail_world(rng)
    ts = K.TailSolver()
    m64 = _tail_model(rng, world, 2, 6)
    ts.solve(m64)
    m32 = _as32(m64)
    tail = ts.solve(m32)
    full = K.solve_kinematic(m32)
    assert tail.value.dtype == np.float32
    assert np.array_equal(full.value, tail.value) and np.array_equal(full.policy, tail.policy)
    back = ts.solve(m64)
    assert back.value.dtype == np.float64 and np.array_equal(back.value, K.solve_kinematic(m64).value)


@pytest.mark.parametrize("seed", range(2))
def test_both_kernels_give_the_same_float32_solution(seed):
    m = _as32(_random_model(np.random.default_rng(seed), nx=22, ny=18, T=20, moving=seed == 1))
    sm, dm, tm = m.masks()
    nx, ny = m.shape
    out = []
    for kern in (K._backward_kin, K._backward_kin_threads):
        Vp = K._padded_values(m.horizon, m.prims.max_layers, 8, nx, ny, np.float32)
        K._interior(Vp, nx, ny)[m.horizon:] = m.terminal[None, None]
        pol = np.empty((m.horizon, 8, nx, ny), dtype=np.int8)
        kern(*K._kernel_args(m, K._padded_blocked(m.blocked, K.PAD), sm, dm, tm, Vp, pol, 0, m.horizon))
        out.append((K._interior(Vp, nx, ny).copy(), pol))
    assert out[0][0].dtype == np.float32
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


def test_a_model_refuses_another_precision():
    m = _random_model(np.random.default_rng(0))
    with pytest.raises(ValueError, match="float64 or float32"):
        dataclasses.replace(m, value_dtype=np.float16, _masks=[])


def test_the_scenario_field_is_validated_and_reaches_the_planner():
    base = {"grid": {"size": [30, 20]}, "uav": {"position_m": [100.0, 300.0], "heading_deg": 0.0},
            "target": {"position_m": [800.0, 300.0]}}
    assert parse_scenario(base, "s").planner.value_dtype is ValueDtype.AUTO
    with pytest.raises(ScenarioError, match="value_dtype"):
        parse_scenario({**base, "planner": {"value_dtype": "float16"}}, "s")
    for dt, used in (("float32", "float32"), ("float64", "float64"), ("auto", "float32")):   # 23 layers away
        sc = parse_scenario({**base, "planner": {"value_dtype": dt}}, "s")
        assert Planner(sc).settings()["value_dtype"] == dt
        r = plan_scenario(sc)
        assert r.value0.dtype == np.dtype(used) and r.status.name == "REACHED", r.status


def test_the_memory_estimate_counts_four_bytes_a_value_in_float32():
    doc = {"grid": {"size": [100, 100]}, "uav": {"position_m": [100.0, 300.0], "heading_deg": 0.0},
           "target": {"position_m": [800.0, 300.0]}, "planner": {"horizon_steps": 240}}
    term = "kinematic value and policy tables"

    def tables(dtype: str) -> float:
        sc = parse_scenario({**doc, "planner": {**doc["planner"], "value_dtype": dtype}}, "s")
        return next(t.bytes for t in memory_estimate(sc) if t.name == term)

    b64, b32 = tables("float64"), tables("float32")
    # the values are 8 bytes a state in float64 and 4 in float32, the policy 1 byte in both, over fewer layers
    assert 0.5 < b32 / b64 < 0.57, (b32, b64)


def test_float32_values_tell_neighbouring_cells_apart_within_the_reach_and_go_flat_beyond():
    """:func:`float32_reach_layers`, the rule of ``"auto"``, on an open 140-cell corridor with the target at its
    east end: at layer 0, heading east, along the target's row, no two neighbouring cells have the same float32
    value within FLOAT32_REACH_FRACTION of the reach (measured: the first equal pair 87 cells out, the reach 79.9
    layers), and some do not far beyond it; in float64 the first equal pair is 126 cells out."""
    ps = build_primitives(30.0, 30.0, 1.0, min_turn_radius_m(30.0, math.radians(25.0)))
    nx, ny, T = 140, 9, 150
    static = np.zeros((nx, ny), dtype=bool)
    tgt = (nx - 3, 4)
    term = K.kinematic_terminal_values(TerminalValue.COST_TO_GO, static, tgt, 20.0, 0.6, 1.0)
    blocked = np.repeat(static[None], T + 1, axis=0)
    tij = np.tile(np.array(tgt), (T + 1, 1)).astype(np.int64)
    reach = K.float32_reach_layers(20.0, -1e-10, 0.6)
    assert 75.0 < reach < 85.0
    d = tgt[0] - np.arange(nx)

    def first_flat(dtype) -> int:
        row = K.solve_kinematic(K.KinematicModel(blocked, static, tij, term, ps, value_dtype=dtype)).value[0, 0, :, 4]
        return int(d[np.flatnonzero(row[:-1] == row[1:])].min())

    flat32 = first_flat(np.float32)
    assert K.FLOAT32_REACH_FRACTION * reach < reach <= flat32 <= reach + 15.0, (reach, flat32)
    assert first_flat(np.float64) > flat32 + 30


@pytest.mark.parametrize("dist_m, used", [(1500.0, "float32"), (3600.0, "float64")])
def test_auto_solves_in_float32_near_the_target_and_in_float64_beyond_its_reach(dist_m, used):
    """A target 50 s of flight away is planned in float32; one 120 s away (beyond 0.8 x 80 layers) in float64, with
    the plan of ``value_dtype = "float64"`` itself."""
    n = int(dist_m // 30) + 12
    doc = {"grid": {"size": [n, 30]}, "uav": {"position_m": [150.0, 450.0], "heading_deg": 90.0},
           "target": {"position_m": [150.0 + dist_m, 450.0]}, "planner": {"horizon_steps": 150}}
    auto = plan_scenario(parse_scenario(doc, "auto"))
    assert auto.value0.dtype == np.dtype(used) and auto.status.name == "REACHED"
    same = plan_scenario(parse_scenario({**doc, "planner": {**doc["planner"], "value_dtype": used}}, "fixed"))
    assert auto.grid_path == same.grid_path
