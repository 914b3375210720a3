"""The mutation check's list stays applicable: every planted bug's text occurs exactly once in its file, and every
test it names exists. (The check itself takes minutes and runs in CI after the suite; a refactor that moves the
guarded code would otherwise only show there, as a BROKEN mutation.)"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mutations():
    spec = importlib.util.spec_from_file_location("mutation_check", ROOT / "tools" / "mutation_check.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["mutation_check"] = mod
    spec.loader.exec_module(mod)
    return mod.MUTATIONS


@pytest.mark.parametrize("m", _mutations(), ids=lambda m: m.id)
def test_each_planted_bug_applies_once_and_names_existing_tests(m):
    text = (ROOT / m.file).read_text()
    assert text.count(m.old) == 1, f"{m.id}: the text to replace occurs {text.count(m.old)} times in {m.file}"
    assert m.new != m.old
    for t in m.tests:
        file, _, name = t.partition("::")
        assert (ROOT / file).is_file(), f"{m.id}: no {file}"
        if name:
            assert f"def {name.split('[')[0]}(" in (ROOT / file).read_text(), f"{m.id}: no test {name} in {file}"
