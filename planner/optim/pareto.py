"""Pareto utilities for minimisation: dominance, non-dominated archive, grid density, hypervolume.

Dominance is 001 Eq. (14)-(16) generalised to any number of objectives:
``a`` dominates ``b`` when it is no worse in every objective and better in
at least one. The exact hypervolume is computed for two objectives by a
sweep; for more, pymoo's indicator is used.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """001 Eq. (14)-(16): ``a`` no worse everywhere and strictly better somewhere (minimisation)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return bool(np.all(a <= b) and np.any(a < b))


def nondominated_mask(points: np.ndarray) -> np.ndarray:
    """True for the rows of ``points`` (n x m) that no other row dominates; duplicates all stay."""
    f = np.asarray(points, dtype=float)
    n = len(f)
    if n == 0:
        return np.zeros(0, dtype=bool)
    # np.all / np.any as their ufunc reductions (the same booleans, without the wrappers: an archive's rows are few)
    le = np.logical_and.reduce(f[:, None, :] <= f[None, :, :], axis=2)
    lt = np.logical_or.reduce(f[:, None, :] < f[None, :, :], axis=2)
    dom = le & lt                       # dom[i, j]: i dominates j
    return ~np.logical_or.reduce(dom, axis=0)


def grid_density(points: np.ndarray, divisions: int = 10,
                 lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> np.ndarray:
    """001 Sec. 4.2.2: number of points in each point's grid cell (cells of size range / divisions)."""
    f = np.asarray(points, dtype=float)
    if len(f) == 0:
        return np.zeros(0, dtype=int)
    lo = f.min(axis=0) if lo is None else np.asarray(lo, dtype=float)
    hi = f.max(axis=0) if hi is None else np.asarray(hi, dtype=float)
    width = np.where(hi - lo > 1e-12, (hi - lo) / divisions, 1.0)
    cell = np.minimum(np.floor((f - lo) / width), divisions - 1).astype(int)
    # What np.unique(cell, axis=0, return_counts=True) counts, by a dict: an archive is a few dozen rows, where
    # numpy's sort of structured rows costs more than the counting.
    rows = [tuple(r) for r in cell.tolist()]
    counts = Counter(rows)
    return np.array([counts[r] for r in rows], dtype=np.intp)


@dataclass
class Archive:
    """An external archive of mutually non-dominated solutions (``x`` decision vectors, ``f`` objectives).

    When it grows past ``max_size`` the member in the most crowded grid cell is
    dropped, which keeps the front spread out (001 Sec. 4.2.2's density idea).
    """

    max_size: int = 100
    divisions: int = 10
    x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    f: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __len__(self) -> int:
        return len(self.f)

    def add(self, x: np.ndarray, f: np.ndarray) -> None:
        """Merge candidates (rows); drop dominated ones and exact duplicates in objective space."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        f = np.atleast_2d(np.asarray(f, dtype=float))
        keep = np.logical_and.reduce(np.isfinite(f), axis=1)
        x, f = x[keep], f[keep]
        if len(f) == 0:
            return
        allx = x if len(self) == 0 else np.vstack([self.x, x])
        allf = f if len(self) == 0 else np.vstack([self.f, f])
        mask = nondominated_mask(allf)
        allx, allf = allx[mask], allf[mask]
        # The first of each group of rows equal to 12 decimals, in order (np.unique's return_index, sorted).
        seen: set[tuple[float, ...]] = set()
        first = [i for i, r in enumerate(map(tuple, np.round(allf, 12).tolist())) if not (r in seen or seen.add(r))]
        allx, allf = allx[first], allf[first]
        while len(allf) > self.max_size:
            dens = grid_density(allf, self.divisions)
            drop = int(np.argmax(dens))
            allx = np.delete(allx, drop, axis=0)
            allf = np.delete(allf, drop, axis=0)
        self.x, self.f = allx, allf


def hypervolume_2d(points: np.ndarray, ref: tuple[float, float]) -> float:
    """Exact area dominated by ``points`` (n x 2, minimisation) and bounded by ``ref``."""
    f = np.asarray(points, dtype=float).reshape(-1, 2)
    f = f[np.all(f < np.asarray(ref), axis=1)]
    if len(f) == 0:
        return 0.0
    f = f[nondominated_mask(f)]
    f = f[np.lexsort((f[:, 1], f[:, 0]))]
    area = 0.0
    prev_y = ref[1]
    for x, y in f:
        if y < prev_y:
            area += (ref[0] - x) * (prev_y - y)
            prev_y = y
    return float(area)


def hypervolume(points: np.ndarray, ref: np.ndarray | tuple[float, ...]) -> float:
    """Hypervolume: exact sweep for two objectives, pymoo's indicator for more."""
    f = np.atleast_2d(np.asarray(points, dtype=float))
    ref_a = np.asarray(ref, dtype=float)
    if f.size == 0:
        return 0.0
    if f.shape[1] == 2:
        return hypervolume_2d(f, (float(ref_a[0]), float(ref_a[1])))
    from pymoo.indicators.hv import HV

    f = f[np.all(f < ref_a, axis=1)]
    return float(HV(ref_point=ref_a)(f)) if len(f) else 0.0


# Reference point in normalised objective space: the nadir plus 10 % of the range, so the
# extreme points of a front still count.
HV_REF = 1.1


@dataclass(frozen=True)
class Normaliser:
    """Min-max normalisation of objectives onto [0, 1] (001 Sec. 5.2.2.3: "T and S were normalised")."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    @classmethod
    def fit(cls, points: np.ndarray) -> Normaliser:
        f = np.atleast_2d(np.asarray(points, dtype=float))
        f = f[np.all(np.isfinite(f), axis=1)]
        return cls(tuple(float(v) for v in f.min(axis=0)), tuple(float(v) for v in f.max(axis=0)))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        return (np.asarray(points, dtype=float) - lo) / np.where(hi - lo > 1e-12, hi - lo, 1.0)

    def hv(self, points: np.ndarray, ref: float = HV_REF) -> float:
        """Hypervolume of the normalised points against the reference point (ref, ..., ref)."""
        if len(points) == 0:
            return 0.0
        z = self(points)
        return hypervolume(z, tuple([ref] * z.shape[1]))


# 001 Table 9: the paper's near-optimal solutions span T 85.7-97.4 s.
TABLE9_SPAN = 97.4 / 85.7


def near_optimal(points: np.ndarray, span: float = TABLE9_SPAN) -> np.ndarray:
    """Mask of the (T, S) front members whose T is within ``span`` times the smallest T.

    001 Table 11's "with optimisation" read as the near-optimal solutions Table 9 lists, not the long tail
    of the front where S keeps falling at a large cost in T.
    """
    f = np.asarray(points, dtype=float)
    if len(f) == 0:
        return np.zeros(0, dtype=bool)
    return f[:, 0] <= span * f[:, 0].min() + 1e-9
