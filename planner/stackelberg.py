"""Stackelberg human-leader / cobot-follower planner and the non-game baseline (001).

``stackelberg-v1`` builds, in every round, the game of 001 Sec. 3.2: the
human's action set A_h and the cobot's A_c, the utilities U_h (Eq. 4-8) and
U_c (Eq. 9-11) for every joint action, and the leader/follower equilibrium
of steps 1-3 (Eq. 2-3). ``nongame-v1`` lets each side maximise its own
utility over all joint actions, Eq. (21)-(24), and combines the two picks.

Readings of the paper (where it leaves things open):

* Actions. A free worker may remove any available task it is allowed to do
  (the cobot: normal screws only, ``robot_able``, and inside
  ``cell.working_range``, an annulus around the base measured in the table
  plane, 001 Fig. 1), or stand by. A worker with nothing left it may ever do
  has the single action *end*; a busy worker has the single action
  *continue* (the evaluator and the twin never interrupt a running task).
* States (Table 1) and continuity (Tables 3-4, "from" column to "to" row).
  A free worker is in standby (it waits for its next job), so its actions
  move it from ``sta`` to ``mov`` (target elsewhere), ``rep`` (cobot, target
  within ``rep_radius``: fine-tuning only), ``dis`` (target where it stands),
  ``sta`` (stand by) or ``end``. A busy worker stays in ``mov`` or ``dis``.
  A free worker whose tool already sits on an available task (001 Case 4:
  "the cobot is disassembling S2", modelled by starting the cobot there) is
  in ``dis`` on it: continuing scores ``dis -> dis``, leaving it
  ``dis -> mov``, and the other worker may not take that task. Transitions
  the tables leave blank score -1 (like abandoning).
* Distances. D_{h-i/c-j} is the distance between the positions where the two
  will work (or stand); D_{h-i}, D_{c-j} the travel to the target (0 for
  standby/continue/end). Each min-max normalisation is over the whole action
  set (Eq. 4, 5, 10); a set with max = min gives 0.
* Penalties. Eq. (6) applies to every non-rusted task the human takes; Eq.
  (7) takes U_{c-state} of the cobot's action in the same joint action, so a
  human choice that leaves the cobot idle (``sta -> sta``, -1) is penalised.
* Constraint 1 (separation above SR1/SR2 of Eq. 1) is imposed on joint
  actions in which *both* work (task or continue): the human's safety range
  is SR2 while on a rusted screw, SR1 otherwise. A joint action with an idle
  member is always admissible, so an equilibrium always exists.
* Giving up. With ``config["give_up"] = True`` both workers may stand by
  while the cell is idle; the evaluator then records a stalled run -- the
  "incomplete disassembly" of 001 Sec. 5.2.2.2. By default (False) that
  joint action is excluded whenever another one is admissible.
* Sequential cells (one worker at a time): only joint actions in which
  exactly one worker works are admissible, and that worker's task is the one
  assignment of the round.
* Non-game (Eq. 23-24): each side maximises its own utility "regardless of
  the other's action" (Sec. 5.1.2), so constraint 1 is not imposed and the
  cobot may end up inside the human's safety range (Table 7); the safety
  *utilities* still count. If both pick the same task, the human keeps it and
  the cobot takes its best action among the others. Where the two picks would
  leave an idle cell idle, or give a sequential cell two tasks, the human's
  own joint action (a_{h-k}, a_{c-k}) is used instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import compress
from typing import Any

import numpy as np

from planner import rules
from planner.base import NotApplicable, PlannerBase
from planner.config_keys import Key, PlannerConfigError
from planner.domain import (
    Assignment,
    CellSpec,
    CellState,
    Decision,
    Product,
    Task,
    Vec3,
)

# 001 Table 9, solution n.1 (the smallest T of the paper's front): the default weights.
DEFAULT_WEIGHTS: dict[str, tuple[float, ...]] = {
    "w_h": (0.209, 0.309, 0.336, 0.146),
    "w_c": (0.180, 0.230, 0.590),
}

# Memoised round geometries per planner instance (see ``StackelbergPlanner.geometry``).
CACHE_SIZE = 50_000

# 001 Table 3: U_{h-state}, keyed (from, to). Missing pairs cannot occur here.
HUMAN_STATE: dict[tuple[str, str], float] = {
    ("mov", "mov"): 0.0, ("sta", "mov"): 1.0, ("dis", "mov"): -1.0,
    ("sta", "sta"): -1.0,
    ("sta", "dis"): 1.0, ("dis", "dis"): 1.0,
    ("mov", "end"): 0.0, ("sta", "end"): 0.0, ("dis", "end"): -1.0, ("end", "end"): 0.0,
}

# 001 Table 4: U_{c-state}, keyed (from, to).
COBOT_STATE: dict[tuple[str, str], float] = {
    ("mov", "mov"): 0.0, ("sta", "mov"): 1.0, ("dis", "mov"): -1.0, ("rep", "mov"): -0.5,
    ("sta", "sta"): -1.0,
    ("sta", "dis"): 1.0, ("dis", "dis"): 1.0,
    ("sta", "rep"): 1.0, ("rep", "rep"): 0.5,
    ("mov", "end"): 0.0, ("sta", "end"): 0.0, ("dis", "end"): -1.0, ("rep", "end"): -0.5, ("end", "end"): 0.0,
}


def _state(table: Mapping[tuple[str, str], float], now: str, to: str) -> float:
    """Tables 3-4; a transition the tables leave blank (e.g. ``dis -> sta``) scores -1, as abandoning does."""
    return table.get((now, to), -1.0)


@dataclass(frozen=True, slots=True)
class Action:
    """One worker's action in a round: ``kind`` is task, standby, continue or end."""

    kind: str
    task: str | None
    position: Vec3
    travel: float
    state: float
    rusted: bool = False

    @property
    def works(self) -> bool:
        return self.kind in ("task", "continue")


@dataclass(frozen=True)
class Game:
    """The round's normal-form game: actions and utility matrices (rows human, columns cobot)."""

    human: tuple[Action, ...]
    cobot: tuple[Action, ...]
    u_h: np.ndarray
    u_c: np.ndarray
    u_h_nongame: np.ndarray
    admissible: np.ndarray
    distance: np.ndarray
    # (i, j) pairs the cell's rules forbid whatever the distance: one task, one worker; AND/OR alternatives.
    exclusive: np.ndarray | None = None


def parse_weights(config: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``config["weights"] = {"w_h": [4], "w_c": [3]}``, each non-negative and summing to 1."""
    raw = config.get("weights") or {}
    unknown = sorted(set(raw) - set(DEFAULT_WEIGHTS))
    if unknown:
        raise ValueError(f"weights.{unknown[0]}: unknown key (expected w_h, w_c)")
    out = []
    for name, n in (("w_h", 4), ("w_c", 3)):
        v = raw.get(name, DEFAULT_WEIGHTS[name])
        numbers = isinstance(v, (list, tuple, np.ndarray)) and all(
            isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in v)
        if not numbers or len(v) != n:
            raise ValueError(f"weights.{name}: expected {n} non-negative numbers, got {v!r}")
        w = np.asarray(v, dtype=float)
        vals = w.tolist()  # plain floats: two comparisons per weight cost less than numpy's reductions
        if not all(math.isfinite(x) for x in vals) or any(x < -1e-9 for x in vals):
            raise ValueError(f"weights.{name}: expected {n} non-negative numbers, got {v!r}")
        if abs(w.sum() - 1.0) > 1e-6:
            raise ValueError(f"weights.{name}: must sum to 1 (001 Eq. 8/11), got {w.sum():.6f}")
        out.append(w)
    return out[0], out[1]


def _minmax(x: np.ndarray) -> np.ndarray:
    lo, hi = np.minimum.reduce(x, axis=None), np.maximum.reduce(x, axis=None)  # x.min(), x.max() without the wrappers
    if hi - lo < 1e-12:
        return np.zeros_like(x)
    return (x - lo) / (hi - lo)


@dataclass(frozen=True)
class Geometry:
    """The weight-free part of a round's game: actions, normalised terms and admissibility.

    It depends only on the cell state, so a planner can reuse it across
    episodes that differ only in their weights (the PSO-Pareto inner loop).
    """

    human: tuple[Action, ...]
    cobot: tuple[Action, ...]
    distance: np.ndarray
    u_safety: np.ndarray
    h_eff: np.ndarray
    c_eff: np.ndarray
    h_state: np.ndarray
    c_state: np.ndarray
    penalty: np.ndarray
    admissible: np.ndarray
    progress: np.ndarray
    admissible_progress: np.ndarray
    exclusive: np.ndarray | None = None

    def game(self, w_h: np.ndarray, w_c: np.ndarray, *, allow_idle: bool = True) -> Game:
        """Weighted utilities, 001 Eq. (8), (11), (21)."""
        u_h_ng = w_h[0] * self.u_safety + (w_h[1] * self.h_eff + w_h[2] * self.h_state)[:, None]   # Eq. (21)
        u_h = u_h_ng + w_h[3] * self.penalty                                                     # Eq. (8)
        u_c = w_c[0] * self.u_safety + (w_c[1] * self.c_eff + w_c[2] * self.c_state)[None, :]    # Eq. (11)
        ok = self.admissible if allow_idle else self.admissible_progress
        return Game(self.human, self.cobot, u_h, u_c, u_h_ng, ok, self.distance, self.exclusive)

    def solve(self, w_h: np.ndarray, w_c: np.ndarray, *, allow_idle: bool = True) -> tuple[int, int, float, float]:
        """``stackelberg(self.game(...))`` without building the utility matrices: (i', j', U_h, U_c).

        The same arithmetic in the same order on the same doubles (Python floats and numpy's element-wise
        ufuncs round alike), over the admissible cells only, so the result and its ties are bit for bit
        those of :func:`stackelberg`; a round's game is a few dozen cells, too few for numpy to pay off.
        The weights are finite (:func:`parse_weights`).
        """
        rows, c_eff, c_state = self._terms_idle if allow_idle else self._terms_progress
        h0, h1, h2, h3 = _floats(w_h, 4)
        c0, c1, c2 = _floats(w_c, 3)
        if len(rows) == 1:  # a busy human: one row, the cobot's terms are needed once each
            i, cols, us, pen, h_e, h_s = rows[0]
            j = -1
            u_c = -math.inf
            for k in cols:                                                   # step 1: j'_i, ties to the lower j
                u = c0 * us[k] + (c1 * c_eff[k] + c2 * c_state[k])           # 001 Eq. (11)
                if u > u_c:
                    u_c = u
                    j = k
            return i, j, (h0 * us[j] + (h1 * h_e + h2 * h_s)) + h3 * pen[j], u_c   # 001 Eq. (8)
        col = [c1 * e + c2 * st for e, st in zip(c_eff, c_state)]  # noqa: B905 - one per action; 001 Eq. (11)
        best_i = best_j = -1
        best_h = best_c = -math.inf
        for i, cols, us, pen, h_e, h_s in rows:
            j = -1
            u_c = -math.inf
            for k in cols:                                                   # step 1: j'_i, ties to the lower j
                u = c0 * us[k] + col[k]                                      # 001 Eq. (11)
                if u > u_c:
                    u_c = u
                    j = k
            u_h = (h0 * us[j] + (h1 * h_e + h2 * h_s)) + h3 * pen[j]         # 001 Eq. (8)
            if u_h > best_h:                                                 # step 2: i', ties to the lower i
                best_i, best_j, best_h, best_c = i, j, u_h, u_c
        if best_i < 0:
            raise RuntimeError("no admissible joint action")
        return best_i, best_j, best_h, best_c

    @cached_property
    def _picks(self) -> dict[tuple[int, int], tuple]:
        """The planner's memo of the weight-free part of each decision taken on this geometry."""
        return {}

    @cached_property
    def _terms_idle(self) -> tuple[tuple[tuple, ...], list[float], list[float]]:
        """For :meth:`solve` with idle joint actions: the rows that have an admissible column, each as (i,
        admissible columns, U_safety row, penalty row, h_eff, h_state), and the cobot's terms."""
        return self._rows_of(self.admissible)

    @cached_property
    def _terms_progress(self) -> tuple[tuple[tuple, ...], list[float], list[float]]:
        """:attr:`_terms_idle` for the joint actions in which somebody works."""
        return self._rows_of(self.admissible_progress)

    @cached_property
    def _lists(self) -> tuple[list, list, list[float], list[float], list[float], list[float]]:
        return (self.u_safety.tolist(), self.penalty.tolist(), self.h_eff.tolist(), self.h_state.tolist(),
                self.c_eff.tolist(), self.c_state.tolist())

    def _rows_of(self, ok: np.ndarray) -> tuple[tuple[tuple, ...], list[float], list[float]]:
        us, pen, h_eff, h_state, c_eff, c_state = self._lists
        columns = range(ok.shape[1])
        rows = []
        for i, flags in enumerate(ok.tolist()):
            cols = tuple(compress(columns, flags))
            if cols:
                rows.append((i, cols, us[i], pen[i], h_eff[i], h_state[i]))
        return tuple(rows), c_eff, c_state


def _floats(w: Sequence[float] | np.ndarray, n: int) -> list[float]:
    """The first ``n`` weights as Python floats (the same doubles)."""
    if isinstance(w, np.ndarray):
        v = w.tolist()
        return v if len(v) == n else v[:n]
    return [float(x) for x in w[:n]]


def build_geometry(
    human: Sequence[Action],
    cobot: Sequence[Action],
    cell: CellSpec,
    *,
    sequential: bool = False,
    separation: bool = True,
    conflict: Callable[[str, str], bool] | None = None,
) -> Geometry:
    """Normalised utility terms (001 Eq. 4-7, 9-10, Tables 3-4) and constraint 1 for every joint action.

    ``conflict(human_task, cobot_task)``: the two may not be started together (e.g. AND/OR alternatives,
    ``planner.rules.exclusive``); such joint actions are not admissible.
    """
    # Per action: x, y, z, travel, state, is-task, works, rusted.
    H = np.array([(*a.position, a.travel, a.state, a.kind == "task", a.works, a.rusted) for a in human], float)
    C = np.array([(*a.position, a.travel, a.state, a.kind == "task", a.works, a.rusted) for a in cobot], float)
    diff = H[:, None, :3] - C[None, :, :3]
    d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    u_safety = _minmax(d)                                             # 001 Eq. (4) = Eq. (9)
    h_eff = -_minmax(H[:, 3])                                         # 001 Eq. (5)
    c_eff = -_minmax(C[:, 3])                                         # 001 Eq. (10)
    s_h, s_c = H[:, 4], C[:, 4]                                       # 001 Tables 3-4
    task_h, task_c = H[:, 5] > 0, C[:, 5] > 0
    works_h, works_c = H[:, 6] > 0, C[:, 6] > 0
    pen1 = np.where(task_h & (H[:, 7] == 0), -1.0, 0.0)               # 001 Eq. (6)
    pen2 = np.minimum(s_c, 0.0)                                       # 001 Eq. (7)
    penalty = 0.5 * pen1[:, None] + 0.5 * pen2[None, :]               # 001 Eq. (8), last term
    if separation:
        # 001 Eq. (1): the range in force for the task the human works on or heads to (the rule book's).
        sr = np.array([rules.safety_range(cell, a if a.works else None) for a in human])
        ok = ~(works_h[:, None] & works_c[None, :]) | (d > sr[:, None])  # 001 Sec. 3.2 constraint 1
    else:
        ok = np.ones(d.shape, dtype=bool)
    cobot_tasks = {a.task: j for j, a in enumerate(cobot) if a.kind == "task"}
    excl = np.zeros(d.shape, dtype=bool)
    for i, a in enumerate(human):
        if a.kind == "task" and a.task in cobot_tasks:
            excl[i, cobot_tasks[a.task]] = True                       # one task, one worker
        if conflict is not None and a.kind == "task":
            for t, j in cobot_tasks.items():
                if conflict(a.task, t):
                    excl[i, j] = True                                 # 002 Eq. (16): not both alternatives
    ok &= ~excl
    if sequential:
        one = task_h[:, None] ^ task_c[None, :]
        ok &= one & ~(task_h[:, None] & works_c[None, :]) & ~(works_h[:, None] & task_c[None, :])
    progress = (task_h | works_h)[:, None] | (task_c | works_c)[None, :]
    ok_progress = ok & progress
    if not np.logical_or.reduce(ok_progress, axis=None):
        ok_progress = ok
    return Geometry(tuple(human), tuple(cobot), d, u_safety, h_eff, c_eff, s_h, s_c, penalty, ok, progress,
                    ok_progress, excl)


def build_game(
    human: Sequence[Action],
    cobot: Sequence[Action],
    w_h: np.ndarray,
    w_c: np.ndarray,
    cell: CellSpec,
    *,
    sequential: bool = False,
    allow_idle: bool = True,
    separation: bool = True,
) -> Game:
    """Utilities of every joint action (001 Eq. 4-11, 21) and which joint actions are admissible."""
    geo = build_geometry(human, cobot, cell, sequential=sequential, separation=separation)
    return geo.game(np.asarray(w_h, float), np.asarray(w_c, float), allow_idle=allow_idle)


def stackelberg(game: Game) -> tuple[int, int, np.ndarray]:
    """001 Sec. 3.2 steps 1-3: follower best responses, then the leader's best; ties go to the lower index.

    Returns ``(i', j'_{i'}, responses)`` where ``responses[i]`` is the cobot's best
    response j'_i to the human's action i (-1 where i has no admissible response).
    """
    ok = game.admissible
    u_c = np.where(ok, game.u_c, -np.inf)
    resp = np.argmax(u_c, axis=1)                                     # step 1
    has = ok[np.arange(len(resp)), resp]
    resp = np.where(has, resp, -1)
    lead = np.where(has, game.u_h[np.arange(len(resp)), np.maximum(resp, 0)], -np.inf)
    if not np.any(has):
        raise RuntimeError("no admissible joint action")
    i = int(np.argmax(lead))                                          # step 2
    return i, int(resp[i]), resp                                      # step 3: Eq. (2)-(3)


def nongame(game: Game, *, sequential: bool = False, idle_cell: bool = False) -> tuple[int, int]:
    """001 Eq. (23)-(24): each side's own argmax over joint actions; the pair (a_{h-k}, a_{c-l})."""
    ok = game.admissible
    if not np.any(ok):
        raise RuntimeError("no admissible joint action")
    uh = np.where(ok, game.u_h_nongame, -np.inf)
    k, c_k = (int(x) for x in np.unravel_index(int(np.argmax(uh)), uh.shape))   # Eq. (23)
    uc = np.where(ok, game.u_c, -np.inf)
    ah = game.human[k]
    if ah.kind == "task":
        # Each side maximises its own utility, but the cell's rules still hold: not the human's task, nor
        # its AND/OR alternative (002 Eq. 16).
        clash = np.array([a.kind == "task" and a.task == ah.task for a in game.cobot])
        if game.exclusive is not None:
            clash |= game.exclusive[k]
        uc[:, clash] = -np.inf
    if not np.any(np.isfinite(uc)):
        return k, c_k
    l_ = int(np.unravel_index(int(np.argmax(uc)), uc.shape)[1])                 # Eq. (24)
    n_tasks = (ah.kind == "task") + (game.cobot[l_].kind == "task")
    if (sequential and n_tasks != 1) or (idle_cell and n_tasks == 0):
        return k, c_k
    return k, l_


class StackelbergPlanner(PlannerBase):
    """``stackelberg-v1``: human leader, cobot follower (001 Sec. 3); see the module docstring.

    Configuration: ``weights`` (``{"w_h": [4], "w_c": [3]}``, default 001 Table 9
    n.1), ``give_up`` (default False), ``rep_radius`` in m (default 0.01).
    """

    id = "stackelberg-v1"
    separation = True
    config_keys = (
        Key("weights", "table", None, help='001 Eq. 8/11 weights {"w_h": [4 numbers], "w_c": [3 numbers]}, each '
            "summing to 1 (default 001 Table 9 n.1)", nullable=True),
        Key("give_up", "bool", False, help="both workers may stand by when every action is too close"),
        Key("rep_radius", "float", 0.01, 0.0, 1.0, "m: repositioning moves within this radius"),
    )

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        super().reset(product, config)
        try:
            self.w_h, self.w_c = parse_weights(self.config)
        except ValueError as exc:
            raise PlannerConfigError(f"-P {exc} ({self.id})") from None
        self.give_up = bool(self.config.get("give_up", False))
        rep_radius = float(self.config.get("rep_radius", 0.01))
        # The geometry cache survives a reset with the same product (new weights only).
        if getattr(self, "_cache_for", None) != (id(product), rep_radius):
            self._cache: dict[tuple, Geometry] = {}
            self._cache_for = (id(product), rep_radius)
            self._cache_product = product  # keeps id(product) from being reused while cached
        self.rep_radius = rep_radius
        cell = product.cell
        tab = rules.tables(product)
        if tab is not None:  # the rule book's ability table: may_do per task, computed once per product
            self._cobot_ok = {tid: p is None for tid, p in zip(tab.ids, tab.ability["robot"], strict=True)}
            self._human_ok = {tid: p is None for tid, p in zip(tab.ids, tab.ability["human"], strict=True)}
        else:
            self._cobot_ok = {t.id: rules.may_do("robot", t, cell) for t in product.tasks}
            self._human_ok = {t.id: rules.may_do("human", t, cell) for t in product.tasks}
        nobody = [t.id for t in product.tasks if not self._cobot_ok[t.id] and not self._human_ok[t.id]]
        if nobody:
            raise NotApplicable(f"tasks {', '.join(nobody)} are hazardous for the human and outside the "
                                "cobot's abilities or working range")

    # --- action sets ------------------------------------------------------------------

    def _busy_action(self, worker: str, state: CellState) -> Action:
        ws = state.workers[worker]
        task = self.product.task(ws.task) if ws.task else None
        work = 0.0 if task is None else (task.human_time if worker == "human" else task.robot_time)
        moving = state.t < ws.free_at - work - 1e-9
        table = HUMAN_STATE if worker == "human" else COBOT_STATE
        now = "mov" if moving else "dis"
        # Where it works, as the rule book judges the separation (the twin reports the tool on its way there).
        where = task.position if task is not None else ws.position
        return Action("continue", ws.task, where, 0.0, table[(now, now)], rusted=bool(task and task.rusted))

    def _engaged(self, worker: str, state: CellState, pool: list[Task]) -> str | None:
        """An available task the free worker's tool already sits on (it is disassembling it)."""
        here = state.workers[worker].position
        allowed = self._human_ok if worker == "human" else self._cobot_ok
        for t in pool:
            if allowed[t.id] and math.dist(here, t.position) < 1e-9:
                return t.id
        return None

    def _free_actions(self, worker: str, state: CellState, pool: list[Task], reserved: str | None) -> list[Action]:
        ws = state.workers[worker]
        here = ws.position
        allowed = self._human_ok if worker == "human" else self._cobot_ok
        table = HUMAN_STATE if worker == "human" else COBOT_STATE
        engaged = self._engaged(worker, state, pool)
        now = "dis" if engaged else "sta"
        if not any(allowed[tid] for tid in state.remaining):
            return [Action("end", None, here, 0.0, _state(table, now, "end"))]
        out = []
        for t in pool:
            if not allowed[t.id] or t.id == reserved:
                continue
            d = math.dist(here, t.position)
            if d < 1e-9:
                to = "dis"
            elif worker == "robot" and d <= self.rep_radius:
                to = "rep"
            else:
                to = "mov"
            out.append(Action("task", t.id, t.position, d, _state(table, now, to), rusted=t.rusted))
        out.append(Action("standby", None, here, 0.0, _state(table, now, "sta")))
        return out

    def _key(self, state: CellState) -> tuple:
        parts: list[Any] = [state.done, state.remaining, state.blocked]
        for w in ("human", "robot"):
            ws = state.workers[w]
            moving = False
            if ws.busy and ws.task:
                t = self.product.task(ws.task)
                moving = state.t < ws.free_at - (t.human_time if w == "human" else t.robot_time) - 1e-9
            parts.append((ws.busy, ws.position, ws.task, moving))
        return tuple(parts)

    def geometry(self, state: CellState) -> Geometry:
        """The weight-free part of the round's game, memoised on the cell state."""
        key = self._key(state)
        geo = self._cache.get(key)
        if geo is None:
            geo = self._build_geometry(state)
            if len(self._cache) >= CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = geo
        return geo

    def game(self, state: CellState) -> Game:
        """The round's game (exposed for tests and reports)."""
        both_free = not state.workers["human"].busy and not state.workers["robot"].busy
        self._idle_cell = both_free and not self.give_up
        return self.geometry(state).game(self.w_h, self.w_c, allow_idle=self.give_up or not both_free)

    def _build_geometry(self, state: CellState) -> Geometry:
        pool = rules.available_now(self.product, state)
        pool = {w: [t for t in pool if (t.id, w) not in state.blocked] for w in ("human", "robot")}
        acts = {}
        for w, other in (("human", "robot"), ("robot", "human")):
            if state.workers[w].busy:
                acts[w] = [self._busy_action(w, state)]
            else:
                reserved = None if state.workers[other].busy else self._engaged(other, state, pool[other])
                acts[w] = self._free_actions(w, state, pool[w], reserved)
        product = self.product
        conflict = (lambda a, b: rules.exclusive(product.task(a), product.task(b))) if product.has_alternatives else None
        return build_geometry(acts["human"], acts["robot"], product.cell,
                              sequential=product.cell.mode == "sequential", separation=self.separation,
                              conflict=conflict)

    def _solve(self, state: CellState) -> tuple[Geometry, int, int, float, float]:
        both_free = not state.workers["human"].busy and not state.workers["robot"].busy
        geo = self.geometry(state)
        i, j, u_h, u_c = geo.solve(self.w_h, self.w_c, allow_idle=self.give_up or not both_free)
        return geo, i, j, u_h, u_c

    def decide(self, state: CellState) -> Decision:
        geo, i, j, u_h, u_c = self._solve(state)
        # What a joint action decides depends on the round's geometry only (whether a worker is busy is part of
        # its key), so it is worked out once per geometry and pick; the utilities are the weights'.
        pick = geo._picks.get((i, j))
        if pick is None:
            pick = geo._picks[(i, j)] = _pick(geo, i, j, state)
        assignments, predicted, d_hc, n_h, n_c, note = pick
        return Decision(
            assignments,
            predicted_human=predicted,
            cost=-u_h,
            scores={"u_h": u_h, "u_c": u_c, "d_hc_m": d_hc, "n_human_actions": n_h, "n_cobot_actions": n_c},
            note=note,
        )

    @classmethod
    def conformance_config(cls, product: Product, seed: int) -> dict:
        return {"weights": {k: list(v) for k, v in DEFAULT_WEIGHTS.items()}}


def _pick(geo: Geometry, i: int, j: int, state: CellState) -> tuple:
    """The weight-free part of a decision for the joint action (i, j): assignments, predicted human position,
    D_{h-i/c-j}, the action counts and the note."""
    ah, ac = geo.human[i], geo.cobot[j]
    out = []
    if ah.kind == "task" and not state.workers["human"].busy:
        out.append(Assignment(ah.task, "human"))
    if ac.kind == "task" and not state.workers["robot"].busy:
        out.append(Assignment(ac.task, "robot"))
    return (tuple(out), tuple(ah.position), float(geo.distance[i, j]), float(len(geo.human)), float(len(geo.cobot)),
            f"human {ah.kind} {ah.task or ''}, cobot {ac.kind} {ac.task or ''}".strip())


class NonGamePlanner(StackelbergPlanner):
    """``nongame-v1``: each side maximises its own utility, 001 Eq. (21)-(24)."""

    id = "nongame-v1"

    separation = False
    keeps_separation = False  # 001 Sec. 5.1.2: each side ignores the other; Table 7 case 4 breaches SR

    def _solve(self, state: CellState) -> tuple[Geometry, int, int, float, float]:
        g = self.game(state)
        i, j = nongame(g, sequential=self.product.cell.mode == "sequential", idle_cell=self._idle_cell)
        return self.geometry(state), i, j, float(g.u_h_nongame[i, j]), float(g.u_c[i, j])
