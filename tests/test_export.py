"""Interchange (issue 11 item 8): ``uavcosim export`` to GeoJSON and KML, and the logging flags.

One short run on the simplified plant is written (``SimResult.write``: ``timeseries.csv`` and ``scenario.toml``) and
exported; the files are checked structurally (RFC 7946 positions [lon, lat], closed polygons, KML 2.2 placemarks)
and against :class:`~uavcosim.plants.geo.LocalTangentPlane`'s conversion of known points.
"""

from __future__ import annotations

import json
import logging
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from uavcosim import simulate
from uavcosim.cli import main
from uavcosim.io.export import KML_NS, load_run, run_features, to_kml, write_geojson, write_kml
from uavcosim.plants.geo import LocalTangentPlane
from uavcosim.scenario import parse_scenario

SHORT = {"name": "short <&> $x$", "duration_s": 8.0, "grid": {"size": [40, 20]},
         "uav": {"position_m": [100.0, 300.0], "heading_deg": 0.0}, "target": {"position_m": [1000.0, 420.0],
                                                                             "velocity_mps": [2.0, 0.0]},
         "forbidden": [{"min_m": [400.0, 400.0], "max_m": [500.0, 500.0]}],
         "intruders": [{"position_m": [700.0, 300.0], "velocity_mps": [-20.0, 0.0]}], "seed": 3,
         "plant": {"origin_lat_deg": -33.9, "origin_lon_deg": 151.2}}   # south and east: signs and order show
K = f"{{{KML_NS}}}"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    simulate(parse_scenario(SHORT, "<short>"), plant="simplified", progress=False).write(d, plots=False)
    assert (d / "scenario.toml").is_file()
    return d


@pytest.fixture(scope="module")
def geojson(run_dir):
    return json.loads(write_geojson(run_dir).read_text())


def _ltp(sc) -> LocalTangentPlane:
    return LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg)


def _lonlat_deg(ltp, x, y) -> list[float]:
    lat, lon = ltp.to_geodetic(x, y)
    return [(math.degrees(lon) + 180.0) % 360.0 - 180.0, math.degrees(lat)]


def _positions(geom) -> list[list[float]]:
    c = geom["coordinates"]
    if geom["type"] == "Polygon":
        return [p for ring in c for p in ring]
    return [c] if geom["type"] == "Point" else c


def test_geojson_is_a_feature_collection_of_named_kinds(geojson):
    assert geojson["type"] == "FeatureCollection" and geojson["name"] == SHORT["name"]
    kinds = {}
    for f in geojson["features"]:
        assert f["type"] == "Feature" and {"name", "kind", "times"} <= set(f["properties"])
        kinds.setdefault(f["properties"]["kind"], set()).add(f["geometry"]["type"])
        for p in _positions(f["geometry"]):
            assert len(p) in (2, 3) and -180.0 <= p[0] <= 180.0 and -90.0 <= p[1] <= 90.0
        if f["geometry"]["type"] == "LineString":
            assert len(f["properties"]["times"]) == len(f["geometry"]["coordinates"]) > 1
    assert kinds == {"flown": {"LineString"}, "reference": {"LineString"}, "intruder": {"LineString"},
                     "target": {"LineString", "Point"}, "start": {"Point"}, "forbidden": {"Polygon"}}


def test_geojson_positions_are_lon_lat_of_the_tangent_plane(run_dir, geojson):
    run = load_run(run_dir)
    sc, ch = run.scenario, run.channels
    ltp = _ltp(sc)
    by_name = {f["properties"]["name"]: f for f in geojson["features"]}
    assert by_name["start"]["geometry"]["coordinates"] == pytest.approx(_lonlat_deg(ltp, *sc.uav.position_m),
                                                                        abs=1e-7)
    ring = by_name["forbidden 0"]["geometry"]["coordinates"][0]
    assert len(ring) == 5 and ring[0] == ring[-1]   # closed
    (x0, y0), (x1, y1) = sc.forbidden[0].min_m, sc.forbidden[0].max_m
    expected = [_lonlat_deg(ltp, x, y) for x, y in ((x0, y0), (x0, y1), (x1, y1), (x1, y0), (x0, y0))]
    assert np.allclose(ring, expected, atol=1e-7)
    area2 = sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:], strict=False))
    assert area2 > 0   # counter-clockwise (RFC 7946's right-hand rule for an exterior ring)
    flown = np.array(by_name["UAV (flown)"]["geometry"]["coordinates"])
    k = len(ch["t_s"]) // 2
    assert flown[k, :2] == pytest.approx(_lonlat_deg(ltp, ch["x_m"][k], ch["y_m"][k]), abs=2e-6)
    assert flown[k, 2] == pytest.approx(ch["altitude_m"][k], abs=0.01)
    assert by_name["UAV (flown)"]["properties"]["times"][k] == pytest.approx(ch["t_s"][k])
    assert 151.2 < flown[0, 0] < 151.3 and -33.9 < flown[0, 1] < -33.8   # [lon, lat], not [lat, lon]


def test_recorded_lat_lon_channels_are_used_as_is(run_dir):
    run = load_run(run_dir)
    n = len(run.channels["t_s"])
    fake = dict(run.channels, lat_deg=np.full(n, 10.0), lon_deg=np.full(n, 20.0))
    flown = run_features(run.scenario, fake)[0]
    assert flown.kind == "flown" and np.allclose(flown.coords[:, :2], [20.0, 10.0])
    without = {k: v for k, v in run.channels.items() if k not in ("lat_deg", "lon_deg")}
    computed = run_features(run.scenario, without)[0]
    assert np.allclose(computed.coords[:, 1], run.channels.get("lat_deg", computed.coords[:, 1]), atol=1e-6)


def test_every_thins_the_tracks(run_dir):
    run = load_run(run_dir)
    full = run_features(run.scenario, run.channels)[0]
    thin = run_features(run.scenario, run.channels, every_s=1.0)[0]
    assert len(thin.coords) == 9 and thin.times_s[-1] == full.times_s[-1]
    assert np.allclose(thin.times_s[:-1], np.arange(0.0, 8.0, 1.0))


def test_kml_parses_with_placemarks_and_altitude_modes(run_dir):
    root = ET.parse(write_kml(run_dir)).getroot()
    assert root.tag == K + "kml"
    doc = root.find(K + "Document")
    assert doc.findtext(K + "name") == SHORT["name"]   # escaped in the file, the same text parsed back
    marks = {pm.findtext(K + "name"): pm for pm in doc.iter(K + "Placemark")}
    assert set(marks) == {"UAV (flown)", "reference", "intruder 0", "target track", "target", "start", "forbidden 0"}
    flown = marks["UAV (flown)"].find(K + "LineString")
    assert flown.findtext(K + "altitudeMode") == "absolute"
    first = flown.findtext(K + "coordinates").split()[0].split(",")
    assert len(first) == 3 and float(first[2]) == pytest.approx(300.0, abs=1.0)
    ring = marks["forbidden 0"].find(f"{K}Polygon/{K}outerBoundaryIs/{K}LinearRing/{K}coordinates").text.split()
    assert len(ring) == 5 and ring[0] == ring[-1]
    assert marks["forbidden 0"].find(f"{K}Polygon/{K}altitudeMode").text == "clampToGround"
    kinds = {pm.findtext(K + "name"): pm.find(f"{K}ExtendedData/{K}Data[@name='kind']/{K}value").text
             for pm in marks.values()}
    assert kinds["intruder 0"] == "intruder" and kinds["start"] == "start"
    lon, lat = (float(v) for v in marks["start"].findtext(f"{K}Point/{K}coordinates").split(","))
    sc = load_run(run_dir).scenario
    assert [lon, lat] == pytest.approx(_lonlat_deg(_ltp(sc), *sc.uav.position_m), abs=1e-7)


def test_kml_escapes_names():
    f = run_features(parse_scenario(SHORT, "<s>"), {"t_s": np.array([0.0, 1.0]), "x_m": np.zeros(2),
                                                     "y_m": np.zeros(2), "x_ref_m": np.zeros(2),
                                                     "y_ref_m": np.zeros(2), "target_x_m": np.zeros(2),
                                                     "target_y_m": np.zeros(2), "intruder0_x_m": np.zeros(2),
                                                     "intruder0_y_m": np.zeros(2)})
    text = ET.tostring(to_kml(f, "a<b>&\"c\"").getroot(), encoding="unicode")
    assert "a&lt;b&gt;&amp;" in text
    assert ET.fromstring(text).find(f"{K}Document/{K}name").text == "a<b>&\"c\""


def test_cli_export_writes_both_by_default_and_to_given_files(run_dir, tmp_path, capsys):
    assert main(["export", str(run_dir)]) == 0
    assert (run_dir / "track.geojson").is_file() and (run_dir / "track.kml").is_file()
    out = tmp_path / "t.json"
    assert main(["export", str(run_dir), "--geojson", str(out), "--every", "2"]) == 0
    assert len(json.loads(out.read_text())["features"][0]["geometry"]["coordinates"]) == 5
    assert not (tmp_path / "t.kml").exists()
    assert str(out) in capsys.readouterr().out


@pytest.mark.parametrize("setup", ["no_toml", "no_dir", "bad_every"])
def test_cli_export_bad_input_is_one_line_exit_2(run_dir, tmp_path, capsys, setup):
    d = tmp_path / "r"
    if setup != "no_dir":
        d.mkdir()
        (d / "timeseries.csv").write_text((run_dir / "timeseries.csv").read_text())
    if setup == "bad_every":
        (d / "scenario.toml").write_text((run_dir / "scenario.toml").read_text())
    args = ["export", str(d), "--kml"] + (["--every", "-1"] if setup == "bad_every" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uavcosim: error: ")
    assert {"no_toml": "no scenario.toml", "no_dir": "not a run directory", "bad_every": "--every"}[setup] in err
    assert not (d / "track.kml").exists()


@pytest.mark.parametrize(("flags", "level"), [([], logging.WARNING), (["-v"], logging.INFO), (["-vv"], logging.DEBUG),
                                              (["-v", "--log-level", "error"], logging.ERROR)])
def test_log_level_flags(monkeypatch, capsys, flags, level):
    seen = {}

    def probe(args):
        log = logging.getLogger("uavcosim")
        seen["level"] = log.getEffectiveLevel()
        logging.getLogger("uavcosim.probe").info("an info record")
        return 0

    import uavcosim.cli as cli

    monkeypatch.setattr(cli, "cmd_scenarios", probe)
    before = logging.getLogger("uavcosim").level, list(logging.getLogger("uavcosim").handlers)
    assert main([*flags, "scenarios"]) == 0
    assert seen["level"] == level
    err = capsys.readouterr().err
    assert ("uavcosim: INFO: uavcosim.probe: an info record" in err) == (level <= logging.INFO)
    # the command restores the logger: in-process calls do not stack handlers
    assert (logging.getLogger("uavcosim").level, logging.getLogger("uavcosim").handlers) == before


def test_jsbsim_repeated_records_are_logged_once_with_a_count(caplog):
    from uavcosim.plants.jsbsim import JSBSimLogBridge

    bridge = JSBSimLogBridge()
    caplog.set_level(logging.DEBUG, logger="uavcosim.jsbsim")
    for _ in range(500):
        bridge.set_level(4)   # JSBSim's error level
        bridge.message("Socket error in Send - UDP data sending: Connection refused")
        bridge.flush()
    bridge.set_level(3)
    bridge.message("a different warning")
    bridge.flush()
    texts = [r.getMessage() for r in caplog.records]
    assert len(texts) == 2
    assert texts[0].startswith("Socket error in Send") and "FlightGear" in texts[0]
    assert caplog.records[0].levelno == logging.WARNING
    assert bridge.report_repeats() == 1
    assert caplog.records[-1].getMessage().endswith("(500 times in all)")
    assert bridge.report_repeats() == 0   # counted afresh after a report
