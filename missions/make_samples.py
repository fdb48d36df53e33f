"""Regenerate the sample missions in this folder (run from the repo root:
``PYTHONPATH=. python missions/make_samples.py``). Geometry is laid out in metres east/north of CMAC's
home (-35.363262, 149.165237, 584 m) and rounded to 1e-7 degrees, the MAVLink integer unit."""
from __future__ import annotations

import math
from pathlib import Path

from uavspline import Mission, MissionItem, write_mission
from uavspline.mission.geo import LocalFrame

HOME = (-35.363262, 149.165237, 584.0)
FRAME = LocalFrame(HOME[0], HOME[1])
HERE = Path(__file__).parent
REL = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT


def at(e: float, n: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.enu_to_geodetic(e, n)
    return round(float(lat), 7), round(float(lon), 7)


def home() -> MissionItem:
    return MissionItem(seq=0, command=16, frame=0, current=1, lat_deg=HOME[0], lon_deg=HOME[1], alt_m=HOME[2])


def wp(e, n, alt, cmd=16, **kw) -> MissionItem:
    lat, lon = at(e, n)
    return MissionItem(seq=0, command=cmd, frame=REL, lat_deg=lat, lon_deg=lon, alt_m=float(alt), **kw)


def do(cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0) -> MissionItem:
    return MissionItem(seq=0, command=cmd, frame=REL, param1=float(p1), param2=float(p2), param3=float(p3),
                       param4=float(p4))


def rotate(e, n, deg):
    a = math.radians(deg)
    return e * math.cos(a) - n * math.sin(a), e * math.sin(a) + n * math.cos(a)


def survey_short_lanes() -> Mission:
    # Lawnmower of 420 m lanes, 40-60 m apart, rotated 20 deg: every lane end is a 180 deg turn
    # on a 20-30 m radius, where a 22 m/s plane at 45 deg bank needs about 49 m.
    spacings = [40, 45, 50, 55, 60, 50, 45, 40]
    items = [home(), wp(*rotate(-300, -560, 20), 60, cmd=22, param1=15.0), wp(*rotate(-300, -380, 20), 100)]
    x = -300.0
    lane = []
    for i, s in enumerate([0] + spacings):
        x += s
        ends = [(x, -200.0), (x, 220.0)]
        lane += ends if i % 2 == 0 else ends[::-1]
    first = True
    for e, n in lane:
        items.append(wp(*rotate(e, n, 20), 100))
        if first:
            items.append(do(206, 25.0, 0, 1))  # DO_SET_CAM_TRIGG_DIST 25 m, trigger now
            first = False
    items.append(do(206, 0.0))  # camera off
    items.append(MissionItem(seq=0, command=20, frame=REL))  # RTL
    return Mission.from_items(items)


def circuit_sharp() -> Mission:
    # A circuit with a 150 deg hairpin, a 120 deg corner, right angles and a zigzag, flown twice
    # (DO_JUMP), then DO_LAND_START, a descending approach and a landing near home.
    items = [home(), wp(0, 150, 50, cmd=22, param1=15.0),
             do(178, 0, 20, -1),                        # DO_CHANGE_SPEED airspeed 20 m/s
             wp(0, 450, 100),                           # seq 3: circuit start, DO_JUMP target
             wp(350, 600, 100), wp(120, 650, 110),      # hairpin
             wp(500, 450, 110), wp(500, 50, 100),       # right angle
             wp(300, 200, 100), wp(300, -150, 90),      # zigzag
             wp(100, 0, 90), wp(-250, -150, 100),
             wp(-400, 250, 100),
             do(177, 3, 1),                             # DO_JUMP to seq 3, once more
             wp(-300, 500, 80),
             MissionItem(seq=0, command=189, frame=REL, lat_deg=at(-200, 600)[0], lon_deg=at(-200, 600)[1]),
             wp(-150, 600, 60), wp(250, 450, 40), wp(450, 150, 25),
             wp(300, -50, 0, cmd=21)]                    # NAV_LAND
    return Mission.from_items(items)


def climb_steps() -> Mission:
    # A climb in steps on long legs with gentle turns: 40 -> 80 -> 150 -> 100 -> 220 -> 80 m.
    # Some steps are steeper than asin(5/22) = 13 deg (climb and sink), some are gentle.
    pts = [(0, 300, 40), (300, 700, 40), (700, 900, 80), (1200, 950, 80), (1400, 1100, 150),
           (1900, 1200, 150), (2300, 1000, 100), (2600, 700, 100), (2700, 350, 220),
           (2500, -50, 220), (2000, -200, 80), (1400, -150, 80)]
    items = [home(), wp(0, 120, 40, cmd=22, param1=12.0)] + [wp(e, n, a) for e, n, a in pts]
    items.append(MissionItem(seq=0, command=20, frame=REL))
    return Mission.from_items(items)


SAMPLES = {"survey-short-lanes.waypoints": survey_short_lanes,
           "circuit-sharp.waypoints": circuit_sharp,
           "climb-steps.waypoints": climb_steps}

if __name__ == "__main__":
    for name, make in SAMPLES.items():
        write_mission(make(), HERE / name)
        print(HERE / name)
