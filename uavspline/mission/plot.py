"""Pictures of a smoothing result: plan view, curvature against the bounds, altitude profile.

:func:`render_smoothing_png` returns PNG bytes (the CLI writes them atomically); matplotlib runs
with the Agg backend and is imported only here.
"""
from __future__ import annotations

import io

import numpy as np

_ANCHOR_STYLE = {
    "nav-command": ("s", "#d62728", "takeoff / land / loiter"),
    "hold-time": ("D", "#9467bd", "hold"),
    "no-autocontinue": ("D", "#9467bd", "hold"),
    "after-takeoff": ("^", "#17becf", "first waypoint after takeoff"),
    "jump-target": ("*", "#ff7f0e", "DO_JUMP target"),
    "jump-source": ("v", "#ff7f0e", "DO_JUMP source"),
    "pinned": ("P", "#8c564b", "pinned"),
    "run-end": ("o", "#2ca02c", "run end"),
}


def render_smoothing_png(result, title: str = "", dpi: int = 130) -> bytes:
    """Render a :class:`~uavspline.mission.pipeline.SmoothMissionResult` as a PNG (bytes).

    Panels: plan view (original legs, smoothed path, dense waypoints, anchors) on the left;
    on the right, curvature along the path against the horizontal and vertical bounds, and
    the altitude profile (original waypoints, smoothed profile, dense waypoints).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.gridspec import GridSpec

    from uavspline.mission.fidelity import drawn_route

    rep = result.report
    lim = rep["limits"]
    k_h, k_v = lim["k_h_1_m"], lim["k_v_1_m"]
    frame = result.frame
    fid = result.fidelity if result.original is not None else None

    fig = plt.figure(figsize=(15, 8.2), constrained_layout=True)
    gs = GridSpec(2, 2, figure=fig, width_ratios=[1.15, 1.0])
    ax_plan = fig.add_subplot(gs[:, 0])
    ax_k = fig.add_subplot(gs[0, 1])
    ax_alt = fig.add_subplot(gs[1, 1], sharex=ax_k)

    # --- plan view
    orig = result.original
    if frame is not None and orig is not None:
        pos = [it for i, it in enumerate(orig.items)
               if it.is_nav and it.has_position and not (orig.has_home and i == 0)]
        if pos:
            e, n, _ = frame.geodetic_to_enu([p.lat_deg for p in pos], [p.lon_deg for p in pos], 0.0)
            if fid is None:
                ax_plan.plot(e, n, "-", color="#9e9e9e", lw=1.2, zorder=1, label="original legs")
            ax_plan.plot(e, n, "o", ms=3.5, mfc="white", mec="#7f7f7f", zorder=2)
            anchors = {orig.items[i].seq for i in result.split.anchors}
            for p, x, y in zip(pos, e, n):
                if p.seq not in anchors:
                    ax_plan.annotate(str(p.seq), (x, y), xytext=(4, -9), textcoords="offset points",
                                     fontsize=7, color="#8a8a8a", zorder=2)
        if orig.has_home and orig.items and orig.items[0].has_position:
            h = orig.items[0]
            he, hn, _ = frame.geodetic_to_enu([h.lat_deg], [h.lon_deg], 0.0)
            ax_plan.plot(he, hn, marker="^", ms=10, color="black", ls="none", zorder=5, label="home")
    if fid is not None:
        _draw_fidelity(ax_plan, fid, drawn_route(orig, frame))
    first = True
    for rr in result.runs:
        if rr.path is None:
            continue
        S = rr.path.samples
        ax_plan.plot(S.east_m, S.north_m, "-", color="#1f77b4", lw=2.0, zorder=3,
                     label="smoothed path" if first else None)
        if len(rr.dense_enu):
            ax_plan.plot(rr.dense_enu[:, 0], rr.dense_enu[:, 1], ".", color="#0b3d91", ms=4, zorder=4,
                         label="dense waypoints" if first else None)
        first = False
    if frame is not None and orig is not None:
        seen = set()
        for idx, reason in sorted(result.split.anchors.items()):
            it = orig.items[idx]
            marker, color, label = _ANCHOR_STYLE.get(reason, ("o", "k", reason))
            e, n, _ = frame.geodetic_to_enu([it.lat_deg], [it.lon_deg], 0.0)
            ax_plan.plot(e, n, marker=marker, color=color, ms=9, ls="none", mec="black", mew=0.6, zorder=6,
                         label=None if label in seen else label)
            ax_plan.annotate(str(it.seq), (e[0], n[0]), xytext=(5, 5), textcoords="offset points",
                             fontsize=8, color="#333333", zorder=7)
            seen.add(label)
    ax_plan.set_aspect("equal", adjustable="datalim")
    ax_plan.set_xlabel("east (m)")
    ax_plan.set_ylabel("north (m)")
    ax_plan.grid(True, color="#e6e6e6", lw=0.6)
    ax_plan.legend(loc="best", fontsize=8, framealpha=0.9)
    ax_plan.set_title(f"plan view — turn radius {lim['turn_radius_m']:.1f} m, tolerance "
                      f"{rep['tolerance_m']:.2g} m", fontsize=10)

    # --- curvature and altitude along the path (runs laid end to end)
    offset = 0.0
    first = True
    for rr in result.runs:
        if rr.path is None:
            continue
        S = rr.path.samples
        s = S.s_m + offset
        ax_k.plot(s, S.k_h_1_m, color="#1f77b4", lw=1.3, label="horizontal" if first else None)
        ax_k.plot(s, S.k_v_1_m, color="#2ca02c", lw=1.1, label="vertical (s, alt)" if first else None)
        ax_alt.plot(s, S.alt_m, color="#1f77b4", lw=1.8, label="smoothed profile" if first else None)
        ax_alt.plot(rr.path.s_vertex_m + offset, rr.path.points[:, 2], "o", ms=4, mfc="white",
                    mec="#7f7f7f", label="original waypoints" if first else None)
        if rr.dense is not None and rr.dense.count:
            ax_alt.plot(rr.dense.s_m + offset, rr.dense_enu[:, 2], ".", color="#0b3d91", ms=3,
                        label="dense waypoints" if first else None)
        if offset > 0:
            for ax in (ax_k, ax_alt):
                ax.axvline(offset, color="#bbbbbb", lw=0.8, ls=":")
        offset += rr.path.length_m
        first = False
    ax_k.axhline(k_h, color="#1f77b4", ls="--", lw=1.0, label=f"k_h bound {k_h:.4g} 1/m")
    ax_k.axhline(k_v, color="#2ca02c", ls="--", lw=1.0, label=f"k_v bound {k_v:.4g} 1/m")
    ax_k.set_ylabel("curvature (1/m)")
    ax_k.set_ylim(0, 1.15 * max(k_h, k_v))
    ax_k.grid(True, color="#e6e6e6", lw=0.6)
    ax_k.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.9)
    ax_k.set_title("curvature along the path (runs end to end)", fontsize=10)
    ax_alt.set_xlabel("along-track distance s (m)")
    ax_alt.set_ylabel("altitude (m, mission frame)")
    ax_alt.grid(True, color="#e6e6e6", lw=0.6)
    ax_alt.legend(loc="best", fontsize=8, framealpha=0.9)
    ax_alt.set_title("altitude profile", fontsize=10)

    sub = (f"{rep['items_in']} items in → {rep['items_out']} out, {rep['dense_item_count']} dense waypoints "
           f"(lower bound {rep['lower_bound']:.0f}); deviation max {rep['deviation_max_m']:.1f} m")
    if fid is not None:
        sub += f"\nfidelity: excursion {fid.excursion_m:.0f} m"
        if fid.length_ratio is not None:
            sub += f", length ×{fid.length_ratio:.2f}"
        if fid.worst_waypoint is not None:
            sub += f", worst waypoint {fid.worst_waypoint.distance_m:.1f} m (seq {fid.worst_waypoint.seq})"
        if fid.legs:
            sub += (f", legs ≥ {fid.min_leg_m:.0f} m followed {100 * fid.leg_share_mean:.0f} % "
                    f"(worst {100 * fid.worst_leg.share:.0f} %)")
    fig.suptitle((title + "\n" if title else "") + sub, fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _draw_fidelity(ax, fid, route) -> None:
    """The drawn route, the excursion, each drawn waypoint's distance from the path and each
    long leg's followed share, on the plan view."""
    p = route.points_en
    ax.plot(p[:, 0], p[:, 1], "-", color="#9e9e9e", lw=1.2, zorder=1, label="drawn legs")
    if fid.excursion_en is not None:
        (x0, y0), (x1, y1) = fid.excursion_en, fid.excursion_nearest_en
        ax.plot([x0, x1], [y0, y1], "-", color="#d62728", lw=1.6, zorder=8,
                label=f"excursion {fid.excursion_m:.0f} m")
        ax.plot([x0], [y0], "x", color="#d62728", ms=8, mew=2, zorder=8)
    for w in fid.waypoints:
        if w.distance_m >= 0.5:  # a waypoint the path passes through needs no number
            ax.annotate(f"{w.distance_m:.0f} m", (w.east_m, w.north_m), xytext=(4, 4), textcoords="offset points",
                        fontsize=7, color="#d62728", zorder=7)
    where = {int(s): i for i, s in enumerate(route.seq)}
    for g in fid.legs:
        i = where.get(g.from_seq)
        if i is None or i + 1 >= len(p):
            continue
        mx, my = 0.5 * (p[i] + p[i + 1])
        ax.annotate(f"{100 * g.share:.0f} %", (mx, my), fontsize=7, color="#2ca02c", ha="center", va="center",
                    zorder=7, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})


__all__ = ["render_smoothing_png"]
