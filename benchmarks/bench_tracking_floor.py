"""How close ArduPlane can fly to the mission it holds on a steady turn: the floor of issue 12's
"tracking p95 <= 3 m", from the L1 model fitted to SITL (uavspline.geometry.placement).

Run from the repo root: ``python benchmarks/bench_tracking_floor.py``. ArduPlane's L1 guidance
on a chain of waypoints has no curvature feed-forward, and the SITL plane model makes only 0.74
of the coordinated turn rate it banks for; on an arc the aircraft flies outside the chord it
tracks. Tracking is scored against the polyline of the waypoints held (docs/fidelity.md), so on
an arc of radius R flown exactly (the waypoints placed inward so that it is), the track is
``R - R_v`` from the polygon at a waypoint and ``R - R_v cos(theta / 2)`` at a chord's middle
(``R_v`` the waypoints' radius, ``theta`` the angle between them). For each turn radius this
prints, over the acceptance radius (param2, 0.25-1 L1: at 1.35 L1 SITL rolled to 46 deg and the
model leaves its fitted range) and
the spacing (10-120 m), ArduPlane's roll limit 45 deg, the smallest largest distance between the track and the polygon along
the arc, and where it is reached; and, for comparison, how far outside the arc ArduPlane flies
waypoints laid on it (no placement) at today's lead (one L1 distance). SITL anchors, for the
model: circles of 100 / 130 m flown at 112 / 139 m with waypoints on them (param2 52 m); the
smoothed missions flown through ``process`` at tracking p95 9.7-11.6 m.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline.geometry.placement import GuidanceModel, flown_radius_m, placement_radius_m  # noqa: E402
from uavspline.mission.limits import Limits  # noqa: E402
from uavspline.flight.airframe import DEFAULT_AIRFRAME  # noqa: E402


def main() -> None:
    lim = Limits.from_params({"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 45.0, "NAVL1_PERIOD": 15.0}) \
        .with_airframe(DEFAULT_AIRFRAME)
    v = lim.turn_speed_ratio * lim.airspeed_m_s
    base = GuidanceModel(ground_speed_m_s=v, navl1_period_s=lim.navl1_period_s, navl1_damping=lim.navl1_damping,
                         acceptance_m=lim.guidance_lead_m, turn_efficiency=lim.turn_efficiency)
    l1 = base.l1_m
    print(f"SITL plane model: {v:.1f} m/s over the ground in turns, NAVL1_PERIOD {lim.navl1_period_s:g}, "
          f"L1 {l1:.1f} m, turn efficiency {lim.turn_efficiency:.2f}; planning radius today "
          f"{lim.turn_radius_m:.1f} m")
    print("| turn radius m | best largest distance track-polygon m | at param2 m | spacing m | "
          "waypoints on the arc: flown outside by m (lead 1 L1, 18 m spacing) |")
    print("|---|---|---|---|---|")
    leads = np.linspace(0.25, 1.0, 16) * l1
    spacings = np.array([10.0, 18.0, 30.0, 45.0, 60.0, 90.0, 120.0])
    for R in (107.1, 150.0, 200.0, 300.0, 500.0):
        best = None
        for a in leads:
            m = GuidanceModel(v, lim.navl1_period_s, lim.navl1_damping, float(a), lim.turn_efficiency, 45.0)
            rv = placement_radius_m(m, np.full(spacings.size, R), spacings)
            th = spacings / R
            worst = np.maximum(np.abs(R - rv), np.abs(R - rv * np.cos(0.5 * th)))
            k = int(np.argmin(worst))
            if best is None or worst[k] < best[0]:
                best = (float(worst[k]), float(a), float(spacings[k]))
        out = float(flown_radius_m(base, np.array([R]), 18.0)[0]) - R
        print(f"| {R:.0f} | {best[0]:.1f} | {best[1]:.0f} | {best[2]:.0f} | {out:.1f} |")
    print("A mission whose scored window spends more than 5 % of its time on turns at a radius whose "
          "floor exceeds 3 m cannot be tracked within 3 m (p95) of the waypoints held, whatever they are.")


if __name__ == "__main__":
    main()
