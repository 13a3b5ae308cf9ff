"""The SSM values a supervisor may change while the twin runs, and their ranges.

Names as in ISO/TS 15066 and 001: ``T_r`` reaction time, ``T_s`` stopping
time, ``C`` intrusion distance, ``Z`` the position uncertainties Z_d + Z_r
(the protective separation distance, ISO/TS 15066:2016 Eq. 1, see
``twin.core.components.safety``), and the operator's safety ranges ``SR1`` / ``SR2``
(001, Eq. (1)). A value outside its range, or an SR2 below SR1, is refused.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    name: str
    field: str  # SSMConfig field, or "sr1" / "sr2"
    lo: float
    hi: float
    unit: str
    help: str


PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("T_r", "t_react", 0.01, 1.0, "s", "monitor + controller reaction time"),
    Param("T_s", "t_stop", 0.01, 2.0, "s", "robot stopping time"),
    Param("C", "intrusion", 0.0, 0.5, "m", "intrusion distance"),
    Param("Z", "uncertainty", 0.0, 0.2, "m", "position uncertainties Z_d + Z_r"),
    Param("SR1", "sr1", 0.01, 1.0, "m", "safety range I around the hand (001 Eq. (1))"),
    Param("SR2", "sr2", 0.01, 1.5, "m", "safety range II, rusted work (001 Eq. (1)); >= SR1"),
)}


def check(name: str, value: object, current: dict[str, float]) -> tuple[float | None, str]:
    """``(value, "")`` when ``name = value`` may be set given the ``current`` values, else ``(None, why)``."""
    p = PARAMS.get(name)
    if p is None:
        return None, f"unknown parameter {name!r} (one of {', '.join(PARAMS)})"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None, f"{name}: expected a number in [{p.lo}, {p.hi}] {p.unit}, got {value!r}"
    v = float(value)
    if not (p.lo <= v <= p.hi):
        return None, f"{name} = {v:g} {p.unit} is out of range [{p.lo:g}, {p.hi:g}] {p.unit}"
    if name == "SR1" and v > current["SR2"]:
        return None, f"SR1 = {v:g} m would exceed SR2 = {current['SR2']:g} m (001 Eq. (1): SR2 >= SR1)"
    if name == "SR2" and v < current["SR1"]:
        return None, f"SR2 = {v:g} m would be below SR1 = {current['SR1']:g} m (001 Eq. (1): SR2 >= SR1)"
    return v, ""
