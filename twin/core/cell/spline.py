"""The cubic spline ``q(sigma)`` of a straight-line move: scipy's not-a-knot ``CubicSpline``, rebuilt.

The same construction as ``scipy.interpolate.CubicSpline(x, y, axis=0)`` with its default
``bc_type="not-a-knot"`` (the slopes at the knots from the tridiagonal system of C2 continuity, the third
derivative continuous across the second and the next-to-last knot; two points: a line; three: the parabola
through them), on plain arrays. A twin needs nothing else of ``scipy.interpolate``, whose import costs a
third of a second in every process that runs the cell (a CLI run, each sweep worker);
``tests/twin/test_cell_motion.py`` checks it against scipy.
"""

from __future__ import annotations

import bisect

import numpy as np


class CubicPiecewise:
    """A piecewise cubic over breakpoints ``x`` (increasing): ``c[:, i]`` are the coefficients of piece ``i``
    in powers of ``(t - x[i])``, highest first, as scipy's ``PPoly.c`` (shape (4, pieces, dims))."""

    __slots__ = ("bp", "c", "last", "x")

    def __init__(self, x: np.ndarray, c: np.ndarray):
        self.x = np.asarray(x, dtype=float)
        self.bp = [float(v) for v in self.x]
        self.c = np.asarray(c, dtype=float)
        self.last = len(self.bp) - 2

    def piece(self, t: float) -> int:
        return min(max(bisect.bisect_right(self.bp, t) - 1, 0), self.last)

    def derivatives_at(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative at ``x``: one small product, for a 2 ms control cycle."""
        i = self.piece(x)
        dx = float(x) - self.bp[i]
        d2 = dx * dx
        basis = np.array([[d2 * dx, d2, dx, 1.0], [3.0 * d2, 2.0 * dx, 1.0, 0.0], [6.0 * dx, 2.0, 0.0, 0.0]])
        out = basis @ self.c[:, i]
        return out[0], out[1], out[2]

    def derivatives_many(self, x: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`derivatives_at` at every point of the increasing ``x``: (len(x), dims) each. A batch of
        control cycles nearly always lies on one piece: then one product of the bases with its
        coefficients; across a breakpoint, point by point."""
        lo, hi = self.piece(x[0]), self.piece(x[-1])
        if lo != hi:
            rows = [self.derivatives_at(v) for v in x]
            return tuple(np.array([r[j] for r in rows]) for j in range(3))  # type: ignore[return-value]
        b = self.bp[lo]
        dxs = [v - b for v in x]
        basis = np.array([[[d * d * d, d * d, d, 1.0] for d in dxs], [[3.0 * d * d, 2.0 * d, 1.0, 0.0] for d in dxs],
                          [[6.0 * d, 2.0, 0.0, 0.0] for d in dxs]])
        out = basis @ self.c[:, lo]
        return out[0], out[1], out[2]

    def __call__(self, t: np.ndarray, nu: int = 0) -> np.ndarray:
        """The ``nu``-th derivative (0-3) at the points ``t`` (inside the breakpoints), shape (len(t), dims)."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.last)
        d = (t - self.x[i])[:, None]
        c3, c2, c1, c0 = self.c[0, i], self.c[1, i], self.c[2, i], self.c[3, i]
        if nu == 0:
            return ((c3 * d + c2) * d + c1) * d + c0
        if nu == 1:
            return (3.0 * c3 * d + 2.0 * c2) * d + c1
        if nu == 2:
            return 6.0 * c3 * d + 2.0 * c2
        if nu == 3:
            return 6.0 * c3 + 0.0 * d
        raise ValueError(f"derivative order {nu} of a cubic")


def not_a_knot(x: np.ndarray, y: np.ndarray) -> CubicPiecewise:
    """The not-a-knot cubic spline through ``(x[k], y[k])``; ``y`` is (n, dims), ``n >= 2``."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(x)
    if n < 2 or y.shape[0] != n:
        raise ValueError("a spline needs at least two points, as many values as breakpoints")
    dx = np.diff(x)
    if np.any(dx <= 0):
        raise ValueError("breakpoints must increase")
    dxr = dx[:, None]
    slope = np.diff(y, axis=0) / dxr
    if n == 2:
        s = np.vstack([slope, slope])
    elif n == 3:  # the parabola through the three points
        a = np.array([[1.0, 1.0, 0.0], [dx[1], 2.0 * (dx[0] + dx[1]), dx[0]], [0.0, 1.0, 1.0]])
        b = np.vstack([2.0 * slope[0], 3.0 * (dxr[0] * slope[1] + dxr[1] * slope[0]), 2.0 * slope[1]])
        s = np.linalg.solve(a, b)
    else:
        a = np.zeros((n, n))
        b = np.empty((n, y.shape[1]))
        k = np.arange(1, n - 1)
        a[k, k] = 2.0 * (dx[:-1] + dx[1:])
        a[k, k + 1] = dx[:-1]
        a[k, k - 1] = dx[1:]
        b[1:-1] = 3.0 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
        d = x[2] - x[0]
        a[0, 0], a[0, 1] = dx[1], d
        b[0] = ((dxr[0] + 2.0 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
        d = x[-1] - x[-3]
        a[-1, -1], a[-1, -2] = dx[-2], d
        b[-1] = (dxr[-1] ** 2 * slope[-2] + (2.0 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
        s = np.linalg.solve(a, b)
    t = (s[:-1] + s[1:] - 2.0 * slope) / dxr
    c = np.empty((4, n - 1, y.shape[1]))
    c[0] = t / dxr
    c[1] = (slope - s[:-1]) / dxr - t
    c[2] = s[:-1]
    c[3] = y[:-1]
    return CubicPiecewise(x, c)
