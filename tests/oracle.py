"""Independent oracle for curves: scipy BSpline derivatives, dense sampling, refinement.

Nothing here uses uavspline's own curvature formulas.
"""
import numpy as np
from scipy.optimize import minimize_scalar


def curvature_scipy(spline, u):
    d1 = spline(u, 1)
    d2 = spline(u, 2)
    cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    speed = np.hypot(d1[..., 0], d1[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(cross) / speed**3


def max_curvature_scipy(spline, per_span=64, refine=True):
    """Max |curvature| by dense sampling of every knot span, refined around each span's max.

    The spline is first translated to its first control point: curvature is translation
    invariant, and a mm-sized feature 10 km from the origin would otherwise drown in the
    rounding of its absolute coordinates.
    """
    from scipy.interpolate import BSpline
    spline = BSpline(spline.t, spline.c - spline.c[0], spline.k)
    t = spline.t
    k = spline.k
    edges = np.unique(t[k:len(t) - k])
    lo, hi = edges[:-1], edges[1:]
    s = (np.arange(per_span + 1) / per_span)
    u = lo[:, None] + (hi - lo)[:, None] * s[None, :]
    u = np.clip(u, edges[0], edges[-1])
    kap = curvature_scipy(spline, u.ravel()).reshape(u.shape)
    kap = np.where(np.isfinite(kap), kap, 0.0)
    best = float(kap.max()) if kap.size else 0.0
    if refine and kap.size:
        j = np.argmax(kap, axis=1)
        # refine the spans whose sampled max is within 10% of the overall max
        for i in np.flatnonzero(kap.max(axis=1) >= 0.9 * best):
            a = u[i, max(j[i] - 1, 0)]
            b = u[i, min(j[i] + 1, per_span)]
            if b <= a:
                continue
            res = minimize_scalar(lambda x: -float(curvature_scipy(spline, np.array([x]))[0]),
                                  bounds=(a, b), method="bounded", options={"xatol": 1e-13})
            best = max(best, -float(res.fun))
    return best
