"""Draw docs/smoothing.png, the README's picture: a mission as drawn and after smoothing.

Run from the repo root: ``python docs/make_figure.py``. Left: the drawn legs of
``missions/circuit-sharp.waypoints``, the curve ``uavspline smooth`` plans (22 m/s, ArduPlane's
default 45 deg bank limit) and its dense waypoints. Right: both missions flown by uavspline's
kinematic ArduPlane model (``uavspline fly``), over the drawn legs, each scored against the
mission it was given (as ``uavspline logcheck`` scores a log).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline import FlyParams, Limits, fly, read_mission, score_flight, smooth_mission  # noqa: E402
from uavspline.geo import frame_for_mission  # noqa: E402

MISSION = ROOT / "missions" / "circuit-sharp.waypoints"
OUT = ROOT / "docs" / "smoothing.png"


def main() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drawn = read_mission(MISSION)
    result = smooth_mission(drawn, Limits(airspeed_m_s=22.0))
    frame = frame_for_mission(drawn)

    def en(lat, lon):
        e, n, _ = frame.geodetic_to_enu(np.asarray(lat), np.asarray(lon), np.zeros(len(lat)))
        return e, n

    pos = [it for it in drawn.items[1:] if it.is_nav and not (it.lat_deg == 0 and it.lon_deg == 0)]
    de, dn = en([it.lat_deg for it in pos], [it.lon_deg for it in pos])
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), constrained_layout=True)
    for ax in axes:
        ax.plot(de, dn, "--", color="0.45", lw=1.2, label="drawn legs")
        ax.plot(de, dn, "o", color="0.3", ms=4)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("north (m)")

    # the smoothed mission as the vehicle holds it: its positioned nav items in order (the dense
    # legs are within the 1 m tolerance of the planned curve; legs kept as drawn show as drawn)
    flown = [it for it in result.mission.items[1:] if it.is_nav and not (it.lat_deg == 0 and it.lon_deg == 0)]
    e, n = en([it.lat_deg for it in flown], [it.lon_deg for it in flown])
    axes[0].plot(e, n, color="#1f77b4", lw=1.8, label="smoothed mission")
    dense = [it for it in result.mission.items[1:] if it.command == 16]
    e, n = en([it.lat_deg for it in dense], [it.lon_deg for it in dense])
    axes[0].plot(e, n, ".", color="#1f77b4", ms=3, label=f"its {len(dense)} waypoints")
    axes[0].set_title(f"{MISSION.name}: as drawn and smoothed (22 m/s, 45° bank)")
    axes[0].legend(loc="best", fontsize=8)

    params = FlyParams(airspeed_m_s=22.0)
    for mission, colour, label in ((drawn, "#d62728", "as drawn"), (result.mission, "#1f77b4", "smoothed")):
        flight = fly(mission, params)
        score = score_flight(flight)  # against the mission it was given, as logcheck does
        e, n = en(flight.track.lat_deg, flight.track.lon_deg)
        axes[1].plot(e, n, color=colour, lw=1.4,
                     label=f"{label}: p95 {score.distance_p95_m:.1f} m off its legs, "
                           f"{100 * score.roll_saturation:.0f} % of the time at the roll limit")
    axes[1].set_title("both flown by the ArduPlane model (uavspline fly)")
    axes[1].legend(loc="upper left", fontsize=8)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
