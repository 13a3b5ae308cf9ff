"""The rule book's fast forms agree with the rules on ids, on random states of generated and shipped products.

``planner.rules.tables`` gives each product its rules as bit masks (precedence, alternatives, modules,
abilities) and the rule functions read them; with the tables switched off (``tables`` answering None) the
same functions take the rules on ids. Every answer must be the same, violation texts included. The
game solver of stackelberg-v1 (plain floats over the admissible cells), the evaluator's safety index
(per coordinate, one slice per human task) and PSO-Pareto's grid density and archive (dict counting)
are held against the numpy formulas they replace, bit for bit.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from planner import rules
from planner.domain import Assignment, CellState, Product, WorkerState
from planner.evaluator import _safety_of, evaluate
from planner.optim.pareto import Archive, grid_density, nondominated_mask
from planner.registry import make
from planner.stackelberg import StackelbergPlanner, stackelberg
from twin.apps.generate import FAMILIES, generate_product
from twin.core.scenario import load

# The shipped scenarios by path (a bare name would go through the package's resource lookup).
SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "twin" / "scenarios").glob("*.toml"))


def _products() -> list[Product]:
    out = [load(p).product for p in SCENARIOS]
    out += [generate_product(f, n, s).product for f in sorted(FAMILIES) for n in (7, 15) for s in (0, 1)]
    return out


PRODUCTS = _products()


def _random_state(product: Product, rng: np.random.Generator) -> CellState:
    """A cell state with random done, under way and blocked tasks and remaining in a random order."""
    ids = list(product.ids)
    rng.shuffle(ids)
    k_done = int(rng.integers(0, len(ids) + 1))
    done, rest = ids[:k_done], ids[k_done:]
    busy = {w: rest.pop() for w in ("human", "robot") if rest and rng.random() < 0.4}
    workers = {}
    for w, start in (("human", product.cell.human_start), ("robot", product.cell.robot_start)):
        tid = busy.get(w)
        workers[w] = WorkerState(busy=tid is not None, position=product.task(tid).position if tid else start, task=tid,
                                 free_at=5.0 if tid else 0.0)
    blocked = {(t, str(rng.choice(["human", "robot"]))) for t in ids if rng.random() < 0.1}
    return CellState(t=1.0, done=frozenset(done), remaining=tuple(rest), workers=workers,
                     in_progress=tuple(busy.values()), blocked=frozenset(blocked))


def _answers(product: Product, state: CellState, rng: np.random.Generator) -> list:
    """Every rule's answer on this state (the same random choices whatever the tables)."""
    out: list = []
    going = state.done | frozenset(state.in_progress)
    out.append([t.id for t in rules.available(product, state.done, state.remaining, state.in_progress)])
    out.append([t.id for t in rules.available(product, list(state.done), list(state.remaining))])  # not memoised
    out.append([t.id for t in rules.available_now(product, state)])
    out.append(sorted(rules.unreachable(product, going)))
    for w in ("human", "robot"):
        out.append([t.id for t in rules.startable(product, state, w)])
        first = rules.startable(product, state, "human" if w == "robot" else "robot")
        taken = [Assignment(first[0].id, "human" if w == "robot" else "robot")] if first else []
        out.append([t.id for t in rules.startable(product, state, w, taken=taken)])
    pairs = [(str(rng.choice(list(product.ids))), str(rng.choice(["human", "robot"]))) for _ in range(6)]
    pairs.append((str(rng.choice(list(product.ids))), "robot"))
    for tid, w in pairs:
        if w in state.workers:
            out.append(rules.admission(product, state, w, tid, blocked=state.blocked))
    decision = [Assignment(t, w) for t, w in pairs if w in state.workers]  # type: ignore[arg-type]
    out.append(rules.admit(product, state, decision, blocked=state.blocked))
    excluded = {t for t in product.ids if rng.random() < 0.1}
    blocked_tasks = {t for t, _ in state.blocked}
    for ex, bl in ((set(), set()), (excluded, set()), (set(), blocked_tasks), (excluded, blocked_tasks)):
        out.append(rules.nothing_left(product, list(state.remaining), set(state.done), excluded=ex,
                                      blocked_tasks=bl))
    out.append(sorted(rules.blocked_closure(product, blocked_tasks, state.done)))
    return out


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.name)
def test_every_rule_answers_the_same_with_and_without_the_tables(product: Product, monkeypatch) -> None:
    tab = rules.tables(product)
    assert tab is not None
    rng = np.random.default_rng(zlib.crc32(product.name.encode()))
    states = [_random_state(product, rng) for _ in range(60)]
    seeds = [int(rng.integers(2**32)) for _ in states]
    fast = [_answers(product, s, np.random.default_rng(k)) for s, k in zip(states, seeds, strict=True)]
    again = [_answers(product, s, np.random.default_rng(k)) for s, k in zip(states, seeds, strict=True)]  # memo hits
    monkeypatch.setattr(rules, "tables", lambda product: None)
    direct = [_answers(product, s, np.random.default_rng(k)) for s, k in zip(states, seeds, strict=True)]
    assert fast == direct
    assert again == direct


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.name)
def test_the_tables_are_the_rules_task_by_task(product: Product) -> None:
    tab = rules.tables(product)
    tasks = product.tasks
    rng = np.random.default_rng(7)
    for i, t in enumerate(tasks):
        for w in ("human", "robot"):
            assert tab.ability[w][i] == rules.ability_problem(w, t, product.cell)
        assert tab.exclusive[i] == sum(1 << j for j, o in enumerate(tasks) if rules.exclusive(t, o))
    for _ in range(200):
        done = {tid for tid in product.ids if rng.random() < 0.5}
        d = tab.mask(done)
        assert tab.id_set(d) == done
        for i, t in enumerate(tasks):
            assert tab.precedence_met(i, d) == rules.precedence_met(t, done), (t.id, sorted(done))
    assert tab.mask(["no such task"]) is None


def test_a_product_with_two_tasks_of_one_id_keeps_the_rules_on_ids() -> None:
    p = PRODUCTS[0]
    twice = Product("twice", (*p.tasks, p.tasks[0]), p.cell)
    assert rules.tables(twice) is None
    assert [t.id for t in rules.available(twice, (), twice.ids)]


def _episodes(product: Product, planner_id: str, weights: list[dict]) -> StackelbergPlanner:
    planner = make(planner_id, product, {"give_up": True})
    for w in weights:
        planner.reset(product, {"give_up": True, "weights": w})
        evaluate(product, planner, record_latency=False)
    return planner  # type: ignore[return-value]


def _weights(rng: np.random.Generator, n: int) -> list[dict]:
    out = []
    for k in range(n):
        w_h, w_c = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
        if k % 3 == 0:  # a corner or an edge of the simplex: zero weights, as PSO-Pareto's projection gives
            w_h[rng.integers(4)] = 0.0
            w_c[rng.integers(3)] = 0.0
            w_h, w_c = w_h / w_h.sum(), w_c / w_c.sum()
        out.append({"w_h": w_h.tolist(), "w_c": w_c.tolist()})
    return out


@pytest.mark.parametrize("scenario", ["cover16", "stackelberg_case4", "control_box"])
def test_the_game_solver_is_stackelberg_on_the_full_matrices(scenario: str) -> None:
    """Geometry.solve (001 Sec. 3.2 steps 1-2 over the admissible cells in plain floats) picks what
    ``stackelberg`` picks on the game's numpy matrices, with U_h and U_c to the last bit."""
    product = next(load(p).product for p in SCENARIOS if p.stem == scenario)
    rng = np.random.default_rng(3)
    planner = _episodes(product, "stackelberg-v1", _weights(rng, 12))
    geos = list(planner._cache.values())
    assert geos
    for w in _weights(rng, 25):
        w_h, w_c = np.array(w["w_h"]), np.array(w["w_c"])
        for geo in geos:
            for allow_idle in (True, False):
                game = geo.game(w_h, w_c, allow_idle=allow_idle)
                if not game.admissible.any():
                    with pytest.raises(RuntimeError):
                        geo.solve(w_h, w_c, allow_idle=allow_idle)
                    continue
                i, j, _ = stackelberg(game)
                got = geo.solve(w_h, w_c, allow_idle=allow_idle)
                assert got[:2] == (i, j)
                assert repr(got[2:]) == repr((float(game.u_h[i, j]), float(game.u_c[i, j])))


def _safety_by_masks(product: Product, segments, makespan: float, dt: float) -> tuple[float, float]:
    """001 Eq. (12) as the evaluator first wrote it: stacked tracks, np.linalg.norm, a boolean mask per task."""
    if makespan <= 0:
        return 0.0, float("inf")
    cell = product.cell
    grid = np.arange(0.0, makespan, dt)

    def track(worker, start):
        ts, ps = [0.0], [start]
        for s in segments:
            if s.worker == worker:
                ts += [s.t0, s.t1]
                ps += [s.p0, s.p1]
        ps_a = np.asarray(ps, dtype=float)
        return np.stack([np.interp(grid, np.asarray(ts), ps_a[:, k]) for k in range(3)], axis=1)

    d = np.linalg.norm(track("human", cell.human_start) - track("robot", cell.robot_start), axis=1)
    sr = np.full(grid.shape, rules.safety_range(cell, None))
    for s in segments:
        if s.worker == "human":
            sr[(grid >= s.t1) & (grid < s.t2)] = rules.safety_range(cell, product.task(s.task))
    return float(np.sum(sr / np.maximum(d, 1e-3)) * dt / makespan), float(d.min())


@pytest.mark.parametrize("product", PRODUCTS[::3], ids=lambda p: p.name)
def test_safety_index_is_the_masked_formula_bit_for_bit(product: Product) -> None:
    for planner_id, failures in (("greedy-v1", False), ("random-v1", True)):
        res = evaluate(product, make(planner_id, product, {"seed": 1}), failures=failures, seed=1,
                       record_latency=False)
        makespan = max((s.t2 for s in res.segments), default=0.0)
        for dt in (0.05, 0.013):
            assert repr(_safety_of(product, res.segments, makespan, dt)) == \
                repr(_safety_by_masks(product, res.segments, makespan, dt))


def _density_by_unique(f: np.ndarray, divisions: int) -> np.ndarray:
    lo, hi = f.min(axis=0), f.max(axis=0)
    width = np.where(hi - lo > 1e-12, (hi - lo) / divisions, 1.0)
    cell = np.minimum(np.floor((f - lo) / width), divisions - 1).astype(int)
    _, inverse, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
    return counts[inverse.reshape(-1)]


def _add_by_unique(archive: Archive, x: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Archive.add as it was first written, with np.unique (the rows it keeps, in order)."""
    keep = np.all(np.isfinite(f), axis=1)
    x, f = x[keep], f[keep]
    if len(f) == 0:
        return archive.x, archive.f
    allx = x if len(archive) == 0 else np.vstack([archive.x, x])
    allf = f if len(archive) == 0 else np.vstack([archive.f, f])
    mask = nondominated_mask(allf)
    allx, allf = allx[mask], allf[mask]
    _, first = np.unique(np.round(allf, 12), axis=0, return_index=True)
    first = np.sort(first)
    allx, allf = allx[first], allf[first]
    while len(allf) > archive.max_size:
        drop = int(np.argmax(_density_by_unique(allf, archive.divisions)))
        allx, allf = np.delete(allx, drop, axis=0), np.delete(allf, drop, axis=0)
    return allx, allf


def test_grid_density_and_the_archive_are_numpys_unique() -> None:
    rng = np.random.default_rng(5)
    for trial in range(300):
        f = rng.random((int(rng.integers(1, 80)), 2))
        if trial % 2:
            f = np.round(f * 4) / 4  # shared cells and duplicate rows
        if trial % 5 == 0:
            f[0] = np.inf  # an infeasible evaluation
        divisions = int(rng.integers(1, 12))
        finite = f[np.all(np.isfinite(f), axis=1)]
        if len(finite):
            assert np.array_equal(grid_density(finite, divisions), _density_by_unique(finite, divisions))
        archive = Archive(max_size=int(rng.integers(3, 40)), divisions=divisions)
        x = rng.random((len(f), 7))
        for part in np.array_split(np.arange(len(f)), 4):
            want_x, want_f = _add_by_unique(archive, x[part], f[part])
            archive.add(x[part], f[part])
            assert np.array_equal(archive.x, want_x) and np.array_equal(archive.f, want_f)
