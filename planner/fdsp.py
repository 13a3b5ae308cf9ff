"""``fdsp-v1``: fuzzy self-evolving disassembly sequence re-planning (003).

The planner keeps, per product, an uncompressed feasibility tensor
``Fu[i, j, d]`` and confidence tensor ``Uu[i, j, d]`` (component ``i`` moved
in direction ``d`` relative to component ``j``), initialised from 003
Table 1, and re-plans after every removal attempt:

* contact matrix ``C`` and relation matrix ``R`` (003 Eq. 1-2): ``C`` marks
  the "Direct/Impossible" relations (the only kind with Contact = 1 in
  Table 1), ``R`` is ``C`` OR-ed over directions;
* layered candidate set (003 Sec. 4.1, Eq. 5): the components removable in
  one iteration form a layer; removability also honours the task's
  ``after`` precedence so products without contact data get their layers
  from ``after`` alone;
* Monte Carlo summation (003 Eq. 6) ``S = F + mu + 2 sigma`` over the
  components still present;
* penalty matrix and recursion stopper on failure (003 Sec. 4.3, Step 5),
  confidence update ``U * exp(0.01 / U)`` on failure (003 Eq. 7) and -10 %
  on a pass (003 Sec. 4.5);
* dual loop (003 Sec. 4.6): the inner loop is one episode (one product);
  the outer loop turns the episode's aggregates into the next episode's
  initial conditions with the steady-state matrices of 003 Eq. (8)-(9),
  kept in memory across ``reset`` calls and, with ``config["state_file"]``,
  in a JSON file so a fresh process continues from what was learned.

Readings of the paper chosen here (003 is silent or ambiguous):

* Compression: the compressed ``F[i, d]`` / ``U[i, d]`` are sums over the
  components still present (003 Sec. 3: "the sum of C1's feasibility when
  moved in X+ relative to other components"); removed components are
  "stripped from the source data" (Step 6).
* Eq. (6): each non-zero confidence entry ``u`` is read as a normal
  N(u, u) (mean = spread = the entry, so an absolutely certain 0 adds
  nothing); ``mu`` and ``sigma`` are the mean and standard deviation over
  ``mc_samples`` draws of their sum over the present components.
* Penalty (Sec. 4.3): on a failed removal of ``i`` in direction ``d`` the
  entries ``(i, j, d)`` for every present ``j`` and ``(k, j, :)`` for every
  present ``k`` in contact with ``i`` ("C2 and C5 will also be punished as
  C1") receive ``penalty_cost * Uu``. Penalising ``(k, i, :)`` instead would
  be lost as soon as ``i`` is removed, since compression skips removed parts.
  "Contact" is the symmetric relation matrix plus the contact-interference
  kinds (thread, perpendicular, parallel) plus ``after`` links. As in
  Eq. (9) only contact-interference entries (the "u-contacts") take
  penalties; the failed entry itself always takes at least its own share so
  a product without contact data still re-plans.
* Recursion stopper (Step 5): when, after the penalty, the failed
  (component, direction) would still be the first choice while another
  option exists, a temporary penalty closing the gap is stored for the next
  decision only.
* Confidence bounds: non-zero entries stay in ``[u_floor, u_max]`` =
  ``[0.001, 1.0]``; entries that start at 0 ("absolutely certain": free or
  impossible) stay 0, as 003 Sec. 4.5 says.
* Layers are strict by default (``strict_layers``): a component of a later
  layer is only proposed when every component of the earlier layers is
  removed or being removed, which is how 003 Tables 7-9 read ("different
  layers cannot be swappable"). With ``strict_layers=False`` any currently
  removable component may be chosen and the layer index only adds
  ``layer_weight`` per layer to its score.
* Workers: the robot attempts every task it may do; the human takes the
  tasks the robot may not do and, with ``config["handover_after"] = k``, a
  task after ``k`` robot failures in the episode. With
  ``config["handover_rate"] = r`` a task whose learned robot failure rate
  (across earlier episodes, from the state; one-sided 95 % Wilson lower
  bound) exceeds ``r`` goes to the human from the start. Both are off by default (pure robotic DSP as in 003).

Sec. 5.2's sequences are available from :meth:`FDSPPlanner.recommended`:
the mode sequence, the most feasible (lowest total F), the most confident
(lowest total U), the best overall (lowest total F*U) and the sequence the
steady-state matrices plan now.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrc_errors import UserError
from planner import rules
from planner.base import PlannerBase
from planner.config_keys import Key
from planner.modules import module_allows
from planner.domain import (
    CONTACT_KINDS,
    Assignment,
    CellState,
    Decision,
    Event,
    Product,
    TaskDone,
    TaskFailed,
)
from planner.rules import exclusive, unreachable

# 003 Table 1: removal relationship -> (contact, feasibility, confidence).
TABLE1: dict[str, tuple[int, float, float]] = {
    "free": (0, 0.0, 0.0),
    "thread": (0, 0.2, 0.1),
    "perpendicular": (0, 0.05, 0.01),
    "parallel": (0, 0.1, 0.05),
    "remote": (0, 0.3, 0.1),
    "impossible": (1, 1.0, 0.0),
}
# 003 Eq. (9): "components with contact interference (parallel, perpendicular or thread)".
U_CONTACT_KINDS = ("thread", "perpendicular", "parallel")
ALL_DIRECTIONS = ("x+", "x-", "y+", "y-", "z+", "z-")
STATE_FORMAT = "fdsp-state/1"

DEFAULTS: dict[str, Any] = {
    "penalty_cost": 0.1,     # 003 Table 4: penalty cost = 0.1
    "mc_samples": 32,        # chosen: Monte Carlo draws per decision (Eq. 6)
    "pass_factor": 0.9,      # 003 Sec. 4.5: -10 % confidence on a pass
    "u_floor": 0.001,        # chosen: lower bound of a non-zero confidence
    "u_max": 1.0,            # Table 1 scale: 1 = very uncertain
    "strict_layers": True,
    "layer_weight": 1.0,     # only with strict_layers = False
    "handover_after": None,  # None/0: pure robotic DSP (003)
    "handover_rate": None,
    "state_file": None,
    "learn": True,           # outer loop on (Eq. 8-9)
}


def wilson_lower(failures: np.ndarray, attempts: np.ndarray, z: float = 1.645) -> np.ndarray:
    """One-sided 95 % Wilson lower bound of the robot's failure rate (0 without attempts).

    Handing a task over only when even this bound exceeds ``handover_rate``
    keeps a few unlucky early failures from sending a good task to the human
    for good (once handed over, the robot no longer gathers evidence on it).
    """
    a = np.maximum(attempts.astype(float), 1.0)
    p = failures / a
    z2 = z * z
    lb = (p + z2 / (2 * a) - z * np.sqrt(p * (1 - p) / a + z2 / (4 * a * a))) / (1 + z2 / a)
    return np.where(attempts > 0, lb, 0.0)


class StateFileError(UserError, ValueError):
    """A state file that does not belong to this product or cannot be read."""


@dataclass(frozen=True)
class FuzzyModel:
    """Constant per-product matrices (003 Sec. 3)."""

    ids: tuple[str, ...]
    directions: tuple[str | None, ...]
    kind: np.ndarray          # (n, n, D) int index into CONTACT_KINDS
    C3: np.ndarray            # (n, n, D) bool: j blocks i in d (003 Eq. 1, reshaped)
    R: np.ndarray             # (n, n) bool (003 Eq. 2)
    F0: np.ndarray            # (n, n, D) Table 1 feasibility
    U0: np.ndarray            # (n, n, D) Table 1 confidence
    ucontact: np.ndarray      # (n, n, D) bool: thread / perpendicular / parallel
    contacting: np.ndarray    # (n, n) bool, symmetric, for penalties
    allowed: np.ndarray       # (n, D) bool: removal directions the part allows
    after: tuple[tuple[int, ...], ...]
    after_mat: np.ndarray     # (n, n) bool: j in after(i)
    any_mat: np.ndarray       # (n, n) bool: j in after_any(i) (002 OR precedence)
    layers: tuple[tuple[int, ...], ...]
    layer_of: np.ndarray      # (n,) int
    alternatives: bool = False  # any AND/OR alternative (002 exclusive_with)

    @property
    def C(self) -> np.ndarray:
        """The contact matrix of 003 Eq. (1): n x (n*D), block j holds C^j_{i d}."""
        n, _, D = self.C3.shape
        return self.C3.reshape(n, n * D).astype(int)


def product_directions(product: Product) -> tuple[str | None, ...]:
    """The product's removal directions; ``(None,)`` when it has no directional data."""
    if product.directions:
        return tuple(product.directions)
    used = {d for t in product.tasks for per in t.contacts.values() for d in per} | {
        d for t in product.tasks for d in t.directions}
    dirs = tuple(d for d in ALL_DIRECTIONS if d in used)
    return dirs or (None,)


def build_model(product: Product) -> FuzzyModel:
    """Contact, relation, feasibility and confidence matrices from the scenario's relations."""
    ids = product.ids
    dirs = product_directions(product)
    n, D = len(ids), len(dirs)
    col = {d: k for k, d in enumerate(dirs)}
    kind = np.zeros((n, n, D), dtype=np.int8)
    for i, t in enumerate(product.tasks):
        for other, per in t.contacts.items():
            j = product.index(other)
            for d, k in per.items():
                if d in col:
                    kind[i, j, col[d]] = CONTACT_KINDS.index(k)
    f_of = np.array([TABLE1[k][1] for k in CONTACT_KINDS])
    u_of = np.array([TABLE1[k][2] for k in CONTACT_KINDS])
    C3 = kind == CONTACT_KINDS.index("impossible")
    R = C3.any(axis=2)
    ucontact = np.isin(kind, [CONTACT_KINDS.index(k) for k in U_CONTACT_KINDS])
    after = tuple(tuple(product.index(a) for a in t.after) for t in product.tasks)
    linked = np.zeros((n, n), dtype=bool)
    any_mat = np.zeros((n, n), dtype=bool)
    for i, t in enumerate(product.tasks):
        linked[i, list(after[i])] = True
        any_mat[i, [product.index(a) for a in t.after_any]] = True
    rel = linked | any_mat
    contacting = R | R.T | ucontact.any(axis=2) | ucontact.any(axis=2).T | rel | rel.T
    np.fill_diagonal(contacting, False)
    allowed = np.ones((n, D), dtype=bool)
    for i, t in enumerate(product.tasks):
        if t.directions and dirs != (None,):
            allowed[i] = [d in t.directions for d in dirs]
    layers = layered_candidate_set(C3, allowed, linked, any_mat)
    layer_of = np.zeros(n, dtype=int)
    for h, layer in enumerate(layers):
        layer_of[list(layer)] = h
    return FuzzyModel(ids, dirs, kind, C3, R, f_of[kind], u_of[kind], ucontact, contacting, allowed, after,
                      linked, any_mat, layers, layer_of, any(t.exclusive_with for t in product.tasks))


def free_directions(C3: np.ndarray, allowed: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(n, D) bool: directions in which no present component blocks the part."""
    blocked = (C3 & present[None, :, None]).any(axis=1)
    return allowed & ~blocked


def precedence_ready(done: np.ndarray, after_mat: np.ndarray, any_mat: np.ndarray) -> np.ndarray:
    """(n,) bool: every ``after`` task done and, if any, one ``after_any`` task done (000 Eq. 7, 002 Eq. 9)."""
    ready = ~(after_mat & ~done[None, :]).any(axis=1)
    if any_mat.any():
        ready &= ~any_mat.any(axis=1) | (any_mat & done[None, :]).any(axis=1)
    return ready


def layered_candidate_set(C3: np.ndarray, allowed: np.ndarray, after_mat: np.ndarray,
                          any_mat: np.ndarray | None = None) -> tuple[tuple[int, ...], ...]:
    """003 Sec. 4.1, Eq. (5): peel off every removable component, layer by layer.

    A component is removable when one allowed direction is free of blockers
    among the components still present and its precedence (``after``, and
    one of ``after_any``) is in earlier layers. Components that never become
    removable (an interlocked contact description) form one last layer.
    """
    n = C3.shape[0]
    any_mat = np.zeros((n, n), dtype=bool) if any_mat is None else any_mat
    present = np.ones(n, dtype=bool)
    layers: list[tuple[int, ...]] = []
    while present.any():
        free = free_directions(C3, allowed, present).any(axis=1)
        ready = precedence_ready(~present, after_mat, any_mat)
        layer = tuple(i for i in range(n) if present[i] and free[i] and ready[i])
        if not layer:
            layer = tuple(i for i in range(n) if present[i])
        layers.append(layer)
        present[list(layer)] = False
    return tuple(layers)


@dataclass
class Learned:
    """Outer-loop state (003 Sec. 4.6 Steps 7-9, Sec. 5.1): what carries across products."""

    run_size: int
    F_store: np.ndarray
    total_aggregate_U: np.ndarray
    U_init: np.ndarray
    attempts: np.ndarray
    failures: np.ndarray
    sequences: dict[str, dict[str, Any]]
    failures_per_episode: list[int]

    @classmethod
    def initial(cls, model: FuzzyModel) -> Learned:
        n = len(model.ids)
        return cls(0, model.F0.copy(), np.zeros_like(model.U0), model.U0.copy(), np.zeros(n, dtype=int),
                   np.zeros(n, dtype=int), {}, [])

    def to_json(self, product: str, model: FuzzyModel) -> dict[str, Any]:
        return {
            "format": STATE_FORMAT,
            "product": product,
            "ids": list(model.ids),
            "directions": list(model.directions),
            "run_size": self.run_size,
            "F_store": self.F_store.tolist(),
            "total_aggregate_U": self.total_aggregate_U.tolist(),
            "U_init": self.U_init.tolist(),
            "attempts": self.attempts.tolist(),
            "failures": self.failures.tolist(),
            "sequences": self.sequences,
            "failures_per_episode": self.failures_per_episode,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any], model: FuzzyModel, label: str) -> Learned:
        if data.get("format") != STATE_FORMAT:
            raise StateFileError(f"{label}: format: expected {STATE_FORMAT!r}, got {data.get('format')!r}")
        if list(data.get("ids", [])) != list(model.ids):
            raise StateFileError(f"{label}: ids: state is for tasks {data.get('ids')}, product has {list(model.ids)}")
        if list(data.get("directions", [])) != list(model.directions):
            raise StateFileError(f"{label}: directions: state has {data.get('directions')}, "
                                 f"product has {list(model.directions)}")
        shape = model.F0.shape
        try:
            arrays = {k: np.asarray(data[k], dtype=float) for k in ("F_store", "total_aggregate_U", "U_init")}
            counts = {k: np.asarray(data[k], dtype=int) for k in ("attempts", "failures")}
            run_size = int(data["run_size"])
        except (KeyError, TypeError, ValueError) as exc:
            raise StateFileError(f"{label}: {exc.args[0] if exc.args else 'field'}: missing or malformed") from None
        for k, a in arrays.items():
            if a.shape != shape:
                raise StateFileError(f"{label}: {k}: expected shape {shape}, got {a.shape}")
        return cls(run_size, arrays["F_store"], arrays["total_aggregate_U"], arrays["U_init"], counts["attempts"],
                   counts["failures"], dict(data.get("sequences", {})),
                   [int(x) for x in data.get("failures_per_episode", [])])


def load_state(path: str | Path, product: Product, model: FuzzyModel | None = None) -> Learned:
    """Read a state file written by :meth:`FDSPPlanner.save_state`."""
    model = model or build_model(product)
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise StateFileError(f"{p}: file: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise StateFileError(f"{p}: file: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                             f"{exc.start})") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise StateFileError(f"{p}: json: {exc}") from None
    if not isinstance(data, dict):
        raise StateFileError(f"{p}: expected a JSON object")
    return Learned.from_json(data, model, str(p))


class FDSPPlanner(PlannerBase):
    """Fuzzy self-evolving disassembly re-planner of 003; see the module docstring."""

    id = "fdsp-v1"
    config_keys = (
        Key("penalty_cost", "float", 0.1, 0.0, 1e6, "003 Table 4 penalty cost"),
        Key("mc_samples", "int", 32, 1, 100_000, "Monte Carlo draws per decision (003 Eq. 6)"),
        Key("pass_factor", "float", 0.9, 0.0, 1.0, "confidence factor on a pass (003 Sec. 4.5)"),
        Key("u_floor", "float", 0.001, 0.0, 1.0, "lower bound of a non-zero confidence"),
        Key("u_max", "float", 1.0, 1e-6, 1.0, "upper bound of a confidence (Table 1 scale: 1 = very uncertain)"),
        Key("strict_layers", "bool", True, help="only the lowest layer of disassembly may be chosen"),
        Key("layer_weight", "float", 1.0, 0.0, 1e6, "weight of the layer in the score (strict_layers = false)"),
        Key("handover_after", "int", None, 0, 1_000_000, "hand a task to the human after N robot failures "
            "(null/0: off)", nullable=True),
        Key("handover_rate", "float", None, 0.0, 1.0, "hand over tasks whose learned failure rate exceeds this",
            nullable=True),
        Key("state_file", "str", None, help="JSON file of the learned state, read at reset, written after",
            nullable=True),
        Key("learn", "bool", True, help="the outer loop (003 Eq. 8-9) updates the learned state"),
    )

    def __init__(self) -> None:
        super().__init__()
        self.model: FuzzyModel | None = None
        self.learned: Learned | None = None

    # --- episode set-up ----------------------------------------------------------------

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        same = self.model is not None and self.product is not None and self.product.ids == product.ids \
            and self.product.name == product.name
        super().reset(product, config)
        self.cfg = {**DEFAULTS, **self.config}
        if not same:
            self.model = build_model(product)
            self.learned = None
        model = self.model
        assert model is not None
        state_file = self.cfg.get("state_file")
        if state_file and Path(state_file).exists():
            self.learned = load_state(state_file, product, model)
        if self.learned is None:
            self.learned = Learned.initial(model)
        n, D = len(model.ids), len(model.directions)
        lrn = self.learned
        self.Fu = lrn.F_store.copy()
        self.Uu = lrn.U_init.copy()
        self.P = np.zeros_like(self.Fu)
        self.stopper = np.zeros((n, D))
        self.fail_count = np.zeros(n, dtype=int)
        self.aggregate_U = np.zeros_like(self.Uu)
        self.present = np.ones(n, dtype=bool)
        self.done_mask = np.zeros(n, dtype=bool)
        self.pending: dict[str, tuple[int, int, str]] = {}
        self.sequence: list[tuple[str, str | None, str]] = []
        self.step_scores: list[tuple[float, float, float]] = []
        self.attempts_ep = np.zeros(n, dtype=int)
        self.failures_ep = np.zeros(n, dtype=int)
        self.handed: set[int] = set()
        self._refused: frozenset[tuple[str, str]] = frozenset()
        rate = self.cfg.get("handover_rate")
        if rate is not None:
            lower = wilson_lower(lrn.failures, lrn.attempts)
            for i, t in enumerate(product.tasks):
                if lower[i] > float(rate) and rules.may_do("human", t, product.cell):
                    self.handed.add(i)
        seed = int(self.cfg.get("seed", 0))
        self.rng = np.random.default_rng([seed, lrn.run_size])
        self._episode_closed = False

    # --- scoring -----------------------------------------------------------------------

    def _free(self, present: np.ndarray) -> np.ndarray:
        m = self.model
        assert m is not None
        return free_directions(m.C3, m.allowed, present)

    def summation(self, rows: np.ndarray, present: np.ndarray, monte_carlo: bool = True) -> np.ndarray:
        """003 Eq. (6) for ``rows``: ``F + mu + 2 sigma`` over the present components, shape (len(rows), D)."""
        cols = np.flatnonzero(present)
        F = (self.Fu[np.ix_(rows, cols)]).sum(axis=1) + self.stopper[rows]
        u = self.Uu[np.ix_(rows, cols)]
        if monte_carlo and int(self.cfg["mc_samples"]) > 1:
            M = int(self.cfg["mc_samples"])
            # Draw only the non-zero entries (a 0 is certain and adds nothing), then sum per (row, d).
            nz = np.nonzero(u)
            r_i, d_i = nz[0], nz[2]
            vals = u[nz]
            total = np.zeros((M, u.shape[0] * u.shape[2]))
            if len(vals):
                draws = vals * (1.0 + self.rng.standard_normal((M, len(vals))))
                flat = r_i * u.shape[2] + d_i
                for_rows = np.zeros((len(vals), total.shape[1]))
                for_rows[np.arange(len(vals)), flat] = 1.0
                total = draws @ for_rows
            total = total.reshape(M, u.shape[0], u.shape[2])
            return F + total.mean(axis=0) + 2.0 * total.std(axis=0)
        # Expected value of the same reading: mean sum(u), std sqrt(sum u^2).
        return F + u.sum(axis=1) + 2.0 * np.sqrt((u * u).sum(axis=1))

    def compressed(self, present: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Compressed feasibility and confidence (n, D) over the ``present`` components."""
        present = self.present if present is None else present
        return (self.Fu * present[None, :, None]).sum(axis=1), (self.Uu * present[None, :, None]).sum(axis=1)

    def _frontier(self, present: np.ndarray, blocked: np.ndarray, done: np.ndarray) -> tuple[np.ndarray,
                                                                                          np.ndarray]:
        """Removable components (003 Sec. 4.1) and their free directions.

        ``blocked[i, d]`` counts the present blockers of ``i`` in ``d``;
        precedence is checked against ``done`` (an alternative ruled out is
        absent, not done).
        """
        m = self.model
        assert m is not None
        free = m.allowed & (blocked == 0)
        ready = present & precedence_ready(done, m.after_mat, m.any_mat)
        module_ok = getattr(self, "_module_ok", None)
        if module_ok is not None:
            ready = ready & module_ok
        cand = ready & free.any(axis=1)
        if not cand.any() and ready.any():
            # Interlocked description: fall back to precedence and the least-blocked direction.
            cand = ready
            counts = np.where(m.allowed, blocked, 10 ** 6)
            free = free | (counts == counts.min(axis=1, keepdims=True))
        if self.cfg["strict_layers"] and cand.any():
            open_ = present if module_ok is None or not (present & module_ok).any() else present & module_ok
            cand = cand & (m.layer_of <= m.layer_of[open_].min())
        return cand, free

    def _blocked(self, present: np.ndarray) -> np.ndarray:
        m = self.model
        assert m is not None
        return np.einsum("ijd,j->id", m.C3, present, dtype=np.int64)

    def _candidates(self, present: np.ndarray, pool: np.ndarray, done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows of ``pool`` removable now and the free directions (n, D)."""
        cand, free = self._frontier(present, self._blocked(present), done)
        rows = pool[cand[pool]] if len(pool) else pool
        return rows, free

    def _score_rows(self, rows: np.ndarray, free: np.ndarray, present: np.ndarray,
                    monte_carlo: bool) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        assert m is not None
        S = self.summation(rows, present, monte_carlo)
        S = np.where(free[rows], S, np.inf)
        best_d = S.argmin(axis=1)
        score = S[np.arange(len(rows)), best_d]
        if not self.cfg["strict_layers"]:
            score = score + float(self.cfg["layer_weight"]) * m.layer_of[rows]
        return score, best_d

    def _gone(self, done_or_going: set[str]) -> np.ndarray:
        """(n,) bool: AND/OR alternatives ruled out by what is done or under way (002 Eq. 16)."""
        m, product = self.model, self.product
        assert m is not None and product is not None
        out = np.zeros(len(m.ids), dtype=bool)
        if m.alternatives and done_or_going:
            for tid in unreachable(product, frozenset(done_or_going)):
                out[product.index(tid)] = True
        return out

    def _robot_ok(self, i: int) -> bool:
        assert self.product is not None
        t = self.product.tasks[i]
        return rules.may_do("robot", t, self.product.cell) and i not in self.handed and (t.id, "robot") not in self._refused

    def _human_ok(self, i: int) -> bool:
        assert self.product is not None
        t = self.product.tasks[i]
        robot = rules.may_do("robot", t, self.product.cell) and (t.id, "robot") not in self._refused
        return rules.may_do("human", t, self.product.cell) and (i in self.handed or not robot)

    # --- the contract ------------------------------------------------------------------

    def decide(self, state: CellState) -> Decision:
        m, product = self.model, self.product
        assert m is not None and product is not None
        self._refused = state.blocked  # pairings refused after repeated failures (planner.rules.FailureCap)
        n = len(m.ids)
        done_mask = np.zeros(n, dtype=bool)
        for tid in state.done:
            done_mask[product.index(tid)] = True
        gone = self._gone(set(state.done) | set(state.in_progress))
        present = ~done_mask & ~gone
        self.present, self.done_mask = present, done_mask
        self._module_ok = None
        if product.cell.finish_modules:  # 000 Sec. V Case II, a rule of the cell (planner/modules.py)
            taken = set(state.done) | set(state.in_progress)
            self._module_ok = np.array([module_allows(t, product, taken) for t in product.tasks], dtype=bool)
        pool = np.array([i for i in (product.index(t) for t in state.remaining) if not gone[i]], dtype=int)
        rows, free = self._candidates(present, pool, done_mask)
        free_workers = state.free_workers()
        out: list[Assignment] = []
        scores: dict[str, float] = {}
        if len(rows):
            score, best_d = self._score_rows(rows, free, present, monte_carlo=True)
            order = np.lexsort((rows, score))
            others = rules.occupied(product, state)
            taken: set[int] = set()
            for w in ("robot", "human"):
                if w not in free_workers:
                    continue
                if product.cell.mode == "sequential" and out:
                    break
                ok = self._robot_ok if w == "robot" else self._human_ok
                for k in order:
                    i = int(rows[k])
                    if i in taken or not ok(i) or any(exclusive(product.tasks[i], product.tasks[j]) for j in taken):
                        continue
                    if not rules.clear_of(product, w, product.tasks[i], others):  # 001 Eq. (1)
                        continue
                    d = int(best_d[k])
                    out.append(Assignment(m.ids[i], w, m.directions[d]))  # type: ignore[arg-type]
                    self.pending[m.ids[i]] = (i, d, w)
                    taken.add(i)
                    others.append((w, product.tasks[i]))
                    if not scores:
                        F, U = self.compressed(present)
                        scores = {"summation": float(score[k]), "feasibility": float(F[i, d]),
                                  "confidence": float(U[i, d]), "layer": float(m.layer_of[i])}
                    break
        self.stopper[:] = 0.0  # temporary penalties last one decision (003 Step 5)
        scores["failures"] = float(self.failures_ep.sum())
        # 003 Step 6: running totals of the removal scores (Sec. 5.2 ranks sequences by them).
        if self.step_scores:
            tot = np.array(self.step_scores).sum(axis=0)
            scores.update(total_F=float(tot[0]), total_U=float(tot[1]), total_FU=float(tot[2]))
        preview = self.plan(present, done_mask, exclude={a.task for a in out} | set(state.in_progress))
        return Decision(tuple(out), preview=tuple(preview), cost=scores.get("summation"), scores=scores,
                        note="fdsp-v1")

    def plan(self, present: np.ndarray | None = None, done: np.ndarray | None = None,
             exclude: set[str] | None = None) -> list[Assignment]:
        """The rest of the sequence the current matrices plan (expected Eq. 6, no failures).

        ``exclude`` are tasks already dispatched (counted as done). Sums are
        kept incrementally (a removed component's column is subtracted) so a
        full plan costs O(n^2 D), not O(n^3 D).
        """
        m, product = self.model, self.product
        assert m is not None and product is not None
        present = (self.present if present is None else present).copy()
        done = (self.done_mask if done is None else done).copy()
        for tid in exclude or ():
            present[product.index(tid)] = False
            done[product.index(tid)] = True
        pm = present.astype(float)
        FU = np.einsum("ijd,j->id", self.Fu + self.Uu, pm)
        U2 = np.einsum("ijd,j->id", self.Uu * self.Uu, pm)
        drop_FU = self.Fu + self.Uu
        drop_U2 = self.Uu * self.Uu
        blocked = self._blocked(present)
        layer_cost = 0.0 if self.cfg["strict_layers"] else float(self.cfg["layer_weight"]) * m.layer_of
        out: list[Assignment] = []
        while present.any():
            cand, free = self._frontier(present, blocked, done)
            if not cand.any():
                break
            S = np.where(free, FU + 2.0 * np.sqrt(np.maximum(U2, 0.0)), np.inf)
            best_d = S.argmin(axis=1)
            score = np.where(cand, S[np.arange(len(S)), best_d] + layer_cost, np.inf)
            i = int(score.argmin())
            w = "robot" if self._robot_ok(i) or not rules.may_do("human", product.tasks[i], product.cell) else "human"
            out.append(Assignment(m.ids[i], w, m.directions[int(best_d[i])]))  # type: ignore[arg-type]
            done[i] = True
            drop = [i]
            if m.alternatives:
                gone = self._gone({m.ids[j] for j in np.flatnonzero(done)})
                drop += [int(j) for j in np.flatnonzero(present & gone) if j != i]
            for j in drop:
                present[j] = False
                FU -= drop_FU[:, j, :]
                U2 -= drop_U2[:, j, :]
                blocked -= m.C3[:, j, :]
        return out

    def observe(self, event: Event) -> None:
        m, product = self.model, self.product
        if m is None or product is None or event.task not in self.pending:
            return
        i, d, worker = self.pending.pop(event.task)
        if isinstance(event, TaskFailed):
            self._on_failure(i, d, worker)
        elif isinstance(event, TaskDone):
            self._on_pass(i, d, worker)

    # --- inner loop --------------------------------------------------------------------

    def _bump_confidence(self, mask: np.ndarray) -> None:
        """003 Eq. (7): U <- U * exp(0.01 / U) on the masked non-zero entries, kept in bounds."""
        u = self.Uu
        hit = mask & (u > 0)
        if hit.any():
            with np.errstate(over="ignore"):
                grown = u[hit] * np.exp(np.minimum(0.01 / u[hit], 50.0))
            u[hit] = np.clip(grown, float(self.cfg["u_floor"]), float(self.cfg["u_max"]))

    def _on_failure(self, i: int, d: int, worker: str) -> None:
        m = self.model
        assert m is not None
        self.fail_count[i] += 1
        if worker != "robot":
            return
        self.attempts_ep[i] += 1
        self.failures_ep[i] += 1
        present = self.present.copy()
        present[i] = True
        cost = float(self.cfg["penalty_cost"])
        # 003 Sec. 4.3: the failed part in the tried direction, against every present part ...
        own = np.zeros_like(self.Fu, dtype=bool)
        own[i, :, d] = present
        # ... and the parts contacting it (coordinates from R), "punished as" it: their own
        # contact-interference entries against the present parts, every direction.
        near = np.zeros_like(own)
        touching = m.contacting[i] & present
        near[np.ix_(touching, present)] = True
        mask = (own | near) & m.ucontact
        pen = np.where(mask, cost * self.Uu, 0.0)
        if pen[i, :, d].sum() <= 0.0:
            # No contact-interference entry to carry it: the failed entry takes the penalty itself.
            pen[i, i, d] += cost * max(float(self.Uu[i, :, d].sum()), float(self.cfg["u_floor"]) * 10)
        self.P += pen
        self.Fu += pen
        self._bump_confidence(mask)
        after = self.cfg.get("handover_after")
        assert self.product is not None
        if after and self.fail_count[i] >= int(after) and rules.may_do("human", self.product.tasks[i], self.product.cell):
            self.handed.add(i)
        self._recursion_stopper(i, d, present)

    def _recursion_stopper(self, i: int, d: int, present: np.ndarray) -> None:
        """003 Step 5: keep a just-failed option from being re-suggested at once when another exists."""
        m = self.model
        assert m is not None
        pool = np.flatnonzero(present)
        rows, free = self._candidates(present, pool, self.done_mask)
        rows = np.array([r for r in rows if self._robot_ok(int(r))], dtype=int)
        if len(rows) == 0:
            return
        S = np.where(free[rows], self.summation(rows, present, monte_carlo=False), np.inf)
        where = np.flatnonzero(rows == i)
        if not len(where):
            return
        mine = S[where[0], d]
        others = S.copy()
        others[where[0], d] = np.inf
        best_other = float(others.min())
        if math.isfinite(best_other) and mine <= best_other:
            self.stopper[i, d] = best_other - mine + 1e-6

    def _on_pass(self, i: int, d: int, worker: str) -> None:
        present = self.present.copy()
        present[i] = True
        F, U = self.compressed(present)
        self.step_scores.append((float(F[i, d]), float(U[i, d]), float(F[i, d] * U[i, d])))
        if worker == "robot":
            self.attempts_ep[i] += 1
            row = self.Uu[i, :, d]
            nz = row > 0
            row[nz] = np.maximum(row[nz] * float(self.cfg["pass_factor"]), float(self.cfg["u_floor"]))
        # 003 Step 6: strip the component's data into the Aggregate matrices.
        self.aggregate_U[i] = self.Uu[i]
        self.present[i] = False
        self.done_mask[i] = True
        assert self.model is not None
        if self.model.alternatives:
            self.present &= ~self._gone({self.model.ids[j] for j in np.flatnonzero(self.done_mask)})
        self.sequence.append((self.model.ids[i], self.model.directions[d], worker))
        if not self.present.any() and not self._episode_closed:
            self._end_episode()

    # --- outer loop --------------------------------------------------------------------

    def _end_episode(self) -> None:
        """003 Steps 7-9, Eq. (8)-(9): renew the initial conditions for the next product."""
        m, lrn = self.model, self.learned
        assert m is not None and lrn is not None
        self._episode_closed = True
        key = " ".join(f"{t}:{d}" for t, d, _ in self.sequence)
        tot = np.array(self.step_scores).sum(axis=0) if self.step_scores else np.zeros(3)
        entry = lrn.sequences.setdefault(key, {
            "count": 0, "first_episode": lrn.run_size + 1,
            "sequence": [[t, d] for t, d, _ in self.sequence],
            "total_F": float(tot[0]), "total_U": float(tot[1]), "total_FU": float(tot[2]),
        })
        entry["count"] += 1
        lrn.attempts += self.attempts_ep
        lrn.failures += self.failures_ep
        lrn.failures_per_episode.append(int(self.failures_ep.sum()))
        lrn.run_size += 1
        if self.cfg["learn"]:
            lrn.total_aggregate_U += self.aggregate_U
            lrn.U_init = lrn.total_aggregate_U / lrn.run_size               # 003 Eq. (8)
            # 003 Eq. (9): keep this product's penalties, subtract their sum spread evenly over the
            # contact-interference entries. Without any such entry (no contact data) the penalties
            # sit on the failed parts' self-entries and simply accumulate.
            n_uc = int(m.ucontact.sum())
            balancer = (self.P.sum() / n_uc) * m.ucontact if n_uc else 0.0
            lrn.F_store = np.maximum(lrn.F_store + self.P - balancer, 0.0)
        state_file = self.cfg.get("state_file")
        if state_file:
            self.save_state(state_file)

    def save_state(self, path: str | Path) -> Path:
        """Write the outer-loop state (steady-state matrices, counts, sequences) as JSON, atomically."""
        assert self.learned is not None and self.model is not None and self.product is not None
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        tmp.write_text(json.dumps(self.learned.to_json(self.product.name, self.model)), encoding="utf-8")
        os.replace(tmp, p)
        return p

    # --- reports -----------------------------------------------------------------------

    def steady_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Compressed mean F and U (n, D) of the steady-state matrices (003 Sec. 5.1, Tables 3, 5, 7-9)."""
        assert self.learned is not None
        return self.learned.F_store.sum(axis=1), self.learned.U_init.sum(axis=1)

    def recommended(self) -> dict[str, Any]:
        """003 Sec. 5.2 / Step 8: mode, most feasible, most confident, best overall and planned sequences."""
        assert self.learned is not None and self.model is not None
        seqs = self.learned.sequences
        out: dict[str, Any] = {}
        if seqs:
            def pick(metric: str) -> dict[str, Any]:
                key = min(seqs, key=lambda k: (seqs[k][metric], k))
                return {"sequence": seqs[key]["sequence"], metric: seqs[key][metric], "count": seqs[key]["count"]}
            mode_key = max(seqs, key=lambda k: (seqs[k]["count"], -seqs[k]["first_episode"]))
            out["mode"] = {"sequence": seqs[mode_key]["sequence"], "count": seqs[mode_key]["count"]}
            out["most_feasible"] = pick("total_F")
            out["most_confident"] = pick("total_U")
            out["best_overall"] = pick("total_FU")
        # The sequence the steady-state matrices plan for a fresh product.
        saved = (self.Fu, self.Uu)
        self.Fu, self.Uu = self.learned.F_store, self.learned.U_init
        try:
            n = len(self.model.ids)
            planned = self.plan(np.ones(n, dtype=bool), np.zeros(n, dtype=bool))
        finally:
            self.Fu, self.Uu = saved
        out["planned"] = {"sequence": [[a.task, a.direction] for a in planned]}
        return out


# --- dual-loop runner (used by `twin evolve` and the benchmark) -------------------------------

def with_chance_of_failure(product: Product, cof: Mapping[str, tuple[float, float]]) -> Product:
    """A copy of ``product`` with other hidden CoF ranges (003 Examples 1b, 2b)."""
    from dataclasses import replace

    unknown = sorted(set(cof) - set(product.ids))
    if unknown:
        raise KeyError(", ".join(unknown))
    tasks = tuple(replace(t, chance_of_failure=tuple(cof[t.id])) if t.id in cof else t for t in product.tasks)
    return Product(product.name, tasks, product.cell, product.description, product.directions)


def evolve(product: Product, episodes: int, seed: int = 0, config: Mapping[str, Any] | None = None,
           planner: FDSPPlanner | None = None, on_episode: Any = None) -> tuple[FDSPPlanner, list[dict[str, Any]]]:
    """Run ``episodes`` products through the fast evaluator with hidden failures (003 Sec. 4.6).

    Episode ``k`` draws its failures with evaluator seed ``seed * 1_000_003 + k``;
    the planner keeps its learned state across episodes (the outer loop).
    Returns the planner and one record per episode.
    """
    from planner.evaluator import evaluate

    planner = planner or FDSPPlanner()
    records: list[dict[str, Any]] = []
    for k in range(episodes):
        planner.reset(product, {"seed": seed, **(config or {})})
        res = evaluate(product, planner, planner_id=FDSPPlanner.id, seed=seed * 1_000_003 + k, failures=True)
        _, U = planner.steady_state()
        rec = {
            "episode": k + 1,
            "finished": res.finished,
            "failures": sum(a["outcome"] == "failed" for a in res.assignments),
            "robot_attempts": sum(a["worker"] == "robot" for a in res.assignments),
            "human_tasks": sum(a["worker"] == "human" and a["outcome"] == "done" for a in res.assignments),
            "makespan_s": res.makespan_s,
            "failed_tasks": [a["task"] for a in res.assignments if a["outcome"] == "failed"],
            "sequence": [[t, d, w] for t, d, w in planner.sequence],
            "confidence": U.tolist(),
            "replan_ms": [r["latency_ms"] for r in res.rounds],
        }
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
    return planner, records
