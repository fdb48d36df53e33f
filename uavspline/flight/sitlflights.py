"""Missions flown in real ArduPlane SITL, as drawn and after the product's main job, and scored.

The library behind ``uavspline sitl`` (and ``benchmarks/bench_sitl.py``):

* :func:`fly` flies one mission in a fresh :class:`uavspline.flight.sitl.SitlInstance` booted at the
  mission's home. ``smooth=True`` uploads the drawn mission, then runs the product's main job,
  ``uavspline process``, against the live autopilot on its SERIAL1 (:func:`run_process`: the
  command's own code, parsed from its own argument list, so the smoothed flight is exactly what
  a user's ``process --connect`` produces, with the vehicle's own limits), then flies what the
  vehicle holds.
* :func:`score` scores the flight from its ``.tlog`` with the project's log scoring: tracking
  against the mission the vehicle held, as ``logcheck`` scores it (:func:`uavspline.flight.score.score_log`:
  p50 / p95 / max, roll at the limit), and the fidelity to the drawn mission (:mod:`uavspline.mission.fidelity`: the
  flown track's closest approach to each drawn waypoint and the share of each long drawn leg
  flown along its line; the held mission's planned length over the drawn length and its
  excursion from the drawn legs).
* :func:`compare` flies the drawn and the smoothed mission, in parallel where the machine has
  the cores (each SITL takes about one core), :func:`comparison_lines` prints them side by
  side and :func:`plot_comparison` draws both tracks over the drawn legs.
"""
from __future__ import annotations

import math
import os
import shlex
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from uavspline.errors import InputError, SitlFlightError
from uavspline.mission.model import DO_JUMP, Mission
from uavspline.flight.sitl import SitlFlight, SitlInstance, fly_mission

#: ArduPlane's AIRSPEED_CRUISE default, for the flight-time estimate of the progress bar.
CRUISE_M_S = 22.0
#: Climb-out and landing add about this much to a mission's length / cruise speed.
TAKEOFF_LANDING_S = 60.0


# --------------------------------------------------------------------------------------------
# before a flight
# --------------------------------------------------------------------------------------------

def endless_jump(mission: Mission):
    """The first DO_JUMP that repeats forever (param2 < 0), or None."""
    return next((it for it in mission.items if it.command == DO_JUMP and it.param2 < 0), None)


def check_flight_ends(mission: Mission, time_limit_s: float | None, where: str = "mission") -> None:
    """Refuse, in one line, a mission that loops forever when no time limit is given.

    Raises
    ------
    InputError
    """
    jump = endless_jump(mission)
    if jump is not None and time_limit_s is None:
        raise InputError(f"{where}: item {jump.seq} is a DO_JUMP repeated forever (param2 "
                         f"{jump.param2:g}): give --time-limit S to end the flight")
    if time_limit_s is not None and not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise InputError(f"--time-limit must be a positive number of seconds, got {time_limit_s:g}")


def estimated_flight_s(mission: Mission, time_limit_s: float | None = None) -> float:
    """Flight time in AUTO to expect: the time limit, or the drawn route at cruise speed plus
    the climb-out and landing (for the progress bar only)."""
    from uavspline.mission.geo import frame_for_mission

    pts = [it for it in mission.items if it.has_position and not (mission.has_home and it.seq == 0)]
    length = 0.0
    if len(pts) >= 2:
        frame = frame_for_mission(mission)
        e, n, _ = frame.geodetic_to_enu(np.array([p.lat_deg for p in pts]), np.array([p.lon_deg for p in pts]))
        length = float(np.hypot(np.diff(e), np.diff(n)).sum())
    estimate = length / CRUISE_M_S + TAKEOFF_LANDING_S
    return min(estimate, time_limit_s) if time_limit_s is not None else estimate


# --------------------------------------------------------------------------------------------
# the main job on the live vehicle
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProcessRun:
    """What ``process`` did on the vehicle: its exit code and the mission it saved with ``-o``."""

    exit_code: int
    saved: Mission
    saved_path: Path
    argv: tuple[str, ...]


def run_process(parser, url: str, output: str | os.PathLike, backup: str | os.PathLike,
                extra_args: Sequence[str] = (), verify: bool = True, quiet: bool = False) -> ProcessRun:
    """Run the product's main job, ``uavspline process --connect URL -o OUTPUT``, in this process.

    ``parser`` is the product's command line (:func:`uavspline.cli.build_parser`), handed in by
    the caller so this library module does not reach up into the command layer. The command's
    own parser and function are used (not a re-implementation): the options
    and their defaults, the limit parameters read from the vehicle, the backup, the smoothing,
    the upload and its verification are those of ``process``.

    Raises
    ------
    UavsplineError
        ``process``'s own error (with its exit code: 20 restored, 21 unknown, ...).
    SitlFlightError
        It returned a non-zero code without an error.
    """
    from uavspline.mission.formats import read_mission

    argv = ["process", "--connect", url, "-o", str(output), "--backup", str(backup)]
    if not verify:
        argv.append("--no-verify")
    if quiet:
        argv.append("-q")
    argv += list(extra_args)
    args = parser.parse_args(argv)
    code = int(args.func(args) or 0)
    if code != 0:
        raise SitlFlightError(f"uavspline {' '.join(argv)} exited with code {code}")
    return ProcessRun(code, read_mission(output), Path(output), tuple(argv))


def split_process_args(text: str | None) -> tuple[str, ...]:
    """``--process-args "--tolerance 2 --turns inside"`` as an argument list."""
    return tuple(shlex.split(text)) if text else ()


# --------------------------------------------------------------------------------------------
# flights
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FlightOptions:
    """How to fly (see :class:`uavspline.flight.sitl.SitlInstance` and :func:`uavspline.flight.sitl.fly_mission`)."""

    binary: str | None = None
    defaults: str | None = None
    speedup: float = 20.0
    params: Mapping[str, float] | None = None
    wind_speed_m_s: float = 0.0
    wind_dir_deg: float = 0.0
    time_limit_s: float | None = None
    verify: bool = True
    process_args: tuple[str, ...] = ()
    quiet: bool = False
    #: the product's command line (:func:`uavspline.cli.build_parser`), whose ``process`` runs
    #: the smoothing of a ``smooth=True`` flight
    cli_parser: Any = None


def fly(mission: Mission, tlog: str | os.PathLike, options: FlightOptions, smooth: bool = False,
        progress: Callable[[float, float | None], None] | None = None,
        log: Callable[[str], None] | None = None,
        on_instance: Callable[[SitlInstance], None] | None = None) -> SitlFlight:
    """Fly ``mission`` in SITL (drawn, or after ``process`` with ``smooth``); see the module
    docstring. The flight's :attr:`~uavspline.flight.sitl.SitlFlight.prepared` is the
    :class:`ProcessRun` when smoothed."""
    prepare = None
    if smooth and options.cli_parser is None:
        raise InputError("a smoothed SITL flight runs the product's `process` command: "
                         "FlightOptions.cli_parser must be uavspline.cli.build_parser()")
    if smooth:
        def prepare(sitl: SitlInstance) -> ProcessRun:
            out = Path(tlog).with_suffix(".waypoints")  # the mission flown, beside its log
            if log is not None:
                log(f"sitl: running uavspline process --connect {sitl.serial1_url}")
            with tempfile.TemporaryDirectory(prefix="uavspline-process-") as tmp:
                return run_process(options.cli_parser, sitl.serial1_url, out,
                                   Path(tmp) / "backup.waypoints", options.process_args,
                                   options.verify, options.quiet)

    flight = fly_mission(mission, tlog, binary=options.binary, defaults=options.defaults,
                         speedup=options.speedup, params=options.params,
                         wind_speed_m_s=options.wind_speed_m_s, wind_dir_deg=options.wind_dir_deg,
                         time_limit_s=options.time_limit_s, verify=options.verify, prepare=prepare,
                         progress=progress, log=log, on_instance=on_instance)
    return flight


# --------------------------------------------------------------------------------------------
# scores
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ScoredFlight:
    """One SITL flight with its scores.

    Attributes
    ----------
    label : ``"drawn"`` or ``"smoothed"``.
    flight : the flight (missions, tlog, end reason, flight time).
    tracking : :class:`uavspline.flight.score.FlightScore` against the held mission.
    roll_max_deg : largest |roll| in the tracking window.
    track_fidelity : the flown track against the drawn mission (:mod:`uavspline.mission.fidelity`).
    plan_fidelity : the held mission's route against the drawn one (length ratio, excursion).
    track_en : (n, 2) the flown track (GPS fix) in :attr:`frame`, for plots.
    frame : the local frame of the fidelity measures.
    """

    label: str
    flight: SitlFlight
    tracking: object
    roll_max_deg: float
    track_fidelity: object
    plan_fidelity: object
    track_en: np.ndarray
    frame: object

    def to_dict(self) -> dict:
        rec = self.flight.record
        return {
            "label": self.label,
            "tlog": str(self.flight.tlog_path),
            "end": rec.end,
            "flight_time_s": rec.flight_time_s,
            "items_drawn": len(self.flight.drawn),
            "items_held": len(self.flight.held),
            "home": {"lat_deg": self.flight.home.lat_deg, "lon_deg": self.flight.home.lon_deg,
                     "alt_m": self.flight.home.alt_m, "heading_deg": self.flight.home.heading_deg,
                     "source": self.flight.home.source},
            "params": dict(self.flight.params),
            "speedup": self.flight.speedup,
            "wall_s": self.flight.wall_s,
            "tracking": self.tracking.to_dict(),
            "roll_max_deg": self.roll_max_deg,
            "track_fidelity": self.track_fidelity.to_dict(),
            "plan_fidelity": self.plan_fidelity.to_dict(),
        }


def score(flight: SitlFlight, label: str) -> ScoredFlight:
    """Score a SITL flight from its tlog (see :class:`ScoredFlight`)."""
    from uavspline.mission.fidelity import fidelity_frame, mission_fidelity, track_fidelity
    from uavspline.mavlink.logs import read_tlog
    from uavspline.flight.score import score_flight, score_log

    log = read_tlog(flight.tlog_path)
    # tracking as logcheck scores it (fidelity.md: the AUTO segment against the mission held,
    # from the second positioned nav item to the landing); the longest scored segment
    segments = [g.score for g in score_log(log, plan=flight.held, fidelity=False).segments
                if g.score is not None]
    tracking = (max(segments, key=lambda t: t.samples) if segments
                else score_flight(log, plan=flight.held))  # no AUTO window in the log: all of it
    roll = np.abs(np.asarray(tracking.track_roll_deg, float))
    roll_max = float(np.nanmax(roll)) if roll.size else float("nan")
    frame = fidelity_frame(flight.drawn)
    t = log.track
    e, n, _ = frame.geodetic_to_enu(np.asarray(t.lat_deg), np.asarray(t.lon_deg))
    track_en = np.column_stack([e, n])
    track_fid = track_fidelity(flight.drawn, track_en, frame)
    plan_fid = mission_fidelity(flight.drawn, flight.held, frame)
    return ScoredFlight(label, flight, tracking, roll_max, track_fid, plan_fid, track_en, frame)


def tlog_paths(tlog: str | os.PathLike | None, workdir: str | os.PathLike, labels: Sequence[str]) -> dict:
    """Where each flight's tlog goes: ``tlog`` itself for one flight, ``NAME-LABEL.tlog`` beside
    it for several, else in ``workdir``."""
    if tlog is None:
        return {lab: Path(workdir) / f"{lab}.tlog" for lab in labels}
    p = Path(tlog)
    if len(labels) == 1:
        return {labels[0]: p}
    return {lab: p.with_name(f"{p.stem}-{lab}{p.suffix or '.tlog'}") for lab in labels}


def fly_and_score(mission: Mission, options: FlightOptions, labels: Sequence[str],
                  tlogs: Mapping[str, Path], parallel: bool | None = None,
                  progress: Callable[[float, float], None] | None = None,
                  log: Callable[[str], None] | None = None) -> list[ScoredFlight]:
    """Fly the mission once per label (``"drawn"``, ``"smoothed"``) and score each flight.

    With two labels and ``parallel`` (default: two or more cores) the smoothed instance is
    booted and ``process`` run on it first, in this thread (its output stays readable), then both
    flights fly at once, the drawn one in a second thread. ``progress(done_s, total_s)`` gets
    the flight time flown so far, summed over the flights.

    Raises
    ------
    The first flight's error; every SITL instance is stopped in any case.
    """
    labels = list(labels)
    for lab in labels:
        if lab not in ("drawn", "smoothed"):
            raise InputError(f"unknown flight {lab!r} (drawn or smoothed)")
    if parallel is None:
        parallel = (os.cpu_count() or 1) >= 2
    per_flight = estimated_flight_s(mission, options.time_limit_s)
    done = {lab: 0.0 for lab in labels}
    lock = threading.Lock()

    def bar(lab):
        if progress is None:
            return None

        def update(t_s, _limit):
            with lock:
                done[lab] = t_s
                progress(sum(done.values()), per_flight * len(labels))
        return update

    results: dict[str, SitlFlight] = {}
    errors: dict[str, BaseException] = {}
    instances: list[SitlInstance] = []

    def run(lab):
        try:
            results[lab] = fly(mission, tlogs[lab], options, smooth=(lab == "smoothed"),
                               progress=bar(lab), log=log, on_instance=instances.append)
        except Exception as exc:  # re-raised by the caller's thread (Ctrl-C is not caught here)
            errors[lab] = exc

    if parallel and len(labels) > 1:
        others = [lab for lab in labels if lab != "smoothed"]
        threads = [threading.Thread(target=run, args=(lab,), name=f"sitl-{lab}", daemon=True)
                   for lab in others]
        for th in threads:
            th.start()
        try:
            if "smoothed" in labels:
                run("smoothed")
                if "smoothed" in errors:  # no comparison without it: end the other flight now
                    for inst in list(instances):
                        inst.stop()
            for th in threads:
                th.join()
        except BaseException:  # Ctrl-C: stop the other flights now instead of waiting for them
            for inst in list(instances):
                inst.stop()
            for th in threads:
                th.join(timeout=10)
            raise
    else:
        for lab in labels:
            run(lab)
            if lab in errors:
                break
    # the smoothed flight's own error first: the other one may only have been stopped for it
    for lab in sorted(errors, key=lambda lab: lab != "smoothed"):
        raise errors[lab]
    return [score(results[lab], lab) for lab in labels]


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------

def _f(x, fmt="{:.1f}", none="-"):
    return none if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def comparison_rows(cards: Sequence[ScoredFlight]) -> list[tuple[str, list[str]]]:
    """(name, one value per flight) rows of the side-by-side table."""
    rows: list[tuple[str, list[str]]] = []

    def row(name, fn):
        rows.append((name, [fn(c) for c in cards]))

    row("items held", lambda c: str(len(c.flight.held)))
    row("flight time (s), end", lambda c: f"{c.flight.record.flight_time_s:.0f}, {c.flight.record.end}")
    row("tracking p50/p95/max (m)", lambda c: f"{c.tracking.distance_p50_m:.1f} / {c.tracking.distance_p95_m:.1f}"
                                              f" / {c.tracking.distance_max_m:.1f}")
    row("samples scored", lambda c: str(c.tracking.samples))
    row("roll max (deg)", lambda c: _f(c.roll_max_deg))
    row("roll at limit (%)", lambda c: _f(100 * c.tracking.roll_saturation))

    def wp(c):
        w = c.track_fidelity.worst_waypoint
        return "-" if w is None else f"{w.distance_m:.1f} (seq {w.seq})"

    def legs(c):
        f = c.track_fidelity
        return "-" if not f.legs else f"{100 * f.leg_share_mean:.0f} / {100 * f.worst_leg.share:.0f}"

    row("worst drawn waypoint (m)", wp)
    row("legs along line mean/worst (%)", legs)
    row("planned length ratio", lambda c: _f(c.plan_fidelity.length_ratio, "{:.2f}"))
    row("planned excursion (m)", lambda c: _f(c.plan_fidelity.excursion_m, "{:.0f}"))
    return rows


def comparison_lines(cards: Sequence[ScoredFlight]) -> list[str]:
    """The table: one column per flight, one row per measure."""
    rows = comparison_rows(cards)
    head = [c.label for c in cards]
    w0 = max(len(r[0]) for r in rows)
    widths = [max(len(head[i]), *(len(r[1][i]) for r in rows)) for i in range(len(cards))]
    lines = ["  ".join([" " * w0] + [h.rjust(w) for h, w in zip(head, widths)])]
    for name, vals in rows:
        lines.append("  ".join([name.ljust(w0)] + [v.rjust(w) for v, w in zip(vals, widths)]))
    return lines


def plot_comparison(cards: Sequence[ScoredFlight], drawn: Mission, path: str | os.PathLike,
                    title: str = "") -> None:
    """A PNG: each flight's track over the drawn legs (and the held smoothed path, thin).

    Raises
    ------
    InputError
        The file cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavspline.flight.logplot import _atomic_save

    if not cards:
        raise InputError("nothing to plot")
    from uavspline.mission.fidelity import drawn_route

    frame = cards[0].frame

    def route(m):
        return drawn_route(m, frame).points_en

    fig, ax = plt.subplots(figsize=(8.5, 8))
    d = route(drawn)
    ax.plot(d[:, 0], d[:, 1], "--", color="0.35", lw=1.4, label="drawn legs", zorder=3)
    ax.plot(d[:, 0], d[:, 1], "o", color="0.2", ms=4, zorder=4)
    colours = {"drawn": "tab:red", "smoothed": "tab:blue"}
    for c in cards:
        col = colours.get(c.label, None)
        if c.label == "smoothed":
            h = route(c.flight.held)
            ax.plot(h[:, 0], h[:, 1], "-", color=col, lw=0.6, alpha=0.5, label="smoothed mission (held)")
        tr = c.track_en
        p95 = c.tracking.distance_p95_m
        ax.plot(tr[:, 0], tr[:, 1], "-", color=col, lw=1.1,
                label=f"flown, {c.label} (p95 {p95:.1f} m from its mission)")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "ArduPlane SITL")
    fig.tight_layout()
    p = Path(path)
    try:
        _atomic_save(fig, p)
    except OSError as exc:
        raise InputError(f"{p}: cannot write the plot: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)


__all__ = ["FlightOptions", "ProcessRun", "ScoredFlight", "check_flight_ends", "comparison_lines",
           "comparison_rows", "endless_jump", "estimated_flight_s", "fly", "fly_and_score",
           "plot_comparison", "run_process", "score", "split_process_args", "tlog_paths"]
