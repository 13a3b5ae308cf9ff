"""``rhc-v1``: the receding-horizon disassembly sequence planner of 000 Sec. IV.

Each round the planner solves 000 Eq. (10)-(19) exactly: over every feasible
sequence of ``N`` (worker, task) steps it minimises the summed step costs

* human step, 000 Eq. (14): ``|q_h(k) - P(v_m)| + tau * S_h(v_m)``,
* robot step, 000 Eq. (15): ``|q_r(k) - P(v_m)| + tau * S_r(v_m)``,

subject to the safety constraint Eq. (6) (a hazardous task never goes to the
human; the cobot also obeys ``may_do``: no rusted screw unless the cell allows
it, nothing it is not able to do) and precedence Eq. (7) -- plus, for products
with an AND/OR graph, 002's OR precedence (Eq. 9) and alternatives (Eq. 16):
a task whose alternative is done or under way is no longer available. The state update
Eq. (17)-(19): the finished task leaves the remaining set, the robot stays at
the task it finished, the human stands by where the configured predictor
(Eq. 16) puts the hand (``none``: at the task). Only the first step is applied.

Readings a careful engineer has to pick:

* Eq. (15) prints ``S^h`` for the robot; Eq. (9) and Table I use the robot's
  own effort ``S^r``, which is what is used here (effort = ``robot_time``).
* Near the end the horizon shrinks to the number of remaining tasks.
* The solver is a depth-first search memoised on (done set, human position,
  robot position, steps left) -- a DP over the remaining set -- so it is exact;
  on the last step it scans each worker's cost-sorted task list and stops at
  the first available task. Ties go to the lower task index, then to the human.

Parallel cells (an extension; 000 plans one assignment a round): a task being
worked on counts as done for the later steps of the horizon (it will be by
then) but not for the first step. The first step must go to a free worker,
be available now and keep the human's safety range (001 Eq. 1: SR2 while the
human works on a rusted screw, SR1 otherwise) from the other worker's task.
When both workers are free the first step is dispatched, its worker is then
treated as busy on it, and the problem is solved again for the other worker,
so a free worker never idles while a safe, allowed task is available.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from planner import rules
from planner.base import PlannerBase
from planner.config_keys import Key
from planner.domain import (
    Assignment,
    CellState,
    Decision,
    Product,
    Vec3,
    WorkerState,
)
from planner.modules import finish_modules, module_allows_mask, module_masks
from planner.predictor import PredictorError, make_predictor
from planner.predictor.base import NonePredictor
from planner.registry import PlannerError

INF = math.inf
HUMAN, ROBOT = 0, 1
_WORKER_NAMES = ("human", "robot")
_CACHE_LIMIT = 200_000


@dataclass(frozen=True, slots=True)
class _Busy:
    """A busy worker's task, as a guard for the first step in parallel cells."""

    worker: int
    task: int


class RHCPlanner(PlannerBase):
    """Exact N-step receding-horizon planner (000 Eq. 10-19); see the module docstring.

    Configuration: ``horizon`` (N, default 3 as in 000 Case I-II), ``predictor``
    (``none``, ``rule-v1``, ``cnn-v1``), ``predictor_config`` (passed to
    ``planner.predictor.make_predictor``) or ``predictor_instance`` (a ready
    predictor shared with the host; then ``predictor`` only names it), and
    ``finish_modules`` (000 Case II's module rule, :mod:`planner.modules`;
    default: the cell's ``finish_modules``).
    """

    id = "rhc-v1"
    # Tables of the product and the cost caches (pure functions of positions): not run state.
    snapshot_skip = ("product", "config", "horizon", "predictor", "_trivial_predictor", "_n", "_ids", "_P", "_eff",
                     "_ok", "_pred", "_pred_any", "_excl", "_modules_on", "_modmask", "_modmasks", "_simple", "_full",
                     "_pos", "_pidx", "_cost", "_sorted", "_hpred")
    config_keys = (
        Key("horizon", "int", 3, 1, 50, "receding horizon N (000 Sec. IV); also --horizon"),
        Key("predictor_config", "table", None, help="options of the predictor (standby_distance, "
            "comfort_distance, weights)", nullable=True),
    )

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        super().reset(product, config)
        horizon = self.config.get("horizon", 3)
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise PlannerError(f"rhc-v1: config.horizon: must be an integer >= 1, got {horizon!r}")
        self.horizon = horizon
        pid = self.config.get("predictor") or "none"
        shared = self.config.get("predictor_instance")
        try:
            # A host (the twin) may hand over the predictor it uses itself: one instance, so the prediction
            # error it logs describes the predictor the planner planned with.
            self.predictor = shared if shared is not None else make_predictor(
                str(pid), product, self.config.get("predictor_config"))
        except PredictorError as exc:
            raise PlannerError(f"rhc-v1: config.predictor: {exc}") from exc
        except (OSError, RuntimeError) as exc:
            raise PlannerError(f"rhc-v1: config.predictor: {pid!r} failed to load: {exc}") from exc
        self._trivial_predictor = isinstance(self.predictor, NonePredictor)

        cell = product.cell
        tasks = product.tasks
        self._n = n = len(tasks)
        self._ids = product.ids
        self._P: list[Vec3] = [t.position for t in tasks]
        # 000 Eq. (14)-(15): tau times the worker's effort on the task.
        self._eff = ([cell.tau * t.human_time for t in tasks], [cell.tau * t.robot_time for t in tasks])
        # The rule book's abilities (000 Eq. 6, 001 Sec. 3.1: hazard, rust, robot_able, working range).
        self._ok = ([rules.may_do("human", t, cell) for t in tasks], [rules.may_do("robot", t, cell) for t in tasks])
        bits = lambda ids: sum(1 << product.index(a) for a in ids if a in product._index)  # noqa: E731
        self._pred = [bits(t.after) for t in tasks]
        # 002 Eq. (9) OR precedence and Eq. (16) alternatives (symmetric), where a product has them.
        self._pred_any = [bits(t.after_any) for t in tasks]
        self._excl = [bits(t.exclusive_with) for t in tasks]
        for i in range(n):
            for j in range(n):
                if self._excl[j] >> i & 1:
                    self._excl[i] |= 1 << j
        # 000 Sec. V, Case II: finish one module before the next (planner/modules.py), when asked for.
        try:
            self._modules_on = finish_modules(product, self.config)
        except ValueError as exc:
            raise PlannerError(f"rhc-v1: {exc}") from exc
        self._modmask, self._modmasks = module_masks(product)
        self._modules_on = self._modules_on and len(self._modmasks) > 1
        self._simple = not any(self._pred_any) and not any(self._excl) and not self._modules_on
        self._full = (1 << n) - 1
        # Positions by index: 0..n-1 are the tasks; stand-by and current positions are appended.
        self._pos: list[Vec3] = []
        self._pidx: dict[Vec3, int] = {}
        self._cost: tuple[list[list[float]], list[list[float]]] = ([], [])
        self._sorted: tuple[list[list[int]], list[list[int]]] = ([], [])
        for p in self._P:
            self._add_position(p, force_new=True)
        self._hpred: dict[tuple[int, int, int], int] = {}
        self._state_t = 0.0
        self._blocked: set[tuple[int, int]] = set()
        self.nodes = 0

    # --- precomputation -----------------------------------------------------------------

    def _add_position(self, p: Vec3, force_new: bool = False) -> int:
        """Index of position ``p``, computing its cost rows and cost-sorted task lists once."""
        if not force_new:
            idx = self._pidx.get(p)
            if idx is not None:
                return idx
        if len(self._pos) > _CACHE_LIMIT:
            self._trim_caches()
        idx = len(self._pos)
        self._pos.append(p)
        self._pidx.setdefault(p, idx)
        for w in (HUMAN, ROBOT):
            eff, ok = self._eff[w], self._ok[w]
            row = [math.dist(p, q) + eff[i] if ok[i] else INF for i, q in enumerate(self._P)]
            self._cost[w].append(row)
            self._sorted[w].append(sorted((i for i in range(self._n) if ok[i]), key=lambda i: (row[i], i)))
        return idx

    def _trim_caches(self) -> None:
        n = self._n
        del self._pos[n:]
        for w in (HUMAN, ROBOT):
            del self._cost[w][n:]
            del self._sorted[w][n:]
        self._pidx = {p: i for i, p in enumerate(self._pos)}
        self._hpred.clear()

    def _mask(self, ids) -> int:
        m = 0
        for tid in ids:
            m |= 1 << self.product.index(tid)
        return m

    def _after_human(self, i: int, done: int, r: int) -> int:
        """Position index of the human's stand-by after task ``i`` (000 Eq. 16, 18)."""
        if self._trivial_predictor:
            return i
        key = (i, done, r)
        idx = self._hpred.get(key)
        if idx is None:
            ids = self._ids
            done_ids = frozenset(ids[j] for j in range(self._n) if done >> j & 1)
            hyp = CellState(
                t=self._state_t,
                done=done_ids,
                remaining=tuple(t for t in ids if t not in done_ids),
                workers={"human": WorkerState(True, self._P[i], ids[i]), "robot": WorkerState(False, self._pos[r])},
            )
            pred = self.predictor.predict(hyp, ids[i], self.product)
            idx = self._add_position(tuple(float(c) for c in pred.position))  # type: ignore[arg-type]
            self._hpred[key] = idx
        return idx

    # --- exact search ---------------------------------------------------------------------

    def _ready(self, i: int, done: int, taken: int) -> bool:
        """000 Eq. (7) precedence on ``done``; 002 OR precedence and alternatives against ``taken``;
        the module rule of 000 Case II against ``taken``."""
        if self._pred[i] & ~done:
            return False
        if self._simple:
            return True
        if self._pred_any[i] and not self._pred_any[i] & done:
            return False
        if self._modules_on and not module_allows_mask(self._modmask[i], self._modmasks, taken):
            return False
        return not self._excl[i] & taken

    def _available(self, done: int, rem: int) -> list[int]:
        if not self._simple:
            return [i for i in range(self._n) if rem >> i & 1 and self._ready(i, done, done)]
        pred = self._pred
        out = []
        i = 0
        while rem:
            if rem & 1 and not pred[i] & ~done:
                out.append(i)
            rem >>= 1
            i += 1
        return out

    def _solve(self, done: int, h: int, r: int, k: int, memo: dict) -> tuple[float, int, int, tuple | None]:
        """Minimum cost of ``k`` more steps from (done, h, r): (cost, worker, task, child key)."""
        key = (done, h, r, k)
        hit = memo.get(key)
        if hit is not None:
            return hit
        self.nodes += 1
        rem = self._full & ~done
        pred = self._pred
        simple = self._simple
        if k == 1:
            # Last step: the first available task in each worker's cost-sorted list.
            best = (INF, -1, -1, None)
            for w, pos in ((HUMAN, h), (ROBOT, r)):
                row = self._cost[w][pos]
                for i in self._sorted[w][pos]:
                    if rem >> i & 1 and (not pred[i] & ~done if simple else self._ready(i, done, done)):
                        c = row[i]
                        if c < best[0] or (c == best[0] and (i, w) < (best[2], best[1])):
                            best = (c, w, i, None)
                        break
            if best[1] < 0:
                best = (0.0, -1, -1, None)  # nothing feasible: the sequence ends here
            memo[key] = best
            return best
        best = (INF, -1, -1, None)
        ch, cr = self._cost[HUMAN][h], self._cost[ROBOT][r]
        for i in self._available(done, rem):
            nd = done | 1 << i
            last = nd == self._full
            c = ch[i]
            if c < INF:
                if last:
                    tot, child = c, None
                else:
                    nh = self._after_human(i, done, r)
                    sub = self._solve(nd, nh, r, k - 1, memo)
                    tot, child = c + sub[0], (nd, nh, r, k - 1)
                if tot < best[0]:
                    best = (tot, HUMAN, i, child)
            c = cr[i]
            if c < INF:
                if last:
                    tot, child = c, None
                else:
                    sub = self._solve(nd, h, i, k - 1, memo)
                    tot, child = c + sub[0], (nd, h, i, k - 1)
                if tot < best[0]:
                    best = (tot, ROBOT, i, child)
        if best[1] < 0:
            best = (0.0, -1, -1, None)
        memo[key] = best
        return best

    def _plan(self, done_now: int, done_plan: int, rem: int, h: int, r: int, workers: tuple[int, ...],
              busy: list[_Busy]) -> tuple[float, list[tuple[int, int, Vec3 | None]], float]:
        """Best N-step plan whose first step goes to one of ``workers``.

        Returns (total cost, [(worker, task, predicted human after it or None)...], first-step cost);
        an empty list when no first step is feasible.
        """
        k = min(self.horizon, bin(rem).count("1"))
        memo: dict = {}
        best = (INF, -1, -1, None, INF)
        for i in range(self._n):
            # First step: precedence on what is finished now; alternatives also against tasks in progress.
            if not rem >> i & 1 or not self._ready(i, done_now, done_plan):
                continue
            nd = done_plan | 1 << i
            for w in workers:
                c = self._cost[w][h if w == HUMAN else r][i]
                if c == INF or (i, w) in self._blocked or not self._safe(w, i, busy):
                    continue
                nh, nr = (self._after_human(i, done_plan, r), r) if w == HUMAN else (h, i)
                if k > 1 and nd != self._full:
                    sub = self._solve(nd, nh, nr, k - 1, memo)
                    tot, child = c + sub[0], (nd, nh, nr, k - 1)
                else:
                    tot, child = c, None
                if tot < best[0]:
                    best = (tot, w, i, child, c)
        if best[1] < 0:
            return INF, [], INF
        steps: list[tuple[int, int, Vec3 | None]] = []
        w, i, child = best[1], best[2], best[3]
        prev = (done_plan, h, r)
        while w >= 0:
            hp = self._pos[self._after_human(i, prev[0], prev[2])] if w == HUMAN else None
            steps.append((w, i, hp))
            if child is None:
                break
            prev = child[:3]
            _, w, i, child = memo[child]
        return best[0], steps, best[4]

    def _safe(self, w: int, i: int, busy: list[_Busy]) -> bool:
        """001 Eq. (1): the human's safety range in force between the new task and a busy worker's task."""
        tasks = self.product.tasks
        return rules.clear_of(self.product, _WORKER_NAMES[w], tasks[i],
                              [(_WORKER_NAMES[b.worker], tasks[b.task]) for b in busy])

    # --- the planner contract -----------------------------------------------------------

    def decide(self, state: CellState) -> Decision:
        product = self.product
        self._state_t = state.t
        self.nodes = 0
        # Pairings the cell refuses after repeated failures (planner.rules.FailureCap): never a first step.
        self._blocked = {(product.index(t), _WORKER_NAMES.index(w)) for t, w in state.blocked if t in product._index}
        sequential = product.cell.mode == "sequential"
        done_now = self._mask(state.done)
        rem = self._mask(state.remaining)
        in_prog = self._mask(t for t in state.in_progress if t in product._index)
        hw, rw = state.workers["human"], state.workers["robot"]
        # q_t^h: the round's predicted stand-by when the twin supplies one, else the measured hand.
        h_now = state.predicted_human if (state.predicted_human is not None and not hw.busy) else hw.position
        h = self._add_position(tuple(float(c) for c in h_now))  # type: ignore[arg-type]
        r = self._add_position(tuple(float(c) for c in rw.position))  # type: ignore[arg-type]
        free = [w for w in (HUMAN, ROBOT) if not state.workers[_WORKER_NAMES[w]].busy]
        if not free or not rem:
            return Decision(())
        if sequential:
            cost, steps, first_cost = self._plan(done_now, done_now | in_prog, rem, h, r, tuple(free), [])
            if not steps:
                return Decision((), note="no feasible step")
            return self._decision([steps[0]], steps, cost, first_cost)

        busy = [_Busy(w, product.index(state.workers[_WORKER_NAMES[w]].task))
                for w in (HUMAN, ROBOT)
                if state.workers[_WORKER_NAMES[w]].busy and state.workers[_WORKER_NAMES[w]].task in product._index]
        dispatched: list[tuple[int, int, Vec3 | None]] = []
        first_plan: tuple[float, list, float] | None = None
        todo = list(free)
        while todo:
            cost, steps, first_cost = self._plan(done_now, done_now | in_prog, rem, h, r, tuple(todo), busy)
            if not steps:
                break
            if first_plan is None:
                first_plan = (cost, steps, first_cost)
            w, i, _ = steps[0]
            dispatched.append(steps[0])
            todo.remove(w)
            busy.append(_Busy(w, i))
            rem &= ~(1 << i)
            in_prog |= 1 << i
            if w == HUMAN:
                h = i
            else:
                r = i
        if first_plan is None:
            return Decision((), note="no feasible safe step for the free worker(s)")
        return self._decision(dispatched, first_plan[1], first_plan[0], first_plan[2])

    def _decision(self, dispatched, plan, cost: float, first_cost: float) -> Decision:
        ids = self._ids
        assignments = tuple(Assignment(ids[i], _WORKER_NAMES[w]) for w, i, _ in dispatched)  # type: ignore[arg-type]
        sent = {(w, i) for w, i, _ in dispatched}
        preview = tuple(Assignment(ids[i], _WORKER_NAMES[w]) for w, i, _ in plan  # type: ignore[arg-type]
                        if (w, i) not in sent)
        predicted = next((hp for w, _, hp in dispatched if w == HUMAN), None)
        return Decision(
            assignments,
            preview=preview,
            predicted_human=predicted,
            cost=float(cost),
            scores={"first_step_cost": float(first_cost), "horizon": float(len(plan)), "nodes": float(self.nodes)},
        )
