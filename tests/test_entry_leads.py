"""The shorter lead around a drawn waypoint that a turn passes (pipeline.entry_leads): from one
lead before its closest point on the path to half a lead after it, checked on a real run path
against a direct walk of the dense waypoints."""
import math

import numpy as np
import pytest

from uavspline.geometry.path import build_run_path
from uavspline.mission import pipeline

K = 1.0 / 107.0
LEAD = 85.0


def _path(turn_deg):
    t = math.radians(turn_deg)
    P = np.array([[-800.0, 0.0, 100.0], [0.0, 0.0, 100.0], [800.0 * math.cos(t), 800.0 * math.sin(t), 100.0],
                  [800.0 * math.cos(t) + 800.0, 800.0 * math.sin(t), 100.0]])
    return build_run_path(P, K, 0.01, turns="fidelity")


def _steady(path, sp):
    """The path curved the same way throughout from three leads before ``sp`` to half a lead
    after it (a walk over the samples)."""
    smp = path.samples
    lo, hi = sp - pipeline.ENTRY_LEAD_STEADY_LEADS * LEAD, sp + pipeline.ENTRY_LEAD_AFTER_LEADS * LEAD
    if lo < smp.s_m[0] or hi > smp.s_m[-1]:
        return False
    k0 = smp.k_h_1_m[int(np.clip(np.searchsorted(smp.s_m, sp), 0, smp.s_m.size - 1))]
    ks = [k for s, k in zip(smp.s_m, smp.k_h_1_m) if lo <= s <= hi]
    return all(k * math.copysign(1.0, k0) > pipeline.ENTRY_LEAD_MIN_K_1_M for k in ks)


@pytest.mark.parametrize("turn_deg, steady", [(40.0, False), (120.0, False), (165.0, True)])
def test_the_dense_waypoints_before_a_turned_waypoint_get_the_shorter_lead(turn_deg, steady):
    # 40 deg: a fillet; 120: a tight turn starting just before its waypoint; 165: a bulb, turning
    # about its waypoint, passed in the middle of a steady arc (no turn entry there: the lead
    # stays whole)
    path = _path(turn_deg)
    s = np.linspace(5.0, float(path.length_m) - 5.0, 200)
    acc = np.full(s.size, LEAD)
    out = pipeline.entry_leads(s, acc, path, LEAD, np.full(2, -1))
    short = float(round(pipeline.ENTRY_LEAD_FRACTION * LEAD))
    sv = np.asarray(path.s_vertex_m)[1:-1]
    # walk every waypoint: shorter exactly where it lies from one lead before a drawn
    # waypoint's closest point on a curved stretch of the path to half a lead after it, that
    # stretch not one steady arc
    j = np.clip(np.searchsorted(path.samples.s_m, sv), 0, path.samples.s_m.size - 1)
    curved = np.abs(path.samples.k_h_1_m[j]) > 1e-4
    assert curved.any()
    entry = [c and not _steady(path, sp) for sp, c in zip(sv, curved)]
    assert any(c and _steady(path, sp) for sp, c in zip(sv, curved)) == steady
    for i, si in enumerate(s):
        near = any(e and sp - pipeline.ENTRY_LEAD_SPAN_LEADS * LEAD <= si <= sp + pipeline.ENTRY_LEAD_AFTER_LEADS * LEAD
                   for sp, e in zip(sv, entry))
        assert out[i] == (short if near else LEAD), (i, si)
    if not steady:
        # the span reaches past the pass point: a tight turn's first arc goes on after its waypoint
        assert any(out[i] == short and si > sv.max() for i, si in enumerate(s))


def test_waypoints_carrying_do_items_keep_the_lead():
    path = _path(40.0)
    s = np.linspace(5.0, float(path.length_m) - 5.0, 200)
    acc = np.full(s.size, LEAD)
    sv = float(np.asarray(path.s_vertex_m)[1])
    i = int(np.argmin(np.abs(s - (sv - 10.0))))
    out = pipeline.entry_leads(s, acc, path, LEAD, np.array([i, -1]))
    assert out[i] == LEAD
    assert out[i - 1] < LEAD


def test_a_turns_exit_waypoints_keep_their_longer_lead_after_the_pass_point():
    # exit_leads completes a turn's last waypoints further ahead so the roll-out starts in time;
    # the span after a pass point leaves those alone (before it, the shorter lead still wins)
    path = _path(120.0)
    s = np.linspace(5.0, float(path.length_m) - 5.0, 200)
    exit_acc = 1.06 * LEAD
    acc = np.full(s.size, exit_acc)
    out = pipeline.entry_leads(s, acc, path, LEAD, np.full(2, -1))
    short = float(round(pipeline.ENTRY_LEAD_FRACTION * LEAD))
    sv = np.asarray(path.s_vertex_m)[1:-1]
    for i, si in enumerate(s):
        before = any(sp - pipeline.ENTRY_LEAD_SPAN_LEADS * LEAD <= si <= sp for sp in sv)
        assert out[i] == (short if before else exit_acc), (i, si)
    assert any(sp < si <= sp + pipeline.ENTRY_LEAD_AFTER_LEADS * LEAD for si in s for sp in sv)
