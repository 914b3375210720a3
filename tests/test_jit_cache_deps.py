"""No cached compiled function calls a compiled function of another module.

numba's on-disk cache (``@njit(cache=True)``) keys a compiled function on its own source file only. A cached
function that calls a compiled function of another module keeps the callee's old machine code after the callee's
module is edited: the program then runs arithmetic that is no longer in its source. (Found when the mutation check's
flipped PBC signs survived: the controller chain's cached copy, in its own module, kept the PBC as it was.) So
callers and callees live in one module (``uavcosim/control/laws.py``, ``uavcosim/plants/lateral.py``), or the caller
keys its cache on its callees' sources too (``uavcosim.jitcache.cache_with``: the loop's compiled ticks).
"""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

import uavcosim
from uavcosim.jitcache import DEPENDENT_KERNELS

ROOT = Path(uavcosim.__file__).parent


def _cached_jit(node: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) and "cache=True" in ast.unparse(d) for d in node.decorator_list)


def cross_module_calls() -> list[tuple[str, str, str, str]]:
    """(module, cached function, callee, callee's module) for every call of a compiled function of another module
    from a cached compiled function."""
    found = []
    for f in sorted(ROOT.rglob("*.py")):
        src = f.read_text(encoding="utf-8")
        if "cache=True" not in src:
            continue
        modname = ".".join(f.relative_to(ROOT.parent).with_suffix("").parts)
        mod = importlib.import_module(modname)
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.FunctionDef) and _cached_jit(node):
                for call in ast.walk(node):
                    if isinstance(call, ast.Call) and isinstance(call.func, ast.Name):
                        obj = getattr(mod, call.func.id, None)
                        callee = getattr(getattr(obj, "py_func", None), "__module__", None)
                        if (isinstance(obj, CPUDispatcher) and callee != modname
                                and callee not in DEPENDENT_KERNELS.get(f"{modname}:{node.name}", ())):
                            found.append((modname, node.name, call.func.id, callee))
    return found


def test_no_cached_kernel_calls_a_kernel_of_another_module():
    assert cross_module_calls() == []


def test_the_check_sees_a_cross_module_call(tmp_path, monkeypatch):
    """The check is not vacuous: a cached kernel calling one of another module is reported."""
    pkg = tmp_path / "uavcosim_probe"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
    (pkg / "b.py").write_text("from numba import njit\nfrom uavcosim_probe.a import f\n\n"
                              "@njit(cache=True)\ndef g(x):\n    return f(x) * 2.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(__import__(__name__), "ROOT", pkg)
    assert cross_module_calls() == [("uavcosim_probe.b", "g", "f", "uavcosim_probe.a")]


def test_the_compiled_ticks_declare_their_callees():
    importlib.import_module("uavcosim.compiled_ticks")
    assert DEPENDENT_KERNELS["uavcosim.compiled_ticks:fly_ticks"] == ("uavcosim.control.laws",
                                                                      "uavcosim.plants.lateral")


@pytest.mark.parametrize("declared", [True, False], ids=["cache_with", "plain-cache"])
def test_a_kernel_keyed_on_its_callees_runs_their_new_code(tmp_path, declared):
    """The failure this module guards against, and its cure: a cached kernel g calls f of another module; f is
    edited; a new process runs g. With ``cache_with(g, a)`` it runs the new f; without, the old one (stale)."""
    pkg = tmp_path / "uavcosim_probe2"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
    (pkg / "b.py").write_text("from numba import njit\nfrom uavcosim.jitcache import cache_with\n"
                              "from uavcosim_probe2 import a\nfrom uavcosim_probe2.a import f\n\n"
                              "@njit(cache=True)\ndef g(x):\n    return f(x) * 2.0\n\n"
                              + ("cache_with(g, a)\n" if declared else ""))
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    env.pop("NUMBA_CACHE_DIR", None)

    def run() -> float:
        out = subprocess.run([sys.executable, "-c", "from uavcosim_probe2.b import g; print(g(1.0))"], env=env,
                             capture_output=True, text=True, timeout=120, check=True)
        return float(out.stdout)

    assert run() == 4.0
    assert run() == 4.0   # from the cache
    (pkg / "a.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 3.0\n")
    assert run() == (8.0 if declared else 4.0)
