"""Densify a smoothed path back into waypoints under a tolerance.

The autopilot flies straight legs between waypoints (altitude interpolated along each leg).
A leg of length c across a part of the curve with curvature k departs from it by about
k·c²/8 (the sagitta), so the fewest waypoints that keep every leg within ``tol`` number about

    B = ∫ sqrt(k(s) / (8·tol)) ds          (the lower bound reported next to the count).

Placement: the waypoint density ``rho(s) = max(sqrt(k_h/(8 tol_h)), sqrt(|alt''|/(8 tol_v)))``
(horizontal sagitta and vertical sagitta of the linear altitude interpolation), clamped to
``[1/max_spacing, 1/min_spacing]``, is integrated and the waypoints equidistributed in it; each
leg is then measured against the samples and any leg that still exceeds the tolerance is split
at its midpoint in the integrated density, until none does (or the leg would get shorter than
twice the minimum spacing). The result is within a few percent of the bound on smooth curves.

Pure numpy; works on :class:`uavspline.geometry.path.PathSamples`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavspline.errors import InputError
from uavspline.geometry.ppoly import unique_sorted

#: Leg deviations are measured on samples; between two samples the true deviation may exceed
#: the sampled one by about tol/65 (see path.SAMPLE_FACTOR), so legs are accepted only below
#: (1 - MEASURE_MARGIN)·tol.
MEASURE_MARGIN = 0.02
#: Density inflation before the first placement: a little more than one waypoint per unit of
#: integrated density avoids most splits (each split costs a whole extra waypoint).
DENSITY_MARGIN = 1.03
_MAX_SPLIT_ROUNDS = 40
#: Rounds of error equidistribution, and the fraction of the limit each leg is aimed at.
EQUIDISTRIBUTION_ROUNDS = 3
#: Rounds of the final pass that drops waypoints whose merged legs still meet the tolerance.
MERGE_ROUNDS = 4
#: Up to this many waypoints (estimated) per run the exact farthest-reach placement is used; it
#: runs a Python loop per waypoint, so longer runs use the vectorised equidistribution instead.
GREEDY_MAX_WAYPOINTS = 2000
PROBE_REACH = True
PROBE_STRIDE = 2
TARGET_FILL = 0.95


@dataclass(frozen=True)
class DensifyResult:
    """Waypoints chosen along one run's path.

    Attributes
    ----------
    indices : ndarray of int
        Indices into the samples of the chosen points, both run ends included.
    s_m : ndarray
        Along-track distance of the interior (dense) waypoints.
    count : int
        Number of interior waypoints (``len(s_m)``).
    lower_bound : float
        ∫ sqrt(k_h/(8 tol_h)) ds: waypoints needed for the horizontal tolerance alone.
    lower_bound_3d : float
        ∫ max(sqrt(k_h/(8 tol_h)), sqrt(|alt''|/(8 tol_v))) ds: both planes.
    lower_bound_spacing : float
        The same with the density at least 1/max_spacing: what the maximum spacing adds on
        straight stretches included.
    deviation_h_max_m, deviation_v_max_m : float
        Largest horizontal / vertical distance between a leg and the curve (on the samples).
    spacing_min_m, spacing_max_m : float
        Shortest and longest leg (along-track).
    tolerance_met : bool
        False when the minimum spacing forbade splitting a leg that exceeds the tolerance.
    """

    indices: np.ndarray
    s_m: np.ndarray
    count: int
    lower_bound: float
    lower_bound_3d: float
    lower_bound_spacing: float
    deviation_h_max_m: float
    deviation_v_max_m: float
    spacing_min_m: float
    spacing_max_m: float
    tolerance_h_m: float
    tolerance_v_m: float
    tolerance_met: bool


def _cumtrapz(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))])


def _density(samples, tol_h: float, tol_v: float, rho_lo: float, rho_hi: float, sl=slice(None)):
    """The waypoint density at the samples ``sl`` (see the module docstring): ``(rho, rho_h,
    rho_hv)``, the density placed (with the margin, clipped to the spacing limits), the
    horizontal one and the larger of the horizontal and vertical ones."""
    rho_h = np.sqrt(np.maximum(samples.k_h_1_m[sl], 0.0) / (8.0 * tol_h))
    rho_v = np.sqrt(np.abs(samples.alt_dd_1_m[sl]) / (8.0 * tol_v))
    rho_hv = np.maximum(rho_h, rho_v)
    return np.clip(rho_hv * DENSITY_MARGIN, rho_lo, rho_hi), rho_h, rho_hv


def _integrated_density(samples, tol_h, tol_v, floor, rho_lo, rho_hi):
    """``phi``, the integral of the density over s (:func:`_cumtrapz` of ``rho``), and the
    three lower bounds (the integrals of ``rho_h``, ``rho_hv`` and ``max(rho_hv, floor)``).

    In cache-sized chunks of samples (each overlapping the next by one): the running sums are
    carried from chunk to chunk as the first term's predecessor, which is exactly the
    addition a whole-array ``np.cumsum`` makes there, so every value has the same bits.
    """
    s = samples.s_m
    m = s.size
    phi = np.empty(m)
    phi[0] = 0.0
    carry = [None, None, None, None]  # running sums of phi and the three bounds
    for i0 in range(0, m - 1, _CHUNK):
        i1 = min(m - 1, i0 + _CHUNK)  # terms i0 .. i1 - 1, between samples i0 .. i1
        sl = slice(i0, i1 + 1)
        rho, rho_h, rho_hv = _density(samples, tol_h, tol_v, rho_lo, rho_hi, sl)
        dx = np.diff(s[sl])
        for q, y in enumerate((rho, rho_h, rho_hv, np.maximum(rho_hv, floor))):
            terms = y[1:] + y[:-1]
            terms *= 0.5
            terms *= dx
            if carry[q] is not None:
                terms[0] += carry[q]
            out = phi[i0 + 1:i1 + 1] if q == 0 else terms
            np.cumsum(terms, out=out)
            carry[q] = out[-1]
    bounds = [0.0 if c is None else float(c) for c in carry[1:]]
    return (phi, *bounds)


def leg_deviations(samples, indices: np.ndarray):
    """Horizontal and vertical deviation of each leg between chosen samples.

    Returns arrays (len(indices) - 1,) of the largest horizontal distance from the samples
    between the leg's ends to the leg, and the largest altitude difference between those
    samples and the leg's linearly interpolated altitude.
    """
    idx = np.asarray(indices)
    # samples idx[k] .. idx[k+1]-1 belong to leg k (a leg's end sample is the next one's start,
    # where both deviations are 0 anyway); the last sample goes with the last leg
    counts = np.diff(idx)
    counts[-1] += 1
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    return _span_deviations(samples, idx[:-1], idx[1:], counts,
                            samples.east_m[sl], samples.north_m[sl], samples.alt_m[sl])


def _span_deviations(samples, a, b, counts, Ej, Nj, Aj):
    """Deviations of the legs a[k] -> b[k] over the samples ``Ej, Nj, Aj``: the ``counts[k]``
    samples from a[k] on, legs one after the other (see :func:`leg_deviations`).

    Legs in groups of about :data:`_CHUNK` samples (temporaries that stay in cache); the
    square root only of each leg's largest squared distance (the root is monotone, so that is
    the largest distance, to the bit).
    """
    n_legs = a.size
    E, N, A = samples.east_m, samples.north_m, samples.alt_m
    ea, na, aa = E[a], N[a], A[a]
    abx, aby, abz = E[b] - ea, N[b] - na, A[b] - aa
    L2 = abx * abx + aby * aby
    inv = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
    dev_h = np.zeros(n_legs)
    dev_v = np.zeros(n_legs)
    if n_legs == 0:
        return dev_h, dev_v
    ends = np.cumsum(counts)
    total = int(ends[-1])
    # first leg of each group: the one holding every _CHUNK-th sample (a longer leg alone)
    cuts = np.searchsorted(ends, np.arange(_CHUNK, total, _CHUNK), side="right")
    bounds = unique_sorted(np.concatenate([[0], np.minimum(cuts, n_legs), [n_legs]])).tolist()
    for l0, l1 in zip(bounds[:-1], bounds[1:]):
        cnt = counts[l0:l1]
        j0, j1 = int(ends[l0] - counts[l0]), int(ends[l1 - 1])
        if j1 == j0:
            continue

        def rep(v):
            return np.repeat(v[l0:l1], cnt)

        apx = Ej[j0:j1] - rep(ea)
        apy = Nj[j0:j1] - rep(na)
        bx, by = rep(abx), rep(aby)
        t = apx * bx
        t += apy * by
        t *= rep(inv)
        np.clip(t, 0.0, 1.0, out=t)
        bx *= t
        apx -= bx
        by *= t
        apy -= by
        apx *= apx
        apy *= apy
        apx += apy  # squared horizontal distance (np.hypot is several times slower)
        dv = Aj[j0:j1] - rep(aa)
        t *= rep(abz)
        dv -= t
        np.abs(dv, out=dv)
        starts = ends[l0:l1] - cnt - j0
        nonempty = cnt > 0
        if nonempty.all():
            dev_h[l0:l1] = np.maximum.reduceat(apx, starts)
            dev_v[l0:l1] = np.maximum.reduceat(dv, starts)
        else:
            dev_h[l0:l1][nonempty] = np.maximum.reduceat(apx, starts[nonempty])
            dev_v[l0:l1][nonempty] = np.maximum.reduceat(dv, starts[nonempty])
    np.sqrt(dev_h, out=dev_h)
    return dev_h, dev_v


def _pair_deviations(samples, a, b, last: int):
    """:func:`leg_deviations` of the separate legs a[k] -> b[k], as if each were part of a
    chain ending at sample ``last`` (a leg ending there also counts its end sample)."""
    counts = b - a
    counts = counts + (b == last)
    total = int(counts.sum())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    j = np.arange(total) - np.repeat(starts - a, counts)
    return _span_deviations(samples, a, b, counts, samples.east_m[j], samples.north_m[j],
                            samples.alt_m[j])


def densify(samples, tolerance_h_m: float, tolerance_v_m: float | None = None, *,
            min_spacing_m: float = 0.0, max_spacing_m: float = np.inf) -> DensifyResult:
    """Choose waypoints along a sampled path so every straight leg stays within tolerance.

    Parameters
    ----------
    samples : PathSamples
        The path, sampled densely (see :func:`uavspline.geometry.path.build_run_path`).
    tolerance_h_m : float
        Largest horizontal distance between a leg and the curve (metres, > 0).
    tolerance_v_m : float, optional
        Largest vertical distance (metres, > 0); defaults to ``tolerance_h_m``.
    min_spacing_m : float
        No leg shorter than this (along-track), so the autopilot does not skip waypoints.
    max_spacing_m : float
        No leg longer than this.

    Returns
    -------
    DensifyResult
    """
    tol_h = float(tolerance_h_m)
    tol_v = tol_h if tolerance_v_m is None else float(tolerance_v_m)
    for name, v in (("tolerance_h_m", tol_h), ("tolerance_v_m", tol_v)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive finite number, got {v}")
    if not (min_spacing_m >= 0 and max_spacing_m > 0 and max_spacing_m > min_spacing_m):
        raise InputError(f"need 0 <= min_spacing_m < max_spacing_m, got {min_spacing_m}, {max_spacing_m}")
    s = samples.s_m
    m = s.size
    if m < 2 or s[-1] <= 0:
        return DensifyResult(np.array([0, m - 1]), np.empty(0), 0, 0.0, 0.0, 0.0, 0.0, 0.0,
                             float(s[-1] if m else 0.0), float(s[-1] if m else 0.0), tol_h, tol_v, True)
    floor = 1.0 / max_spacing_m if np.isfinite(max_spacing_m) else 0.0
    lim_h = tol_h * (1.0 - MEASURE_MARGIN)
    lim_v = tol_v * (1.0 - MEASURE_MARGIN)
    rho_lo = 1.0 / max_spacing_m if np.isfinite(max_spacing_m) else 0.0
    rho_hi = 1.0 / min_spacing_m if min_spacing_m > 0 else np.inf
    phi, bound_h, bound_3d, bound_sp = _integrated_density(samples, tol_h, tol_v, floor, rho_lo, rho_hi)

    def place_at(phi):
        n_legs = max(1, int(np.ceil(phi[-1] - 1e-9)))
        targets = phi[-1] * np.arange(1, n_legs) / n_legs
        inner = np.searchsorted(phi, targets)
        inner = np.clip(inner, 1, m - 2) if m > 2 else inner[:0]
        return np.unique(np.concatenate([[0], inner, [m - 1]]))

    def place(rho):
        phi = _cumtrapz(rho, s)
        return phi, place_at(phi)

    if phi[-1] <= GREEDY_MAX_WAYPOINTS:
        idx, met = _greedy(samples, phi, lim_h, lim_v, min_spacing_m, max_spacing_m)
        return _result(samples, idx, met, bound_h, bound_3d, bound_sp, tol_h, tol_v, lim_h, lim_v,
                       min_spacing_m, max_spacing_m)
    if PROBE_REACH:
        idx = _probe_reach(samples, phi, lim_h, lim_v, min_spacing_m, max_spacing_m, PROBE_STRIDE)
    else:
        rho = _density(samples, tol_h, tol_v, rho_lo, rho_hi)[0]
        idx = place_at(phi)
    # Equidistribute the error: a leg's deviation grows as its length squared, so scaling the
    # density on a leg by sqrt(dev/limit) makes its deviation about the limit. A few rounds
    # absorb the variation of curvature inside each leg that the sagitta rule ignores.
    for _ in range(0 if PROBE_REACH else EQUIDISTRIBUTION_ROUNDS):
        dev_h, dev_v = leg_deviations(samples, idx)
        ratio = np.maximum(dev_h / lim_h, dev_v / lim_v) / TARGET_FILL
        if not np.any(ratio > 1.0):
            break
        # only raise the density (lowering it moves points away from where they are needed),
        # and spread the raise to the neighbouring legs so the extra point can slide there
        f = np.maximum(1.0, np.sqrt(ratio))
        f = np.maximum.reduce([f, np.r_[1.0, f[:-1]], np.r_[f[1:], 1.0]])
        counts = np.diff(idx)
        counts[-1] += 1
        rho = np.clip(rho * np.repeat(f, counts), rho_lo, rho_hi)
        phi, idx = place(rho)
    met = True
    # deviations of the current legs; after a split only the new legs are measured
    dev_h, dev_v = leg_deviations(samples, idx)
    for _ in range(_MAX_SPLIT_ROUNDS):
        length = s[idx[1:]] - s[idx[:-1]]
        bad = (dev_h > lim_h) | (dev_v > lim_v) | (length > max_spacing_m * (1 + 1e-9))
        if not bad.any():
            break
        splittable = bad & (idx[1:] - idx[:-1] >= 2) & (length >= 2.0 * min_spacing_m)
        if not splittable.all() and (bad & ~splittable).any():
            met = False
        k = np.nonzero(splittable)[0]
        if k.size == 0:
            break
        a, b = idx[k], idx[k + 1]
        mid = np.searchsorted(phi, 0.5 * (phi[a] + phi[b]))
        mid = np.clip(mid, a + 1, b - 1)
        # each mid lies strictly inside its own leg: inserting keeps idx sorted and unique
        idx = np.insert(idx, k + 1, mid)
        first = k + np.arange(k.size)  # new position of the first half of split leg k
        ha = np.empty(2 * k.size, dtype=idx.dtype)
        hb = np.empty_like(ha)
        ha[0::2], ha[1::2] = a, mid
        hb[0::2], hb[1::2] = mid, b
        nh, nv = _pair_deviations(samples, ha, hb, int(idx[-1]))
        dev_h = np.insert(dev_h, k + 1, 0.0)
        dev_v = np.insert(dev_v, k + 1, 0.0)
        dev_h[first], dev_h[first + 1] = nh[0::2], nh[1::2]
        dev_v[first], dev_v[first + 1] = nv[0::2], nv[1::2]
    if MERGE_ROUNDS and not PROBE_REACH:
        idx = _merge_pass(samples, idx, lim_h, lim_v, min_spacing_m, max_spacing_m)
        dev_h = dev_v = None
    return _result(samples, idx, met, bound_h, bound_3d, bound_sp, tol_h, tol_v, lim_h, lim_v,
                   min_spacing_m, max_spacing_m, devs=None if dev_h is None else (idx, dev_h, dev_v))


def _fix_last_leg(samples, idx, lim_h, lim_v, min_spacing_m, max_spacing_m):
    """The last leg is whatever remained after the others: keep it no shorter than the minimum
    spacing, by dropping the waypoint before it when the merged leg meets the tolerance, else
    by moving that waypoint to the middle of its two legs."""
    s = samples.s_m
    if idx.size < 3 or s[idx[-1]] - s[idx[-2]] >= min_spacing_m:
        return idx
    a0, end = idx[-3], idx[-1]
    dh, dv = leg_deviations(samples, np.array([a0, end]))
    if dh[0] <= lim_h and dv[0] <= lim_v and s[end] - s[a0] <= max_spacing_m:
        return np.concatenate([idx[:-2], idx[-1:]])
    mid = int(np.searchsorted(s, 0.5 * (s[a0] + s[end])))
    out = idx.copy()
    out[-2] = min(max(mid, a0 + 1), end - 1)
    return out


def _result(samples, idx, met, bound_h, bound_3d, bound_sp, tol_h, tol_v, lim_h, lim_v,
            min_spacing_m=0.0, max_spacing_m=np.inf, devs=None) -> DensifyResult:
    """``devs``: (idx, dev_h, dev_v) already measured for ``idx``, reused when the last leg
    needs no fixing."""
    s = samples.s_m
    fixed = _fix_last_leg(samples, np.asarray(idx), lim_h, lim_v, min_spacing_m, max_spacing_m)
    if devs is not None and fixed is devs[0]:
        dev_h, dev_v = devs[1], devs[2]
    else:
        dev_h, dev_v = leg_deviations(samples, fixed)
    idx = fixed
    met = met and bool(np.all(dev_h <= lim_h) and np.all(dev_v <= lim_v))
    length = s[idx[1:]] - s[idx[:-1]]
    return DensifyResult(indices=idx, s_m=s[idx[1:-1]].copy(), count=int(idx.size - 2),
                         lower_bound=bound_h, lower_bound_3d=bound_3d, lower_bound_spacing=bound_sp,
                         deviation_h_max_m=float(dev_h.max()), deviation_v_max_m=float(dev_v.max()),
                         spacing_min_m=float(length.min()), spacing_max_m=float(length.max()),
                         tolerance_h_m=tol_h, tolerance_v_m=tol_v, tolerance_met=met)


def _merge_pass(samples, idx, lim_h, lim_v, min_spacing_m, max_spacing_m):
    """Drop waypoints whose two legs, merged into one, still meet the tolerance.

    Alternately tries every other interior waypoint (so no two neighbours go at once): the
    merged legs are exactly the legs of the index list without them, measured in one pass.
    """
    s = samples.s_m
    for _ in range(MERGE_ROUNDS):
        removed = False
        for parity in (1, 2):
            if idx.size <= 2:
                break
            cand = np.arange(parity, idx.size - 1, 2)
            if cand.size == 0:
                continue
            keep = np.ones(idx.size, bool)
            keep[cand] = False
            trial = idx[keep]
            dev_h, dev_v = leg_deviations(samples, trial)
            length = s[trial[1:]] - s[trial[:-1]]
            ok = (dev_h <= lim_h) & (dev_v <= lim_v) & (length <= max_spacing_m)
            # merged leg k of ``trial`` spans candidate cand[j] when trial[k] == idx[cand[j] - 1]
            pos = np.searchsorted(trial, idx[cand - 1])
            drop = cand[ok[pos]]
            if drop.size:
                keep = np.ones(idx.size, bool)
                keep[drop] = False
                idx = idx[keep]
                removed = True
        if not removed:
            break
    return idx


def _greedy(samples, phi, lim_h, lim_v, min_spacing_m, max_spacing_m):
    """Farthest-reach placement: from each waypoint, the farthest sample whose leg meets the
    tolerance (galloping from the density estimate, then bisection). Fewest waypoints when a
    leg that meets the tolerance has sub-legs that meet it too, which holds for the sagitta.

    Returns the chosen sample indices and whether the tolerance was met everywhere.
    """
    s, E, N, A = samples.s_m, samples.east_m, samples.north_m, samples.alt_m
    m = s.size

    def ok(a, b):
        ex, ny = E[b] - E[a], N[b] - N[a]
        px, py = E[a:b + 1] - E[a], N[a:b + 1] - N[a]
        L2 = ex * ex + ny * ny
        t = (px * ex + py * ny) / L2 if L2 > 0 else np.zeros(b - a + 1)
        np.clip(t, 0.0, 1.0, out=t)
        if np.max(np.hypot(px - t * ex, py - t * ny)) > lim_h:
            return False
        return np.max(np.abs(A[a:b + 1] - (A[a] + t * (A[b] - A[a])))) <= lim_v

    out = [0]
    met = True
    a = 0
    while a < m - 1:
        b_max = min(m - 1, int(np.searchsorted(s, s[a] + max_spacing_m, side="right")) - 1)
        b_min = min(b_max, max(a + 1, int(np.searchsorted(s, s[a] + min_spacing_m, side="left"))))
        if b_min >= b_max:
            b = b_max
            met = met and ok(a, b)
        elif not ok(a, b_min):
            b = b_min  # the minimum spacing wins over the tolerance here
            met = False
        else:
            lo, hi = b_min, b_max + 1  # ok(lo); hi: first index not known to be ok
            g = min(max(int(np.searchsorted(phi, phi[a] + 1.0)), lo + 1), b_max)
            step = max(1, (g - a) // 4)
            if ok(a, g):
                lo = g
                while lo + step <= b_max and ok(a, lo + step):
                    lo += step
                    step *= 2
                hi = min(hi, lo + step)
            else:
                hi = g
                while hi - step > lo and not ok(a, hi - step):
                    hi -= step
                    step *= 2
                lo = max(lo, hi - step)
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if ok(a, mid):
                    lo = mid
                else:
                    hi = mid
            b = lo
        out.append(b)
        a = b
    return np.asarray(out, dtype=np.int64), met


#: Elements per chunk of the vectorised probes (temporaries of 16k doubles stay in cache).
_CHUNK = 16384
#: Candidates between the starts of the chains :func:`_probe_reach` follows at once.
LANE_SPACING = 64
#: The probes of a leg in :func:`_probe_reach`, at these fractions of its samples.
PROBE_FRACTIONS = np.array([1, 2, 3, 4, 5]) / 6.0
_MIDDLE = 2
#: Legs per chunk of the probes (each has five probes and a dozen temporaries).
_PROBE_CHUNK = 8192
#: From this many legs on, the probes are decided middle-first (below, the extra numpy calls
#: of the two passes cost more than the probes they save).
_MIDDLE_FIRST_MIN = 2048
#: Legs of up to this many samples take their probe offsets from a table.
_OFFSET_TABLE = 4096
#: From this many candidates on, :func:`_probe_reach` follows the chains of the two halves of
#: the run in two threads. Each thread makes as many numpy calls as one thread alone would (on
#: arrays half as long), so only the loops inside numpy overlap: at 10,000 waypoints (300,000
#: candidates) the two threads took 25 % more CPU and no less wall time than one on the
#: shared 2-core machine (densify 250 -> 190 ms both ways, alternating runs).
PARALLEL_MIN_CANDIDATES = 1_000_000


def _rows(*columns) -> np.ndarray:
    """Up to four columns (m,) side by side as rows of 4 doubles (m, 4), 32-byte aligned so no
    row straddles a cache line; the fourth column of three is never read (left unset)."""
    m = columns[0].size
    buf = np.empty(4 * m + 4)
    start = (-buf.ctypes.data % 32) // 8
    rows = buf[start:start + 4 * m].reshape(m, 4)
    for i, c in enumerate(columns):
        rows[:, i] = c
    return rows


def _within(dx: np.ndarray, dy: np.ndarray, lim: float) -> np.ndarray:
    """``np.hypot(dx, dy) <= lim``, decided on the squares (np.hypot is several times slower)
    and with np.hypot itself only where the squares are too close to the limit to tell."""
    q = dx * dx + dy * dy
    lim2 = lim * lim
    out = q <= lim2
    near = np.nonzero(np.abs(q - lim2) <= 1e-9 * lim2)
    if near[0].size:
        out[near] = np.hypot(dx[near], dy[near]) <= lim
    return out


def _probe_reach(samples, phi, lim_h, lim_v, min_spacing_m, max_spacing_m, stride: int = 1):
    """Farthest-reach placement for long runs, vectorised over many chains at once.

    Candidates are every ``stride``-th sample (and the last). The reach of a candidate a is
    the farthest candidate b whose leg meets the tolerance at five probe samples spread along
    it (bisection within 0.4-2.5 units of integrated density of a); the placement is the
    chain of reaches from the first sample. The probes can miss a deviation peak between
    them: the caller measures every leg and splits those that fail.

    Only the chain's reaches matter, and chains started anywhere join the chain from the
    first sample within a few steps (the reach is nearly monotone). So chains are followed
    from ``LANE_SPACING``-spaced starts all at once, one step per round, each until it
    arrives at a candidate whose reach is already known: the reaches computed are those of
    the chain plus a few per start, not those of every candidate, and the chain followed
    from the first sample is exactly the one of the full computation.
    """
    s_all = samples.s_m
    m_all = s_all.size
    # candidate c is sample min(c * stride, m_all - 1): every stride-th and the last
    last_in = (m_all - 1) % stride == 0
    s, ph = s_all[::stride], phi[::stride]
    if not last_in:
        s, ph = np.append(s, s_all[-1]), np.append(ph, phi[-1])
    m = s.size
    # a probe reads east, north and altitude of one sample from one cache line (the probes
    # of thousands of chains are spread over the whole run: every read is a cache miss)
    rows = _rows(samples.east_m, samples.north_m, samples.alt_m)

    def sample_of(c):
        return np.minimum(c * stride, m_all - 1)

    # probe offsets (samples from the leg's start) for every leg of up to _OFFSET_TABLE samples:
    # a table lookup instead of rounding per probe
    d_max = int(min(m_all, _OFFSET_TABLE))
    offsets = np.round(np.arange(d_max)[:, None] * PROBE_FRACTIONS[None, :]).astype(np.int64)

    def probe_ok(j, ea, na, za, ex, ny, az, inv):
        # the probe samples j of legs from (ea, na, za) along (ex, ny, az): within both limits?
        g = rows.take(j, axis=0)
        px = g[..., 0] - ea
        py = g[..., 1] - na
        t = px * ex
        t += py * ny
        t *= inv
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        px -= t * ex
        py -= t * ny
        good = _within(px, py, lim_h)
        dz = g[..., 2] - za
        dz -= t * az
        np.abs(dz, out=dz)
        good &= dz <= lim_v
        return good

    def ok_chunk(ca, cb):
        aa, bb = sample_of(ca), sample_of(cb)
        span = bb - aa
        ga, gb = rows.take(aa, axis=0), rows.take(bb, axis=0)
        ea, na, za = ga[:, 0], ga[:, 1], ga[:, 2]
        ex, ny, az = gb[:, 0] - ea, gb[:, 1] - na, gb[:, 2] - za
        L2 = ex * ex + ny * ny
        inv = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
        if span.size and int(span.max()) < d_max:
            off = offsets[span]
        else:
            off = np.round(span[:, None] * PROBE_FRACTIONS[None, :]).astype(np.int64)
        if ca.size < _MIDDLE_FIRST_MIN:
            # few legs: all five probes at once, (legs, 5) arrays (fewer numpy calls)
            good = probe_ok(aa[:, None] + off, ea[:, None], na[:, None], za[:, None], ex[:, None],
                            ny[:, None], az[:, None], inv[:, None])
            return good.all(axis=1)
        # the middle probe first, on every leg: most legs that fail fail there, and the other
        # four probes are measured only on the legs that pass it (the verdict is the same)
        good = probe_ok(aa + off[:, _MIDDLE], ea, na, za, ex, ny, az, inv)
        rest = np.nonzero(good)[0]
        if rest.size:
            a2, off2 = aa[rest], off[rest]
            args = [v[rest] for v in (ea, na, za, ex, ny, az, inv)]
            g2 = np.ones(rest.size, bool)
            for k in range(PROBE_FRACTIONS.size):
                if k != _MIDDLE:
                    g2 &= probe_ok(a2 + off2[:, k], *args)
            good[rest] = g2
        return good

    def ok(ca, cb):
        # in chunks: temporaries that stay in cache are several times faster than ones the
        # size of the whole run
        if ca.size <= _PROBE_CHUNK:
            return ok_chunk(ca, cb)
        return np.concatenate([ok_chunk(ca[i:i + _PROBE_CHUNK], cb[i:i + _PROBE_CHUNK])
                               for i in range(0, ca.size, _PROBE_CHUNK)])

    def reach_of(a):
        """Reach of the candidates ``a`` (sorted, unique, < m - 1): bisection, all at once."""
        sa, pa = s[a], ph[a]
        lo_ph = np.searchsorted(ph, pa + 0.4)
        hi_ph = np.searchsorted(ph, pa + 2.5)
        # the spacing bounds by binary search only where they can bind (the density ones
        # mostly decide; the results are those of searching everywhere): the minimum
        # spacing where the density's lower end is closer, the maximum where the last
        # candidate the bracket can reach (or its lower end) is further
        lo = np.maximum(a + 1, lo_ph)
        near = np.nonzero(s[np.minimum(lo, m - 1)] < sa + min_spacing_m)[0]
        if near.size:
            lo[near] = np.maximum(lo[near], np.searchsorted(s, sa[near] + min_spacing_m, side="left"))
        top = np.minimum(hi_ph, m - 1)
        cap = np.full(a.size, m - 1)
        far = np.nonzero((s[top] > sa + max_spacing_m) | (lo > top))[0]
        if far.size:
            cap[far] = np.searchsorted(s, sa[far] + max_spacing_m, side="right") - 1
        cap = np.maximum(np.minimum(cap, m - 1), a + 1)
        lo = np.minimum(lo, cap)
        hi = np.minimum(cap, hi_ph) + 1
        hi = np.maximum(hi, lo + 1)
        act = np.nonzero(hi - lo > 1)[0]
        while act.size:
            mid = (lo[act] + hi[act]) // 2
            g = ok(a[act], mid)
            lo[act] = np.where(g, mid, lo[act])
            hi[act] = np.where(g, hi[act], mid)
            act = act[hi[act] - lo[act] > 1]
        return lo

    reach = np.full(m, -1, dtype=np.int64)
    reach[m - 1] = m - 1

    def follow(pos, end=m):
        """Follow the chains from ``pos`` until each arrives at a known reach (it has joined
        another chain there; two arriving at the same candidate go on as one) or at a
        candidate >= ``end``; returns those last ones, reaches not known."""
        pos = pos[pos < m - 1]
        beyond = []
        while pos.size:
            r = reach_of(pos)
            reach[pos] = r
            pos = np.unique(r[reach[r] < 0])
            if end < m:
                beyond.append(pos[pos >= end])
                pos = pos[pos < end]
        return np.unique(np.concatenate(beyond)) if beyond else pos

    starts = np.unique(np.concatenate([[0], np.arange(0, m - 1, max(1, LANE_SPACING))]))
    if m >= PARALLEL_MIN_CANDIDATES:
        # the chains of the two halves in two threads (numpy releases the GIL in its loops:
        # on two cores they overlap). The first half's chains stop at the second half, whose
        # chains its thread follows; each thread writes only its own half of ``reach``, and
        # a reach does not depend on who computes it, so the placement is the same. Chains
        # left at the border are followed on after both are done.
        from concurrent.futures import ThreadPoolExecutor

        half = m // 2
        with ThreadPoolExecutor(max_workers=1) as pool:
            upper = pool.submit(follow, starts[starts >= half])
            left = follow(starts[starts < half], end=half)
            upper.result()
        follow(left[reach[left] < 0])
    else:
        follow(starts)
    # the chain from the first candidate (a memoryview reads single entries as Python ints
    # without converting the whole array)
    nxt = memoryview(reach)
    out = [0]
    k = 0
    while k < m - 1:
        k = nxt[k]
        out.append(k)
    return sample_of(np.asarray(out, dtype=np.int64))
