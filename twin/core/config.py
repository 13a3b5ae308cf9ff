"""One typed run configuration, resolved once.

``resolve(scenario, **options)`` turns command-line options (or a sweep's grid
point, a benchmark's or a test's choices), the scenario's ``[run]`` table and
the defaults into one :class:`TwinConfig`. ``twin run``, sweep episodes,
``twin bench`` and the tests all call it, so a default is written once, here:

=====================  ========================================================
option                 precedence (first given wins)
=====================  ========================================================
planner                ``--plan`` (=> ``fixed-plan-v1``), ``--planner``, ``[run] planner``, greedy-v1
predictor              ``--predictor``, ``[run] predictor``, ``none``
seed                   ``--seed``, ``[run] seed``, 0
horizon                ``--horizon``, ``[run] horizon`` (when the table sets it), the planner's own
macro step             ``[run] macro_step``, 10 ms
bus / channel          ``--bus`` (one of ``drivers.screwdriver.bus.BUS_KINDS``), ``--channel``,
                       the bus's default channel (``DEFAULT_CHANNELS``); a virtual bus gets a channel
                       of its own per twin, so two twins in one process never hear each other
=====================  ========================================================

Bad values raise :class:`ConfigError` with one line naming the option.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from drivers.screwdriver.bus import BUS_KINDS
from planner.rules import DEFAULT_FAILURE_CAP
from twin.core.components.liveness import DEFAULT_TIMEOUT_S
from twin.core.components.safety import SSMConfig
from twin.errors import UsageError

VIRTUAL_PREFIX = "hrc-twin"
_virtual_ids = itertools.count()


class ConfigError(UsageError, ValueError):
    """An option that cannot be used; the message is one line naming the option and the problem."""


@dataclass(frozen=True)
class TwinConfig:
    planner: str = "greedy-v1"
    predictor: str = "none"
    seed: int = 0
    planner_config: dict[str, Any] = field(default_factory=dict)
    macro_step: float = 0.01
    frame_every: int = 5  # frames (/tf, /scene, Rerun) at 20 Hz
    human_every: int = 10  # /human at 10 Hz
    mode: str | None = None  # override the scenario's parallel/sequential
    logging: bool = True
    rerun: bool = True
    max_sim_time: float = 1800.0
    bus: str = "virtual"
    bus_channel: str | None = None  # None: the bus's default (a private one for a virtual bus)
    external_emulator: bool = False
    emulator_timeout_s: float = 10.0  # how long to wait for an external emulator's first heartbeat
    # Pace simulated time to the wall clock (hardware or another process in the loop). Default: on
    # exactly when the screwdriver emulator runs as its own, real-time process.
    realtime: bool | None = None
    ssm: SSMConfig = field(default_factory=SSMConfig)
    # Liveness (twin.core.components.liveness): simulated seconds without progress before a stall is handled, and the
    # failures of one (task, worker) pairing after which it is blocked (planner.rules.FailureCap).
    watchdog_s: float = DEFAULT_TIMEOUT_S
    failure_cap: int = DEFAULT_FAILURE_CAP
    # Step every component every macro step (the reference the event-driven master is checked against).
    lockstep: bool = False
    # Recorder sinks by registry name (``hrc_twin.sinks``); None: MCAP, plus Rerun when ``rerun``.
    sinks: tuple[str, ...] | None = None
    record_body: str | None = None  # --record-body: the human's body track written as CSV (twin.core.shadow)

    def sink_names(self) -> tuple[str, ...]:
        if not self.logging:
            return ()
        if self.sinks is not None:
            return tuple(self.sinks)
        return ("mcap", "rerun") if self.rerun else ("mcap",)

    def channel(self) -> str:
        """The CAN channel this run opens (see the module table)."""
        from drivers.screwdriver.bus import DEFAULT_CHANNELS

        if self.bus_channel:
            return self.bus_channel
        if self.bus == "virtual":
            return f"{VIRTUAL_PREFIX}-{os.getpid()}-{next(_virtual_ids)}"
        return DEFAULT_CHANNELS[self.bus]


def resolve(scenario, *, planner: str | None = None, plan: str | Path | None = None, allow_partial: bool = False,
            predictor: str | None = None, seed: int | None = None, mode: str | None = None,
            horizon: int | None = None, params: dict[str, Any] | None = None, bus: str | None = None,
            channel: str | None = None, external_emulator: bool = False, logging: bool = True,
            rerun: bool = True, max_sim_time: float | None = None, lockstep: bool | None = None,
            **extra: Any):
    """``(Scenario, TwinConfig)`` for a scenario name, path or loaded :class:`~twin.core.scenario.Scenario`.

    ``extra`` are further :class:`TwinConfig` fields (``frame_every``, ``ssm``, ``sinks``...).
    ``lockstep=None`` reads ``HRC_TWIN_LOCKSTEP`` (``1``: the lock-step reference master for every run
    that does not choose; how ``twin bench`` times today's sweep against the event-driven one).

    Raises:
        ConfigError: a bad option (one line).
        twin.core.scenario.ScenarioError: the scenario does not load.
    """
    from planner.registry import PlannerError, load_class
    from twin.core import options as opt
    from twin.core.scenario import Scenario, load

    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    planner_config: dict[str, Any] = dict(params or {})
    planner_id = planner or sc.run.planner
    if plan is not None:
        if planner not in (None, "fixed-plan-v1"):
            raise ConfigError("--plan and --planner: give one of them (a plan runs with fixed-plan-v1)")
        if not Path(plan).is_file():
            raise ConfigError(f"{plan}: plan: no such file")
        planner_id = "fixed-plan-v1"
        planner_config["plan"] = str(plan)
        if allow_partial:
            planner_config["allow_partial"] = True
    elif allow_partial:
        raise ConfigError("--allow-partial: only with --plan")
    run_table = (sc.raw.get("run") or {}) if isinstance(sc.raw, dict) else {}
    # The checks are twin.core.options' (the same line wherever a value came from); they raise UsageError.
    if horizon is None and "horizon" in run_table and "horizon" not in planner_config:
        horizon = opt.horizon(sc.run.horizon, f"{sc.path}: run.horizon")
    if horizon is not None:
        planner_config["horizon"] = opt.horizon(horizon)
    opt.mode(mode)
    bus = bus or "virtual"
    if bus not in BUS_KINDS:
        raise ConfigError(f"--bus: expected {', '.join(BUS_KINDS)}, got {bus!r}")
    if max_sim_time is not None:
        max_sim_time = opt.max_sim_time(max_sim_time)
    if seed is not None:
        seed = opt.seed(seed)
    try:
        cls = load_class(planner_id)  # unknown ids fail here with a clear line
    except PlannerError as exc:
        raise ConfigError(f"--planner: {exc}") from exc
    from planner.config_keys import check_config

    check_config(planner_id, cls, dict(params or {}))  # unknown keys and bad values: one line
    predictor_id = opt.predictor(predictor, "--predictor") if predictor else \
        opt.predictor(sc.run.predictor, f"{sc.path}: run.predictor")
    if lockstep is None:
        lockstep = os.environ.get("HRC_TWIN_LOCKSTEP", "") not in ("", "0")
    cfg = TwinConfig(
        planner=planner_id, predictor=predictor_id, seed=sc.run.seed if seed is None else int(seed),
        planner_config=planner_config, macro_step=sc.run.macro_step, mode=mode, logging=logging, rerun=rerun,
        max_sim_time=1800.0 if max_sim_time is None else float(max_sim_time), bus=bus, bus_channel=channel,
        external_emulator=external_emulator, lockstep=lockstep,
    )
    if extra:
        try:
            cfg = replace(cfg, **extra)
        except TypeError as exc:
            raise ConfigError(f"configuration: {exc}") from exc
    if "ssm" not in extra and sc.operator.approach_speed != cfg.ssm.v_h_model:
        # The scenario's [human] approach_speed picks the monitor's v_h (an explicit ssm= wins).
        cfg = replace(cfg, ssm=replace(cfg.ssm, v_h_model=sc.operator.approach_speed))
    return sc, cfg
