"""Angle helpers shared by the plants, the controller and the loop (radians)."""

from __future__ import annotations

import math

__all__ = ["wrap_pi"]


def wrap_pi(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)
