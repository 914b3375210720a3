"""No cached compiled function calls a compiled function of another module.

numba's on-disk cache (``@njit(cache=True)``) keys a compiled function on its own source file only. A cached
function that calls a compiled function of another module keeps the callee's old machine code after the callee's
module is edited: the program then runs arithmetic that is no longer in its source. (Found when the mutation check's
flipped PBC signs survived: the controller chain's cached copy, in its own module, kept the PBC as it was.) So
callers and callees live in one module (``uavcosim/control/laws.py``, ``uavcosim/plants/lateral.py``).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

from numba.core.registry import CPUDispatcher

import uavcosim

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
                        if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ != modname:
                            found.append((modname, node.name, call.func.id, obj.py_func.__module__))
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
