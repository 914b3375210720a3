"""The public API documents itself (after python-control's ``docstrings_test.py``): every public function and method
of the modules users import has a docstring, with an ``Args:`` section when it takes arguments, ``Returns:`` when
it returns something, and ``Raises:`` when its own body raises.

"Public" is what the modules below export in ``__all__`` (and, for classes, their methods not starting with ``_``).
Protocol methods (the plant and planner contracts) are documented on the protocol, so they are not checked on each
implementation. A new public function without these sections fails here."""

from __future__ import annotations

import ast
import importlib
import inspect
import textwrap

import pytest

PUBLIC_MODULES = ("uavcosim", "uavcosim.sim", "uavcosim.plants", "uavcosim.plants.registry", "uavcosim.planner",
                  "uavcosim.planner.protocol", "uavcosim.planner.solvers", "uavcosim.scenario", "uavcosim.metrics",
                  "uavcosim.compare", "uavcosim.errors", "uavcosim.resources",
                  "uavcosim.jitcache", "uavcosim.io.export", "uavcosim.io.plots", "uavcosim.io.atomic",
                  "uavcosim.io.run_record", "uavcosim.io.scenario_toml", "uavcosim.io.results",
                  "uavcosim.io.plan_output", "uavcosim.claims", "uavcosim.planner.references",
                  "uavcosim.campaign", "uavcosim.campaign.spec", "uavcosim.campaign.model", "uavcosim.campaign.fly",
                  "uavcosim.campaign.execute", "uavcosim.campaign.report", "uavcosim.campaign.stats",
                  "uavcosim.campaign.plots")
PROTOCOL_METHODS = {"reset", "step", "close", "model_terms", "plan", "review", "emit", "start", "command"}


def _public_callables():
    seen = set()
    for mod_name in PUBLIC_MODULES:
        mod = importlib.import_module(mod_name)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if inspect.isfunction(obj) and obj.__module__.startswith("uavcosim"):
                key = f"{obj.__module__}.{obj.__qualname__}"
                if key not in seen:
                    seen.add(key)
                    yield key, obj
            elif inspect.isclass(obj) and obj.__module__.startswith("uavcosim") and not issubclass(obj, BaseException):
                for mname, m in vars(obj).items():
                    if mname.startswith("_") or not inspect.isfunction(m) or mname in PROTOCOL_METHODS:
                        continue
                    key = f"{obj.__module__}.{obj.__qualname__}.{mname}"
                    if key not in seen:
                        seen.add(key)
                        yield key, m


def _needs(fn) -> tuple[bool, bool, bool]:
    """(takes arguments, returns a value, raises) from the signature and the function's own source."""
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return bool(params), False, False
    fdef = tree.body[0]
    nested = {id(n) for d in ast.walk(fdef) if isinstance(d, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
              and d is not fdef for n in ast.walk(d)}
    own = [n for n in ast.walk(fdef) if id(n) not in nested]
    returns = any(isinstance(n, ast.Return) and n.value is not None and not (
        isinstance(n.value, ast.Constant) and n.value.value is None) for n in own)
    raises = any(isinstance(n, ast.Raise) and n.exc is not None for n in own)
    ann = sig.return_annotation
    if ann in (None, "None"):
        returns = False
    return bool(params), returns, raises


CASES = sorted(_public_callables(), key=lambda kv: kv[0])


def test_the_public_api_is_found():
    names = {k for k, _ in CASES}
    assert "uavcosim.sim.simulate" in names and "uavcosim.plants.registry.register_plant" in names
    assert len(CASES) >= 30


@pytest.mark.parametrize(("name", "fn"), CASES, ids=[k for k, _ in CASES])
def test_public_function_documents_args_returns_raises(name, fn):
    doc = inspect.getdoc(fn) or ""
    assert doc.strip(), f"{name}: no docstring"
    takes, returns, raises = _needs(fn)
    missing = [sec for sec, need in (("Args:", takes), ("Returns:", returns), ("Raises:", raises))
               if need and sec not in doc]
    assert not missing, f"{name}: docstring lacks {', '.join(missing)}"
