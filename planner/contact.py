"""Contact limits by body region: power and force limiting, ISO/TS 15066:2016 clause 5.5.5 and Annex A.

When the moving robot touches, or nearly touches, a body region of the operator, the relative speed must stay
below the region's maximum permissible speed. Annex A A.3.2 models the contact as the robot and the body
region meeting through the region's spring: the relative kinetic energy is stored in the spring, so

    E = F^2 / (2 k) = 1/2 mu v_rel^2                   (Formulas A.1, A.2)
    mu = (1/m_H + 1/m_R)^-1                            (Formula A.3: reduced mass of the two bodies)
    m_R = M/2 + m_L                                    (Formula A.4: effective mass of the robot)
    v_rel,max = F_max / sqrt(mu k)                     (Formula A.6)

with F_max the maximum permissible force of the region (Table A.2), k its effective spring constant and m_H
its effective mass (Table A.3), M the total mass of the robot's moving parts and m_L its effective payload
(tool and workpiece). The table with its sources is package data, ``planner/data/iso_ts_15066_annex_a.toml``.

Which contact is which (clause 5.5.5, the two contact types of power and force limiting):

* **transient** -- a dynamic impact after which the body part can recoil from the robot, free of clamping.
  Table A.2 permits twice the quasi-static force, except on the skull and forehead and the face, where
  transient contact is not permissible: their limit is 0 m/s, so any moving contact with them is a
  violation.
* **quasi-static** -- clamping or crushing: the body part is trapped between the robot and a fixed or
  moving part of the cell and cannot recoil; the quasi-static force of Table A.2 applies.

The twin calls with ``transient=True`` for contacts in free space and may pass ``transient=False`` where the
body part is pinned against the table or fixture.

Only the force criterion is checked. Formula A.6 also bounds the speed by ``p_max A`` (Table A.2's pressure
times the contact area), which binds for small contact areas; a capsule contact gives no area, so the limit
here is the force-based one and is not conservative for sharp or small contacts.

Nothing here imports the simulator.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from types import MappingProxyType
from typing import NamedTuple

from planner.rules import Violation, ViolationKind

TABLE = "iso_ts_15066_annex_a.toml"
# The values every region carries, each with its own source and the sources it was checked against.
VALUE_FIELDS = ("force_quasi_static_n", "transient_allowed", "transient_multiplier", "effective_mass_kg",
                "spring_constant_n_per_mm")

# The UR5's (CB3) published weight, 18.4 kg. Formula A.4 asks for the mass of the moving parts; the
# whole arm is taken, base included, because a larger m_R only lowers the permissible speed (the twin's URDF
# gives 17.0 kg for the links above the base, 4.0 kg for the base).
UR5_MOVING_MASS_KG = 18.4
# The twin's screwdriver at the flange: the housing and bit geoms weigh 0.8 + 0.02 kg (twin.core.cell.scene).
SCREWDRIVER_MASS_KG = 0.82


@dataclass(frozen=True, slots=True)
class BodyRegion:
    """One body region of Annex A: Table A.2's quasi-static force and transient rule, Table A.3's effective mass
    and spring constant, and where each value was read (``sources``: value field -> source string)."""

    key: str
    name: str
    force_quasi_static_n: float
    transient_allowed: bool
    transient_multiplier: float
    effective_mass_kg: float
    spring_constant_n_per_mm: float
    sources: Mapping[str, str] = field(hash=False)
    checked_against: Mapping[str, tuple[str, ...]] = field(hash=False)
    body_areas: tuple[str, ...] = ()

    @property
    def spring_constant_n_per_m(self) -> float:
        return self.spring_constant_n_per_mm * 1e3

    def permissible_force_n(self, transient: bool) -> float:
        """F_max (N): the quasi-static force, or the transient force (0 where transient contact is not
        permissible)."""
        if not transient:
            return self.force_quasi_static_n
        return self.force_quasi_static_n * self.transient_multiplier if self.transient_allowed else 0.0


def _region(key: str, d: dict, known_sources: set[str]) -> BodyRegion:
    sources, checked = d.get("source", {}), d.get("checked_against", {})
    for f in VALUE_FIELDS:
        if f not in d or not sources.get(f) or not checked.get(f):
            raise ValueError(f"{TABLE}: region {key!r} lacks {f}, its source or what it was checked against")
        unknown = set(checked[f]) - known_sources
        if unknown:
            raise ValueError(f"{TABLE}: region {key!r}, {f}: unknown checked source(s) {sorted(unknown)}")
    allowed, mult = bool(d["transient_allowed"]), float(d["transient_multiplier"])
    # The two fields say one thing: a multiplier exactly where transient contact is permitted.
    if allowed != (mult > 0.0):
        raise ValueError(f"{TABLE}: region {key!r}: transient_allowed={allowed} with multiplier {mult}")
    for f in ("force_quasi_static_n", "effective_mass_kg", "spring_constant_n_per_mm"):
        if not float(d[f]) > 0.0:
            raise ValueError(f"{TABLE}: region {key!r}: {f} must be positive")
    return BodyRegion(
        key=key, name=str(d["name"]), force_quasi_static_n=float(d["force_quasi_static_n"]),
        transient_allowed=allowed, transient_multiplier=mult, effective_mass_kg=float(d["effective_mass_kg"]),
        spring_constant_n_per_mm=float(d["spring_constant_n_per_mm"]),
        sources=MappingProxyType({f: str(sources[f]) for f in VALUE_FIELDS}),
        checked_against=MappingProxyType({f: tuple(checked[f]) for f in VALUE_FIELDS}),
        body_areas=tuple(d.get("body_areas", ())))


def table_text() -> str:
    """The TOML table as shipped, read through importlib.resources (works from an installed wheel)."""
    return resources.files("planner").joinpath("data", TABLE).read_text(encoding="utf-8")


def _regions(doc: dict) -> dict[str, BodyRegion]:
    known = set(doc.get("checked_sources", {}))
    return {key: _region(key, d, known) for key, d in doc["regions"].items()}


def load_regions(text: str | None = None) -> dict[str, BodyRegion]:
    """Parse and check the Annex A table (the shipped one unless ``text`` is given)."""
    return _regions(tomllib.loads(table_text() if text is None else text))


_DOC = tomllib.loads(table_text())
REGIONS: dict[str, BodyRegion] = _regions(_DOC)
# The sources the table's values were compared with: id -> description.
CHECKED_SOURCES: dict[str, str] = dict(_DOC["checked_sources"])


def get_region(key: str | BodyRegion) -> BodyRegion:
    """A region by its key (``REGIONS``), or the region itself."""
    if isinstance(key, BodyRegion):
        return key
    try:
        return REGIONS[key]
    except KeyError:
        raise ValueError(f"unknown body region {key!r}; known: {', '.join(REGIONS)}") from None


def robot_effective_mass(moving_mass_kg: float = UR5_MOVING_MASS_KG, payload_kg: float = SCREWDRIVER_MASS_KG) -> float:
    """m_R = M/2 + m_L (ISO/TS 15066:2016 A.3.2, Formula A.4): half the moving mass of the robot plus its
    effective payload. The default is the UR5 with the screwdriver: 18.4/2 + 0.82 = 10.02 kg."""
    if not moving_mass_kg > 0.0 or not payload_kg >= 0.0:
        raise ValueError(f"moving mass must be > 0 and payload >= 0, got {moving_mass_kg}, {payload_kg}")
    return moving_mass_kg / 2.0 + payload_kg


UR5_EFFECTIVE_MASS_KG = robot_effective_mass()


def reduced_mass(m_h: float, m_r: float) -> float:
    """mu = (1/m_H + 1/m_R)^-1 (ISO/TS 15066:2016 A.3.2, Formula A.3); an infinite m_R gives m_H."""
    if not m_h > 0.0 or not m_r > 0.0:
        raise ValueError(f"masses must be positive, got m_H={m_h}, m_R={m_r}")
    return 1.0 / (1.0 / m_h + 1.0 / m_r)


def permissible_speed(region: str | BodyRegion, robot_mass_kg: float = UR5_EFFECTIVE_MASS_KG,
                      transient: bool = True) -> float:
    """v_rel,max = F_max / sqrt(mu k) in m/s (ISO/TS 15066:2016 A.3.2, Formula A.6), k in N/m; F_max the
    quasi-static force of Table A.2, times the transient multiplier for a transient contact; 0.0 for a
    transient contact with the skull and forehead or the face. ``robot_mass_kg`` is m_R (Formula A.4)."""
    r = get_region(region)
    force = r.permissible_force_n(transient)
    if force == 0.0:
        return 0.0
    return force / math.sqrt(reduced_mass(r.effective_mass_kg, robot_mass_kg) * r.spring_constant_n_per_m)


class ContactCheck(NamedTuple):
    """One robot link against one body part, for the log: speed and limit in m/s, ``ok`` when speed <= limit."""

    region: str
    human_part: str
    robot_link: str
    speed: float
    limit: float
    transient: bool
    ok: bool

    def detail(self) -> str:
        kind = "transient" if self.transient else "quasi-static"
        if self.transient and self.limit == 0.0:
            kind += ": transient contact not permissible"
        return (f"contact: {self.robot_link} at {self.speed:.3f} m/s on the operator's {self.human_part} "
                f"({self.region}), limit {self.limit:.3f} m/s (ISO/TS 15066 Table A.2/A.3, {kind})")


def assess_contact(region: str | BodyRegion, relative_speed: float, robot_link: str, human_part: str,
                   robot_mass_kg: float = UR5_EFFECTIVE_MASS_KG, transient: bool = True) -> ContactCheck:
    """The structured check: ``relative_speed`` (m/s) is the speed of the robot link toward the body part;
    moving apart (<= 0) never breaks the limit."""
    speed = float(relative_speed)
    if not math.isfinite(speed):
        raise ValueError(f"relative speed must be finite, got {relative_speed!r}")
    r = get_region(region)
    limit = permissible_speed(r, robot_mass_kg, transient)
    return ContactCheck(r.key, human_part, robot_link, speed, limit, bool(transient), speed <= limit)


def check_contact(region: str | BodyRegion, relative_speed: float, t: float, task: str | None, robot_link: str,
                  human_part: str, robot_mass_kg: float = UR5_EFFECTIVE_MASS_KG,
                  transient: bool = True) -> Violation | None:
    """The rule: ``None`` when the contact is within the region's permissible speed, else a ``contact``
    violation by the robot at simulated time ``t`` during ``task``."""
    c = assess_contact(region, relative_speed, robot_link, human_part, robot_mass_kg, transient)
    return None if c.ok else Violation(ViolationKind.CONTACT, t, task, "robot", c.detail())
