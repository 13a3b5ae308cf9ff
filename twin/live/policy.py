"""Scripted supervisors: a policy file, and the client that plays it over the Foxglove WebSocket protocol.

A policy (TOML) is a list of rules tried in order on every decision that
waits for a verdict (``/supervisor/pending``)::

    name = "cautious"
    default = "approve"        # verdict for what no rule decided: approve, veto or none (leave it to the server)

    [[rule]]
    when = "robot_near_hand"   # a robot task whose point is within distance_m of the hand
    distance_m = 0.3
    then = "veto"

    [[rule]]
    when = "separation_below"  # hand-to-tool distance at the decision
    value_m = 0.25
    then = "pause"
    for_s = 2.0                # simulated seconds; the server resumes by itself

    [[rule]]
    when = "round"
    round = 3
    then = "param"
    name = "SR1"
    value = 0.2

Conditions (``when``): ``always``, ``round`` (``round = N``), ``task``
(``task = "s1"``, optional ``worker``), ``robot_near_hand`` /
``human_near_tool`` (``distance_m``), ``separation_below`` (``value_m``),
``whatif_fewer_stops`` (optional ``horizon_s``, ``margin`` default 1): the
assignments whose leaving-out gives at least ``margin`` fewer protective
stops than the decision as proposed, asked of the twin itself through
``/supervisor/whatif`` (each alternative rolled forward in a fork of the run).
Actions (``then``): ``approve``, ``veto``, ``reassign`` (optional ``worker``)
act on the assignments the condition matched; ``pause`` (optional
``for_s``), ``resume``, ``hazard`` (``task``, default the matched ones),
``param`` (``name``, ``value``) act on the cell. ``once = true`` fires a rule
at most once per run. The scripted supervisor speaks only the protocol a
person's client speaks: it reads ``/supervisor/pending`` and calls the
``/supervisor/*`` services. Against ``twin run --live --supervise`` every
round waits for it, so the same seed gives the same interventions at the same
simulated times (deterministic payloads).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.live.params import PARAMS

CONDITIONS = {"always": (), "round": ("round",), "task": ("task",), "robot_near_hand": ("distance_m",),
              "human_near_tool": ("distance_m",), "separation_below": ("value_m",), "whatif_fewer_stops": ()}
WHATIF_CONDITIONS = ("whatif_fewer_stops",)
ACTIONS = ("approve", "veto", "reassign", "pause", "resume", "hazard", "param")
VERDICTS = ("approve", "veto", "reassign")
RULE_KEYS = {"when", "then", "once", "round", "task", "worker", "distance_m", "value_m", "for_s", "name", "value",
             "horizon_s", "margin"}


class PolicyError(Exception):
    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass(frozen=True)
class Rule:
    when: str
    then: str
    args: dict[str, Any] = field(default_factory=dict)
    once: bool = False


@dataclass(frozen=True)
class Policy:
    name: str
    default: str
    rules: tuple[Rule, ...]


def load_policy(path: str | Path) -> Policy:
    from twin.core.scenario import read_toml

    path = Path(path)
    data, _ = read_toml(path, str(path), PolicyError)
    return policy_from_dict(data, str(path))


def policy_from_dict(data: dict[str, Any], label: str) -> Policy:
    problems: list[str] = []
    unknown = set(data) - {"name", "default", "rule"}
    if unknown:
        problems.append(f"{label}: unknown keys {sorted(unknown)} (name, default, [[rule]])")
    default = data.get("default", "approve")
    if default not in ("approve", "veto", "none"):
        problems.append(f"{label}: default: expected approve, veto or none, got {default!r}")
    rules = []
    raw = data.get("rule", [])
    if not isinstance(raw, list):
        problems.append(f"{label}: rule: expected [[rule]] tables")
        raw = []
    for k, r in enumerate(raw, 1):
        where = f"{label}: rule {k}"
        if not isinstance(r, dict):
            problems.append(f"{where}: expected a table")
            continue
        bad = set(r) - RULE_KEYS
        if bad:
            problems.append(f"{where}: unknown keys {sorted(bad)}")
        when, then = r.get("when"), r.get("then")
        if when not in CONDITIONS:
            problems.append(f"{where}: when: expected one of {', '.join(CONDITIONS)}, got {when!r}")
            continue
        if then not in ACTIONS:
            problems.append(f"{where}: then: expected one of {', '.join(ACTIONS)}, got {then!r}")
            continue
        for key in CONDITIONS[when]:
            if key not in r:
                problems.append(f"{where}: when = {when!r} needs {key}")
        for key in ("distance_m", "value_m", "for_s", "horizon_s", "margin"):
            if key in r and (isinstance(r[key], bool) or not isinstance(r[key], (int, float)) or r[key] <= 0):
                problems.append(f"{where}: {key}: expected a positive number, got {r[key]!r}")
        if "worker" in r and r["worker"] not in ("human", "robot"):
            problems.append(f"{where}: worker: expected human or robot, got {r['worker']!r}")
        if then == "param" and (r.get("name") not in PARAMS or "value" not in r):
            problems.append(f"{where}: then = 'param' needs name (one of {', '.join(PARAMS)}) and value")
        if then == "hazard" and when not in ("task",) and "task" not in r:
            problems.append(f"{where}: then = 'hazard' needs a task")
        args = {key: r[key] for key in r if key not in ("when", "then", "once")}
        rules.append(Rule(when, then, args, bool(r.get("once", False))))
    if problems:
        raise PolicyError(problems)
    return Policy(str(data.get("name", Path(label).stem)), default, tuple(rules))


def _matches(rule: Rule, p: dict[str, Any]) -> list[dict[str, Any]] | None:
    """The assignments a rule's condition picks out of the pending decision, or None when it does not hold."""
    open_ = [a for a in p["assignments"] if not a.get("decided")]
    w, a = rule.when, rule.args
    if w == "always":
        return open_
    if w == "round":
        return open_ if p["round"] == a["round"] else None
    if w == "task":
        hit = [x for x in open_ if x["task"] == str(a["task"]) and a.get("worker", x["worker"]) == x["worker"]]
        return hit or None
    if w in ("robot_near_hand", "human_near_tool"):
        worker, ref = ("robot", p["hand"]) if w == "robot_near_hand" else ("human", p["tool"])
        hit = [x for x in open_ if x["worker"] == worker and math.dist(x["position"], ref) < a["distance_m"]]
        return hit or None
    if w == "separation_below":
        return open_ if p["separation_m"] < a["value_m"] else None
    if w == "whatif_fewer_stops":
        # /supervisor/whatif's branches: the decision as proposed, then each of its assignments left out.
        branches = p.get("whatif") or []
        if len(branches) != len(p["assignments"]) + 1:
            return None
        proposed = branches[0]["protective_stops"]
        margin = a.get("margin", 1)
        hit = [x for x, b in zip(p["assignments"], branches[1:], strict=True)
               if not x.get("decided") and proposed - b["protective_stops"] >= margin]
        return hit or None
    return None


def plan_requests(policy: Policy, pending: dict[str, Any], fired: set[int]) -> list[tuple[str, dict[str, Any], str]]:
    """What the policy does about one pending decision: ``(service, request, why)`` in order. Pure, so the same
    pending decision always gives the same requests; ``fired`` collects the ``once`` rules already used."""
    out: list[tuple[str, dict[str, Any], str]] = []
    decided: set[str] = set()
    rnd = pending["round"]
    for k, rule in enumerate(policy.rules, 1):
        if rule.once and k in fired:
            continue
        hit = _matches(rule, pending)
        if hit is None:
            continue
        why = f"rule {k}: {rule.when}" + "".join(f" {key}={v}" for key, v in rule.args.items()
                                                 if key in ("round", "task", "distance_m", "value_m"))
        a = rule.args
        if rule.then in VERDICTS:
            todo = [x for x in hit if x["task"] not in decided]
            if not todo:
                continue
            for x in todo:
                req = {"round": rnd, "task": x["task"]}
                if rule.then == "reassign" and "worker" in a:
                    req["worker"] = a["worker"]
                out.append((f"/supervisor/{rule.then}", req, why))
                decided.add(x["task"])
        elif rule.then == "pause":
            out.append(("/supervisor/pause", {"for_s": a["for_s"]} if "for_s" in a else {}, why))
        elif rule.then == "resume":
            out.append(("/supervisor/resume", {}, why))
        elif rule.then == "hazard":
            for tid in ([a["task"]] if "task" in a else [x["task"] for x in hit]):
                out.append(("/supervisor/hazard", {"task": str(tid)}, why))
        elif rule.then == "param":
            out.append(("/supervisor/param", {"name": a["name"], "value": a["value"]}, why))
        if rule.once:
            fired.add(k)
    if policy.default != "none":
        for x in pending["assignments"]:
            if not x.get("decided") and x["task"] not in decided:
                out.append((f"/supervisor/{policy.default}", {"round": rnd, "task": x["task"]}, "default"))
    # Cell actions (pause, resume, hazard, param) before the verdicts: the round waits for its verdicts, so what
    # comes before them applies at the decision's simulated time; a request sent after the last verdict races
    # the next macro step, and the same seed would give different payloads.
    return [r for r in out if r[0].rsplit("/", 1)[1] not in VERDICTS] + \
        [r for r in out if r[0].rsplit("/", 1)[1] in VERDICTS]


def supervise(url: str, policy: Policy, *, name: str | None = None, say: Callable[[str], None] = print,
              connect_timeout: float = 10.0, token: str | None = None) -> list[dict[str, Any]]:
    """Play ``policy`` against the live twin at ``url`` until it ends; returns every request and its answer.
    With ``token``, log in first (``/supervisor/login``: a run served beyond loopback needs it to be steered)."""
    import time

    from twin.live.client import FoxgloveClient, ProtocolError

    client_name = name or f"policy:{policy.name}"
    end = time.monotonic() + connect_timeout
    while True:
        try:
            client = FoxgloveClient(url, name=client_name, timeout=connect_timeout)
            break
        except (OSError, ProtocolError):
            if time.monotonic() > end:
                raise
            time.sleep(0.1)
    info = client.server_info or {}
    say(f"connect {url}: server {info.get('name', '?')}, capabilities {', '.join(info.get('capabilities', []))}")
    log: list[dict[str, Any]] = []
    fired: set[int] = set()
    done_rounds: set[int] = set()
    try:
        if token is not None:
            say(f"login: {client.login(token).get('detail', '')}")
        client.subscribe("/supervisor/pending")
        while not client.closed:
            m = client.next_message({"/supervisor/pending"}, timeout=1.0)
            if m is None:
                continue
            p = json.loads(m[2])
            if p["round"] in done_rounds or all(a.get("decided") for a in p["assignments"]):
                continue
            done_rounds.add(p["round"])
            d = ", ".join(f"{a['task']}->{a['worker']}" for a in p["assignments"])
            say(f"round {p['round']} at t = {p['t_s']:.2f} s: {d} (separation {p['separation_m']:.3f} m)")
            asks = [r for r in policy.rules if r.when in WHATIF_CONDITIONS]
            if asks:
                req = {"round": p["round"], **({"horizon_s": asks[0].args["horizon_s"]}
                                               if "horizon_s" in asks[0].args else {})}
                try:
                    reply = client.call("/supervisor/whatif", req)
                except ProtocolError as exc:
                    reply = {"ok": False, "detail": str(exc)}
                log.append({"service": "/supervisor/whatif", "request": req, "why": "whatif", "reply": reply})
                p["whatif"] = reply.get("branches") if reply.get("ok") else None
                say("  whatif -> " + (reply.get("detail", "") if reply.get("ok") else f"refused: {reply.get('detail')}"))
            for service, req, why in plan_requests(policy, p, fired):
                try:
                    reply = client.call(service, req)
                except ProtocolError as exc:
                    reply = {"ok": False, "detail": str(exc)}
                log.append({"service": service, "request": req, "why": why, "reply": reply})
                args = " ".join(f"{k}={v}" for k, v in req.items() if k != "round")
                verdict = "accepted" if reply.get("ok") else f"refused: {reply.get('detail')}"
                say(f"  {service.rsplit('/', 1)[1]} {args} ({why}) -> {verdict}")
    finally:
        client.close()
    say(f"disconnect: the run ended ({len(log)} requests)")
    return log
