"""``uavspline smooth IN -o FILE``: make a mission flyable and write it back as dense waypoints."""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

from uavspline.commands._limits_args import add_limits_arguments, describe_limits, limits_from_args
from uavspline.errors import InputError

OUTPUT_EXTENSIONS = (".waypoints", ".txt", ".plan", ".kml", ".geojson")


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("smooth a sample mission for a 22 m/s aircraft at ArduPlane's default 45 deg bank limit",
     "uavspline smooth missions/circuit-sharp.waypoints -o circuit-dense.waypoints --airspeed 22"),
    ("limits from the aircraft's parameter file, planned at 30 deg; a report and a plot too",
     "uavspline smooth survey.plan -o survey-smooth.plan --params plane.param --roll-limit 30 "
     "--report survey.json --plot survey.png"),
    ("view the result in Google Earth: the drawn legs, the curve and the dense waypoints",
     "uavspline smooth missions/survey-short-lanes.waypoints -o lanes.kml --airspeed 22"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "smooth", help="smooth a mission into a flyable dense mission",
        description="Replace every run of plain waypoints by a curvature-bounded cubic B-spline "
                    "(horizontal: bank limit; vertical: pull-up/push-over limit) and write it back as "
                    "dense waypoints. Takeoffs, landings, loiters, DO_JUMP targets and pinned items "
                    "stay where they are; DO_* items keep their place; DO_JUMPs are renumbered.")
    p.add_argument("input", metavar="IN", help="mission file (.waypoints, .txt, .plan)")
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="output file; format by extension: " + ", ".join(OUTPUT_EXTENSIONS))
    p.add_argument("--report", metavar="FILE.json", help="write the JSON report (curves, deviations, counts)")
    p.add_argument("--plot", metavar="FILE.png", help="write a plot: plan view, curvature, altitude profile")
    p.add_argument("--tolerance", type=float, default=1.0, metavar="M",
                   help="largest distance between a written leg and the curve, horizontal and vertical "
                        "(default 1 m)")
    p.add_argument("--max-items", type=int, default=700, metavar="N",
                   help="fit the output in N items by coarsening the tolerance (default 700; 0 = unlimited)")
    p.add_argument("--pin", type=int, action="append", default=[], metavar="SEQ",
                   help="keep waypoint SEQ exactly (repeatable)")
    p.add_argument("--max-deviation", type=float, metavar="M",
                   help="fail if, at any corner, the path must leave the two legs that meet there "
                        "(or pass the corner's waypoint) by more than M metres")
    p.add_argument("--max-excursion", type=float, metavar="M",
                   help="fail if the smoothed mission leaves the drawn legs (the nearest of any) by more "
                        "than M metres; U-turns flown outside that break it are flown inside instead")
    p.add_argument("--strict", action="store_true", help="climb/descent angles beyond the limits are an error")
    add_turns_argument(p)
    add_lane_order_argument(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_limits_arguments(p)
    p.set_defaults(func=run)


def add_turns_argument(parser) -> None:
    """``--turns fidelity|outside|inside`` (shared with ``process``)."""
    parser.add_argument("--turns", choices=("fidelity", "outside", "inside"), default="fidelity",
                        help="how corners are turned: 'fidelity' (default) plans each turn at the turn radius "
                             "to keep to the drawn mission (corners inside within 15 m of the waypoint, else a "
                             "tight turn beyond it; narrow circuits and survey lane ends as racetracks with a "
                             "lead-in, lanes flown end to end); 'outside' and 'inside' use the segment method "
                             "(tight U-turns as bulbs beyond the lanes, or always inside the waypoints' hull)")


def add_lane_order_argument(parser) -> None:
    """``--lane-order as-drawn|alternate|shortest`` (shared with ``process``)."""
    parser.add_argument("--lane-order", choices=("as-drawn", "alternate", "shortest"), default="as-drawn",
                        help="survey lanes (camera items, a .plan survey, or parallel long legs): 'as-drawn' "
                             "(default); 'alternate' flies every other lane and the rest on the way back where "
                             "the lanes are closer than two turn radii; 'shortest' the order and directions of "
                             "least length at the turn radius. Camera items move with their lanes")


def _ordinal(n: int) -> str:
    """3 -> '3rd', 4 -> '4th', 11 -> '11th', 22 -> '22nd'."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def lane_order_lines(report: dict) -> list[str]:
    """The printed lines about the lane order (none when the lanes were left as drawn unasked)."""
    lo = report.get("lane_order") or {}
    if lo.get("sets") is None:
        return []
    if not lo["sets"]:
        return [f"lane order {lo['requested']}: no survey lanes recognised"]
    out = []
    for s in lo["sets"]:
        lens = ", ".join(f"{k} {v:.0f} m" for k, v in s["length_m"].items() if v is not None)
        out.append(f"lanes: {s['lanes']} ({s['source']}, seqs {s['lane_seqs'][0][0]}-{s['lane_seqs'][-1][1]}, "
                   f"{s['spacing_m']:.0f} m apart = {s['spacing_turn_radii']:.2f} turn radii); flown {s['order']}"
                   + (f" (every {_ordinal(s['alternate_stride'])} lane per pass)" if s["order"] == "alternate"
                      and s.get("alternate_stride", 2) > 2 else "")
                   + f"; length at the {lo['turn_radius_m']:.0f} m turn radius: {lens}"
                   + (f" ({s['note']})" if s.get("note") else ""))
    return out


#: Missions up to this many items are searched for survey lanes to suggest a lane order.
LANE_HINT_MAX_ITEMS = 3000
#: ... suggested when it is at least this much shorter than the order drawn.
LANE_HINT_GAIN = 0.9


def lane_hint_lines(result) -> list[str]:
    """A suggestion when the lanes were left as drawn unasked and are closer than two turn
    radii: the lengths ``--lane-order alternate`` and ``shortest`` would fly (none otherwise)."""
    lo = result.report.get("lane_order") or {}
    if lo.get("sets") is not None or len(result.original) > LANE_HINT_MAX_ITEMS:
        return []
    from uavspline.errors import UavsplineError
    from uavspline.mission.lanes import order_lanes

    radius = float(result.report["limits"]["turn_radius_m"])
    try:
        lr = order_lanes(result.original, radius, "alternate")
    except UavsplineError:
        return []
    out = []
    for ls, lengths in zip(lr.sets, lr.lengths_m):
        drawn, alt, best = (lengths.get(k) for k in ("as-drawn", "alternate", "shortest"))
        if ls.spacing_m >= 2.0 * radius or not drawn or not (alt or best):
            continue
        gain = min(v for v in (alt, best) if v)
        if gain > LANE_HINT_GAIN * drawn:
            continue
        seqs = f"{ls.lanes[0].first_seq}-{ls.lanes[-1].last_seq}"
        out.append(f"hint: the {len(ls.lanes)} lanes at seqs {seqs} are {ls.spacing_m:.0f} m apart "
                   f"({ls.spacing_m / radius:.2f} turn radii): flown as drawn each lane end is a loop; "
                   + " or ".join(f"--lane-order {k} flies {v:.0f} m" for k, v in (("alternate", alt), ("shortest", best))
                                 if v)
                   + f" instead of {drawn:.0f} m at the {radius:.0f} m turn radius")
    return out


def _check_output_paths(args) -> None:
    ext = Path(args.output).suffix.lower()
    if ext not in OUTPUT_EXTENSIONS:
        raise InputError(f"{args.output}: unknown output extension {ext or '(none)'!r}; expected one of "
                         + ", ".join(OUTPUT_EXTENSIONS))
    outs = [args.output] + [p for p in (args.report, args.plot) if p]
    for p in outs:
        d = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(d):
            raise InputError(f"{p}: directory {d} does not exist")
    if len({os.path.abspath(p) for p in outs}) != len(outs):
        raise InputError("--output, --report and --plot must be different files")
    for p in outs:
        if os.path.abspath(p) == os.path.abspath(args.input):
            raise InputError(f"{p}: refusing to overwrite the input mission")
    if args.plot and Path(args.plot).suffix.lower() != ".png":
        raise InputError(f"{args.plot}: --plot writes a PNG; name it .png")


def _smoothed_geodetic(result):
    """The smoothed path of every run as (lat, lon, alt), runs joined in order."""
    import numpy as np
    lats, lons, alts = [], [], []
    for rr in result.runs:
        if rr.path is None:
            continue
        S = rr.path.samples
        step = max(1, S.s_m.size // 4000)
        idx = np.unique(np.r_[np.arange(0, S.s_m.size, step), S.s_m.size - 1])
        lat, lon, alt = result.frame.enu_to_geodetic(S.east_m[idx], S.north_m[idx], S.alt_m[idx])
        lats.append(lat), lons.append(lon), alts.append(alt)
    if not lats:
        return None
    return np.concatenate(lats), np.concatenate(lons), np.concatenate(alts)


def summary_lines(result) -> list[str]:
    """The short summary printed after smoothing."""
    rep = result.report
    runs = [r for r in rep["runs"] if r.get("smoothed")]
    out = lane_order_lines(rep) + lane_hint_lines(result)
    out += [f"runs: {len(rep['runs'])} ("
           + ", ".join(f"{r['first_seq']}-{r['last_seq']}" for r in rep["runs"]) + ")" if rep["runs"]
           else "runs: none (nothing to smooth: no two plain waypoints between anchors)"]
    tol = rep["tolerance_m"]
    tol_note = "" if math.isclose(tol, rep["tolerance_requested_m"]) else \
        f", coarsened from {rep['tolerance_requested_m']:g} m to fit the budget of {rep['max_items']} items"
    out.append(f"items: {rep['items_in']} in -> {rep['items_out']} out; {rep['dense_item_count']} dense waypoints "
               f"(lower bound {rep['lower_bound']:.1f} at tolerance {tol:.3g} m{tol_note})")
    if runs:
        kh = max(r["horizontal"]["max_curvature_1_m"] for r in runs)
        kv = max(r["vertical"]["max_curvature_1_m"] for r in runs)
        lim = rep["limits"]
        out.append(f"curvature: horizontal max {kh:.5g} <= bound {lim['k_h_1_m']:.5g} 1/m "
                   f"(radius {1 / kh if kh > 0 else math.inf:.1f} m >= {lim['turn_radius_m']:.1f} m); "
                   f"vertical max {kv:.5g} <= bound {lim['k_v_1_m']:.5g} 1/m")
        worst = max(((c["deviation_m"], c["seq"]) for r in runs for c in r["corner_deviation_m"]), default=(0, None))
        out.append(f"deviation from the original legs: max {rep['deviation_max_m']:.1f} m (near seq {worst[1]}), "
                   f"mean {rep['deviation_mean_m']:.1f} m")
        L0, L1 = rep["length_in_m"], rep["length_out_m"]
        out.append(f"length of the smoothed runs: {L0:.0f} m -> {L1:.0f} m ({100 * (L1 - L0) / L0:+.1f} %)"
                   if L0 > 0 else "length: 0 m")
        radius = lim["turn_radius_m"]
        turned = rep.get("outside_turns") or []
        if turned:
            out.append(f"outside turns: {len(turned)} U-turn(s) flown beyond the lanes (seqs "
                       + ", ".join(f"{t['first_seq']}-{t['last_seq']}" for t in turned)
                       + f"), planned radius {max(t['radius_m'] for t in turned):.0f} m; the path leaves "
                       f"the waypoints' hull by up to {rep['outside_excursion_max_m']:.0f} m (--turns inside: never)")
        from uavspline.mission.pipeline import cut_across

        cut = cut_across(rep)
        if cut is not None:
            worst = cut
            # Said loudly: the file is written, but it is not the mission that was drawn.
            out.append(f"warning: the turns near seq {worst[1]} do not fit the {radius:.0f} m turn radius "
                       f"between the drawn legs: the smoothed path cuts across them, up to "
                       f"{cut[0]:.0f} m from the legs (length {100 * (L1 - L0) / L0:+.0f} %); "
                       f"--max-deviation M refuses such output")
    exc = rep.get("max_excursion")
    if exc:
        out.append(f"excursion from the drawn legs: {exc['excursion_m']:.1f} m "
                   f"<= --max-excursion {exc['limit_m']:g} m")
    fence = rep.get("geofence")
    if fence:
        out.append(f"geofence: {len(fence['zones'])} zone(s) of {fence['source']} "
                   f"({', '.join(fence['zones'])}): the path and the dense waypoints keep inside every inclusion zone and out of every exclusion zone")
    out.extend(fidelity_lines(result.fidelity))
    for w in result.warnings:
        out.append(f"warning: {w}")
    return out


def fidelity_lines(fid, prefix: str = "fidelity") -> list[str]:
    """The fidelity of a smoothed mission to the drawn one, as printed by ``smooth`` and ``check``."""
    return [] if fid is None else [f"{prefix}: {line}" for line in fid.lines()]


def run(args: argparse.Namespace) -> int:
    from uavspline.mission.formats import read_mission, write_mission
    from uavspline.mission.formats._io import atomic_write_text
    from uavspline.mission.pipeline import smooth_mission

    _check_output_paths(args)
    mission = read_mission(args.input)
    limits = limits_from_args(args)
    result = smooth_mission(mission, limits, tolerance_m=args.tolerance, max_items=args.max_items,
                            pins=args.pin, max_deviation_m=args.max_deviation, strict=args.strict,
                            lead=getattr(args, "lead", True), turns=args.turns,
                            max_excursion_m=args.max_excursion,
                            lane_order=getattr(args, "lane_order", "as-drawn"))
    # everything that can fail is computed before the first file is written
    png = None
    if args.plot:
        from uavspline.mission.plot import render_smoothing_png
        png = render_smoothing_png(result, title=os.path.basename(args.input))
    report_text = None
    if args.report:
        rep = result.report_with_fidelity()
        rep["input"] = str(args.input)
        rep["limits_used"] = {k: v for k, v in limits.to_dict().items()}
        report_text = json.dumps(_finite(rep), indent=1, allow_nan=False) + "\n"

    ext = Path(args.output).suffix.lower()
    if ext == ".kml":
        from uavspline.mission.formats.kml import write_kml
        write_kml(result.original, args.output, smoothed_path=_smoothed_geodetic(result), dense_waypoints=result.mission)
    elif ext == ".geojson":
        from uavspline.mission.formats.geojson import write_geojson
        write_geojson(result.original, args.output, smoothed_path=_smoothed_geodetic(result),
                      dense_waypoints=result.mission)
    else:
        write_mission(result.mission, args.output)
    if report_text is not None:
        atomic_write_text(args.report, report_text)
    if png is not None:
        _atomic_write_bytes(args.plot, png)

    if not args.quiet:
        for line in describe_limits(limits, args):
            print(line)
        for line in summary_lines(result):
            print(line)
        wrote = [args.output] + [p for p in (args.report, args.plot) if p]
        print("wrote " + ", ".join(wrote))
    return 0


def _finite(obj):
    """The report with non-finite numbers as null (strict JSON has no NaN or Infinity)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _atomic_write_bytes(path: str, data: bytes) -> None:
    import tempfile
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".uavspline-", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
