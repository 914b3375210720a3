"""The repository is self-contained (issue 11 item 3): no file points outside it or to a document it lacks, and
every repository path the docs name in backquotes exists."""

from __future__ import annotations

import re
import subprocess

import pytest

from tests.conftest import ROOT

TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".json", ".xml", ""}
FORBIDDEN = ("../shared", "shared/data", "shared/paper", "DESIGN.md")
PATH_IN_DOC = re.compile(r"`((?:uavcosim|tests|tools|docs)/[A-Za-z0-9_./-]+)`")


def _tracked() -> list:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True,
                             timeout=30).stdout.split()
    except (OSError, subprocess.SubprocessError):
        pytest.skip("not a git checkout")
    return [ROOT / f for f in out if (ROOT / f).suffix in TEXT_SUFFIXES and (ROOT / f).is_file()]


def test_no_file_points_outside_the_repository():
    me = ROOT / "tests" / "test_self_contained.py"
    bad = [(f.relative_to(ROOT), s) for f in _tracked() if f != me
           for s in FORBIDDEN if s in f.read_text(errors="replace")]
    assert not bad, bad


def test_every_path_the_docs_name_exists():
    docs = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    missing = [(d.name, m.group(1)) for d in docs for m in PATH_IN_DOC.finditer(d.read_text())
               if "*" not in m.group(1) and "<" not in m.group(1)
               and not (ROOT / m.group(1).rstrip(".,:")).exists()]
    assert not missing, missing
