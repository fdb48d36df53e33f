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

:class:`BSplineCurve` is the B-spline itself, knots and coefficients, evaluated by de Boor's
recursion with the very arithmetic of ``scipy.interpolate.BSpline.__call__`` (the same bits):
the pipeline builds and evaluates its curves with it, so smoothing a mission never imports
``scipy.interpolate`` (~0.3 s of start-up, most of ``uavspline check``'s wall time on a small
mission). The public ``SmoothResult.spline`` and ``spline_from_polyline`` still hand out
scipy BSplines, made on first use.

Pure numpy.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["BSplineCurve", "CubicPieces", "curvature", "norm2", "speed_curvature", "unique_sorted"]

#: Points per chunk: the temporaries of 16k doubles stay in cache.
_CHUNK = 16384


def unique_sorted(a) -> np.ndarray:
    """``np.unique`` of an array already sorted (non-decreasing): the first of each run of equal
    values. Plain ``np.unique`` imports ``numpy.ma`` on its first call (~6 ms of a small
    ``uavspline check``'s start)."""
    a = np.asarray(a).ravel()
    if a.dtype.kind == "f":
        zero_sign = np.signbit(a[a == 0])
        if np.isnan(a).any() or (zero_sign.any() and not zero_sign.all()):
            return np.unique(a)  # NaNs, or zeros of both signs: which one np.unique keeps is its own
    keep = np.ones(a.size, dtype=bool)
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]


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


class BSplineCurve:
    """A B-spline (knots, coefficients, degree) evaluated as ``scipy.interpolate.BSpline`` is.

    ``__call__`` runs scipy's own algorithm (``_find_interval`` and ``_deBoor_D`` of its
    ``__fitpack.cc``, then the sum of the k + 1 coefficient terms, lowest first) on numpy
    arrays, one operation of that arithmetic per array operation in the same order, so every
    value, derivative, NaN and signed zero is the bit scipy gives (``tests/test_ppoly.py``
    compares them on random knots, repeated knots, derivative orders and points outside).

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing.
    c : array_like, shape (n,) or (n, d)
        Coefficients.
    k : int
        Degree.
    extrapolate : bool
        Outside ``[t[k], t[n]]``: continue the end polynomials (True) or give NaN (False).

    Examples
    --------
    >>> sp = BSplineCurve([0, 0, 0, 0, 1, 1, 1, 1], [[0, 0], [1, 0], [2, 1], [3, 3]], 3)
    >>> sp(np.array([0.0, 1.0])).tolist(), sp(1.0, 1).tolist()
    ([[0.0, 0.0], [3.0, 3.0]], [3.0, 6.0])
    """

    def __init__(self, t, c, k: int, extrapolate: bool = True):
        self.t = np.ascontiguousarray(t, dtype=float)
        self.c = np.ascontiguousarray(c, dtype=float)
        self.k = int(k)
        self.extrapolate = bool(extrapolate)
        n = self.t.size - self.k - 1
        if self.k < 0 or n < self.k + 1 or self.c.shape[0] < n or not self.t[n] > self.t[self.k]:
            raise ValueError(f"BSplineCurve: {self.t.size} knots, {self.c.shape[0]} coefficients "
                             f"and degree {self.k} do not make a spline")
        # each coefficient column contiguous: the per-point gathers are 1-D takes
        cc = self.c.reshape(self.c.shape[0], -1)
        self._columns = [np.ascontiguousarray(cc[:, j]) for j in range(cc.shape[1])]
        # knots evenly spaced over the base interval (every curve the smoother makes): the
        # interval is then a multiplication and a correction, not a binary search
        inner = self.t[self.k:n + 1]
        step = (inner[-1] - inner[0]) / (n - self.k)
        self._inv_step = 1.0 / step if np.all(np.abs(np.diff(inner) - step) <= 1e-9 * step) else None

    def to_scipy(self):
        """The same spline as a ``scipy.interpolate.BSpline`` (imports scipy.interpolate)."""
        from scipy.interpolate import BSpline

        return BSpline(self.t, self.c, self.k, extrapolate=self.extrapolate)

    def __call__(self, x, nu: int = 0, extrapolate=None) -> np.ndarray:
        """Value (``nu`` = 0) or derivative ``nu`` at ``x``: shape ``x.shape + c.shape[1:]``."""
        return self.derivatives(x, (nu,), extrapolate)[0]

    def derivatives(self, x, orders=(0, 1, 2), extrapolate=None) -> list:
        """``[self(x, nu) for nu in orders]``, the interval search, knot differences and the
        de Boor rounds all orders share done once (the same operations, so the same bits)."""
        orders = tuple(int(nu) for nu in orders)
        for nu in orders:
            if not 0 <= nu <= self.k:
                # scipy's recursion needs nu <= k too (higher derivatives of a degree-k spline are 0)
                raise ValueError(f"derivative order {nu} not in 0..{self.k}")
        ext = self.extrapolate if extrapolate is None else bool(extrapolate)
        x = np.asarray(x)
        xf = np.ascontiguousarray(x.ravel(), dtype=np.float64)
        m = len(self._columns)
        outs = [np.empty((m, xf.size)) for _ in orders]
        for lo in range(0, xf.size, _CHUNK):
            self._eval_chunk(xf[lo:lo + _CHUNK], orders, ext, [o[:, lo:lo + _CHUNK] for o in outs])
        return [o.T.reshape(x.shape + self.c.shape[1:]) for o in outs]

    def interval(self, x: np.ndarray) -> np.ndarray:
        """The interval l of each x with t[l] <= x < t[l + 1], within [k, n - 1]: where scipy's
        search from any start ends (the last such l where knots repeat; NaN: n - 1)."""
        t, k = self.t, self.k
        n = t.size - k - 1
        if self._inv_step is None:
            ell = np.searchsorted(t, x, side="right") - 1
            return np.clip(ell, k, n - 1, out=ell)
        with np.errstate(invalid="ignore"):
            g = np.floor((x - t[k]) * self._inv_step)
        ell = np.clip(np.nan_to_num(g, nan=n - 1 - k), 0, n - 1 - k).astype(np.intp) + k
        # the guess is off where rounding puts x on the wrong side of a knot: step to the
        # last l with t[l] <= x (knots non-decreasing, so each step is toward it)
        while True:
            down = (ell > k) & (t.take(ell) > x)
            up = (ell < n - 1) & (t.take(np.minimum(ell + 1, n - 1)) <= x)
            if not (down.any() or up.any()):
                return ell
            ell -= down
            ell += up

    def _eval_chunk(self, x, orders, ext, outs):
        t, k = self.t, self.k
        n = t.size - k - 1
        ell = self.interval(x)
        # scipy's _deBoor_D, round j, term i reads xb = t[l + i] and xa = t[l + i - j]; the
        # differences it forms (xb - xa, xb - x, x - xa) are formed here once per point
        knot = {q: t.take(ell + q) for q in range(1 - k, k + 1)}
        right = {i: knot[i] - x for i in range(1, k + 1)}   # xb - x
        left = {q: x - knot[q] for q in range(1 - k, 1)}    # x - xa
        den, same = {}, {}
        for j in range(1, k + 1):
            for i in range(1, j + 1):
                den[j, i] = knot[i] - knot[i - j]
                eq = knot[i] == knot[i - j]  # a repeated knot: scipy skips the term
                same[j, i] = eq if eq.any() else None
        with np.errstate(divide="ignore", invalid="ignore"):
            # h after m "standard" rounds (the basis of degree m), m = 0 .. k - min(orders)
            basis = [[np.ones(x.size)]]
            for j in range(1, k - min(orders) + 1):
                h, saved = list(basis[-1]), 0.0
                for i in range(1, j + 1):  # w = h / (xb - xa); h[i-1] = saved + w (xb - x); saved = w (x - xa)
                    w = h[i - 1] / den[j, i]
                    prev, nxt = saved + w * right[i], w * left[i - j]
                    if same[j, i] is not None:
                        prev, nxt = np.where(same[j, i], saved, prev), np.where(same[j, i], 0.0, nxt)
                    h[i - 1], saved = prev, nxt
                basis.append(h + [saved])
            for nu, out in zip(orders, outs):
                h = list(basis[k - nu])
                for j in range(k - nu + 1, k + 1):  # the nu derivative rounds
                    saved = 0.0
                    for i in range(1, j + 1):  # w = j h / (xb - xa); h[i-1] = saved - w; saved = w
                        w = (j * h[i - 1]) / den[j, i]
                        prev, nxt = saved - w, w
                        if same[j, i] is not None:
                            prev, nxt = np.where(same[j, i], saved, prev), np.where(same[j, i], 0.0, nxt)
                        h[i - 1], saved = prev, nxt
                    if j < len(h):
                        h[j] = saved
                    else:
                        h.append(saved)
                base = ell - k
                for col, o in zip(self._columns, out):  # o = sum of c[l + a - k] h[a], a = 0..k, from 0.0
                    o[:] = 0.0
                    for a in range(k + 1):
                        o += col.take(base + a) * h[a]
        bad = np.isnan(x)
        if not ext:
            bad |= (x < t[k]) | (x > t[n])
        if bad.any():
            for out in outs:
                out[:, bad] = np.nan


class CubicPieces:
    """A degree-3 B-spline as per-span cubic polynomials.

    Parameters
    ----------
    spline : BSplineCurve or scipy.interpolate.BSpline
        Degree 3; coefficients of shape (n,) or (n, d). The spans' coefficients are taken
        from its own evaluation at the breaks.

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
        breaks = unique_sorted(t[3:n + 1])  # knots are sorted
        if breaks.size < 2:
            raise ValueError("CubicPieces: the spline's base interval is empty")
        self.breaks = breaks
        x0 = breaks[:-1]
        self.x0 = x0
        self.n_int = x0.size
        # derivatives at each span's left break; scipy takes the span starting there
        # (right-continuous), which is the one whose third derivative we need
        many = getattr(spline, "derivatives", None)  # a BSplineCurve: the four orders at once
        d = many(x0, (0, 1, 2, 3)) if many is not None else [spline(x0, nu) for nu in range(4)]
        d = [np.asarray(v, dtype=float).reshape(x0.size, -1) for v in d]
        self.dim = d[0].shape[1]
        # one contiguous array per (power, coordinate): gathers and Horner steps then run on
        # contiguous memory
        self._c = [[np.ascontiguousarray(d[p][:, j] / math.factorial(p)) for j in range(self.dim)]
                   for p in range(4)]
        # Horner's rule at the far end of the last span rounds: the curve's end point (where
        # a clamped spline ends exactly at its last control point) is taken from scipy
        end = (many(np.array([self.b]), (0, 1, 2, 3)) if many is not None
               else [spline(np.array([self.b]), nu) for nu in range(4)])
        self._end = [np.asarray(v, dtype=float).reshape(self.dim) for v in end]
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
