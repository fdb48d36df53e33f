"""Densify on curves whose geometry is known in closed form, checked by an independent oracle
(the exact curve resampled 40x finer than the densifier saw it)."""
import numpy as np
import pytest

from uavspline.geometry.densify import densify
from uavspline.errors import InputError
from uavspline.geometry.path import PathSamples


def _samples(s, e, n, alt, k, add):
    z = np.zeros_like(s)
    return PathSamples(s_m=s, east_m=e, north_m=n, alt_m=alt, k_h_1_m=k, k_v_1_m=z, slope=z, alt_dd_1_m=add)


def arc(R, angle, m):
    s = np.linspace(0.0, R * angle, m)
    return s, R * np.sin(s / R), R * (1 - np.cos(s / R))


def _oracle_leg_deviation(curve, s_pts):
    """Largest horizontal distance from the exact curve between consecutive points to their chord."""
    worst = 0.0
    for a, b in zip(s_pts[:-1], s_pts[1:]):
        s = np.linspace(a, b, 400)
        p = curve(s)
        pa, pb = curve(np.array([a]))[0], curve(np.array([b]))[0]
        d = pb - pa
        L = np.hypot(*d)
        t = np.clip(((p - pa) @ d) / L ** 2, 0, 1)
        worst = max(worst, float(np.max(np.hypot(*(p - pa - t[:, None] * d).T))))
    return worst


@pytest.fixture(params=["greedy", "probe-reach", "equidistribution"])
def method(request, monkeypatch):
    """Run each test with every placement: exact farthest reach (short runs), the vectorised
    probe reach and the equidistribution fallback (long runs)."""
    import uavspline.geometry.densify as D
    if request.param != "greedy":
        monkeypatch.setattr(D, "GREEDY_MAX_WAYPOINTS", 0)
    if request.param == "equidistribution":
        monkeypatch.setattr(D, "PROBE_REACH", False)
    return request.param


@pytest.mark.parametrize("R,tol", [(40.0, 1.0), (150.0, 0.5), (60.0, 5.0)])
def test_circle_count_is_near_the_bound_and_legs_stay_within_tolerance(R, tol, method):
    angle = 3.0
    s, e, n = arc(R, angle, 4000)
    smp = _samples(s, e, n, np.full_like(s, 100.0), np.full_like(s, 1.0 / R), np.zeros_like(s))
    res = densify(smp, tol)
    bound = R * angle * np.sqrt(1.0 / (8.0 * R * tol))
    assert res.lower_bound == pytest.approx(bound, rel=1e-9)
    # target: within 1.3x of the bound plus the two run ends
    assert res.count + 2 <= 1.3 * bound + 2
    s_pts = np.concatenate([[0.0], res.s_m, [s[-1]]])
    curve = lambda q: np.column_stack([R * np.sin(q / R), R * (1 - np.cos(q / R))])
    assert _oracle_leg_deviation(curve, s_pts) <= tol
    assert res.tolerance_met


def test_varying_curvature_and_vertical_profile(method):
    # an S-shaped curve with curvature k(s) = k0 sin(2 pi s / P), and a sine altitude profile
    k0, P, A, W = 1 / 50.0, 600.0, 20.0, 400.0
    s = np.linspace(0.0, 1200.0, 60001)
    k = k0 * np.sin(2 * np.pi * s / P)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(s))])
    e = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])) * np.diff(s))])
    n = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])) * np.diff(s))])
    alt = 100 + A * np.sin(2 * np.pi * s / W)
    add = -A * (2 * np.pi / W) ** 2 * np.sin(2 * np.pi * s / W)
    fine = _samples(s, e, n, alt, np.abs(k), add)
    coarse_idx = np.arange(0, s.size, 40)
    coarse = _samples(*(a[coarse_idx] for a in (s, e, n, alt, np.abs(k), add)))
    res = densify(coarse, 1.0, 0.5)
    idx = coarse_idx[res.indices]
    # oracle on the 40x finer samples: horizontal and vertical deviation of every leg
    worst_h = worst_v = 0.0
    for a, b in zip(idx[:-1], idx[1:]):
        pa, pb = np.array([e[a], n[a]]), np.array([e[b], n[b]])
        p = np.column_stack([e[a:b + 1], n[a:b + 1]])
        d = pb - pa
        t = np.clip(((p - pa) @ d) / (d @ d), 0, 1)
        worst_h = max(worst_h, float(np.max(np.hypot(*(p - pa - t[:, None] * d).T))))
        worst_v = max(worst_v, float(np.max(np.abs(alt[a:b + 1] - (alt[a] + t * (alt[b] - alt[a]))))))
    assert worst_h <= 1.0 and worst_v <= 0.5
    assert res.count <= 1.3 * res.lower_bound_3d + 2
    assert res.lower_bound_3d >= res.lower_bound


def test_spacing_limits(method):
    s, e, n = arc(40.0, 3.0, 4000)
    smp = _samples(s, e, n, np.zeros_like(s), np.full_like(s, 1 / 40.0), np.zeros_like(s))
    # min spacing beyond what the tolerance needs: legs stay long, the tolerance is reported unmet
    res = densify(smp, 0.05, min_spacing_m=10.0)
    assert res.spacing_min_m >= 10.0 * 0.98 and not res.tolerance_met
    # a straight line with a maximum spacing
    s = np.linspace(0, 5000, 2001)
    z = np.zeros_like(s)
    res = densify(_samples(s, s, z, z, z, z), 1.0, max_spacing_m=700.0)
    assert res.spacing_max_m <= 700.0 + 1e-9 and res.count == int(np.ceil(5000 / 700.0)) - 1
    assert res.lower_bound == 0.0


def test_bad_arguments():
    s = np.linspace(0, 10, 11)
    z = np.zeros_like(s)
    smp = _samples(s, s, z, z, z, z)
    with pytest.raises(InputError, match="tolerance_h_m"):
        densify(smp, 0.0)
    with pytest.raises(InputError, match="min_spacing_m"):
        densify(smp, 1.0, min_spacing_m=5.0, max_spacing_m=5.0)


def _reach_everywhere(samples, phi, lim_h, lim_v, min_sp, max_sp, stride):
    """Reference for _probe_reach: the reach of *every* candidate by the same bisection and
    probes, written plainly (one candidate at a time), then the chain from the first one."""
    s_all, E, N, A = samples.s_m, samples.east_m, samples.north_m, samples.alt_m
    cidx = np.arange(0, s_all.size, stride)
    if cidx[-1] != s_all.size - 1:
        cidx = np.append(cidx, s_all.size - 1)
    s, ph = s_all[cidx], phi[cidx]
    m = cidx.size

    def ok(a, b):
        ia, ib = cidx[a], cidx[b]
        ex, ny, az = E[ib] - E[ia], N[ib] - N[ia], A[ib] - A[ia]
        L2 = ex * ex + ny * ny
        for f in np.array([1, 2, 3, 4, 5]) / 6.0:
            j = ia + int(np.round((ib - ia) * f))
            px, py = E[j] - E[ia], N[j] - N[ia]
            t = min(max((px * ex + py * ny) * (1.0 / L2) if L2 > 0 else 0.0, 0.0), 1.0)
            if np.hypot(px - t * ex, py - t * ny) > lim_h or abs(A[j] - A[ia] - t * az) > lim_v:
                return False
        return True

    reach = []
    for a in range(m - 1):
        cap = max(min(m - 1, int(np.searchsorted(s, s[a] + max_sp, side="right")) - 1), a + 1)
        lo = max(a + 1, int(np.searchsorted(s, s[a] + min_sp, side="left")),
                 int(np.searchsorted(ph, ph[a] + 0.4)))
        lo = min(lo, cap)
        hi = max(min(cap, int(np.searchsorted(ph, ph[a] + 2.5))) + 1, lo + 1)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if ok(a, mid) else (lo, mid)
        reach.append(lo)
    out, k = [0], 0
    while k < m - 1:
        k = reach[k]
        out.append(k)
    return cidx[np.asarray(out)]


@pytest.mark.parametrize("seed", range(4))
def test_probe_reach_follows_the_chain_of_every_candidates_reach(seed):
    """Following chains only from spaced starts must give exactly the chain computed from
    every candidate's reach (wiggly 3D paths, uneven sampling, both spacing limits active)."""
    import uavspline.geometry.densify as D

    rng = np.random.default_rng(seed)
    m = int(rng.integers(300, 900))
    ds = rng.exponential(rng.uniform(0.5, 4.0), m)
    ds[rng.random(m) < 0.05] *= 40.0  # a few long gaps: the spacing limits bind there
    s = np.concatenate([[0.0], np.cumsum(ds[:-1])])
    heading = np.cumsum(rng.normal(0.0, 0.08, m))
    e = np.cumsum(ds * np.cos(heading))
    n = np.cumsum(ds * np.sin(heading))
    alt = 100.0 + np.cumsum(rng.normal(0.0, 0.3, m))
    k = np.abs(np.gradient(heading, s))
    smp = _samples(s, e, n, alt, k, np.zeros(m))
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (np.sqrt(k[1:] / 8) + np.sqrt(k[:-1] / 8)) * ds[:-1])])
    phi += s / 500.0
    args = (smp, phi, 0.98, 0.98, float(rng.uniform(0.0, 5.0)), float(rng.uniform(30.0, 300.0)))
    for stride in (1, 2, 3):
        want = _reach_everywhere(*args, stride)
        for lanes in (1, 7, 64):
            for threads in (False, True):  # the two halves' chains in two threads, or not
                old, old_par = D.LANE_SPACING, D.PARALLEL_MIN_CANDIDATES
                try:
                    D.LANE_SPACING = lanes
                    D.PARALLEL_MIN_CANDIDATES = 2 if threads else 10 ** 12
                    got = D._probe_reach(*args, stride)
                finally:
                    D.LANE_SPACING, D.PARALLEL_MIN_CANDIDATES = old, old_par
                assert np.array_equal(got, want), (lanes, stride, threads)


def _wiggly_samples(rng, m):
    ds = rng.exponential(rng.uniform(0.5, 4.0), m)
    ds[rng.random(m) < 0.05] = 0.0  # repeated distances (zero-length steps)
    s = np.concatenate([[0.0], np.cumsum(ds[:-1])])
    heading = np.cumsum(rng.normal(0.0, 0.08, m))
    e = np.cumsum(ds * np.cos(heading))
    n = np.cumsum(ds * np.sin(heading))
    alt = 100.0 + np.cumsum(rng.normal(0.0, 0.3, m))
    k = rng.normal(0.0, 0.01, m)  # negative curvatures are clipped to 0 by the density
    add = rng.normal(0.0, 0.02, m)
    return _samples(s, e, n, alt, k, add)


@pytest.mark.parametrize("chunk", [1, 7, 1000, 16384])
def test_integrated_density_has_the_bits_of_the_whole_array_trapezoids(chunk, monkeypatch):
    """The chunked integration (running sums carried across chunks) against the plain
    whole-array formulas it replaces, to the bit."""
    import uavspline.geometry.densify as D

    monkeypatch.setattr(D, "_CHUNK", chunk)
    rng = np.random.default_rng(chunk)
    for m in (2, 3, 50, 2345):
        smp = _wiggly_samples(rng, m)
        tol_h, tol_v, floor, lo, hi = 0.7, 1.3, 1 / 900.0, 1 / 900.0, 1 / 3.0

        def trapz(y):
            return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(smp.s_m))])

        rho_h = np.sqrt(np.maximum(smp.k_h_1_m, 0.0) / (8.0 * tol_h))
        rho_hv = np.maximum(rho_h, np.sqrt(np.abs(smp.alt_dd_1_m) / (8.0 * tol_v)))
        want_phi = trapz(np.clip(rho_hv * D.DENSITY_MARGIN, lo, hi))
        want = (trapz(rho_h)[-1], trapz(rho_hv)[-1], trapz(np.maximum(rho_hv, floor))[-1])
        phi, *bounds = D._integrated_density(smp, tol_h, tol_v, floor, lo, hi)
        assert np.array_equal(phi, want_phi)
        assert tuple(bounds) == tuple(float(w) for w in want)


@pytest.mark.parametrize("chunk", [1, 5, 64, 16384])
def test_leg_deviations_have_the_bits_of_the_whole_array_measure(chunk, monkeypatch):
    """Legs measured in groups (and the root taken of each leg's largest square) against the
    whole-array measure, to the bit, and against a plain per-leg loop (np.hypot) to rounding;
    also the separate legs of :func:`_pair_deviations`."""
    import uavspline.geometry.densify as D

    monkeypatch.setattr(D, "_CHUNK", chunk)
    rng = np.random.default_rng(100 + chunk)
    smp = _wiggly_samples(rng, 700)
    E, N, A = smp.east_m, smp.north_m, smp.alt_m

    def whole(a, b, counts, j):
        ea, na, aa = E[a], N[a], A[a]
        abx, aby, abz = E[b] - ea, N[b] - na, A[b] - aa
        L2 = abx * abx + aby * aby
        inv = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
        rep = lambda v: np.repeat(v, counts)  # noqa: E731
        apx, apy = E[j] - rep(ea), N[j] - rep(na)
        t = np.clip((apx * rep(abx) + apy * rep(aby)) * rep(inv), 0.0, 1.0)
        ex, ey = apx - t * rep(abx), apy - t * rep(aby)
        dh = np.sqrt(ex * ex + ey * ey)
        dv = np.abs(A[j] - rep(aa) - t * rep(abz))
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        ne = counts > 0
        out_h, out_v = np.zeros(a.size), np.zeros(a.size)
        out_h[ne] = np.maximum.reduceat(dh, starts[ne])
        out_v[ne] = np.maximum.reduceat(dv, starts[ne])
        return out_h, out_v

    for _ in range(5):
        idx = np.unique(np.concatenate([[0, 699], rng.integers(0, 700, rng.integers(1, 60))]))
        counts = np.diff(idx)
        counts[-1] += 1
        j = np.arange(idx[0], idx[-1] + 1)
        got = D.leg_deviations(smp, idx)
        want = whole(idx[:-1], idx[1:], counts, j)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        for k, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
            # a leg's samples: from its start up to the next leg's (the last leg: its end too)
            e = b + 1 if k == len(idx) - 2 else b
            p = np.column_stack([E[a:e], N[a:e]]) - [E[a], N[a]]
            d = np.array([E[b] - E[a], N[b] - N[a]])
            t = np.clip(p @ d / (d @ d), 0, 1) if d @ d > 0 else np.zeros(len(p))
            assert got[0][k] == pytest.approx(np.max(np.hypot(*(p - t[:, None] * d).T)), abs=1e-9)
            assert got[1][k] == pytest.approx(np.max(np.abs(A[a:e] - A[a] - t * (A[b] - A[a]))), abs=1e-9)
        # separate (overlapping) legs, as the split rounds measure them
        a = np.sort(rng.integers(0, 690, 20))
        b = np.minimum(a + rng.integers(1, 40, 20), 699)
        counts = b - a + (b == 699)
        j = np.concatenate([np.arange(x, x + c) for x, c in zip(a, counts)])
        got = D._pair_deviations(smp, a, b, 699)
        want = whole(a, b, counts, j)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
