"""Fast adapter over the human-motion FMU (``fmus/build/human_motion.fmu``).

:class:`HumanFMU` wraps :class:`fmpy.fmi2.FMU2Slave` for the twin's inner loop:
value references are resolved once, inputs go in with one ``fmi2SetReal`` and
one ``fmi2SetInteger`` call, outputs come back with one ``fmi2GetReal`` and one
``fmi2GetInteger`` call into preallocated buffers, and every FMI status is
checked in one place (:meth:`HumanFMU._check`), which raises
:class:`HumanFMUError` naming the call and quoting the FMU's own log message.

The whole body comes separately, so that :meth:`HumanFMU.outputs` stays as
cheap as it was: :meth:`HumanFMU.body` reads the twelve :data:`BODY_POINTS`
(position and velocity) with one ``fmi2GetReal``, :meth:`HumanFMU.posture`
the trunk lean, the stance and whether the hand is within reach.

The FMU owns no clock: the caller passes ``t`` and ``h`` to :meth:`do_step`
(``t = n * h`` from an integer counter), and the FMU refuses a step that does
not continue from where the last one ended.

The ``human`` component: the operator's motion model (the FMU, or an injected stand-in with its ports).

Its outputs are the FMU's -- the working hand, its phase and counters -- and the whole body: twelve points
with their velocities (``body()``, ``twin.core.body.BODY_POINTS``), read after every step the FMU takes.

It is stepped at the macro step while the hand moves. A resting hand (working or standing by) whose
inputs did not change is not stepped at all: the next step takes the FMU in one ``doStep`` from where
its clock stands up to the current time (the FMU is exact whatever the step size, fmus/README.md),
never past ``next_event_s``, the end of its current phase.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.resources
import os
import shutil
import weakref
import zipfile
from collections.abc import Mapping
from enum import IntEnum
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import fmpy
import numpy as np
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
    fmi2Integer,
    fmi2OK,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.model_description import ModelDescription, read_model_description

from planner.domain import Task
from twin.core.components.clock import clock, first_step_reaching
from twin.core.context import run_state

__all__ = [
    "ANTHROPOMETRY_NAMES",
    "BODY_OUTPUT_NAMES",
    "BODY_POINTS",
    "FMUState",
    "HumanFMU",
    "HumanFMUError",
    "HumanOutputs",
    "INPUT_NAMES",
    "PARAMETER_NAMES",
    "Posture",
    "build_user_fmu",
    "fmu_path",
    "user_fmu_path",
]

# The checkout (the tests' root); an installed wheel has no checkout, only the package data below.
REPO_ROOT = Path(__file__).resolve().parents[3]
_FMUS = Path(str(importlib.resources.files("fmus")))
_PACKAGE_FMU = _FMUS / "build" / "human_motion.fmu"
_SOURCE_DIR = _FMUS / "human_motion"

_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

REAL_INPUTS = (
    "target_x",
    "target_y",
    "target_z",
    "work_time",
    "robot_x",
    "robot_y",
    "robot_z",
    "hint_x",
    "hint_y",
)
INTEGER_INPUTS = ("command", "condition")
INPUT_NAMES = REAL_INPUTS + INTEGER_INPUTS
# Vector shorthands accepted by HumanFMU.set_inputs.
_VECTOR_INPUTS = {
    "target": ("target_x", "target_y", "target_z"),
    "robot": ("robot_x", "robot_y", "robot_z"),
    "hint": ("hint_x", "hint_y"),
}
PARAMETER_NAMES = (
    "hand_speed",
    "x0",
    "y0",
    "z0",
    "sr1",
    "sr2",
    "comfort_distance",
    "standby_distance",
    "standby_lift",
    "direction_noise",
    "offscript_probability",
    "work_time_sigma",
    "standby_distance_sigma",
    "speed_sigma",
    "ws_x_min",
    "ws_x_max",
    "ws_y_min",
    "ws_y_max",
    "ws_z_min",
    "ws_z_max",
    "seed",
    "stance_x",
    "stance_y",
    "facing",
    "floor_z",
    "stature",
    "handedness",
    "reach_model",
    "fitts_a",
    "fitts_b",
    "fitts_w",
    "peak_speed",
    "max_lean",
    "max_step",
)
# The operator's body points, in the FMU's order; the twin publishes them as /tf frames ``human/<point>``.
BODY_POINTS = (
    "pelvis",
    "chest",
    "neck",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)
# What HumanFMU.body() reads, row by row: x, y, z, vx, vy, vz of each point.
_BODY_STATE_NAMES = tuple(f"{p}_{c}" for p in BODY_POINTS for c in ("x", "y", "z", "vx", "vy", "vz"))
_BODY_SPEED_NAMES = tuple(f"{p}_speed" for p in BODY_POINTS)
BODY_OUTPUT_NAMES = _BODY_STATE_NAMES + _BODY_SPEED_NAMES
# Calculated parameters: segment lengths and heights from stature (Winter 2009, Fig. 4.1).
ANTHROPOMETRY_NAMES = (
    "upper_arm_length",
    "forearm_length",
    "hand_length",
    "shoulder_width",
    "hip_width",
    "trunk_length",
    "neck_length",
    "hip_height",
    "shoulder_height",
    "reach_max",
    "reach_min",
)


class Command(IntEnum):
    """The FMU's ``command`` input (fmus/README.md): what the operator is told to do."""

    STAND_BY = 0  # no new order
    WORK = 1  # go to the target and work on it (a rising edge starts a task)
    RETREAT = 2  # move to the stand-by point
    STEP_ASIDE = 3  # go to the target and rest there: no work, not counted


class Phase(IntEnum):
    """The FMU's ``state`` output (fmus/README.md, 001 Table 1): the hand's phase."""

    IDLE = 0  # at a stand-by point
    MOVING = 1  # reaching, retreating or stepping aside
    WORKING = 2
    DRIFTING = 3  # to stand-by after a task


class HumanFMUError(RuntimeError):
    """An FMI call on the human-motion FMU did not return fmi2OK, or bad use of the adapter."""


class HumanOutputs(NamedTuple):
    """All outputs of the FMU after a step (names as in ``modelDescription.xml``)."""

    hand_x: float
    hand_y: float
    hand_z: float
    hand_speed_now: float
    safety_range: float
    standby_x: float
    standby_y: float
    standby_z: float
    next_event_s: float
    state: int
    tasks_done: int
    standby_direction: int
    standby_intended: int
    standby_count: int
    standby_offscript: int
    standby_rule: int

    @property
    def hand(self) -> tuple[float, float, float]:
        """Hand position (m)."""
        return (self.hand_x, self.hand_y, self.hand_z)

    @property
    def standby(self) -> tuple[float, float, float]:
        """Last stand-by point chosen (m)."""
        return (self.standby_x, self.standby_y, self.standby_z)


class Posture(NamedTuple):
    """The body's posture after a step (:meth:`HumanFMU.posture`)."""

    lean: float  # rad, trunk lean from vertical
    twist: float  # rad, twist of the shoulder line about the vertical (counter-clockwise positive)
    stance_now_x: float  # m, midpoint between the feet now
    stance_now_y: float
    reach_deficit: float  # m, hand to the arm's reach; 0 when reachable
    reachable: int  # 1 when the working hand point is the hand, 0 when the arm stretches toward it

    @property
    def stance(self) -> tuple[float, float]:
        """Midpoint between the feet now (m)."""
        return (self.stance_now_x, self.stance_now_y)


_REAL_OUTPUTS = HumanOutputs._fields[:9]
_INTEGER_OUTPUTS = HumanOutputs._fields[9:]
_N_REAL_OUT = ctypes.c_size_t(len(_REAL_OUTPUTS))
_N_INT_OUT = ctypes.c_size_t(len(_INTEGER_OUTPUTS))
_POSTURE_REAL = Posture._fields[:5]
_N_BODY = ctypes.c_size_t(len(_BODY_STATE_NAMES))
_N_BODY_SPEED = ctypes.c_size_t(len(_BODY_SPEED_NAMES))
_N_POSTURE_REAL = ctypes.c_size_t(len(_POSTURE_REAL))
_N_ONE = ctypes.c_size_t(1)
_c_double = ctypes.c_double


def _closed_call(*args: object) -> int:
    """Stands in for the FMI functions after terminate(): returns fmi2Error."""
    return 3


_make_outputs = HumanOutputs._make


class FMUState:
    """Opaque handle to an FMU snapshot taken by :meth:`HumanFMU.get_state`.

    Freed when its :class:`HumanFMU` terminates.
    """

    __slots__ = ("_handle", "_owner")

    def __init__(self, handle: fmi2FMUstate, owner: HumanFMU) -> None:
        self._handle = handle
        self._owner = weakref.ref(owner)


def fmu_path(build: bool = False) -> Path:
    """The human-motion FMU the twin runs, found without building anything.

    In this order: ``$HRC_TWIN_FMU`` when set; the package's own
    ``fmus/build/human_motion.fmu`` (a wheel carries it, built by its build
    hook; in a checkout ``make setup`` builds it); the per-user copy that
    ``twin fmu build`` writes (:func:`user_fmu_path`). A copy whose
    ``sources/`` differ from the installed C sources is out of date and is
    not used.

    Args:
        build: build the per-user copy first when no up-to-date FMU is found
            (``twin fmu build`` does this; a run never does).

    Raises:
        HumanFMUError: none found (the message says how to build one), or the build failed.
    """
    env = os.environ.get("HRC_TWIN_FMU")
    if env:
        if not Path(env).is_file():
            raise HumanFMUError(f"HRC_TWIN_FMU={env}: no such file")
        return Path(env)
    shipped = _PACKAGE_FMU
    if shipped.is_file() and _is_current(shipped):
        return shipped
    user = user_fmu_path()
    if user.is_file() and _is_current(user):
        return user
    if build:
        return build_user_fmu()
    if shipped.is_file():
        raise HumanFMUError(f"{shipped} is older than its C sources in {_SOURCE_DIR}: rebuild it with "
                            "`make fmu` (in a checkout) or `twin fmu build`")
    raise HumanFMUError(f"the human-motion FMU is not built ({shipped} not found): build it with "
                        "`twin fmu build` (needs gcc) or, in a checkout, `make setup`")


def user_fmu_path() -> Path:
    """The per-user FMU for the installed C sources: ``$XDG_CACHE_HOME/hrc-twin/fmu/<sources digest>/``
    (``~/.cache`` when unset), so that another version's copy is never picked up."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "hrc-twin" / "fmu" / _sources_digest()[:16] / "human_motion.fmu"


def build_user_fmu(force: bool = False) -> Path:
    """Compile the installed C sources into :func:`user_fmu_path` (``twin fmu build``; needs gcc)."""
    from fmus import build as fmu_build

    try:
        return fmu_build.build(force=force, quiet=True, out_dir=user_fmu_path().parent)
    except fmu_build.BuildError as exc:
        raise HumanFMUError(f"FMU build failed: {exc}") from None


_SOURCE_NAMES = ("model.c", "fmi2_cs.c", "model.h", "prng.h", "buildDescription.xml")


def _sources_digest() -> str:
    h = hashlib.sha256()
    for name in (*_SOURCE_NAMES, "modelDescription.xml"):
        p = _SOURCE_DIR / name
        h.update(name.encode())
        h.update(p.read_bytes() if p.is_file() else b"")
    return h.hexdigest()


def _is_current(fmu: Path) -> bool:
    """The FMU was built from the installed sources: its ``sources/`` and ``modelDescription.xml`` are theirs."""
    if not _SOURCE_DIR.is_dir():
        return True  # no sources to compare with
    try:
        with zipfile.ZipFile(fmu) as zf:
            for name in _SOURCE_NAMES:
                if zf.read(f"sources/{name}") != (_SOURCE_DIR / name).read_bytes():
                    return False
            return zf.read("modelDescription.xml") == (_SOURCE_DIR / "modelDescription.xml").read_bytes()
    except (OSError, KeyError, zipfile.BadZipFile):
        return False


@lru_cache(maxsize=8)
def _model_description(path: str, mtime_ns: int) -> ModelDescription:
    del mtime_ns  # part of the cache key only
    return read_model_description(path)


class HumanFMU:
    """One instance of the human-motion FMU, initialised and ready to step.

    Args:
        path: the ``.fmu`` file (default: :func:`fmu_path`).
        instance_name: FMI instance name (shows in the FMU's log messages).
        parameters: parameter values by name (:data:`PARAMETER_NAMES`: ``hand_speed``, ..., ``seed``,
            ``stature``, ...);
            unknown names raise :class:`HumanFMUError`.
        start_time: simulated start time (s).
        inputs: initial input values, set before initialisation.

    Use as a context manager, or call :meth:`terminate` (idempotent).
    """

    def __init__(
        self,
        path: str | Path | None = None,
        instance_name: str = "human",
        parameters: Mapping[str, float | int] | None = None,
        start_time: float = 0.0,
        inputs: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = Path(path) if path is not None else fmu_path()
        if not self.path.is_file():
            raise HumanFMUError(f"{self.path}: FMU file not found")
        self.instance_name = instance_name
        self.messages: list[str] = []
        self._closed = True
        self._initialized = False
        self._states: list[fmi2FMUstate] = []
        self._input_cache: dict[tuple[str, ...], tuple[Any, ...]] = {}
        self.input_version = 0
        md = _model_description(str(self.path), self.path.stat().st_mtime_ns)
        self.model_description = md
        self._vr: dict[str, int] = {v.name: v.valueReference for v in md.modelVariables}
        self._type: dict[str, str] = {v.name: v.type for v in md.modelVariables}
        self._causality: dict[str, str] = {v.name: v.causality for v in md.modelVariables}
        missing = [n for n in (*BODY_OUTPUT_NAMES, *Posture._fields) if n not in self._vr]
        if missing:
            raise HumanFMUError(f"{self.path} has no {missing[0]} output: an FMU built before the body model; "
                                "rebuild it (`make fmu` in a checkout, or `twin fmu build`)")

        self._unzipdir = fmpy.extract(str(self.path))
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._unzipdir, True)
        self._slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._setup_functions()
        self._callbacks = self._make_callbacks()
        try:
            self._slave.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            self._slave.freeLibrary()
            raise HumanFMUError(f"fmi2Instantiate failed for {self.path}: {self._last_message()}") from exc
        self._c = self._slave.component
        self._cp = ctypes.c_void_p(self._c)
        self._closed = False
        try:
            self._check("fmi2SetupExperiment", self._f_setup(self._c, 0, 0.0, float(start_time), 0, 0.0))
            if parameters:
                self.set_parameters(parameters)
            if inputs:
                self.set_inputs(**inputs)
            self._check("fmi2EnterInitializationMode", self._f_enter(self._c))
            self._check("fmi2ExitInitializationMode", self._f_exit(self._c))
        except Exception:
            self.terminate()
            raise
        self._initialized = True
        self._out_real_vr = (fmi2ValueReference * len(_REAL_OUTPUTS))(*(self._vr[n] for n in _REAL_OUTPUTS))
        self._out_int_vr = (fmi2ValueReference * len(_INTEGER_OUTPUTS))(*(self._vr[n] for n in _INTEGER_OUTPUTS))
        self._out_real = (fmi2Real * len(_REAL_OUTPUTS))()
        self._out_int = (fmi2Integer * len(_INTEGER_OUTPUTS))()
        n_body = len(_BODY_STATE_NAMES)
        self._body_vr = (fmi2ValueReference * n_body)(*(self._vr[n] for n in _BODY_STATE_NAMES))
        self._body_buf = (fmi2Real * n_body)()
        self._body_view = np.ctypeslib.as_array(self._body_buf).reshape(len(BODY_POINTS), 6)
        n_speed = len(_BODY_SPEED_NAMES)
        self._speed_vr = (fmi2ValueReference * n_speed)(*(self._vr[n] for n in _BODY_SPEED_NAMES))
        self._speed_buf = (fmi2Real * n_speed)()
        self._speed_view = np.ctypeslib.as_array(self._speed_buf)
        self._posture_vr = (fmi2ValueReference * len(_POSTURE_REAL))(*(self._vr[n] for n in _POSTURE_REAL))
        self._posture_real = (fmi2Real * len(_POSTURE_REAL))()
        self._reachable_vr = (fmi2ValueReference * 1)(self._vr["reachable"])
        self._reachable = (fmi2Integer * 1)()

    # ------------------------------------------------------------------ plumbing

    def _setup_functions(self) -> None:
        dll = self._slave.dll
        # fmpy set argtypes and restype on the library's attributes; calling
        # them directly skips its wrapper so that _check sees every status.
        typed = {
            name: getattr(dll, f"fmi2{name}")
            for name in (
                "SetupExperiment",
                "EnterInitializationMode",
                "ExitInitializationMode",
                "Terminate",
                "SetReal",
                "SetInteger",
                "GetReal",
                "GetInteger",
                "GetFMUstate",
                "SetFMUstate",
                "FreeFMUstate",
                "SerializedFMUstateSize",
                "SerializeFMUstate",
                "DeSerializeFMUstate",
            )
        }
        self._f_setup = typed["SetupExperiment"]
        self._f_enter = typed["EnterInitializationMode"]
        self._f_exit = typed["ExitInitializationMode"]
        self._f_terminate = typed["Terminate"]
        self._f_set_real = typed["SetReal"]
        self._f_set_int = typed["SetInteger"]
        self._f_get_real = typed["GetReal"]
        self._f_get_int = typed["GetInteger"]
        self._f_get_state = typed["GetFMUstate"]
        self._f_set_state = typed["SetFMUstate"]
        self._f_free_state = typed["FreeFMUstate"]
        self._f_state_size = typed["SerializedFMUstateSize"]
        self._f_serialize = typed["SerializeFMUstate"]
        self._f_deserialize = typed["DeSerializeFMUstate"]

        # The inner loop uses separate function objects for the same symbols
        # (dll[name] makes a new one) without argtypes, called with ready-made
        # ctypes arguments: ctypes then skips argument conversion, which is
        # most of the cost of a call (about 1.9 us -> 0.3 us for fmi2GetReal).
        def fast(name: str) -> Any:
            fn = dll[name]
            fn.restype = ctypes.c_int
            return fn

        self._x_set_real = fast("fmi2SetReal")
        self._x_set_int = fast("fmi2SetInteger")
        self._x_get_real = fast("fmi2GetReal")
        self._x_get_int = fast("fmi2GetInteger")
        self._x_do_step = fast("fmi2DoStep")
        self._true = ctypes.c_int(1)

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        messages = self.messages

        def logger(env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            messages.append(f"[{label}] {message.decode('utf-8', 'replace')}")
            del messages[:-100]  # keep the last hundred

        cb = fmi2CallbackFunctions()
        self._logger_fn = fmi2CallbackLoggerTYPE(logger)
        cb.logger = self._logger_fn
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        from fmpy.logging import addLoggerProxy

        # The proxy formats the variadic arguments the FMU passes to its logger.
        addLoggerProxy(ctypes.byref(cb))
        return cb

    def _last_message(self) -> str:
        return self.messages[-1] if self.messages else "no message from the FMU"

    def _check(self, call: str, status: int) -> None:
        """The one place where FMI statuses are checked.

        Hot paths call it only when the status is not fmi2OK (0), to save a
        Python call per FMI call.
        """
        if status != fmi2OK:
            if self._closed:
                raise HumanFMUError(f"{self.instance_name}: {call} after terminate()")
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            raise HumanFMUError(f"{self.instance_name}: {call} returned fmi2{label}: {self._last_message()}")

    def _require_open(self, call: str) -> None:
        if self._closed:
            raise HumanFMUError(f"{self.instance_name}: {call} after terminate()")

    # ------------------------------------------------------------------ values

    def set_parameters(self, parameters: Mapping[str, float | int]) -> None:
        """Set parameters (only before initialisation; the constructor calls this).

        Names: :data:`PARAMETER_NAMES`.
        """
        self._require_open("set_parameters")
        for name in parameters:
            if self._causality.get(name) != "parameter":
                raise HumanFMUError(f"unknown parameter {name!r}; known: {', '.join(PARAMETER_NAMES)}")
        self._set(parameters, "set_parameters")

    def set_inputs(self, **named: Any) -> None:
        """Set inputs by name with one fmi2SetReal and one fmi2SetInteger call.

        Names are those of ``modelDescription.xml`` (``target_x``, ``command``, ...);
        ``target=(x, y, z)``, ``robot=(x, y, z)`` and ``hint=(x, y)`` are shorthands.
        """
        self.input_version += 1  # a master that steps lazily learns that an input changed
        key = tuple(named)
        entry = self._input_cache.get(key)
        if entry is None:
            if not _VECTOR_INPUTS.keys().isdisjoint(named):
                self.set_inputs(**self._expand(named))
                return
            entry = self._input_cache[key] = self._input_entry(key)
        reals, ints, vr_r, val_r, vr_i, val_i, n_r, n_i = entry
        if reals:
            for i, n in enumerate(reals):
                val_r[i] = named[n]
            status = self._x_set_real(self._cp, vr_r, n_r, val_r)
            if status:
                self._check("fmi2SetReal", status)
        if ints:
            for i, n in enumerate(ints):
                v = named[n]
                if int(v) != v:
                    raise HumanFMUError(f"set_inputs: {n} must be an integer, got {v!r}")
                val_i[i] = int(v)
            status = self._x_set_int(self._cp, vr_i, n_i, val_i)
            if status:
                self._check("fmi2SetInteger", status)

    @staticmethod
    def _expand(named: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, value in named.items():
            names = _VECTOR_INPUTS.get(name)
            if names is None:
                out[name] = value
                continue
            if len(value) != len(names):
                raise HumanFMUError(f"set_inputs: {name} needs {len(names)} components, got {len(value)}")
            out.update(zip(names, value, strict=True))
        return out

    def _input_entry(self, key: tuple[str, ...]) -> tuple[Any, ...]:
        for name in key:
            if self._causality.get(name) != "input":
                raise HumanFMUError(f"set_inputs: unknown input {name!r}; known: {', '.join(INPUT_NAMES)}")
        reals = tuple(n for n in key if self._type[n] == "Real")
        ints = tuple(n for n in key if self._type[n] == "Integer")
        return (
            reals,
            ints,
            (fmi2ValueReference * len(reals))(*(self._vr[n] for n in reals)),
            (fmi2Real * len(reals))(),
            (fmi2ValueReference * len(ints))(*(self._vr[n] for n in ints)),
            (fmi2Integer * len(ints))(),
            ctypes.c_size_t(len(reals)),
            ctypes.c_size_t(len(ints)),
        )

    def _set(self, values: Mapping[str, Any], call: str) -> None:
        reals = [(self._vr[n], float(v)) for n, v in values.items() if self._type[n] == "Real"]
        ints = [(self._vr[n], int(v)) for n, v in values.items() if self._type[n] == "Integer"]
        if reals:
            vr = (fmi2ValueReference * len(reals))(*(r for r, _ in reals))
            val = (fmi2Real * len(reals))(*(v for _, v in reals))
            self._check("fmi2SetReal", self._f_set_real(self._c, vr, len(reals), val))
        if ints:
            vr = (fmi2ValueReference * len(ints))(*(r for r, _ in ints))
            val = (fmi2Integer * len(ints))(*(v for _, v in ints))
            self._check("fmi2SetInteger", self._f_set_int(self._c, vr, len(ints), val))

    def get(self, *names: str) -> list[float | int]:
        """Read any variables by name (slower path, for tests and logging)."""
        self._require_open("get")
        out: list[float | int] = []
        for n in names:
            if n not in self._vr:
                raise HumanFMUError(f"get: unknown variable {n!r}")
            vr = (fmi2ValueReference * 1)(self._vr[n])
            if self._type[n] == "Real":
                buf: Any = (fmi2Real * 1)()
                self._check("fmi2GetReal", self._f_get_real(self._c, vr, 1, buf))
            else:
                buf = (fmi2Integer * 1)()
                self._check("fmi2GetInteger", self._f_get_int(self._c, vr, 1, buf))
            out.append(buf[0])
        return out

    # ------------------------------------------------------------------ stepping

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` (the end of the previous step) to ``t + h``."""
        status = self._x_do_step(self._cp, _c_double(t), _c_double(h), self._true)
        if status:
            self._check("fmi2DoStep", status)

    def outputs(self) -> HumanOutputs:
        """All outputs, with one fmi2GetReal and one fmi2GetInteger call."""
        status = self._x_get_real(self._cp, self._out_real_vr, _N_REAL_OUT, self._out_real)
        if status:
            self._check("fmi2GetReal", status)
        status = self._x_get_int(self._cp, self._out_int_vr, _N_INT_OUT, self._out_int)
        if status:
            self._check("fmi2GetInteger", status)
        return _make_outputs(self._out_real[:] + self._out_int[:])

    def body(self) -> np.ndarray:
        """The body points now: a fresh ``(12, 6)`` array, one row per :data:`BODY_POINTS` entry with
        x, y, z (m) and vx, vy, vz (m/s), read with one fmi2GetReal into a preallocated buffer."""
        status = self._x_get_real(self._cp, self._body_vr, _N_BODY, self._body_buf)
        if status:
            self._check("fmi2GetReal", status)
        return self._body_view.copy()

    def body_speeds(self) -> np.ndarray:
        """The speed (m/s) of each of the :data:`BODY_POINTS`: a fresh ``(12,)`` array, one fmi2GetReal."""
        status = self._x_get_real(self._cp, self._speed_vr, _N_BODY_SPEED, self._speed_buf)
        if status:
            self._check("fmi2GetReal", status)
        return self._speed_view.copy()

    def posture(self) -> Posture:
        """Trunk lean and twist, the stance after stepping and the reachability of the hand
        (one fmi2GetReal and one fmi2GetInteger)."""
        status = self._x_get_real(self._cp, self._posture_vr, _N_POSTURE_REAL, self._posture_real)
        if status:
            self._check("fmi2GetReal", status)
        status = self._x_get_int(self._cp, self._reachable_vr, _N_ONE, self._reachable)
        if status:
            self._check("fmi2GetInteger", status)
        return Posture(*self._posture_real[:], self._reachable[0])

    def anthropometry(self) -> dict[str, float]:
        """The calculated parameters (segment lengths and heights in m, from ``stature``) by name."""
        self._require_open("anthropometry")
        return {n: float(v) for n, v in zip(ANTHROPOMETRY_NAMES, self.get(*ANTHROPOMETRY_NAMES), strict=True)}

    def outputs_dict(self, out: HumanOutputs | None = None) -> dict[str, float | int]:
        """``out`` (default: fresh :meth:`outputs`) as a plain dict, e.g. for a JSON log record."""
        return (out if out is not None else self.outputs())._asdict()

    # ------------------------------------------------------------------ FMU state

    def get_state(self) -> FMUState:
        """Snapshot the complete FMU state (model, random stream, time)."""
        self._require_open("get_state")
        handle = fmi2FMUstate()
        self._check("fmi2GetFMUstate", self._f_get_state(self._c, ctypes.byref(handle)))
        self._states.append(handle)
        return FMUState(handle, self)

    def set_state(self, state: FMUState | bytes) -> None:
        """Restore a snapshot from :meth:`get_state`, or bytes from :meth:`serialize`."""
        self._require_open("set_state")
        if isinstance(state, bytes | bytearray):
            state = self.deserialize(bytes(state))
        if not isinstance(state, FMUState) or state._owner() is not self:
            raise HumanFMUError("set_state: the state must come from this instance's get_state() or deserialize()")
        self._check("fmi2SetFMUstate", self._f_set_state(self._c, state._handle))

    def serialize(self, state: FMUState | None = None) -> bytes:
        """Serialise ``state`` (default: the current state) to bytes."""
        self._require_open("serialize")
        own = state is None
        if state is None:
            state = self.get_state()
        size = ctypes.c_size_t()
        self._check("fmi2SerializedFMUstateSize", self._f_state_size(self._c, state._handle, ctypes.byref(size)))
        buf = ctypes.create_string_buffer(size.value)
        self._check("fmi2SerializeFMUstate", self._f_serialize(self._c, state._handle, buf, size))
        if own:
            self._free(state._handle)
        return buf.raw

    def deserialize(self, data: bytes) -> FMUState:
        """Turn bytes from :meth:`serialize` (any instance of this FMU) into a state handle."""
        self._require_open("deserialize")
        handle = fmi2FMUstate()
        buf = ctypes.create_string_buffer(data, len(data))
        self._check("fmi2DeSerializeFMUstate", self._f_deserialize(self._c, buf, len(data), ctypes.byref(handle)))
        self._states.append(handle)
        return FMUState(handle, self)

    def release_state(self, state: FMUState) -> None:
        """Free a snapshot from :meth:`get_state` or :meth:`deserialize` now (else at :meth:`terminate`)."""
        if isinstance(state, FMUState) and state._owner() is self and not self._closed:
            self._free(state._handle)

    def _free(self, handle: fmi2FMUstate) -> None:
        for i, h in enumerate(self._states):
            if h is handle:
                del self._states[i]
                break
        self._f_free_state(self._c, ctypes.byref(handle))

    # ------------------------------------------------------------------ lifetime

    def terminate(self) -> None:
        """Terminate and free the instance; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        try:
            for handle in self._states:
                self._f_free_state(self._c, ctypes.byref(handle))
            self._states.clear()
            if self._initialized:
                self._f_terminate(self._c)
            self._slave.freeInstance()
        finally:
            # A NULL component makes any later FMI call return fmi2Error instead of crashing.
            # The library may be unloaded now: calling into it would crash, so
            # the inner-loop entry points become a stub that reports an error.
            self._c = None
            self._cp.value = None
            self._x_set_real = self._x_set_int = self._x_get_real = self._x_get_int = _closed_call
            self._x_do_step = _closed_call
            self._cleanup()

    close = terminate

    def __enter__(self) -> HumanFMU:
        return self

    def __exit__(self, *exc: object) -> None:
        self.terminate()

    def __repr__(self) -> str:
        status = "terminated" if self._closed else "open"
        return f"HumanFMU({self.instance_name!r}, {status})"


PROBE_S = 120.0


@run_state("t", "inputs_seen", "out", "hand", "body", "body_version", "do_steps")
class HumanComponent:
    def __init__(self, fmu: Any, h: float, lockstep: bool):
        self.fmu = fmu
        self.h = h
        self.lockstep = lockstep
        self.t = 0.0  # where the FMU's clock stands (behind the master while the hand rests unstepped)
        self.inputs_seen = -1  # FMU inputs changed since its last step: it must be stepped
        # Read at the first step (start): an injected human is checked for its ports by the diagram first.
        self.out = None
        self.hand = None
        self.body = None  # (12, 6): the body points and their velocities (twin.core.body.BODY_POINTS)
        self.body_version = 0  # bumped whenever the body is read anew
        self.do_steps = 0  # FMU doStep calls (twin bench's work counts)
        self.u = None  # the inputs, wired by the diagram (bind): the tool position

    def bind(self, u, send) -> None:  # noqa: ARG002 - the human sends no events
        self.u = u

    @property
    def tasks_done(self) -> int:
        """The FMU's count of finished tasks, as last read (0 before the first read)."""
        return 0 if self.out is None else self.out.tasks_done

    def start(self) -> None:
        """At the first macro step: the outputs as the FMU gives them after initialisation."""
        self.out = self.fmu.outputs()
        self.hand = (self.out.hand_x, self.out.hand_y, self.out.hand_z)
        self.body = self.fmu.body()
        self.body_version += 1
        self.t = 0.0
        self.inputs_seen = -1

    # -- when it needs a step ---------------------------------------------------------------
    def quiet(self) -> bool:
        """The hand rests (working or standing by) and no input changed since the FMU's last step."""
        out = self.out
        return out.hand_speed_now == 0.0 and out.state in (Phase.IDLE, Phase.WORKING) and self.fmu.input_version == self.inputs_seen

    def quiet_until(self) -> float | None:
        """The end of the resting phase (``next_event_s``), or ``None`` while the hand moves."""
        return self.out.next_event_s if self.quiet() else None

    def next_step(self, n: int) -> int:
        """The first macro step from ``n`` on that this component needs (``n``: this one)."""
        until = self.quiet_until()
        return n if until is None else first_step_reaching(until, n, self.h)

    # -- stepping -----------------------------------------------------------------------------
    def sync(self, t: float, tool=None) -> None:
        """Bring the FMU to ``t`` with the inputs it has (one long step over a resting hand), seeing the tool
        where its input says (``tool``: where it was read already)."""
        if self.t < t:
            if tool is None:
                tool = self.u.tool_position()
            self.fmu.set_inputs(robot_x=float(tool[0]), robot_y=float(tool[1]), robot_z=float(tool[2]))
            self.fmu.do_step(self.t, t - self.t)
            self.do_steps += 1
            self.t = t

    def step(self, n: int):
        """The FMU over step ``n``, seeing the tool where its input says it is at ``t_n``; a resting hand whose
        phase does not end in this step is not stepped."""
        if not self.lockstep and self.quiet() and n < first_step_reaching(self.out.next_event_s, n, self.h):
            return self.out
        tool = self.u.tool_position()
        t = clock(n, self.h)
        self.sync(t, tool)
        fmu = self.fmu
        fmu.set_inputs(robot_x=float(tool[0]), robot_y=float(tool[1]), robot_z=float(tool[2]))
        fmu.do_step(t, self.h)
        self.do_steps += 1
        self.t = clock(n + 1, self.h)
        self.inputs_seen = fmu.input_version
        self.out = fmu.outputs()
        self.hand = (self.out.hand_x, self.out.hand_y, self.out.hand_z)
        self.body = fmu.body()
        self.body_version += 1
        return self.out

    # -- orders from the master -----------------------------------------------------------------
    def order(self, task: Task, hint: tuple[float, float]) -> None:
        """Start ``task`` (Command.WORK); ``hint`` is 000 Case II's direction of the unfinished tasks."""
        p = task.position
        self.fmu.set_inputs(target_x=p[0], target_y=p[1], target_z=p[2], work_time=task.human_time,
                            condition=1 if task.rusted else 0, hint_x=hint[0], hint_y=hint[1], command=Command.WORK)

    def step_aside(self, point, t: float | None = None) -> None:
        """Go to ``point`` and rest there (Command.STEP_ASIDE: no work, not counted), at ``t`` (the FMU reaches
        it with its old inputs first)."""
        if t is not None:
            self.sync(t)
        self.fmu.set_inputs(target_x=point[0], target_y=point[1], target_z=point[2], command=Command.STEP_ASIDE)

    def pose_for(self, point) -> tuple | None:
        """How the operator would stand with the working hand stepped aside to ``point``: ``(body points (12, 6),
        reachable)``, from the FMU itself (its state saved, the step-aside played to its end, the state restored:
        the run does not notice), or None for a human that cannot be asked (no FMU state)."""
        fmu = self.fmu
        if not all(callable(getattr(fmu, m, None)) for m in ("get_state", "set_state", "posture", "release_state")):
            return None
        version = fmu.input_version
        snap = fmu.get_state()
        try:
            fmu.set_inputs(target_x=float(point[0]), target_y=float(point[1]), target_z=float(point[2]), command=Command.STEP_ASIDE)
            fmu.do_step(self.t, PROBE_S)
            return fmu.body(), bool(fmu.posture().reachable)
        finally:
            fmu.set_state(snap)
            fmu.release_state(snap)
            fmu.input_version = version

    def release(self) -> None:
        """Drop the command, so the next order is a rising edge even at the same target."""
        self.fmu.set_inputs(command=Command.STAND_BY)

    def outputs_dict(self, out=None) -> dict[str, float]:
        return self.fmu.outputs_dict(self.out if out is None else out)

    def terminate(self) -> None:
        if hasattr(self.fmu, "terminate"):
            self.fmu.terminate()
