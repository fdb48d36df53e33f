"""Plot a scored flight: the flown track coloured by roll over the plan and the original legs.

Output only (PNG through a temporary file that is renamed into place); the numbers come from
:mod:`uavspline.flight.score`.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from uavspline.errors import InputError
from uavspline.mission.model import Mission
from uavspline.flight.score import FlightScore


def _atomic_save(fig, path: Path) -> None:
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=directory)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=130)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def plot_flight(score: FlightScore, path: str | os.PathLike, *, title: str = "",
                original: Mission | None = None,
                max_distance_m: float | None = None) -> None:
    """Write a PNG: map (track coloured by |roll|, plan, original legs, worst corner) beside the
    distance to the path and the roll over time.

    Parameters
    ----------
    score : a :class:`~uavspline.flight.score.FlightScore` (carries the track and the plan).
    path : the PNG to write.
    title : figure title (e.g. the log's file name).
    original : the mission as drawn, its route (``fidelity.md``) as dashed legs.
    max_distance_m : a threshold line on the distance panel.

    Raises
    ------
    InputError
        When the file cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.gridspec import GridSpec

    path = Path(path)
    en, roll = score.track_en, np.abs(score.track_roll_deg)
    lim = score.roll_limit_deg
    plan = score.plan.en

    fig = plt.figure(figsize=(13.5, 7.2))
    gs = GridSpec(2, 2, width_ratios=[1.35, 1], height_ratios=[1, 1], figure=fig,
                  left=0.06, right=0.97, top=0.88, bottom=0.08, wspace=0.22, hspace=0.32)
    ax = fig.add_subplot(gs[:, 0])
    ax_d = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 1], sharex=ax_d)

    # map ---------------------------------------------------------------------------------
    if original is not None:
        from uavspline.mission.fidelity import drawn_route

        # the drawn route of fidelity.md (home after a takeoff, no takeoff vertex)
        o = drawn_route(original, score.plan.projection.frame).points_en
        if len(o) >= 2:
            ax.plot(o[:, 0], o[:, 1], "--", color="0.55", lw=1.2, zorder=1,
                    label="drawn legs")
    ax.plot(plan[:, 0], plan[:, 1], "-", color="#1f77b4", lw=1.4, alpha=0.9, zorder=2,
            label="plan (path given)")
    for k, (a, b) in enumerate(score.plan.jump_en):
        ax.plot([a[0], b[0]], [a[1], b[1]], ":", color="#1f77b4", lw=1.4, alpha=0.9, zorder=2,
                label="DO_JUMP leg" if k == 0 else None)
    if len(plan) <= 60:
        ax.plot(plan[:, 0], plan[:, 1], "o", color="#1f77b4", ms=4, zorder=3)
    seg = np.stack([en[:-1], en[1:]], axis=1)
    lc = LineCollection(seg, cmap="inferno", norm=plt.Normalize(0, max(lim * 1.1, 1.0)),
                        linewidths=2.2, zorder=4)
    lc.set_array(0.5 * (roll[:-1] + roll[1:]))
    ax.add_collection(lc)
    ax.plot(*en[0], marker=">", color="green", ms=9, zorder=6, ls="none", label="start")
    if len(plan) <= 40:
        for seq, (x, y) in zip(score.plan.seqs, plan):
            ax.annotate(str(seq), (x, y), xytext=(4, 4), textcoords="offset points",
                        fontsize=7, color="#1f77b4", zorder=3)
    allp = np.vstack([en, plan])
    ax.update_datalim(allp)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.05)
    w = score.worst_corner
    if w is not None:
        r = max(w.worst_m, 15.0)
        ax.add_patch(plt.Circle((w.east_m, w.north_m), r, fill=False, ec="red", lw=1.8,
                                zorder=5))
        # put the label on the side of the corner facing the middle of the map
        centre = allp.mean(axis=0)
        dx = -1 if w.east_m > centre[0] else 1
        dy = -1 if w.north_m > centre[1] else 1
        ax.annotate(f"worst corner: seq {w.seq}\novershoot {w.overshoot_m:.0f} m, "
                    f"cut {w.cut_m:.0f} m", (w.east_m, w.north_m), xytext=(28 * dx, 28 * dy),
                    textcoords="offset points", color="red", fontsize=9, zorder=7,
                    ha="right" if dx < 0 else "left", va="top" if dy < 0 else "bottom",
                    arrowprops=dict(arrowstyle="-", color="red", lw=1),
                    bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="red", alpha=0.9))
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    cb = fig.colorbar(lc, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label(f"|roll| [deg]   (limit {lim:g})")
    cb.ax.axhline(0.95 * lim, color="cyan", lw=1.5)

    # distance over time ------------------------------------------------------------------
    t = score.track_t_s - score.track_t_s[0]
    ax_d.plot(t, score.track_distance_m, color="#1f77b4", lw=1.0)
    ax_d.axhline(score.distance_p95_m, color="#d62728", ls="--", lw=1,
                 label=f"p95 {score.distance_p95_m:.1f} m")
    ax_d.axhline(score.distance_p50_m, color="#2ca02c", ls=":", lw=1.2,
                 label=f"p50 {score.distance_p50_m:.1f} m")
    if max_distance_m is not None:
        ax_d.axhline(max_distance_m, color="k", lw=1.2, label=f"threshold {max_distance_m:g} m")
    ax_d.set_ylabel("distance to path [m]")
    ax_d.set_ylim(bottom=0)
    ax_d.grid(alpha=0.3)
    ax_d.legend(loc="upper right", fontsize=8)
    ax_d.set_title("distance from the track to the path", fontsize=10)

    # roll over time ----------------------------------------------------------------------
    ax_r.plot(t, score.track_roll_deg, color="#444444", lw=0.9)
    for sgn in (1, -1):
        ax_r.axhline(sgn * lim, color="#d62728", lw=1)
        ax_r.axhspan(sgn * 0.95 * lim, sgn * lim * 1.2, color="#d62728", alpha=0.12, lw=0)
    ax_r.set_ylim(-lim * 1.2, lim * 1.2)
    ax_r.set_ylabel("roll [deg]")
    ax_r.set_xlabel("flight time in window [s]")
    ax_r.grid(alpha=0.3)
    ax_r.set_title(f"roll: {100 * score.roll_saturation:.0f}% of the time at >= 95% of "
                   f"the {lim:g} deg limit", fontsize=10)

    head = title or "flight"
    fig.suptitle(f"{head}\ndistance to path p50 {score.distance_p50_m:.1f} m, "
                 f"p95 {score.distance_p95_m:.1f} m, max {score.distance_max_m:.1f} m;  "
                 f"roll saturated {100 * score.roll_saturation:.0f}%", fontsize=11)
    try:
        _atomic_save(fig, path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write plot: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
