"""The sample missions: what make_samples.py writes, and what each is meant to exercise.

Distances and bearings come from pyproj.Geod, independently of uavspline.mission.geo."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

from uavspline import Limits, read_mission, write_mission

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
GEOD = Geod(ellps="WGS84")


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_samples", MISSIONS / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _legs(m):
    pts = [it for it in m.items[1:] if it.has_position and it.command == 16]
    lat = np.array([p.lat_deg for p in pts])
    lon = np.array([p.lon_deg for p in pts])
    az, _, dist = GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    alt = np.array([p.alt_m for p in pts])
    return np.asarray(az), np.asarray(dist), alt


@pytest.mark.parametrize("name", ["survey-short-lanes.waypoints", "circuit-sharp.waypoints", "climb-steps.waypoints"])
def test_files_are_what_the_generator_writes(name, tmp_path):
    gen = _load_generator()
    write_mission(gen.SAMPLES[name](), tmp_path / name)
    assert (tmp_path / name).read_text() == (MISSIONS / name).read_text()
    m = read_mission(MISSIONS / name)
    assert m.has_home and (m.home.lat_deg, m.home.lon_deg, m.home.alt_m) == (-35.363262, 149.165237, 584.0)


def test_survey_lanes_are_40_to_60_m_apart_and_too_tight():
    m = read_mission(MISSIONS / "survey-short-lanes.waypoints")
    _, dist, _ = _legs(m)
    cross = dist[dist < 100]
    lanes = dist[dist > 300]
    assert len(cross) == 8 and cross.min() > 39.9 and cross.max() < 60.1
    assert len(lanes) == 9
    # a lane-end U-turn needs two turn radii; every spacing is below that
    assert cross.max() < 2 * Limits(22.0).turn_radius_m
    assert {206, 20} <= {it.command for it in m}


def test_circuit_has_sharp_corners_and_the_mission_commands():
    m = read_mission(MISSIONS / "circuit-sharp.waypoints")
    cmds = [it.command for it in m]
    for c in (22, 178, 177, 189, 21):
        assert c in cmds
    jump = next(it for it in m if it.command == 177)
    assert m.items[int(jump.param1)].command == 16 and jump.param2 == 1
    assert cmds[-1] == 21
    az, _, _ = _legs(m)
    turns = np.abs((np.diff(az) + 180) % 360 - 180)
    assert turns.max() > 150 and np.sum(turns > 90) >= 4


def test_climb_steps_exceed_the_climb_and_sink_angles():
    m = read_mission(MISSIONS / "climb-steps.waypoints")
    _, dist, alt = _legs(m)
    grade = np.degrees(np.arctan2(np.diff(alt), dist))
    lim = Limits(22.0)
    assert grade.max() > lim.climb_angle_max_deg and -grade.min() > lim.sink_angle_max_deg
    assert np.sum((np.abs(grade) > 1) & (np.abs(grade) < lim.climb_angle_max_deg)) >= 2
    assert len(set(alt)) >= 5
