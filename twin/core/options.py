"""Validators for run options: each takes a value and where it came from, returns the value or fails with one line.

Every limit here is one a component would otherwise enforce later, less clearly: the FMU's parameter
ranges, MuJoCo's step, Python's integer seeds, the screwdriver bus. Command lines, scenario ``[run]``
tables and ``twin.core.config`` call the same functions, so a value is refused the same way wherever it came
from. Each raises ``twin.errors.UsageError`` (a ``UserError``: ``twin: <line>``, exit 2).
"""

from __future__ import annotations

import ipaddress
import math
from pathlib import Path
from typing import Any

from twin.errors import fail

# The co-simulation step (s): at least one MuJoCo step of 2 ms (twin/core/cell/scene.py), at most 0.1 s, beyond
# which the SSM monitor reacts later than its reaction time T_r covers (001 Eq. 2) and the FMU's reaches
# (~1 s) are cut in a handful of samples.
PHYSICS_STEP_S = 0.002
MACRO_STEP_RANGE = (PHYSICS_STEP_S, 0.1)
# Longest simulated time a run may ask for (one week): a limit on the log size, far beyond any product.
MAX_SIM_TIME_S = 7 * 24 * 3600.0
MAX_SEED = 2**63 - 1
EMULATOR_TIMEOUT_RANGE = (0.1, 3600.0)
from drivers.screwdriver.bus import BUS_KINDS, DEFAULT_CHANNELS  # noqa: E402 - one table of buses and channels

MODES = ("parallel", "sequential")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def seed(value: Any, where: str = "--seed") -> int:
    """Seeds are integers in [0, 2**63 - 1] (numpy's generators refuse negative ones)."""
    if not isinstance(value, int) or isinstance(value, bool):
        fail(f"{where}: expected an integer >= 0, got {value!r}")
    if not 0 <= value <= MAX_SEED:
        fail(f"{where}: must be an integer in [0, 2**63 - 1], got {value}")
    return int(value)


def max_sim_time(value: Any, where: str = "--max-sim-time") -> float:
    if not _finite(value) or value <= 0:
        fail(f"{where}: must be a finite number of seconds > 0, got {value!r}")
    if value > MAX_SIM_TIME_S:
        fail(f"{where}: at most {MAX_SIM_TIME_S:g} s (one week), got {value!r}")
    return float(value)


def macro_step_problem(value: Any) -> str | None:
    """Why a macro step is refused, or None (shared with the scenario reader's ``[run].macro_step``)."""
    lo, hi = MACRO_STEP_RANGE
    if not _finite(value):
        return f"expected a finite number of seconds, got {value!r}"
    if not lo - 1e-12 <= value <= hi + 1e-12:
        return f"must be in [{lo:g}, {hi:g}] s, got {value!r}"
    k = value / PHYSICS_STEP_S
    if abs(k - round(k)) > 1e-6:
        return f"must be a whole number of MuJoCo steps ({PHYSICS_STEP_S:g} s), got {value!r}"
    return None


def macro_step(value: Any, where: str = "macro_step") -> float:
    if (msg := macro_step_problem(value)) is not None:
        fail(f"{where}: {msg}")
    return float(value)


def horizon(value: Any, where: str = "--horizon") -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        fail(f"{where}: must be an integer >= 1, got {value!r}")
    if value > 50:
        fail(f"{where}: at most 50 (the search grows with the horizon), got {value}")
    return int(value)


def mode(value: Any, where: str = "--mode") -> str | None:
    if value is not None and value not in MODES:
        fail(f"{where}: expected parallel or sequential, got {value!r}")
    return value


def predictor(value: Any, where: str = "--predictor") -> str:
    from planner.predictor import known_predictors

    known = known_predictors()  # built-ins and hrc_twin.predictors plugins
    if value not in known:
        fail(f"{where}: unknown predictor {value!r}; known: {', '.join(known)}")
    return str(value)


def emulator_timeout(value: Any, where: str = "--emulator-timeout") -> float:
    lo, hi = EMULATOR_TIMEOUT_RANGE
    if not _finite(value) or not lo <= value <= hi:
        fail(f"{where}: must be a number of seconds in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def bus(kind: Any, channel: Any, external_emulator: bool = False) -> tuple[str, str | None]:
    """The CAN bus kind and channel, checked before anything opens them."""
    if kind not in BUS_KINDS:
        fail(f"--bus: expected virtual, udp_multicast or socketcan, got {kind!r}")
    if external_emulator and kind == "virtual":
        fail("--external-emulator: the virtual bus lives inside this process, so no other process can reach it; "
             "use --bus udp_multicast or --bus socketcan")
    if channel is None:
        channel = None if kind == "virtual" else DEFAULT_CHANNELS[kind]
    if kind == "udp_multicast":
        try:
            addr = ipaddress.ip_address(str(channel))
        except ValueError:
            fail(f"--channel: udp_multicast needs a multicast IP address (e.g. 239.74.163.2), got {channel!r}")
        if not addr.is_multicast:
            fail(f"--channel: {channel} is not a multicast address (224.0.0.0/4 or ff00::/8)")
    elif kind == "socketcan":
        name = str(channel)
        if not name or "/" in name or name in (".", ".."):
            fail(f"--channel: expected a CAN interface name such as can0 or vcan0, got {channel!r}")
        if not (Path("/sys/class/net") / name).exists():
            fail(f"--channel: no network interface {name!r} on this machine for --bus socketcan "
                 f"(create one: ip link add dev {name} type vcan && ip link set up {name})")
    elif channel is not None and not str(channel):
        fail("--channel: must not be empty")
    return str(kind), None if channel is None else str(channel)


def planner_id(value: Any, where: str = "--planner") -> str:
    from planner.registry import load_class

    load_class(str(value))  # PlannerError (a UserError) names the known ids
    return str(value)
