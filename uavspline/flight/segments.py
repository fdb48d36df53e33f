"""AUTO segments of a flight log, and the mission the vehicle held while flying each.

A ground-station log of the product's normal use holds several missions: the drawn one
(uploaded, or downloaded from the vehicle, first) and the smoothed one (uploaded by
``uavspline process``, possibly from another program with its own system id), each perhaps read
back. A flight is scored against what the vehicle *held* while it flew, so:

* **AUTO segments** are the runs of the vehicle's HEARTBEATs (its autopilot component) in the
  AUTO mode (ArduPlane ``custom_mode`` 10), from the first AUTO heartbeat of a run to the last
  (to the end of the log when the log ends in AUTO); in a DataFlash log, from a MODE change to
  AUTO to the next MODE change. A mission accepted during a run splits it: each part is flown
  with another mission. A log without modes (a simulated flight, DataFlash without MODE) is
  one segment, the whole track.
* **The held mission** of a segment is the last mission that reached the vehicle or came from it
  before the segment started: an upload the vehicle accepted (MISSION_ACK 0, every item seen) or
  a complete download (the vehicle's own read-back, MISSION_ITEM(_INT) sent by the vehicle). An
  upload the vehicle did not accept after some of its items were written may have left a mix of
  old and new items: then the held mission is rebuilt from the last item seen for each seq, if
  every seq is covered. When no transfer precedes the segment, a complete download after it
  (with no upload in between) says what the vehicle held.
* **Evidence.** MISSION_CURRENT's ``total`` (the number of items held, home excluded on
  ArduPilot) and the highest seq it reports during the segment must fit the chosen mission;
  when they do not, the mission changed outside what this log saw, and the segment is refused
  with a reason rather than scored against the wrong mission.

Pure: a :class:`uavspline.mavlink.logs.FlightLog` in, records out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from uavspline.mission.model import Mission

#: ArduPlane's AUTO mode number (HEARTBEAT.custom_mode).
ARDUPLANE_AUTO = 10
#: MAV_MISSION_NO_SPACE and friends, sent before any item is written: the vehicle keeps its
#: mission. Any other refusal after items were written may leave a mix.
_NOTHING_WRITTEN = frozenset({4})


@dataclass(frozen=True)
class HeldMission:
    """The mission a vehicle held, and where the log shows it.

    Attributes
    ----------
    mission : the items (seq 0 is the vehicle's home where it came from the vehicle).
    source : ``"upload"`` (accepted upload), ``"download"`` (read back from the vehicle),
        ``"items"`` (rebuilt from the last item seen for each seq), ``"file"`` (given by the
        user).
    t_s : flight time when it was sent, read back or last seen (NaN for a file).
    sysid : system id of the side that sent it (the uploader, or the vehicle); None for a file.
    note : how the log confirms it (MISSION_CURRENT evidence), or where it came from.
    upload_sysid, upload_t_s : for a read-back, the accepted upload it repeats item for item
        (who put the mission there, and when); None / NaN when the log shows none.
    """

    mission: Mission
    source: str
    t_s: float
    sysid: int | None = None
    note: str = ""
    upload_sysid: int | None = None
    upload_t_s: float = float("nan")

    @property
    def count(self) -> int:
        return len(self.mission)

    def describe(self) -> str:
        """One phrase: item count, how and when the log shows it, by whom."""
        n = f"{self.count} items"
        if self.source == "file":
            return f"{n}, from {self.note}"
        tail = f"; {self.note}" if self.note else ""
        if self.source == "upload":
            by = "" if self.sysid is None else f" by system {self.sysid}"
            return f"{n}, uploaded{by} and accepted at t = {self.t_s:.1f} s{tail}"
        if self.source == "items":
            return f"{n}, rebuilt from the last item seen for each seq (t = {self.t_s:.1f} s){tail}"
        if self.mission.meta.get("source") == "dataflash":
            return f"{n}, logged by the vehicle (DataFlash CMD) at t = {self.t_s:.1f} s{tail}"
        up = ""
        if self.upload_sysid is not None:
            up = f"uploaded by system {self.upload_sysid} at t = {self.upload_t_s:.1f} s, "
        return f"{n}, {up}read back from the vehicle at t = {self.t_s:.1f} s{tail}"


@dataclass(frozen=True)
class AutoSegment:
    """One stretch of the flight in AUTO, with the mission held during it.

    Attributes
    ----------
    index : 1-based, in log order.
    t_start_s, t_end_s : flight time.
    held : the mission held, or None when the log shows none that fits (``refusal`` says why).
    refusal : why there is no held mission (None when there is one).
    from_modes : False when the log has no flight-mode information and the segment is the
        whole track.
    """

    index: int
    t_start_s: float
    t_end_s: float
    held: HeldMission | None
    refusal: str | None = None
    from_modes: bool = True


def auto_runs(log, auto_mode: int = ARDUPLANE_AUTO) -> list[tuple[float, float]]:
    """(t_start, t_end) of every run of AUTO heartbeats; ``[]`` when there are heartbeats but
    never AUTO; None when the log has no mode information at all."""
    modes = getattr(log, "modes", None)
    if modes is None or len(modes) == 0:
        return None
    t = np.asarray(modes.t_s, float)
    auto = np.asarray(modes.custom_mode) == auto_mode
    track_end = float(log.track.t_s[-1]) if len(log.track) else float(t[-1])
    # first and last heartbeat of every run of AUTO ones
    step = np.diff(np.r_[0, auto.astype(np.int8), 0])
    firsts, lasts = np.flatnonzero(step == 1), np.flatnonzero(step == -1) - 1
    runs = []
    changes = getattr(modes, "changes", False)
    for i, j in zip(firsts, lasts):
        if j + 1 >= len(t):  # a log that ends in AUTO: the run goes on to the last fix
            end = max(float(t[j]), track_end)
        elif changes:  # one entry per mode change: AUTO holds until the next one
            end = float(t[j + 1])
        else:  # periodic heartbeats: the last one known to be in AUTO
            end = float(t[j])
        runs.append((float(t[i]), end))
    return runs


def _good(tr) -> bool:
    """A transfer after which the vehicle holds exactly its items."""
    if tr.direction == "upload":
        return tr.accepted
    return tr.complete


def _spoils(tr) -> bool:
    """An upload the vehicle did not accept after some of its items were sent."""
    return (tr.direction == "upload" and not tr.accepted and bool(tr.received)
            and tr.result not in _NOTHING_WRITTEN)


def _t_done(tr) -> float:
    return tr.t_end_s if not math.isnan(tr.t_end_s) else tr.t_s


def _from_transfer(tr, note: str = "", transfers=()) -> HeldMission:
    up_sysid, up_t = None, float("nan")
    if tr.direction == "download":
        # name the upload this read-back repeats: that is who put the mission there
        ups = [u for u in transfers if u.direction == "upload" and u.accepted
               and _t_done(u) <= tr.t_s and _same_items(u.mission, tr.mission)]
        if ups:
            up_sysid, up_t = ups[-1].sender_sysid, _t_done(ups[-1])
    return HeldMission(mission=tr.mission, source=tr.direction, t_s=_t_done(tr),
                       sysid=tr.sender_sysid, note=note, upload_sysid=up_sysid, upload_t_s=up_t)


def _same_items(a: Mission, b: Mission) -> bool:
    """The same mission at the vehicle's precision, home (seq 0, rewritten by ArduPilot) aside:
    ArduPilot keeps lat/lon in 1e-7 degrees and altitude in whole centimetres."""
    if len(a) != len(b):
        return False
    for x, y in zip(a.items[1:], b.items[1:]):
        if (x.command, x.frame) != (y.command, y.frame):
            return False
        if abs(x.lat_deg - y.lat_deg) > 1.5e-7 or abs(x.lon_deg - y.lon_deg) > 1.5e-7:
            return False
        if not abs(x.alt_m - y.alt_m) <= 0.011 and not (math.isnan(x.alt_m) and math.isnan(y.alt_m)):
            return False
    return True


def _rebuilt(transfers, t: float, count: int) -> HeldMission | None:
    """The mission from the last item seen for each seq 0..count-1 before ``t`` (uploads that
    were written, downloads), or None when a seq was never seen."""
    last: dict[int, object] = {}
    when = -math.inf
    for tr in transfers:
        if _t_done(tr) > t or (tr.direction == "upload" and tr.result in _NOTHING_WRITTEN):
            continue
        for it in tr.received:
            last[it.seq] = it
        if tr.received:
            when = max(when, _t_done(tr))
    if count <= 0 or any(s not in last for s in range(count)):
        return None
    items = tuple(last[s] for s in range(count))
    return HeldMission(mission=Mission(items=items, has_home=True, meta={"source": "tlog items"}),
                       source="items", t_s=when)


def _evidence(log, t0: float, t1: float) -> tuple[int | None, int | None]:
    """(items held per MISSION_CURRENT.total, highest seq reported) during [t0, t1]."""
    p = log.progress
    ct = np.asarray(p.current_t_s, float)
    sel = (ct >= t0) & (ct <= t1)
    seq = np.asarray(p.current_seq)[sel]
    top = int(seq.max()) if seq.size else None
    tot = np.asarray(getattr(p, "current_total", np.zeros(0)))
    total = None
    if tot.size == ct.size and tot.size:
        t = tot[sel]
        t = t[(t > 0) & (t != 0xFFFF)]  # 0: not supported; UINT16_MAX: no mission
        if t.size:
            vals, counts = np.unique(t, return_counts=True)
            total = int(vals[np.argmax(counts)])
    return total, top


def _fits_evidence(count: int, total: int | None, top: int | None,
                   what: str = "MISSION_CURRENT") -> str | None:
    """None when a mission of ``count`` items fits the evidence, else why not."""
    if total is not None and total not in (count - 1, count):
        return (f"the vehicle reports {total} items besides home ({what} total) "
                f"during the flight")
    if top is not None and top >= count:
        return f"the vehicle flies seq {top} ({what})"
    return None


def held_mission(log, t0: float, t1: float) -> tuple[HeldMission | None, str | None]:
    """The mission the vehicle held while flying [t0, t1], or (None, why not).

    See the module docstring for the rules.
    """
    transfers = list(getattr(log, "transfers", ()))
    total, top = _evidence(log, t0, t1)
    what = getattr(log.progress, "source", "MISSION_CURRENT")
    before = [tr for tr in transfers if _t_done(tr) <= t0 and (_good(tr) or _spoils(tr))]
    checked = f"{what} agrees" if total is not None else ""

    def fits(count, total, top):
        return _fits_evidence(count, total, top, what)

    if before and _good(before[-1]):
        cand = _from_transfer(before[-1], checked, transfers)
        why = fits(cand.count, total, top)
        if why is None:
            return cand, None
        # the log missed a change (another link, a recording started late): items may tell
        rebuilt = _rebuilt(transfers, t0, (total + 1) if total is not None else 0)
        if rebuilt is not None and fits(rebuilt.count, total, top) is None:
            return _with_note(rebuilt, checked), None
        return None, (f"{why}, but the last mission in the log before it has {cand.count} "
                      f"({cand.describe()}): the mission changed outside this log")
    if before:  # the last upload was refused part-way: the vehicle may hold a mix
        spoiler = before[-1]
        counts = [c for c in ((total + 1) if total is not None else None, spoiler.count) if c]
        for count in counts:
            rebuilt = _rebuilt(transfers, t0, count)
            if rebuilt is not None and fits(rebuilt.count, total, top) is None:
                return _with_note(rebuilt, f"after an upload refused with MISSION_ACK "
                                  f"{spoiler.result}" + (f"; {checked}" if checked else "")), None
        return None, (f"the last upload before it (t = {spoiler.t_s:.1f} s, {spoiler.count} "
                      f"items) was refused with MISSION_ACK {spoiler.result} after items were "
                      "written: the vehicle may hold a mix of old and new items, and the log "
                      "does not show every one")
    # nothing before the flight: a read-back after it, with no upload in between
    for tr in transfers:
        if _t_done(tr) <= t0:
            continue
        if tr.direction == "upload" and tr.received:
            break
        if tr.direction == "download" and tr.complete:
            cand = _from_transfer(tr, "read back after the flight" + (f"; {checked}" if checked
                                                                      else ""), transfers)
            if fits(cand.count, total, top) is None:
                return cand, None
            break
    if total is not None:
        rebuilt = _rebuilt(transfers, t1, total + 1)
        if rebuilt is not None and fits(rebuilt.count, total, top) is None:
            return _with_note(rebuilt, checked), None
    return None, "the log shows no complete mission accepted by or read back from the vehicle"


def _with_note(h: HeldMission, note: str) -> HeldMission:
    return replace(h, note=note)


def auto_segments(log, auto_mode: int = ARDUPLANE_AUTO, plan: Mission | None = None,
                  plan_name: str = "the given plan") -> tuple[AutoSegment, ...]:
    """The AUTO segments of a log with the mission held in each (see the module docstring).

    Parameters
    ----------
    log : a :class:`uavspline.mavlink.logs.FlightLog` (or anything with ``track``, ``progress``,
        ``transfers`` and optionally ``modes``).
    auto_mode : the autopilot's AUTO mode number.
    plan : score every segment against this mission instead of the one the log shows.
    plan_name : how to name ``plan`` in the output.

    Returns
    -------
    tuple of AutoSegment
        Empty when the log has flight modes but never AUTO.
    """
    runs = auto_runs(log, auto_mode)
    from_modes = runs is not None
    if runs is None:
        if len(log.track) == 0:
            return ()
        runs = [(float(log.track.t_s[0]), float(log.track.t_s[-1]))]
    # a mission that reached the vehicle during a run starts a new segment
    changes = sorted(_t_done(tr) for tr in getattr(log, "transfers", ())
                     if tr.direction == "upload" and (_good(tr) or _spoils(tr)))
    pieces = []
    for a, b in runs:
        cuts = [c for c in changes if a < c < b]
        edges = [a, *cuts, b]
        pieces.extend(zip(edges[:-1], edges[1:]))
    out = []
    for k, (a, b) in enumerate(pieces, start=1):
        if plan is not None:
            held, why = HeldMission(plan, "file", float("nan"), None, plan_name), None
        elif not from_modes:
            # no modes: the whole log, against the last mission it shows
            held, why = held_mission(log, b, b)
        else:
            held, why = held_mission(log, a, b)
        out.append(AutoSegment(index=k, t_start_s=a, t_end_s=b, held=held, refusal=why,
                               from_modes=from_modes))
    return tuple(out)


def first_mission(log) -> HeldMission | None:
    """The first mission the log shows reaching or coming from the vehicle (an accepted upload
    or a complete download): the mission as drawn, in a log of the product's normal use (the
    drawn mission goes up, or is read from the vehicle, before ``process`` replaces it). An
    upload keeps the planner's home; a read-back has the vehicle's (0/0 before the GPS fix)."""
    transfers = list(getattr(log, "transfers", ()))
    for tr in transfers:
        if _good(tr) and tr.count > 0:
            return _from_transfer(tr, "the first mission in the log", transfers)
    return None


__all__ = ["ARDUPLANE_AUTO", "AutoSegment", "HeldMission", "auto_runs", "auto_segments",
           "first_mission", "held_mission"]
