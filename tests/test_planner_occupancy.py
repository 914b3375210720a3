"""Time-space occupancy: inflated rectangles, intruder discs per layer, target cells; conservativeness."""

from __future__ import annotations

import numpy as np
import pytest

from uavcosim.planner.occupancy import build_occupancy, cell_centre, static_blocked
from uavcosim.scenario import Rect
from uavcosim.world import rect_clearance

CELL = 30.0


def cell_points(i: int, j: int, n: int = 7) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.stack(np.meshgrid((i + s) * CELL, (j + s) * CELL, indexing="ij"), axis=-1).reshape(-1, 2)


@pytest.mark.parametrize("margin", [0.0, 10.0, 21.2, 45.0])
def test_free_cells_keep_the_margin_and_blocked_cells_come_closer(margin):
    rects = (Rect((95.0, 130.0), (205.0, 170.0)), Rect((300.0, 20.0), (330.0, 260.0)))
    blk = static_blocked(rects, 14, 10, CELL, margin)
    for i in range(14):
        for j in range(10):
            d = rect_clearance(rects, cell_points(i, j)).min()
            if blk[i, j]:
                assert d < margin + 1e-9 or d <= 0.0 + 1e-9
            else:
                assert d >= margin - 1e-9 and d > 0


def test_rectangle_on_cell_boundaries_grows_by_one_cell_at_the_derived_margin():
    blk = static_blocked((Rect((90.0, 90.0), (150.0, 150.0)),), 10, 10, CELL, 21.2)
    rows = np.flatnonzero(blk.any(axis=1))
    assert list(rows) == [2, 3, 4, 5]          # cells 3, 4 inside, 2 and 5 touch the edges


def test_intruder_discs_move_with_the_layers_and_are_conservative():
    static = np.zeros((20, 12), dtype=bool)
    p0, v = np.array([[100.0, 200.0]]), np.array([[30.0, -6.0]])
    occ = build_occupancy(static, 11, 1.0, CELL, p0, v, 50.0, np.array([500.0, 100.0]), np.zeros(2))
    assert occ.blocked.shape == (11, 20, 12)
    centres = cell_centre(np.stack(np.meshgrid(np.arange(20), np.arange(12), indexing="ij"), -1), CELL)
    for t in range(11):
        pos = p0[0] + v[0] * t
        assert np.allclose(occ.intruder_xy[t, 0], pos)
        d_centre = np.hypot(*(centres - pos).transpose(2, 0, 1))
        assert np.array_equal(occ.blocked[t], d_centre <= occ.intruder_radius_m)
        # no point of a free cell is within the safety distance of the predicted intruder
        for i, j in np.argwhere(~occ.blocked[t])[::7]:
            assert np.hypot(*(cell_points(i, j) - pos).T).min() > 50.0


def test_target_cells_per_layer_and_off_grid():
    static = np.zeros((10, 5), dtype=bool)
    occ = build_occupancy(static, 8, 1.0, CELL, np.zeros((0, 2)), np.zeros((0, 2)), 50.0,
                          np.array([250.0, 75.0]), np.array([15.0, 0.0]))
    assert [tuple(c) for c in occ.target_ij[:4]] == [(8, 2), (8, 2), (9, 2), (9, 2)]
    assert np.all(occ.target_ij[4:] == -1)    # x >= 300 m: off the 10-cell grid
    assert not occ.blocked.any()
