"""What an aircraft cannot fly as drawn: per corner and per leg, without changing the mission.

- Turn (horizontal corner with heading change θ at a vertex): the tightest turn (radius R)
  starts R·tan(θ/2) before the vertex and ends as far after it. When that is more than half of
  either leg, the turn does not fit between the corners: the aircraft overshoots into the next
  leg or cuts the previous one.
- Pull-up / push-over (change Δγ of the flight-path angle at a vertex): the same with the
  vertical radius 1/k_v, measured along the horizontal legs.
- Climb / descent (per leg): the leg's angle against asin(climb_rate/airspeed) and
  asin(sink_rate/airspeed).

Legs flown vertically by a VTOL (into a VTOL takeoff or landing, out of a VTOL landing) have no
fixed-wing grade and are not checked for it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from uavspline.mission.model import NAV_VTOL_LAND, NAV_VTOL_TAKEOFF, Mission
from uavspline.mission.runs import jump_legs, split_runs


@dataclass(frozen=True)
class Finding:
    """One thing the aircraft cannot fly as drawn.

    Attributes
    ----------
    seq : int
        The corner's waypoint, or the first waypoint of the leg.
    to_seq : int or None
        The leg's last waypoint (None for corners).
    kind : str
        "turn", "pull-up", "push-over", "climb" or "descent".
    value, limit : float
        Needed and available: metres of leg for corners, degrees for grades.
    message : str
    """

    seq: int
    to_seq: int | None
    kind: str
    value: float
    limit: float
    message: str


def _vertical_leg(a, b) -> bool:
    return b.command in (NAV_VTOL_LAND, NAV_VTOL_TAKEOFF) or a.command == NAV_VTOL_LAND


def check_mission(mission: Mission, limits) -> tuple[Finding, ...]:
    """Corners and legs of ``mission`` that ``limits`` cannot fly as drawn, in mission order."""
    from uavspline.mission.geo import frame_for_mission
    from uavspline.mission.validate import validate_mission

    validate_mission(mission)
    items = mission.items
    split = split_runs(mission)
    first = 1 if mission.has_home else 0
    positioned = [i for i in range(first, len(items)) if items[i].is_nav and items[i].has_position]
    # the legs flown in sequence, and those a DO_JUMP makes the aircraft fly
    legs = list(split.legs) + [leg for leg in jump_legs(mission, positioned) if leg not in split.legs]
    if not legs:
        return ()
    frame = frame_for_mission(mission)
    idx = sorted({i for leg in legs for i in leg})
    e, n, _ = frame.geodetic_to_enu([items[i].lat_deg for i in idx], [items[i].lon_deg for i in idx],
                                    [0.0] * len(idx))
    pos = {i: (float(x), float(y), float(items[i].alt_m)) for i, x, y in zip(idx, e, n)}
    R = float(limits.turn_radius_m)
    Rv = 1.0 / float(limits.k_v_1_m)
    climb_max = math.radians(limits.climb_angle_max_deg)
    sink_max = math.radians(limits.sink_angle_max_deg)

    def geom(a, b):
        (xa, ya, za), (xb, yb, zb) = pos[a], pos[b]
        d = math.hypot(xb - xa, yb - ya)
        return d, math.atan2(yb - ya, xb - xa), math.atan2(zb - za, d) if (d > 0 or zb != za) else 0.0

    out: list[Finding] = []
    by_start = {a: b for a, b in legs}
    for a, b in legs:
        A, B = items[a], items[b]
        d, _, gamma = geom(a, b)
        # corner at b, if the aircraft goes on from b to c
        c = by_start.get(b)
        if c is not None and d > 0:
            d2, h2, g2 = geom(b, c)
            _, h1, g1 = geom(a, b)
            if d2 > 0:
                theta = abs((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)
                need = R * math.tan(theta / 2) if theta < math.pi - 1e-9 else math.inf
                room = 0.5 * min(d, d2)
                if need > room:
                    out.append(Finding(B.seq, None, "turn", need, room,
                                       f"seq {B.seq}: {math.degrees(theta):.0f}° turn needs {need:.1f} m of each "
                                       f"leg at the {R:.1f} m turn radius; half the shorter leg is {room:.1f} m"))
                if not (_vertical_leg(A, B) or _vertical_leg(B, items[c])):
                    dg = g2 - g1
                    need_v = Rv * math.tan(abs(dg) / 2)
                    if need_v > room:
                        kind = "pull-up" if dg > 0 else "push-over"
                        out.append(Finding(B.seq, None, kind, need_v, room,
                                           f"seq {B.seq}: {kind} of {math.degrees(abs(dg)):.1f}° needs {need_v:.1f} m "
                                           f"of each leg at the {Rv:.1f} m vertical radius; half the shorter leg "
                                           f"is {room:.1f} m"))
        if _vertical_leg(A, B):
            continue
        if gamma > climb_max + 1e-12:
            out.append(Finding(A.seq, B.seq, "climb", math.degrees(gamma), math.degrees(climb_max),
                               f"leg {A.seq}->{B.seq}: climb {math.degrees(gamma):.1f}° exceeds the "
                               f"{math.degrees(climb_max):.1f}° limit"))
        elif -gamma > sink_max + 1e-12:
            out.append(Finding(A.seq, B.seq, "descent", math.degrees(-gamma), math.degrees(sink_max),
                               f"leg {A.seq}->{B.seq}: descent {math.degrees(-gamma):.1f}° exceeds the "
                               f"{math.degrees(sink_max):.1f}° limit"))
    out.sort(key=lambda f: (f.seq, f.to_seq is not None))
    return tuple(out)
