"""Every sample and real mission flown in real ArduPlane SITL, as drawn and after ``process``.

Run from the repo root: ``python benchmarks/bench_sitl.py [--speedup N] [--time-limit S]
[--binary PATH] [--json OUT] [--process-args "ARGS"] [MISSION ...]`` (``--process-args``: more
arguments for ``process``, e.g. ``"--lane-order shortest"``). For each mission of ``missions/`` and
``../shared/missions-real/`` (an absent directory is skipped; the binary defaults to
``../shared/sitl/arduplane``) it runs ``uavspline.flight.sitlflights.fly_and_score``: two SITL instances
booted at the mission's home (``plane.parm`` defaults, ROLL_LIMIT_DEG 45, RTL_AUTOLAND 1, no
wind), one flying the mission as drawn, the other flying it after the product's main job,
``uavspline process --connect`` on its SERIAL1 with the vehicle's own limits, in parallel. Each
flight ends at the end of its mission (disarmed after the landing, or RTL after "Mission
complete") or after ``--time-limit`` seconds of flight time (missions that loop forever).

One row per flight, scored from its .tlog (definitions: docs/fidelity.md): tracking distance to
the mission the vehicle held (p50 / p95 / max, the scoring window of ``logcheck``), the largest
|roll| and the share of time at >= 95 % of the roll limit in that window, the flown track's
worst distance to a drawn waypoint, the mean and worst share of the drawn legs >= 200 m flown
along their line, the planned route's length over the drawn one and its excursion from the drawn
legs. A mission with terrain-relative items is not flown (row "not flown"): this SITL has no
terrain data and ArduPlane will not arm for it.

A second table gives, per mission, each of issue 12's targets for the flight after ``process``
with its number: tracking p95 <= 3 m; roll <= 0.9 x ROLL_LIMIT_DEG (40.5 deg); every drawn
waypoint within 15 m; the long legs' mean share at least the flight as drawn's; no long leg
under 40 %; every survey lane (``uavspline.mission.lanes.recognise_lanes`` on the drawn mission,
at the default airframe's planning radius) >= 90 %; length <= x1.4; excursion <= 174 m (two of
the turn radii the issue measured); then how many missions meet each.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline.mission.formats import read_mission  # noqa: E402
from uavspline.cli import build_parser  # noqa: E402
from uavspline.flight.sitlflights import FlightOptions, fly_and_score, split_process_args, tlog_paths  # noqa: E402
from uavspline.mission.lanes import recognise_lanes  # noqa: E402

DIRS = (ROOT / "missions", ROOT.parent / "shared" / "missions-real")
BINARY = ROOT.parent / "shared" / "sitl" / "arduplane"

HEADER = ("| mission | flown | items | flight s, end | p50 / p95 / max m | roll max deg | at limit % "
          "| worst waypoint m | legs mean / worst % | length | excursion m | wall s |")


def row(name: str, card) -> str:
    t, tf, pf, rec = card.tracking, card.track_fidelity, card.plan_fidelity, card.flight.record
    w = tf.worst_waypoint
    wp = f"{w.distance_m:.1f} (seq {w.seq})" if w else "-"
    legs = f"{100 * tf.leg_share_mean:.0f} / {100 * tf.worst_leg.share:.0f}" if tf.legs else "-"
    return (f"| {name} | {card.label} | {len(card.flight.held)} | {rec.flight_time_s:.0f}, {rec.end} | "
            f"{t.distance_p50_m:.1f} / {t.distance_p95_m:.1f} / {t.distance_max_m:.1f} | "
            f"{card.roll_max_deg:.1f} | {100 * t.roll_saturation:.1f} | {wp} | {legs} | "
            f"x{pf.length_ratio:.2f} | {pf.excursion_m:.0f} | {card.flight.wall_s:.0f} |")


#: Issue 12's targets for a flight after ``process`` (its "Done when").
P95_MAX_M = 3.0
ROLL_MAX_FRACTION = 0.9
WAYPOINT_MAX_M = 15.0
LEG_MIN_SHARE = 0.40
LANE_MIN_SHARE = 0.90
LENGTH_MAX_RATIO = 1.4
EXCURSION_MAX_M = 174.0
TARGETS = ("p95 <= 3 m", "roll <= 40.5 deg", "waypoints <= 15 m", "legs >= as drawn", "no leg < 40 %",
           "lanes >= 90 %", "length <= x1.4", "excursion <= 174 m")


def lane_legs(mission) -> list[tuple[int, int]]:
    """(first seq, last seq) of every survey lane recognised in the drawn mission."""
    from uavspline import Limits
    from uavspline.flight.airframe import DEFAULT_AIRFRAME

    radius_m = 1.0 / Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME).k_h_1_m
    return [(ln.first_seq, ln.last_seq) for ls in recognise_lanes(mission, radius_m) for ln in ls.lanes]


def target_cells(drawn, smoothed, lanes, roll_limit_deg: float = 45.0) -> list[tuple[bool | None, str]]:
    """(met, number) for each of :data:`TARGETS`; met None where the target does not apply."""
    t, tf, pf = smoothed.tracking, smoothed.track_fidelity, smoothed.plan_fidelity
    w = tf.worst_waypoint
    cells = [(t.distance_p95_m <= P95_MAX_M, f"{t.distance_p95_m:.1f} m"),
             (smoothed.roll_max_deg <= ROLL_MAX_FRACTION * roll_limit_deg, f"{smoothed.roll_max_deg:.1f} deg"),
             (None, "-") if w is None else (w.distance_m <= WAYPOINT_MAX_M, f"{w.distance_m:.1f} m (seq {w.seq})")]
    if tf.legs:
        base = drawn.track_fidelity.leg_share_mean
        # the drawn flight's share rounded as the table prints it: 53 % against 53 % is met
        cells.append((round(100 * tf.leg_share_mean) >= round(100 * base),
                      f"{100 * tf.leg_share_mean:.0f} vs {100 * base:.0f} %"))
        worst = tf.worst_leg
        cells.append((worst.share >= LEG_MIN_SHARE, f"{100 * worst.share:.0f} % ({worst.from_seq}-{worst.to_seq})"))
    else:
        cells += [(None, "no leg >= 200 m")] * 2
    # a lane is the drawn legs from its first to its last seq; its share over all of its bins
    lane_share = []
    for a, b in lanes:
        legs = [g for g in tf.legs if a <= g.from_seq and g.to_seq <= b]
        if legs:
            lane_share.append((sum(g.bins_followed for g in legs) / sum(g.bins for g in legs), a, b))
    if lane_share:
        s, a, b = min(lane_share)
        cells.append((s >= LANE_MIN_SHARE, f"worst {100 * s:.0f} % ({a}-{b}) of {len(lane_share)}"))
    else:
        cells.append((None, "no lanes"))
    cells.append((pf.length_ratio <= LENGTH_MAX_RATIO, f"x{pf.length_ratio:.2f}"))
    cells.append((pf.excursion_m <= EXCURSION_MAX_M, f"{pf.excursion_m:.0f} m"))
    return cells


def target_table(rows) -> list[str]:
    """Markdown lines: per mission (name, drawn card, smoothed card, lanes), each target met or
    not with its number, then how many missions meet each."""
    head = "| mission | " + " | ".join(TARGETS) + " |"
    out = [head, "|" + "---|" * (len(TARGETS) + 1)]
    met = [[0, 0] for _ in TARGETS]
    for name, drawn, smoothed, lanes in rows:
        cells = target_cells(drawn, smoothed, lanes, float(smoothed.flight.params.get("ROLL_LIMIT_DEG", 45.0)))
        for k, (ok, _) in enumerate(cells):
            if ok is not None:
                met[k][0] += ok
                met[k][1] += 1
        out.append(f"| {name} | " + " | ".join("-" if ok is None else f"{'met' if ok else 'NOT met'}: {v}"
                                               for ok, v in cells) + " |")
    out.append("| missions meeting it | " + " | ".join(f"{a} of {n}" for a, n in met) + " |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("missions", nargs="*", help="mission files (default: every mission of the two folders)")
    ap.add_argument("--binary", default=str(BINARY))
    ap.add_argument("--speedup", type=float, default=30.0)
    ap.add_argument("--time-limit", type=float, default=900.0, metavar="S",
                    help="flight time in AUTO after which a flight is stopped (default 900 s)")
    ap.add_argument("--json", metavar="OUT", help="also write every flight's scores here")
    ap.add_argument("--keep", metavar="DIR", help="keep the tlogs and smoothed missions in DIR")
    ap.add_argument("--process-args", metavar="ARGS",
                    help='more arguments for process, quoted (e.g. "--lane-order shortest")')
    args = ap.parse_args(argv)
    if not Path(args.binary).is_file():
        print(f"ArduPlane SITL not found at {args.binary}: nothing to fly", file=sys.stderr)
        return 2
    files = [Path(p) for p in args.missions] or [p for d in DIRS if d.is_dir() for p in sorted(d.glob("*.waypoints"))]
    options = FlightOptions(binary=args.binary, speedup=args.speedup, time_limit_s=args.time_limit, quiet=True,
                            cli_parser=build_parser(), process_args=split_process_args(args.process_args))
    print(f"ArduPlane SITL {args.binary}, speedup {args.speedup:g}, time limit {args.time_limit:g} s of "
          f"flight, ROLL_LIMIT_DEG 45, no wind; drawn and smoothed flights in parallel")
    print(HEADER)
    print("|" + "---|" * (HEADER.count("|") - 1))
    out = []
    verdicts = []
    t0 = time.monotonic()
    for path in files:
        mission = read_mission(path)
        with tempfile.TemporaryDirectory(prefix="bench-sitl-") as tmp:
            where = Path(args.keep) if args.keep else Path(tmp)
            where.mkdir(parents=True, exist_ok=True)
            tlogs = tlog_paths(where / f"{path.stem}.tlog", tmp, ["drawn", "smoothed"])
            try:
                with contextlib.redirect_stdout(io.StringIO()):  # process's own step messages
                    cards = fly_and_score(mission, options, ["drawn", "smoothed"], tlogs)
            except Exception as exc:  # one mission's failure is a row, not the end of the table
                print(f"| {path.name} | not flown: {type(exc).__name__}: {exc} |", flush=True)
                continue
        for c in cards:
            print(row(path.name, c), flush=True)
            out.append({"mission": str(path), **c.to_dict()})
        verdicts.append((path.name, cards[0], cards[1], lane_legs(mission)))
    print(f"total wall time {time.monotonic() - t0:.0f} s")
    if verdicts:
        print("\nIssue 12's targets, after process:")
        print("\n".join(target_table(verdicts)))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
