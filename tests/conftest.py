"""Shared fixtures: repository paths, scenario files."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_DIR = ROOT / "uavcosim" / "scenarios"
"""The shipped scenarios in this checkout (``uavcosim/scenarios``; the package finds them with importlib.resources)."""
SCENARIOS = sorted(SCENARIO_DIR.glob("*.toml"))


def scenario_file(name: str) -> Path:
    """The checkout's shipped scenario ``name`` (``"case1_static"``)."""
    return SCENARIO_DIR / f"{name}.toml"


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT

