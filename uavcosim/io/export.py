"""A run directory as geographic interchange files: GeoJSON (RFC 7946) and KML 2.2 (``uavcosim export``).

A run directory holds ``timeseries.csv`` and ``scenario.toml`` (the resolved scenario, beside ``summary.json``).
From them the export builds one list of :class:`Feature`: the flown track, the reference track (``x_ref_m``,
``y_ref_m``), each intruder's track, the target (its track when it moves, and its final position), the start and
the forbidden rectangles as polygons. Local x north / y east metres become latitude/longitude through the
scenario's tangent plane (``plant.origin_lat_deg``, ``origin_lon_deg``;
:class:`~uavcosim.plants.geo.LocalTangentPlane`), or come from the run's ``lat_deg`` / ``lon_deg`` channels when it
recorded them. See ``docs/outputs.md``.

Both writers use the standard library only (:mod:`json`, :mod:`xml.etree.ElementTree`, which escapes text).
"""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uavcosim.errors import InputError

__all__ = ["KML_NS", "Feature", "RunData", "load_run", "geodetic_deg", "run_features", "to_geojson", "to_kml",
           "write_geojson", "write_kml"]

KML_NS = "http://www.opengis.net/kml/2.2"
"""The KML 2.2 namespace."""

_DECIMALS = 7   # degrees: ~1 cm
# KML colours are aabbggrr
_KML_STYLES = {"flown": "ff0000ff", "reference": "ffff0000", "intruder": "ff800080", "target": "ff00a5ff",
               "forbidden": "ff404040", "start": "ff00ff00"}


@dataclass(frozen=True)
class Feature:
    """One geographic feature of a run.

    Attributes:
        name: what people read ("UAV (flown)", "intruder 0", "forbidden 2").
        kind: ``flown``, ``reference``, ``intruder``, ``target``, ``start`` or ``forbidden``.
        geometry: ``LineString``, ``Polygon`` (one closed ring) or ``Point``.
        coords: (N, 2) longitude, latitude in degrees, or (N, 3) with the altitude (m above mean sea level).
        times_s: the time of each coordinate (s from the start of the run), or None (a polygon).
        properties: further properties (``index`` of an intruder or a rectangle).
    """

    name: str
    kind: str
    geometry: str
    coords: np.ndarray
    times_s: np.ndarray | None = None
    properties: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunData:
    """A run directory read back: the scenario and the time-series channels.

    Attributes:
        path: the run directory.
        scenario: the resolved scenario (``scenario.toml``).
        channels: ``timeseries.csv`` column name -> values.
    """

    path: Path
    scenario: Any
    channels: dict[str, np.ndarray]


def load_run(run_dir: str | Path) -> RunData:
    """Read a run directory written by ``uavcosim run``.

    Args:
        run_dir: the directory with ``scenario.toml`` and ``timeseries.csv``.

    Returns:
        The :class:`RunData`.

    Raises:
        InputError: the directory, ``scenario.toml`` or ``timeseries.csv`` is missing, or the time series lacks
            a column the export needs or has no row (a :class:`~uavcosim.errors.ScenarioError` for a bad
            ``scenario.toml``).
    """
    from uavcosim.scenario import load_scenario

    path = Path(run_dir)
    if not path.is_dir():
        raise InputError(f"{path}: not a run directory")
    toml = path / "scenario.toml"
    if not toml.is_file():
        raise InputError(f"{path}: no scenario.toml (a run directory written by 'uavcosim run' has one)")
    csv_path = path / "timeseries.csv"
    if not csv_path.is_file():
        raise InputError(f"{path}: no timeseries.csv")
    sc = load_scenario(toml)
    with csv_path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise InputError(f"{csv_path}: no rows")
    names = rows[0]
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:] if r], dtype=float)
    except ValueError as e:
        raise InputError(f"{csv_path}: not a number: {e}") from None
    if data.ndim != 2 or data.shape[1] != len(names):
        raise InputError(f"{csv_path}: rows do not match the header's {len(names)} columns")
    channels = {n: data[:, k] for k, n in enumerate(names)}
    need = ["t_s", "x_m", "y_m", "x_ref_m", "y_ref_m", "target_x_m", "target_y_m"]
    need += [f"intruder{j}_{a}_m" for j in range(len(sc.intruders)) for a in "xy"]
    missing = [n for n in need if n not in channels]
    if missing:
        raise InputError(f"{csv_path}: no column {', '.join(missing)}")
    return RunData(path, sc, channels)


def geodetic_deg(sc, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
    """Local x north / y east (m) to latitude and longitude (degrees) on the scenario's tangent plane.

    Args:
        sc: the scenario (``plant.origin_lat_deg``, ``plant.origin_lon_deg``).
        x_m: x (m), a number or an array.
        y_m: y (m), the same shape.

    Returns:
        (latitude, longitude) in degrees; the longitude wrapped to [-180, 180).
    """
    from uavcosim.plants.geo import LocalTangentPlane

    ltp = LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg)
    lat, lon = ltp.to_geodetic(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
    return np.degrees(lat), (np.degrees(lon) + 180.0) % 360.0 - 180.0


def _lonlat(sc, x, y, alt=None) -> np.ndarray:
    lat, lon = geodetic_deg(sc, x, y)
    cols = [np.atleast_1d(lon), np.atleast_1d(lat)]
    if alt is not None:
        cols.append(np.atleast_1d(np.asarray(alt, dtype=float)))
    return np.column_stack(cols)


def run_features(sc, channels, every_s: float | None = None) -> list[Feature]:
    """The features of a run: tracks, target, start and forbidden rectangles.

    Args:
        sc: the scenario.
        channels: the time series (``SimResult.channels`` or :attr:`RunData.channels`).
        every_s: keep one sample per this many seconds on the tracks (None, 0 or at most a tick: every tick; the
            last sample is always kept).

    Returns:
        The features, in the order: flown, reference, intruders, target, start, forbidden.

    Raises:
        InputError: ``every_s`` is negative or not finite.
    """
    t = np.asarray(channels["t_s"], dtype=float)
    if every_s and not (math.isfinite(every_s) and every_s > 0):
        raise InputError(f"every_s {every_s!r}: must be a positive number of seconds")
    ticks = np.diff(t)
    if every_s and len(t) > 1 and every_s > float(np.min(ticks)):   # at most one tick apart: every sample kept
        keep = np.unique(np.concatenate([np.searchsorted(t, np.arange(t[0], t[-1], every_s) - 1e-9),
                                         [len(t) - 1]]))
    else:
        keep = np.arange(len(t))

    def col(name: str) -> np.ndarray:
        return np.asarray(channels[name], dtype=float)[keep]

    tk = t[keep]
    alt = col("altitude_m") if "altitude_m" in channels else None
    if "lat_deg" in channels and "lon_deg" in channels:
        flown = np.column_stack([col("lon_deg"), col("lat_deg")] + ([alt] if alt is not None else []))
    else:
        flown = _lonlat(sc, col("x_m"), col("y_m"), alt)
    feats = [_line("UAV (flown)", "flown", flown, tk),
             _line("reference", "reference", _lonlat(sc, col("x_ref_m"), col("y_ref_m")), tk)]
    for j in range(len(sc.intruders)):
        feats.append(_line(f"intruder {j}", "intruder", _lonlat(sc, col(f"intruder{j}_x_m"), col(f"intruder{j}_y_m")),
                           tk, {"index": j}))
    target = _line("target track", "target", _lonlat(sc, col("target_x_m"), col("target_y_m")), tk)
    if len(target.coords) > 1 and np.ptp(target.coords, axis=0).any():
        feats.append(target)
    if len(target.coords):
        feats.append(Feature("target", "target", "Point", target.coords[-1:], target.times_s[-1:]))
    feats.append(Feature("start", "start", "Point", _lonlat(sc, *sc.uav.position_m), t[:1]))
    for n, r in enumerate(sc.forbidden):
        (x0, y0), (x1, y1) = r.min_m, r.max_m
        # counter-clockwise in (lon, lat) = (y, x), as RFC 7946 asks of an exterior ring; closed
        ring = _lonlat(sc, np.array([x0, x0, x1, x1, x0]), np.array([y0, y1, y1, y0, y0]))
        feats.append(Feature(f"forbidden {n}", "forbidden", "Polygon", ring, None, {"index": n}))
    return feats


def _pos(row) -> list[float]:
    return [round(float(v), _DECIMALS if k < 2 else 2) for k, v in enumerate(row)]


def _line(name: str, kind: str, coords: np.ndarray, times: np.ndarray, props: dict | None = None) -> Feature:
    """A LineString of the finite samples only (NaN is not JSON, nor a KML coordinate)."""
    ok = np.isfinite(coords).all(axis=1) & np.isfinite(times)
    return Feature(name, kind, "LineString", coords[ok], times[ok], props or {})


def to_geojson(features: list[Feature], name: str = "") -> dict[str, Any]:
    """The features as a GeoJSON FeatureCollection (RFC 7946: positions are [longitude, latitude(, altitude)]).

    Args:
        features: from :func:`run_features`.
        name: the collection's name (a foreign member, e.g. the scenario name).

    Returns:
        A JSON-ready dict; each feature's properties are ``name``, ``kind``, ``times`` (seconds per position, or
        null for a polygon) and the feature's own properties.
    """
    out = []
    for f in features:
        pts = [_pos(p) for p in np.asarray(f.coords)]
        if f.geometry == "Point":
            geom = {"type": "Point", "coordinates": pts[0]}
        elif f.geometry == "Polygon":
            geom = {"type": "Polygon", "coordinates": [pts]}
        else:
            geom = {"type": "LineString", "coordinates": pts}
        times = None if f.times_s is None else [round(float(v), 6) for v in f.times_s]
        out.append({"type": "Feature", "geometry": geom,
                    "properties": {"name": f.name, "kind": f.kind, "times": times, **f.properties}})
    return {"type": "FeatureCollection", "name": name, "features": out}


def _kml_coords(coords: np.ndarray) -> str:
    return " ".join(",".join(f"{v:.{_DECIMALS if k < 2 else 2}f}" for k, v in enumerate(p)) for p in np.asarray(coords))


def to_kml(features: list[Feature], name: str = "") -> ET.ElementTree:
    """The features as a KML 2.2 document: one Placemark each (LineString, Polygon or Point).

    A 3-D track (the flown one, with the altitude channel) is ``altitudeMode`` ``absolute`` (metres above mean
    sea level); everything else ``clampToGround``. Each Placemark carries ``kind``, and the first and last time
    of its samples, as ExtendedData.

    Args:
        features: from :func:`run_features`.
        name: the document's name.

    Returns:
        The element tree (root ``kml`` in the KML 2.2 namespace).
    """
    ET.register_namespace("", KML_NS)

    def sub(parent, tag: str, text: str | None = None, **attrib):
        e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}", attrib)
        if text is not None:
            e.text = text
        return e

    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = sub(root, "Document")
    sub(doc, "name", name)
    for kind, colour in _KML_STYLES.items():
        st = sub(doc, "Style", id=kind)
        ls = sub(st, "LineStyle")
        sub(ls, "color", colour)
        sub(ls, "width", "3" if kind == "flown" else "2")
        ps = sub(st, "PolyStyle")
        sub(ps, "color", "66" + colour[2:])
    for f in features:
        pm = sub(doc, "Placemark")
        sub(pm, "name", f.name)
        sub(pm, "styleUrl", f"#{f.kind}")
        ext = sub(pm, "ExtendedData")
        data = {"kind": f.kind, **{k: str(v) for k, v in f.properties.items()}}
        if f.times_s is not None and len(f.times_s):
            data["t_start_s"] = f"{float(f.times_s[0]):g}"
            data["t_end_s"] = f"{float(f.times_s[-1]):g}"
        for k, v in data.items():
            d = sub(ext, "Data", name=k)
            sub(d, "value", v)
        coords = np.asarray(f.coords)
        mode = "absolute" if coords.shape[1] == 3 else "clampToGround"
        if f.geometry == "Point":
            g = sub(pm, "Point")
            sub(g, "altitudeMode", mode)
            sub(g, "coordinates", _kml_coords(coords[:1]))
        elif f.geometry == "Polygon":
            g = sub(pm, "Polygon")
            sub(g, "altitudeMode", mode)
            ring = sub(sub(g, "outerBoundaryIs"), "LinearRing")
            sub(ring, "coordinates", _kml_coords(coords))
        else:
            g = sub(pm, "LineString")
            sub(g, "tessellate", "1")
            sub(g, "altitudeMode", mode)
            sub(g, "coordinates", _kml_coords(coords))
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def _target(run_dir: Path, path: str | Path | None, default: str) -> Path:
    return run_dir / default if path in (None, "") else Path(path)


def _owned_by_run(run_dir: Path, out: Path) -> None:
    """An export written into the run directory belongs to the run's set: the next run there replaces it."""
    from uavcosim.io.atomic import own

    if out.resolve().parent == run_dir.resolve():
        own(run_dir, out.name)


def write_geojson(run_dir: str | Path, path: str | Path | None = None, every_s: float | None = None) -> Path:
    """Write a run directory's features as GeoJSON.

    Args:
        run_dir: the run directory (``scenario.toml``, ``timeseries.csv``).
        path: the file (None: ``run_dir/track.geojson``).
        every_s: thin the tracks to one sample per this many seconds (None: every tick).

    Returns:
        The path written.

    Raises:
        InputError: the run directory is incomplete (:func:`load_run`).
    """
    run = load_run(run_dir)
    out = _target(run.path, path, "track.geojson")
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = to_geojson(run_features(run.scenario, run.channels, every_s), run.scenario.name)
    out.write_text(json.dumps(doc, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n", encoding="utf-8")
    _owned_by_run(run.path, out)
    return out


def write_kml(run_dir: str | Path, path: str | Path | None = None, every_s: float | None = None) -> Path:
    """Write a run directory's features as KML 2.2.

    Args:
        run_dir: the run directory (``scenario.toml``, ``timeseries.csv``).
        path: the file (None: ``run_dir/track.kml``).
        every_s: thin the tracks to one sample per this many seconds (None: every tick).

    Returns:
        The path written.

    Raises:
        InputError: the run directory is incomplete (:func:`load_run`).
    """
    run = load_run(run_dir)
    out = _target(run.path, path, "track.kml")
    out.parent.mkdir(parents=True, exist_ok=True)
    to_kml(run_features(run.scenario, run.channels, every_s), run.scenario.name).write(
        out, encoding="utf-8", xml_declaration=True)
    _owned_by_run(run.path, out)
    return out
