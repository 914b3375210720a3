"""Write a scenario back as a TOML file that loads to the same :class:`~uavcosim.scenario.Scenario`.

A run writes its resolved scenario (every default filled in, the command line's overrides applied) as
``scenario.toml`` in its directory: flying that file again reproduces the run byte for byte. The writer walks the
scenario's field declarations (:func:`uavcosim.scenario.spec` / ``section``), so a new field is written without a
change here. Floats are written with ``repr`` (the shortest text that reads back to the same double).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

from uavcosim.scenario import Scenario

__all__ = ["dump_scenario"]


def _value(v: Any) -> str:
    if isinstance(v, enum.Enum):
        v = v.value
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"dump_scenario: {v!r} is not a finite number")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)   # a JSON string is a valid TOML basic string
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    raise TypeError(f"dump_scenario: cannot write {type(v).__name__} {v!r}")


def _key(k: str) -> str:
    return k if k.replace("_", "").isalnum() and k.isascii() else json.dumps(k)


def _table(obj: Any, path: str, lines: list[str], array: bool = False) -> None:
    """Write ``obj``'s scalar fields under ``[path]`` (``[[path]]`` for an array element), then its sections."""
    fields = [f for f in dataclasses.fields(obj) if f.metadata.get("in_file", True)]
    scalars = [f for f in fields if f.metadata.get("section") is None]
    sections = [f for f in fields if f.metadata.get("section") is not None]
    if path:
        lines.append("")
        lines.append(f"[[{path}]]" if array else f"[{path}]")
    for f in scalars:
        v = getattr(obj, f.name)
        if v is None:
            continue   # None: the key is absent (the file cannot write None)
        lines.append(f"{_key(f.name)} = {_value(v)}")
    for f in sections:
        v = getattr(obj, f.name)
        sub = f"{path}.{f.name}" if path else f.name
        if f.metadata.get("array"):
            for item in v:
                _table(item, sub, lines, array=True)
        else:
            _table(v, sub, lines)


def dump_scenario(sc: Scenario) -> str:
    """The TOML text of ``sc``: every field the file format has, defaults included.

    Args:
        sc: the scenario.

    Returns:
        TOML text; ``load_scenario`` of it gives a scenario equal to ``sc`` (its ``source`` aside).

    Raises:
        ValueError: a value a TOML file cannot hold (a non-finite number).
        TypeError: a value of a type the writer does not know.
    """
    src = sc.source.encode("unicode_escape", "backslashreplace").decode("ascii")   # one line, whatever the path
    lines = [f"# uavcosim scenario, resolved (every default filled in) from {src}"]
    _table(sc, "", lines)
    return "\n".join(lines) + "\n"
