"""KML and GeoJSON exports: they parse (xml.etree / json) and hold the coordinates given."""
import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from uavspline import InputError, Mission, MissionFormatError, MissionItem, read_mission, write_mission
from uavspline.mission.formats.geojson import write_geojson
from uavspline.mission.formats.kml import write_kml
from uavspline.mission.formats.wpl import parse_wpl
from tests.project_data import real_missions

NS = {"k": "http://www.opengis.net/kml/2.2"}
GOLDEN = Path(__file__).parent / "golden" / "formats"

WPL = ("QGC WPL 110\n"
       "0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584\t1\n"
       "1\t0\t3\t22\t15\t0\t0\t0\t0\t0\t40\t1\n"                    # takeoff "here": not a leg point
       "2\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\t100\t1\n"
       "3\t0\t3\t178\t0\t20\t0\t0\t0\t0\t0\t1\n"
       "4\t0\t3\t16\t0\t0\t0\t0\t-35.365\t149.17\t120\t1\n"
       "5\t0\t3\t21\t0\t0\t0\t0\t-35.3633\t149.1652\t0\t1\n")


def _coords(text):
    return [tuple(float(v) for v in c.split(",")) for c in text.split()]


def _path():
    t = np.linspace(0, 1, 50)
    return -35.36 - 0.005 * t, 149.16 + 0.01 * t, 100 + 20 * t


def test_kml_parses_and_holds_legs_path_and_dense(tmp_path):
    m = parse_wpl(WPL)
    out = tmp_path / "m.kml"
    lat, lon, alt = _path()
    dense = np.column_stack([lat[::7], lon[::7], alt[::7]])
    write_kml(m, out, smoothed_path=(lat, lon, alt), dense_waypoints=dense)
    root = ET.parse(out).getroot()
    assert root.tag == "{http://www.opengis.net/kml/2.2}kml"
    lines = {pm.find("k:name", NS).text: pm for pm in root.iter("{%s}Placemark" % NS["k"])
             if pm.find("k:LineString", NS) is not None}
    legs = _coords(lines["original legs"].find("k:LineString/k:coordinates", NS).text)
    # lon, lat, alt; home-relative altitudes shown absolute (home 584 m AMSL)
    assert legs == [(149.16, -35.36, 684.0), (149.17, -35.365, 704.0), (149.1652, -35.3633, 584.0)]
    assert lines["original legs"].find("k:LineString/k:altitudeMode", NS).text == "absolute"
    path = np.array(_coords(lines["smoothed path"].find("k:LineString/k:coordinates", NS).text))
    assert np.allclose(path[:, 0], lon, atol=1e-9) and np.allclose(path[:, 1], lat, atol=1e-9)
    assert np.allclose(path[:, 2], alt + 584.0, atol=1e-3)
    folders = {f.find("k:name", NS).text: f for f in root.iter("{%s}Folder" % NS["k"])}
    dense_pts = [_coords(p.text)[0] for p in folders["Dense waypoints (8)"].iter("{%s}coordinates" % NS["k"])]
    assert np.allclose(np.array(dense_pts)[:, :2], dense[:, [1, 0]], atol=1e-9)
    styles = {s.get("id") for s in root.iter("{%s}Style" % NS["k"])}
    assert {"legs", "smoothed", "dense"} <= styles


def test_kml_mixed_frames_are_relative_to_ground(tmp_path):
    m = parse_wpl(WPL.replace("4\t0\t3\t16", "4\t0\t10\t16"))
    write_mission(m, tmp_path / "mixed.kml")
    root = ET.parse(tmp_path / "mixed.kml").getroot()
    modes = {e.text for e in root.iter("{%s}altitudeMode" % NS["k"])}
    assert "relativeToGround" in modes
    legs = [pm for pm in root.iter("{%s}Placemark" % NS["k"]) if pm.find("k:name", NS).text == "original legs"][0]
    assert _coords(legs.find("k:LineString/k:coordinates", NS).text)[1] == (149.17, -35.365, 120.0)


def test_geojson_feature_collection(tmp_path):
    m = parse_wpl(WPL)
    lat, lon, alt = _path()
    dense = parse_wpl(WPL)  # a Mission works as dense waypoints too
    out = tmp_path / "m.geojson"
    write_geojson(m, out, smoothed_path=(lat, lon, alt), dense_waypoints=dense)
    doc = json.loads(out.read_text())
    assert doc["type"] == "FeatureCollection"
    by_kind = {}
    for f in doc["features"]:
        assert f["type"] == "Feature"
        by_kind.setdefault(f["properties"]["kind"], []).append(f)
    legs = by_kind["legs"][0]
    assert legs["geometry"]["type"] == "LineString"
    assert legs["geometry"]["coordinates"] == [[149.16, -35.36, 100.0], [149.17, -35.365, 120.0],
                                               [149.1652, -35.3633, 0.0]]
    assert legs["properties"]["seqs"] == [2, 4, 5]
    assert [f["properties"]["seq"] for f in by_kind["mission_item"]] == [2, 4, 5]
    assert by_kind["mission_item"][2]["properties"]["command_name"] == "LAND"
    assert by_kind["home"][0]["geometry"]["coordinates"] == [149.165237, -35.363262, 584.0]
    sp = np.array(by_kind["smoothed_path"][0]["geometry"]["coordinates"])
    assert np.array_equal(sp, np.column_stack([lon, lat, alt]))
    assert [f["geometry"]["coordinates"] for f in by_kind["dense_waypoint"]] == legs["geometry"]["coordinates"]


def test_write_mission_exports_real_missions(tmp_path):
    files = real_missions() or [GOLDEN / "hand.waypoints"]
    for p in files:
        m = read_mission(p)
        write_mission(m, tmp_path / (p.stem + ".kml"))
        write_mission(m, tmp_path / (p.stem + ".geojson"))
        ET.parse(tmp_path / (p.stem + ".kml"))
        doc = json.loads((tmp_path / (p.stem + ".geojson")).read_text())
        n_items = sum(1 for f in doc["features"] if f["properties"]["kind"] == "mission_item")
        assert n_items == sum(1 for it in m.items[1:] if it.has_position)


def test_bad_path_and_invalid_mission(tmp_path):
    m = parse_wpl(WPL)
    with pytest.raises(InputError, match=r"smoothed_path: lat\[1\] is nan"):
        write_kml(m, tmp_path / "x.kml", smoothed_path=([1.0, np.nan], [2.0, 3.0], [0.0, 0.0]))
    with pytest.raises(InputError, match="different lengths"):
        write_geojson(m, tmp_path / "x.geojson", dense_waypoints=([1.0], [2.0, 3.0], [0.0]))
    bad = Mission.from_items([MissionItem(seq=0, command=16, frame=0, lat_deg=-35, lon_deg=149),
                              MissionItem(seq=0, command=16, lat_deg=-35, lon_deg=200.0)])
    with pytest.raises(MissionFormatError, match="longitude 200.0"):
        write_mission(bad, tmp_path / "bad.geojson")
    assert os.listdir(tmp_path) == []
