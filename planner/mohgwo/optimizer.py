"""MOHGWO: multi-objective hybrid grey wolf optimiser over the four-vector encoding (002 Sec. III-C).

The multi-objective machinery is MOGWO's (002 ref. [17], Mirjalili et al.
2016): an external archive of non-dominated wolves with an adaptive
hypercube grid; alpha, beta and delta are drawn from the archive by
roulette wheel over grid cells with probability ``N_c^-beta`` (less crowded
cells preferred), each leader removed from the wheel before the next is
drawn; when the archive overflows, members are removed from crowded cells
with probability ``N_c^gamma``.

The position update is hybrid (002 refs. [18], [19]):

* execution and robot bits: binary GWO (Emary et al., bGWO2) -- the
  continuous GWO step ``X_k = X_leader - A |C X_leader - X|`` toward each
  leader, averaged, squashed by ``sigmoid(10 (x - 0.5))`` and sampled; then
  a bit-flip mutation of rate 1/M (without it the pack collapses onto the
  leaders' majority as ``a`` -> 0; on control_box it raises the mean
  hypervolume by about 3 %, see ``benchmarks/bench_mohgwo.py``);
* sequence: discrete GWO (after Lu et al.) -- for each leader, when
  ``|A| < 1`` (exploitation) a precedence-preserving crossover with the
  leader's sequence, otherwise (exploration) a random insertion move.

``a`` falls linearly from 2 to 0 over the iterations, as in GWO. Every new
wolf is repaired by :func:`planner.mohgwo.encoding.decode`, so the archive
only ever holds feasible plans. The evaluation budget is
``population * (iterations + 1)`` decodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.mohgwo.encoding import Wolf, decode, random_wolf
from planner.mohgwo.model import Model
from planner.optim.pareto import dominates, nondominated_mask

__all__ = ["Budget", "GridArchive", "dominates", "nondominated", "optimise", "step"]


@dataclass(frozen=True)
class Budget:
    """Optimiser settings; the defaults keep one run well under a second on 14 tasks."""

    population: int = 25
    iterations: int = 40
    archive: int = 40
    grid: int = 10
    grid_inflation: float = 0.1
    leader_pressure: float = 4.0     # MOGWO beta
    deletion_pressure: float = 2.0   # MOGWO gamma
    mutation: float = 1.0            # expected bit flips per binary vector and update

    @property
    def evaluations(self) -> int:
        return self.population * (self.iterations + 1)


def nondominated(wolves: Sequence[Wolf]) -> list[Wolf]:
    """The non-dominated wolves (``planner.optim.pareto.nondominated_mask``, 001 Eq. 14-16), one per distinct
    objective vector, in input order."""
    if not wolves:
        return []
    f = np.round(np.array([w.minimised for w in wolves], dtype=float), 9)
    keep = nondominated_mask(f)
    out: list[Wolf] = []
    seen: set[tuple[float, ...]] = set()
    for i, w in enumerate(wolves):
        key = tuple(f[i])
        if not keep[i] or key in seen:
            continue
        seen.add(key)
        out.append(w)
    return out


def _roulette(weights: Sequence[float], rng: np.random.Generator) -> int:
    r = rng.random() * sum(weights)
    acc = 0.0
    for i, w in enumerate(weights):
        acc += w
        if r < acc:
            return i
    return len(weights) - 1


class GridArchive:
    """MOGWO's external archive with its adaptive hypercube grid (recomputed whenever the archive changes).

    Unlike ``planner.optim.pareto.Archive`` (deterministic: drop from the most crowded cell), members
    are deleted and leaders drawn by roulette over grid cells, as MOGWO prescribes; dominance is
    ``planner.optim.pareto``'s.
    """

    def __init__(self, budget: Budget, rng: np.random.Generator):
        self.budget = budget
        self.rng = rng
        self.members: list[Wolf] = []
        self.cells: list[tuple[int, ...]] = []

    def add(self, wolves: Sequence[Wolf]) -> None:
        self.members = nondominated(self.members + list(wolves))
        self.cells = self._grid()
        while len(self.members) > self.budget.archive:
            counts = self._counts(self.cells)
            occupied = sorted(counts)
            cell = occupied[_roulette([counts[c] ** self.budget.deletion_pressure for c in occupied], self.rng)]
            victims = [i for i, c in enumerate(self.cells) if c == cell]
            del self.members[victims[int(self.rng.integers(len(victims)))]]
            self.cells = self._grid()

    def _grid(self) -> list[tuple[int, ...]]:
        if not self.members:
            return []
        f = np.array([w.minimised for w in self.members], dtype=float)
        lo, hi = f.min(axis=0), f.max(axis=0)
        span = hi - lo
        lo = lo - self.budget.grid_inflation * span
        hi = hi + self.budget.grid_inflation * span
        width = np.where(hi > lo, (hi - lo) / self.budget.grid, 1.0)
        idx = np.clip(((f - lo) / width).astype(int), 0, self.budget.grid - 1)
        return [tuple(int(x) for x in row) for row in idx]

    @staticmethod
    def _counts(cells: Sequence[tuple[int, ...]]) -> dict[tuple[int, ...], int]:
        counts: dict[tuple[int, ...], int] = {}
        for c in cells:
            counts[c] = counts.get(c, 0) + 1
        return counts

    def leaders(self) -> list[Wolf]:
        """Alpha, beta, delta by grid roulette (``N_c^-beta``); repeats only when the archive is too small."""
        cells = self.cells
        pool = list(range(len(self.members)))
        out: list[Wolf] = []
        for _ in range(3):
            if not pool:
                pool = list(range(len(self.members)))
            counts = self._counts([cells[i] for i in pool])
            occupied = sorted(counts)
            cell = occupied[_roulette([counts[c] ** -self.budget.leader_pressure for c in occupied], self.rng)]
            inside = [i for i in pool if cells[i] == cell]
            pick = inside[int(self.rng.integers(len(inside)))]
            out.append(self.members[pick])
            pool.remove(pick)
        return out


def _ppx(child: list[int], leader: Sequence[int], rng: np.random.Generator) -> list[int]:
    """Precedence-preserving crossover: each slot takes the next unused task of the leader or of the child."""
    mask = rng.random(len(child)) < 0.5
    used: set[int] = set()
    out: list[int] = []
    ia = ib = 0
    for take_leader in mask:
        src, i = (leader, ia) if take_leader else (child, ib)
        while src[i] in used:
            i += 1
        out.append(src[i])
        used.add(src[i])
        if take_leader:
            ia = i
        else:
            ib = i
        while ia < len(leader) and leader[ia] in used:
            ia += 1
        while ib < len(child) and child[ib] in used:
            ib += 1
    return out


def _insertion(seq: list[int], rng: np.random.Generator) -> list[int]:
    if len(seq) < 2:
        return list(seq)
    s = list(seq)
    i, k = (int(x) for x in rng.choice(len(s), 2, replace=False))
    s.insert(k, s.pop(i))
    return s


def _binary_step(x: np.ndarray, leaders: np.ndarray, a: float, rng: np.random.Generator,
                 mutation: float = 1.0) -> np.ndarray:
    """bGWO2 (Emary et al. 2016): continuous GWO step toward the three leaders, a sigmoid sample, then bit flips.

    The flips (``mutation / M`` per bit) keep the pack exploring once ``a`` is
    small and the sample has collapsed onto the leaders' majority.
    """
    r1 = rng.random(leaders.shape)
    r2 = rng.random(leaders.shape)
    big_a = 2.0 * a * r1 - a
    big_c = 2.0 * r2
    d = np.abs(big_c * leaders - x)
    moved = (leaders - big_a * d).mean(axis=0)
    prob = 1.0 / (1.0 + np.exp(-10.0 * (moved - 0.5)))
    bits = (rng.random(x.shape) < prob).astype(int)
    flip = rng.random(x.shape) < mutation / max(len(x), 1)
    return np.where(flip, 1 - bits, bits)


def step(model: Model, wolf: Wolf, leaders: Sequence[Wolf], a: float, rng: np.random.Generator,
         mutation: float = 1.0) -> Wolf:
    """One hybrid position update of ``wolf`` guided by alpha, beta, delta."""
    seq = list(wolf.sequence)
    for leader in leaders:
        big_a = 2.0 * a * rng.random() - a
        seq = _ppx(seq, leader.sequence, rng) if abs(big_a) < 1.0 else _insertion(seq, rng)
    exe = _binary_step(np.array(wolf.execution), np.array([w.execution for w in leaders]), a, rng, mutation)
    rob = _binary_step(np.array(wolf.robot), np.array([w.robot for w in leaders]), a, rng, mutation)
    return decode(model, seq, exe, rob)


def optimise(model: Model, budget: Budget = Budget(), seed: int = 0) -> list[Wolf]:
    """Run MOHGWO; the final archive (feasible, mutually non-dominated wolves) in archive order."""
    if model.m == 0:
        return []
    rng = np.random.default_rng(seed)
    pack = [random_wolf(model, rng) for _ in range(budget.population)]
    archive = GridArchive(budget, rng)
    archive.add(pack)
    for it in range(budget.iterations):
        a = 2.0 - 2.0 * it / max(budget.iterations, 1)
        new = []
        for w in pack:
            new.append(step(model, w, archive.leaders(), a, rng, budget.mutation))
        pack = new
        archive.add(pack)
    return list(archive.members)
