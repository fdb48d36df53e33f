"""Splitting a mission into runs of plain waypoints, and putting it back together.

A *run* is a maximal sequence of plain ``NAV_WAYPOINT`` items that share one frame, together
with the fixed points at its two ends. Smoothing replaces the interior waypoints of a run by
dense waypoints along a curve that starts at the run's first node and ends at its last one;
every other item (anchors, DO_* and CONDITION_* commands, items without a position) is kept.

Anchors (the path passes through them exactly, runs end there):

- every positioned NAV item that is not a plain waypoint: takeoff, land, loiters, VTOL items,
  spline waypoints, ...;
- waypoints with a hold time (param1 > 0) or with autocontinue = 0;
- the first waypoint after a takeoff: the aircraft flies to it direct from wherever its
  climb-out ends (ArduPlane ignores the takeoff's lat/lon), so the curve starts there, along
  the climb-out (``pipeline``'s end tangents);
- DO_JUMP targets and the items the user pins (``pins``, by seq);
- DO_JUMP sources, the NAV item right before a DO_JUMP: the jump must follow that item
  directly (a dense waypoint between them would be flown on every lap), so a curve ends there
  and the curve of the exit starts there. A jump that repeats forever has no exit and wants
  exactly that: its loop may be closed by a connector between source and DO_JUMP
  (:func:`jump_connectors`).

Breaks (no curve crosses them; the nodes on both sides become run ends):

- a NAV item without a position (lat = lon = 0, RTL, NAV_DELAY, local frames, ...);
- a DO_JUMP that repeats forever (param2 = -1; or whose target or count is not a number): the
  leg after it is never flown;
- two DO_JUMPs or more between the same two nodes (which exit is flown when depends on their
  counters);
- a DO_JUMP target that is not itself a waypoint (the jump arrives *between* two nodes);
- a frame change between two consecutive nodes.

Not breaks: a DO_JUMP with an exit (the leg from its source to the next node is flown once,
after the last repeat: it is smoothed like any other, the curve starting at the source) and a
DO_LAND_START (a DO command, not a nav target: ArduPlane flies from the node before it to the
node after it; its position only picks the landing sequence an RTL jumps to). The DO items of
a crossing stay between the two nodes' items: after the source, before the exit's dense
waypoints (:func:`reassemble`).

``ArduPilot``'s home (seq 0 when ``mission.has_home``) is never part of a run.
"""
from __future__ import annotations

import gc
import math
from collections import deque
from dataclasses import dataclass
from itertools import chain, compress, repeat
from typing import Iterable, Sequence

import numpy as np

from uavspline.errors import InputError
from uavspline.mission.model import (DO_JUMP, FRAME_ALT_REFERENCE, FRAME_MISSION, NAV_LAST, NAV_TAKEOFF,
                               NAV_VTOL_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem, item_column)

#: Anchor reasons, as they appear in reports and plots.
ANCHOR_REASONS = ("nav-command", "hold-time", "no-autocontinue", "after-takeoff", "jump-target", "jump-source",
                  "pinned", "run-end")


@dataclass(frozen=True)
class Run:
    """One run: node item indices (into ``mission.items``), both end nodes included.

    Attributes
    ----------
    nodes : tuple of int
        Indices of the positioned items the curve passes near, in order; ``nodes[0]`` and
        ``nodes[-1]`` are fixed ends (kept as they are), the others are replaced.
    frame : int
        The MAV_FRAME shared by all nodes.
    before : int or None
        For a DO_JUMP connector (:func:`jump_connectors`): the DO_JUMP's item index, before
        which its dense waypoints go (after its source's DO items); None: before the run's
        first interior node, or its last node when it has none.
    """

    nodes: tuple[int, ...]
    frame: int
    before: int | None = None

    @property
    def interior(self) -> tuple[int, ...]:
        return self.nodes[1:-1]


@dataclass(frozen=True)
class RunSplit:
    """Result of :func:`split_runs`.

    Attributes
    ----------
    runs : tuple of Run
        Runs with at least one interior waypoint, in mission order.
    anchors : dict
        Item index -> reason, for every node that is a fixed point (run ends included).
    trailing : dict
        Node item index -> tuple of the non-NAV item indices that follow it up to the next
        node (only for interior nodes: those items are re-attached after a dense waypoint).
    legs : tuple of (int, int)
        Every pair of consecutive nodes the aircraft flies between with no break in between
        (item indices), inside runs or not.
    """

    runs: tuple[Run, ...]
    anchors: dict
    trailing: dict
    legs: tuple = ()


def _is_positioned(item: MissionItem) -> bool:
    return item.has_position and item.frame in FRAME_ALT_REFERENCE and \
        math.isfinite(item.lat_deg) and math.isfinite(item.lon_deg) and math.isfinite(item.alt_m)


def _positioned_mask(items) -> np.ndarray:
    """:func:`_is_positioned` of every item, on the item columns."""
    cmd, frame = item_column(items, "command"), item_column(items, "frame")
    lat, lon, alt = item_column(items, "lat_deg"), item_column(items, "lon_deg"), item_column(items, "alt_m")
    nav = np.trunc(cmd) < NAV_LAST  # is_nav_command: int(command) < NAV_LAST
    return (nav & ~((lat == 0.0) & (lon == 0.0)) & (frame != FRAME_MISSION)
            & np.isin(frame, list(FRAME_ALT_REFERENCE))
            & np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt))


def jump_targets(mission: Mission) -> set[int]:
    """Item indices that some DO_JUMP points at (param1 = target seq)."""
    items = mission.items
    n = len(items)
    out = set()
    for j in np.flatnonzero(item_column(items, "command") == DO_JUMP).tolist():
        it = items[j]
        if math.isfinite(it.param1):
            t = int(round(it.param1))
            if 0 <= t < n:
                out.add(t)
    return out


def _jump_has_exit(target, repeat):
    """Whether DO_JUMPs with these targets (param1) and repeat counts (param2) are ever passed,
    elementwise: ArduPlane jumps forever when the count, cut to a whole number, is -1
    (AP_MISSION_JUMP_REPEAT_FOREVER), and then never flies the leg after the jump."""
    target, repeat = np.asarray(target, dtype=float), np.asarray(repeat, dtype=float)
    ok = np.isfinite(target) & np.isfinite(repeat)
    return ok & (np.trunc(np.where(ok, repeat, 0.0)) != -1.0)


def jump_legs(mission: Mission, nodes: Iterable[int]) -> list[tuple[int, int]]:
    """(from, to) node pairs the aircraft flies because of a DO_JUMP: from the NAV item right
    before the jump to the first NAV item at or after its target (both in ``nodes``)."""
    items = mission.items
    node_set = nodes if isinstance(nodes, (set, frozenset)) else set(nodes)
    out = []
    for j in np.flatnonzero(item_column(items, "command") == DO_JUMP).tolist():
        if not math.isfinite(items[j].param1):
            continue
        k, t = jump_ends_at(items, j)
        if k in node_set and t in node_set and t != k and (k, t) not in out:
            out.append((k, t))
    return out


def node_set(split: RunSplit) -> set:
    """Every node of ``split``: the runs' and the legs' between anchors."""
    return set(chain.from_iterable(split.legs)).union(*(r.nodes for r in split.runs))


def jump_ends_at(items, j) -> tuple[int, int]:
    """The DO_JUMP at ``j``'s source (the NAV item right before it, -1: none) and target (the
    first NAV item at or after its param1, past the end: none)."""
    k = j - 1
    while k >= 0 and not items[k].is_nav:
        k -= 1
    t = int(round(items[j].param1))
    while 0 <= t < len(items) and not items[t].is_nav:
        t += 1
    return k, t


def jump_connectors(mission: Mission, split: RunSplit) -> list[tuple[int, int, int]]:
    """DO_JUMPs that repeat forever whose loop is closed by a curve of its own: (source, target,
    DO_JUMP item index), item indices.

    Such a jump is passed on every lap and never left, so dense waypoints between its source
    and the DO_JUMP item are flown on every lap and only there: the curve from the source,
    along the leg that reaches it, to the target, along the leg that leaves it, makes the turns
    of the jump after the source and before the target, not in the drawn legs on either side
    (issue 12: "DO_JUMP targets entered along the leg"). Source and target must be plain
    waypoints of one frame, nodes of ``split``, each with a drawn leg on its side of the loop.
    A jump with an exit keeps its straight jump leg: its dense waypoints would be flown on the
    last lap too, and the exit would start from them.
    """
    items = mission.items
    nodes = node_set(split)
    pred = {b: a for a, b in split.legs}
    succ = dict(split.legs)
    out = []
    seen = set()
    for j in np.flatnonzero(item_column(items, "command") == DO_JUMP).tolist():
        it = items[j]
        if bool(_jump_has_exit([it.param1], [it.param2])[0]) or not math.isfinite(it.param1):
            continue
        k, t = jump_ends_at(items, j)
        if not (k in nodes and t in nodes and t != k) or k in seen:
            continue
        if items[k].command != NAV_WAYPOINT or items[t].command != NAV_WAYPOINT \
                or items[k].frame != items[t].frame or k not in pred or t not in succ:
            continue
        seen.add(k)
        out.append((k, t, j))
    return out


def with_jump_connectors(split: RunSplit, connectors, mission: Mission) -> RunSplit:
    """``split`` with a run of two nodes (source, target) for each of ``connectors``
    (:func:`jump_connectors`), its dense waypoints before the DO_JUMP item."""
    if not connectors:
        return split
    extra = tuple(Run(nodes=(k, t), frame=mission.items[t].frame, before=j) for k, t, j in connectors)
    runs = tuple(sorted(split.runs + extra, key=lambda r: (r.nodes[0], r.before is not None)))
    return RunSplit(runs=runs, anchors=split.anchors, trailing=split.trailing, legs=split.legs)


def split_runs(mission: Mission, pins: Iterable[int] = ()) -> RunSplit:
    """Split ``mission`` into runs of plain waypoints between anchors.

    Parameters
    ----------
    mission : Mission
        The input mission (``items[i].seq == i``).
    pins : iterable of int
        Sequence numbers the user wants kept exactly (``--pin SEQ``).

    Returns
    -------
    RunSplit

    Raises
    ------
    InputError
        When a pin names no item, or an item without a position.
    """
    items = mission.items
    n = len(items)
    pins = {int(p) for p in pins}
    for p in sorted(pins):
        if not 0 <= p < n:
            raise InputError(f"--pin {p}: the mission has no item with that seq (0..{n - 1})")
        if not _is_positioned(items[p]) or (mission.has_home and p == 0):
            raise InputError(f"--pin {p}: item {p} (command {items[p].command}) is not a positioned "
                             f"navigation item")
    targets = jump_targets(mission)
    first = 1 if mission.has_home else 0

    # Nodes are positioned NAV items; a break (a NAV item without a position, a DO_JUMP that
    # repeats forever, a jump target that is no node) between two nodes, two DO_JUMPs between
    # them, or a frame change, means that no curve may join them. All on the item columns, no
    # loop over the items.
    cmd, frame = item_column(items, "command"), item_column(items, "frame")
    nav = np.trunc(cmd) < NAV_LAST
    positioned = _positioned_mask(items)
    target = np.zeros(n, dtype=bool)
    target[sorted(targets)] = True
    jump = cmd == DO_JUMP
    endless = jump & ~_jump_has_exit(item_column(items, "param1"), item_column(items, "param2"))
    breaks = (~positioned & (nav | target)) | endless
    breaks[:first] = False
    jump[:first] = False
    node = np.flatnonzero(positioned)
    node = node[node >= first]
    before = np.cumsum(breaks)  # breaks up to and including each item
    jumps = np.cumsum(jump)  # DO_JUMPs likewise
    gap = np.ones(len(node), dtype=bool)  # gap_before of each node (the first has one)
    gap[1:] = (before[node[1:] - 1] > before[node[:-1]]) | (frame[node[1:]] != frame[node[:-1]]) \
        | (jumps[node[1:] - 1] - jumps[node[:-1]] > 1)
    nodes: list[int] = node.tolist()
    # the NAV item right before each DO_JUMP (its source)
    last_nav = np.maximum.accumulate(np.where(nav, np.arange(n), -1)) if n else np.zeros(0, dtype=int)
    at = np.flatnonzero(jump)
    at = at[at > 0]
    src = last_nav[at - 1] if at.size else np.zeros(0, dtype=int)
    source = np.zeros(n, dtype=bool)
    source[src[src >= 0]] = True

    # Anchors, in node order, the first reason that applies.
    p1, auto = item_column(items, "param1")[node], item_column(items, "autocontinue")[node]
    prev_takeoff = np.zeros(len(node), dtype=bool)
    prev_takeoff[1:] = np.isin(cmd[node[:-1]], (NAV_TAKEOFF, NAV_VTOL_TAKEOFF))
    pinned = np.isin(node, sorted(pins))
    reasons = (cmd[node] != NAV_WAYPOINT, prev_takeoff, np.isfinite(p1) & (p1 > 0), auto == 0,
               target[node], source[node], pinned)
    names = ("nav-command", "after-takeoff", "hold-time", "no-autocontinue", "jump-target", "jump-source",
             "pinned")
    code = np.select(reasons, list(range(len(names))), -1)
    anchors: dict[int, str] = {i: names[c] for i, c in zip(node[code >= 0].tolist(), code[code >= 0].tolist())}

    # Segments: consecutive nodes without a gap; their ends are fixed. Runs: between
    # consecutive anchors of a segment, with at least one node between them.
    k_first = np.flatnonzero(gap)
    k_last = np.concatenate([k_first[1:] - 1, [len(node) - 1]]) if len(node) else k_first
    for a, b in zip(k_first.tolist(), k_last.tolist()):
        anchors.setdefault(nodes[a], "run-end")
        anchors.setdefault(nodes[b], "run-end")
    legs = tuple(zip(node[:-1][~gap[1:]].tolist(), node[1:][~gap[1:]].tolist()))
    ak = np.searchsorted(node, sorted(anchors))  # node positions of the anchors (all nodes), in order
    seg = np.cumsum(gap)
    span = (np.diff(ak) >= 2) & (seg[ak[1:]] == seg[ak[:-1]]) if len(ak) else np.zeros(0, dtype=bool)
    runs: list[Run] = [Run(nodes=tuple(nodes[a:b + 1]), frame=items[nodes[a]].frame)
                       for a, b in zip(ak[:-1][span].tolist(), ak[1:][span].tolist())]
    trailing: dict[int, tuple[int, ...]] = {}
    for run in runs:  # interior nodes: the items after each up to its successor
        trailing.update(zip(run.nodes[1:-1], map(tuple, map(range, [a + 1 for a in run.nodes[1:-1]],
                                                                run.nodes[2:]))))
    return RunSplit(runs=tuple(runs), anchors=anchors, trailing=trailing, legs=legs)


def with_leg_runs(split: RunSplit, legs: Iterable[tuple[int, int]], mission: Mission) -> RunSplit:
    """``split`` with each of ``legs`` (pairs of consecutive nodes in ``split.legs`` that no run
    covers) added as a run of two nodes, in mission order.

    A run of two nodes has no interior: its dense waypoints are inserted between its ends
    (:func:`reassemble`). The pipeline makes one where an end of the leg must be met along a
    direction other than the leg's (a DO_JUMP's target or source, the climb-out of a takeoff).
    A takeoff and the nav item after it (only DO items between) make a leg even when the
    takeoff has no position: it is flown from where the aircraft takes off.
    """
    known = set(split.legs)
    covered = set(chain.from_iterable(zip(r.nodes[:-1], r.nodes[1:]) for r in split.runs))
    extra = []
    for a, b in legs:
        takeoff = 0 <= a < b < len(mission.items) and mission.items[a].command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF) \
            and all(not it.is_nav for it in mission.items[a + 1:b])
        if ((a, b) not in known and not takeoff) or (a, b) in covered:
            raise InputError(f"with_leg_runs: ({a}, {b}) is not a leg outside the runs")
        extra.append(Run(nodes=(a, b), frame=mission.items[b].frame))
    if not extra:
        return split
    runs = tuple(sorted(split.runs + tuple(extra), key=lambda r: r.nodes[0]))
    return RunSplit(runs=runs, anchors=split.anchors, trailing=split.trailing, legs=split.legs)


@dataclass(frozen=True)
class DenseRun:
    """Replacement for one run's interior: the dense waypoints and where DO items go.

    Attributes
    ----------
    items : sequence of MissionItem
        The dense items (seq ignored), in flight order. Alternatively, for speed with tens of
        thousands of waypoints, ``template`` and ``columns``.
    attach : sequence of int
        For each interior node of the run, in order, the index into the dense items after which
        that node's trailing DO/CONDITION items are emitted (-1: before the first one).
        Must be non-decreasing.
    template : MissionItem, optional
        A NAV_WAYPOINT whose fields every dense item copies, except those in ``columns``.
    columns : mapping of field name -> sequence, optional
        Per-item values (e.g. ``lat_deg``, ``lon_deg``, ``alt_m``, ``param2``), all the same length.
    """

    items: Sequence[MissionItem] = ()
    attach: Sequence[int] = ()
    template: MissionItem | None = None
    columns: dict | None = None

    def __len__(self) -> int:
        if self.columns:
            return len(next(iter(self.columns.values())))
        return len(self.items)

    def make(self, first_seq: int, seqs: Sequence[int] | None = None) -> list[MissionItem]:
        """The dense items, numbered from ``first_seq`` (or numbered ``seqs``, one each)."""
        numbers = range(first_seq, first_seq + len(self)) if seqs is None else seqs
        if not self.columns:
            return [_with_seq(it, k) for k, it in zip(numbers, self.items)]
        # copying a template's fields is 10x faster than the dataclass constructor
        base = dict(self.template.__dict__)
        names = list(self.columns)
        if sorted(names) == _DENSE_COLUMNS and all(n in base for n in names):
            return self._make_dense(base, numbers)
        cols = [np.asarray(self.columns[n], dtype=float).tolist() for n in names]
        cls = type(self.template)
        new, set_attr = object.__new__, object.__setattr__
        out = []
        # tens of thousands of new objects would trigger several full garbage collections
        # (none of them can be garbage: they all end up in ``out``)
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            for k, values in zip(numbers, zip(*cols)):
                d = base.copy()  # keeps the field order; existing keys keep their place
                for name, v in zip(names, values):
                    d[name] = v
                d["seq"] = k
                it = new(cls)
                set_attr(it, "__dict__", d)  # the item owns d: no second copy
                out.append(it)
        finally:
            if was_enabled:
                gc.enable()
        return out


    def _make_dense(self, base: dict, numbers) -> list[MissionItem]:
        """:meth:`make` for the pipeline's columns (:data:`_DENSE_COLUMNS`): each item's fields
        a copy of the template's dict (a copy keeps the field order and is made in one piece,
        where a dict display inserts key by key and grows) with its own values set in it,
        unrolled: a third faster than ``{**base, ...}``."""
        c = self.columns
        la, lo, al, p2 = (np.asarray(c[k], dtype=float).tolist() for k in ("lat_deg", "lon_deg", "alt_m", "param2"))
        cls = type(self.template)
        copy = base.copy
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            fields = []
            append = fields.append
            for k, a, b, h, p in zip(numbers, la, lo, al, p2):
                d = copy()
                d["param2"] = p
                d["lat_deg"] = a
                d["lon_deg"] = b
                d["alt_m"] = h
                d["seq"] = k
                append(d)
            out = list(map(object.__new__, repeat(cls, len(fields))))
            # each item owns its dict (no second copy)
            deque(map(object.__setattr__, out, repeat("__dict__"), fields), maxlen=0)
        finally:
            if was_enabled:
                gc.enable()
        return out


#: The per-item columns of the pipeline's dense waypoints (sorted).
_DENSE_COLUMNS = ["alt_m", "lat_deg", "lon_deg", "param2"]


def reassemble(mission: Mission, split: RunSplit, dense: Sequence[DenseRun]) -> tuple[Mission, np.ndarray]:
    """Build the output mission: runs' interiors replaced, DO_JUMP targets renumbered.

    Parameters
    ----------
    mission : Mission
        The input mission.
    split : RunSplit
        From :func:`split_runs` on the same mission.
    dense : sequence of DenseRun
        One per ``split.runs``, in order.

    Returns
    -------
    mission : Mission
        The new mission (seq renumbered 0..n-1, has_home and meta kept).
    origin : ndarray of int, shape (n_out,)
        For each output item, the index of the input item it is (-1 for dense waypoints).
    """
    if len(dense) != len(split.runs):
        raise InputError(f"reassemble: {len(dense)} dense runs for {len(split.runs)} runs")
    items = mission.items
    block_at: dict[int, int] = {}
    replaced: set[int] = set()
    for r, run in enumerate(split.runs):
        # a single leg's dense waypoints go right before its last node: the DO items after
        # its first node still run when the aircraft leaves it
        block_at[run.before if run.before is not None else run.interior[0] if run.interior
                 else run.nodes[-1]] = r
        replaced.update(run.interior)
        replaced.update(chain.from_iterable(map(split.trailing.get, run.interior, repeat(()))))
        if len(dense[r].attach) != len(run.interior):
            raise InputError(f"reassemble: run {r} has {len(run.interior)} interior nodes but "
                             f"{len(dense[r].attach)} attach positions")
    out: list[MissionItem] = []
    origin: list[int] = []

    def emit_original(j):
        out.append(_with_seq(items[j], len(out)))
        origin.append(j)

    # only the items kept and the blocks' places are visited (a long run replaces most items)
    visit = np.ones(len(items), dtype=bool)
    visit[list(replaced)] = False
    visit[list(block_at)] = True
    for i in np.flatnonzero(visit).tolist():
        if i in block_at:
            r = block_at[i]
            run, d = split.runs[r], dense[r]
            attach = np.asarray(d.attach, dtype=int)
            if np.any(np.diff(attach) < 0):
                raise InputError(f"reassemble: run {r}: attach positions must be non-decreasing")
            pending = [split.trailing.get(node, ()) for node in run.interior]
            n_dense = len(d)
            # group the trailing items by the dense waypoint they follow (-1: before the first)
            groups: dict[int, list[int]] = {}
            at = attach.tolist()
            for k in compress(range(len(pending)), pending):  # the nodes with trailing items
                groups.setdefault(min(at[k], n_dense - 1), []).extend(pending[k])
            for j in groups.pop(-1, []):
                emit_original(j)
            if not groups:
                out.extend(d.make(len(out)))
                origin.extend([-1] * n_dense)
                if not run.interior:
                    emit_original(i)  # the leg's last node (a connector's DO_JUMP), after its dense waypoints
                continue
            # each dense waypoint's seq counts the trailing items emitted before it
            before = np.zeros(n_dense, dtype=np.int64)
            for m, js in groups.items():
                if m + 1 < n_dense:
                    before[m + 1] += len(js)
            seqs = (len(out) + np.arange(n_dense) + np.cumsum(before)).tolist()
            made = d.make(0, seqs=seqs)
            prev = 0
            for m in sorted(groups):
                out.extend(made[prev:m + 1])
                origin.extend([-1] * (m + 1 - prev))
                prev = m + 1
                for j in groups[m]:
                    emit_original(j)
            out.extend(made[prev:])
            origin.extend([-1] * (n_dense - prev))
            continue
        emit_original(i)
    origin_arr = np.asarray(origin, dtype=int)
    new_index = np.full(len(items), -1, dtype=int)
    new_index[origin_arr[origin_arr >= 0]] = np.nonzero(origin_arr >= 0)[0]
    for k in np.nonzero(origin_arr >= 0)[0].tolist():  # dense waypoints are never DO_JUMPs
        if out[k].command == DO_JUMP and math.isfinite(out[k].param1):
            t = int(round(out[k].param1))
            if 0 <= t < len(items) and new_index[t] >= 0:
                out[k] = _replace_param1(out[k], float(new_index[t]))
    new = Mission(items=tuple(out), has_home=mission.has_home, meta=dict(mission.meta))
    return new, origin_arr


def _replace_param1(item: MissionItem, value: float) -> MissionItem:
    from dataclasses import replace
    return replace(item, param1=value)


def _with_seq(item: MissionItem, seq: int) -> MissionItem:
    """``item`` with ``seq``: a shallow copy instead of ``dataclasses.replace``, which is 20x
    slower for the tens of thousands of items a dense mission can have."""
    if item.seq == seq:
        return item
    new = object.__new__(type(item))
    new.__dict__.update(item.__dict__)
    object.__setattr__(new, "seq", seq)
    return new
