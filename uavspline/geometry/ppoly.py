"""Fast evaluation of cubic B-splines in piecewise-polynomial (power) form.

``scipy.interpolate.BSpline.__call__`` runs de Boor's recursion for every point and every
derivative order, with an interval search each time; the pipeline evaluates half a million
points of one curve for the value and the first two derivatives, several times over.
:class:`CubicPieces` converts the spline once to per-span power coefficients (what
``scipy.interpolate.PPoly.from_spline`` computes: the derivatives at each span's left
break, divided by j!) and evaluates all three orders by Horner's rule on coefficients gathered
once per point. The interval lookup is a multiplication where the breaks are uniform (every
midpoint spline of :mod:`uavspline.geometry.smooth`) and skipped altogether when the caller knows the
span. Results agree with scipy to rounding (about 1e-15 relative to the coordinates).

Pure numpy.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["CubicPieces", "curvature", "norm2", "speed_curvature"]

#: Points per chunk: the temporaries of 16k doubles stay in cache.
_CHUNK = 16384


def norm2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``sqrt(x² + y²)``: np.hypot guards against overflow at several times the cost; the
    lengths and speeds here (metres, at most ~1e12 per unit parameter) cannot overflow."""
    out = x * x
    out += y * y
    return np.sqrt(out, out=out)


def curvature(d1: np.ndarray, d2: np.ndarray, chunk: int = _CHUNK) -> np.ndarray:
    """Curvature |d1 x d2| / |d1|^3 of a planar curve from its first two derivatives, (n,)."""
    return speed_curvature(d1, d2, chunk)[1]


def speed_curvature(d1: np.ndarray, d2: np.ndarray, chunk: int = _CHUNK):
    """Speed |d1| and curvature |d1 x d2| / |d1|^3 (0 where the speed vanishes)."""
    n = len(d1)
    speed, k = np.empty(n), np.empty(n)
    for i in range(0, n, chunk):  # in chunks whose temporaries stay in cache
        a, b = d1[i:i + chunk], d2[i:i + chunk]
        cross = a[:, 0] * b[:, 1]
        cross -= a[:, 1] * b[:, 0]
        np.abs(cross, out=cross)
        sp = speed[i:i + chunk]  # norm2, written in place
        np.multiply(a[:, 0], a[:, 0], out=sp)
        sp += a[:, 1] * a[:, 1]
        np.sqrt(sp, out=sp)
        kk = k[i:i + chunk]
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(cross, sp ** 3, out=kk)
        slow = ~(sp > 1e-12)
        if slow.any():
            kk[slow] = 0.0
    return speed, k


class CubicPieces:
    """A degree-3 ``scipy.interpolate.BSpline`` as per-span cubic polynomials.

    Parameters
    ----------
    spline : scipy.interpolate.BSpline
        Degree 3; coefficients of shape (n,) or (n, d).

    Notes
    -----
    Outside the base interval ``[t[3], t[n]]`` the result is NaN when the spline does not
    extrapolate (as scipy's), else the end polynomials are continued.

    Examples
    --------
    >>> from uavspline.geometry.smooth import spline_from_polyline
    >>> sp = spline_from_polyline([[0, 0], [10, 0], [10, 10]])
    >>> CubicPieces(sp)(np.array([0.0, 1.0])).tolist()
    [[0.0, 0.0], [10.0, 10.0]]
    """

    def __init__(self, spline):
        if int(spline.k) != 3:
            raise ValueError(f"CubicPieces needs a cubic spline, got degree {spline.k}")
        t = np.asarray(spline.t, dtype=float)
        c = np.asarray(spline.c, dtype=float)
        self._scalar = c.ndim == 1
        n = len(t) - 4
        self.a, self.b = float(t[3]), float(t[n])
        breaks = np.unique(t[3:n + 1])
        if breaks.size < 2:
            raise ValueError("CubicPieces: the spline's base interval is empty")
        self.breaks = breaks
        x0 = breaks[:-1]
        self.x0 = x0
        self.n_int = x0.size
        # derivatives at each span's left break; scipy takes the span starting there
        # (right-continuous), which is the one whose third derivative we need
        d = [np.asarray(spline(x0, nu), dtype=float).reshape(x0.size, -1) for nu in range(4)]
        self.dim = d[0].shape[1]
        # one contiguous array per (power, coordinate): gathers and Horner steps then run on
        # contiguous memory
        self._c = [[np.ascontiguousarray(d[p][:, j] / math.factorial(p)) for j in range(self.dim)]
                   for p in range(4)]
        # Horner's rule at the far end of the last span rounds: the curve's end point (where
        # a clamped spline ends exactly at its last control point) is taken from scipy
        self._end = [np.asarray(spline(np.array([self.b]), nu), dtype=float).reshape(self.dim)
                     for nu in range(4)]
        self.extrapolate = bool(getattr(spline, "extrapolate", True))
        h = np.diff(breaks)
        step = (self.b - self.a) / self.n_int
        self._uniform = bool(np.all(np.abs(h - step) <= 1e-9 * step))
        self._inv_step = 1.0 / step

    # --- interval lookup
    def span(self, u: np.ndarray) -> np.ndarray:
        """Index of the span holding each of ``u`` (the last span for u at the right end;
        the end spans for u outside)."""
        u = np.asarray(u, dtype=float)
        last = self.n_int - 1
        if not self._uniform:
            return np.clip(np.searchsorted(self.breaks, u, side="right") - 1, 0, last)
        with np.errstate(invalid="ignore"):
            g = np.floor((u - self.a) * self._inv_step)
        i = np.clip(np.nan_to_num(g, nan=0.0), 0, last).astype(np.intp)
        # the guess is off by one where rounding puts u on the wrong side of a break
        i -= (u < self.x0[i]) & (i > 0)
        i += (i < last) & (u >= self.breaks[np.minimum(i + 1, last)])
        return i

    # --- evaluation
    def derivs(self, u, span=None, orders=(0, 1, 2)):
        """Value and derivatives at ``u`` (k,), each (k, d) (or (k,) for a scalar spline).

        ``span``: the span index of every u when the caller knows it (skips the lookup).
        ``orders``: which of 0, 1, 2, 3 to return, in that order. The (k, d) results are
        views of (d, k) arrays: each coordinate's column is contiguous.
        """
        u = np.ascontiguousarray(u, dtype=float).ravel()
        k = u.size
        for order in orders:
            if order not in (0, 1, 2, 3):
                raise ValueError(f"derivative order {order} not in 0..3")
        outs = [np.empty((self.dim, k)) for _ in orders]
        for lo in range(0, k, _CHUNK):
            hi = min(k, lo + _CHUNK)
            uc = u[lo:hi]
            sc = self.span(uc) if span is None else np.asarray(span[lo:hi])
            self._eval_chunk(uc, sc, orders, [o[:, lo:hi] for o in outs])
        at_end = np.nonzero(u == self.b)[0]
        if at_end.size:
            for order, o in zip(orders, outs):
                o[:, at_end] = self._end[order][:, None]
        if not self.extrapolate:
            with np.errstate(invalid="ignore"):
                out_of = ~((u >= self.a) & (u <= self.b))
            if out_of.any():
                for o in outs:
                    o[:, out_of] = np.nan
        if self._scalar:
            return tuple(o[0] for o in outs)
        return tuple(o.T for o in outs)

    def derivs_at_fractions(self, frac, orders=(0, 1, 2), spans=None):
        """:meth:`derivs` at ``breaks[i] + (breaks[i+1] - breaks[i]) * frac[j]`` for every span
        i and fraction j in [0, 1), span by span (rows i * len(frac) + j), without gathers: the
        coefficients broadcast over the fractions. Same arithmetic, so the same bits, as
        :meth:`derivs` at those parameters. ``spans``: ``(first, stop)``, only those spans."""
        frac = np.asarray(frac, dtype=float).ravel()
        if not np.all((frac >= 0.0) & (frac < 1.0)):
            raise ValueError("fractions must lie in [0, 1)")
        first, stop = (0, self.n_int) if spans is None else spans
        x0, x1 = self.x0, self.breaks[1:]
        outs = [np.empty((self.dim, stop - first, frac.size)) for _ in orders]
        step = max(1, _CHUNK // max(frac.size, 1))
        for lo in range(first, stop, step):
            hi = min(stop, lo + step)
            a = x0[lo:hi, None]
            u = a + (x1[lo:hi, None] - a) * frac[None, :]
            self._eval_chunk(u, slice(lo, hi), orders, [o[:, lo - first:hi - first] for o in outs], x=u - a,
                             coef=lambda p, j: self._c[p][j][lo:hi, None])
        outs = [o.reshape(self.dim, -1) for o in outs]
        if self._scalar:
            return tuple(o[0] for o in outs)
        return tuple(o.T for o in outs)

    def first_derivative_rows(self, u, span):
        """First derivative at the points ``u`` (k, p), row r in the span ``span[r]`` or on its
        right break (there the next span's, as :meth:`derivs` looks it up): one array (k, p) per
        coordinate. The coefficients are gathered once per row, not per point; the arithmetic
        is that of :meth:`derivs` (``orders=(1,)``, with the span given), so are the bits."""
        u = np.asarray(u, dtype=float)
        sp = np.asarray(span)
        x = u - self.x0.take(sp)[:, None]
        x3 = 3.0 * x
        outs = []
        for j in range(self.dim):
            c1, c2, c3 = (self._c[p][j].take(sp)[:, None] for p in (1, 2, 3))
            r = np.multiply(c3, x3)  # (3 c3 x + 2 c2) x + c1, as in _eval_chunk
            r += 2.0 * c2
            r *= x
            r += c1
            outs.append(r)
        # the rare points that need another polynomial or value: on the next span's first
        # break, at the curve's right end, outside the base interval without extrapolation
        nxt = self.breaks[np.minimum(sp + 1, self.n_int)][:, None]
        other = (u >= nxt) & (sp < self.n_int - 1)[:, None]
        special = other | (u == self.b)
        if not self.extrapolate:
            with np.errstate(invalid="ignore"):
                special |= ~((u >= self.a) & (u <= self.b))
        if special.any():
            rows = np.nonzero(special)
            fixed = self.derivs(u[rows], span=np.broadcast_to(sp[:, None], u.shape)[rows] + other[rows],
                                orders=(1,))[0]
            fixed = fixed.reshape(-1, self.dim)
            for j, o in enumerate(outs):
                o[rows] = fixed[:, j]
        return tuple(outs)

    def _eval_chunk(self, u, span, orders, outs, x=None, coef=None):
        if x is None:
            x = u - self.x0.take(span)
        if coef is None:
            coef = lambda p, j: self._c[p][j].take(span)  # noqa: E731
        x3 = 3.0 * x if 1 in orders else None
        x6 = 6.0 * x if 2 in orders else None
        for j in range(self.dim):
            c0, c1, c2, c3 = (coef(p, j) if p >= min(orders) else None for p in range(4))
            for order, o in zip(orders, outs):
                r = o[j]
                if order == 0:  # ((c3 x + c2) x + c1) x + c0
                    np.multiply(c3, x, out=r)
                    r += c2
                    r *= x
                    r += c1
                    r *= x
                    r += c0
                elif order == 1:  # (3 c3 x + 2 c2) x + c1
                    np.multiply(c3, x3, out=r)
                    r += 2.0 * c2
                    r *= x
                    r += c1
                elif order == 2:  # 6 c3 x + 2 c2
                    np.multiply(c3, x6, out=r)
                    r += 2.0 * c2
                else:
                    np.multiply(c3, 6.0, out=r)

    def __call__(self, u, nu: int = 0) -> np.ndarray:
        """Like ``BSpline.__call__(u, nu)`` for ``nu`` in 0..3: shape ``u.shape + (d,)``."""
        u = np.asarray(u, dtype=float)
        out = self.derivs(u.ravel(), orders=(int(nu),))[0]
        return out.reshape(u.shape + (() if self._scalar else (self.dim,)))
