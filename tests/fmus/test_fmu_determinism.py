"""Seeds, snapshots and serialised states (through twin.core.components.human.HumanFMU)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twin.core.components.human import FMUState, HumanFMU, HumanFMUError, HumanOutputs

H = 0.02
# Closer than comfort_distance to the first task, far from the others.
ROBOT = (0.45, 0.20, 0.15)
PLAN = [  # (step index, inputs)
    (0, dict(target=(0.45, 0.12, 0.02), command=1, work_time=2.0, condition=0, robot=ROBOT)),
    (400, dict(target=(0.60, -0.20, 0.03), work_time=3.0, condition=1, hint=(0.0, 1.0))),
    (800, dict(target=(0.30, 0.05, 0.02), work_time=1.0, condition=0, hint=(-0.6, -0.8))),
    (1100, dict(command=2)),
    (1150, dict(command=1, target=(0.50, 0.30, 0.02))),
]
N = 1500


def _run(h: HumanFMU, first: int = 0, last: int = N) -> list[HumanOutputs]:
    plan = dict(PLAN)
    out = []
    for n in range(first, last):
        if n in plan:
            h.set_inputs(**plan[n])
        h.do_step(n * H, H)
        out.append(h.outputs())
    return out


def _trace(fmu: Path, seed: int) -> list[HumanOutputs]:
    with HumanFMU(fmu, "a", {"seed": seed}) as h:
        return _run(h)


def test_same_seed_same_outputs(fmu: Path) -> None:
    assert _trace(fmu, 11) == _trace(fmu, 11)


def test_different_seeds_differ(fmu: Path) -> None:
    a, b = _trace(fmu, 11), _trace(fmu, 12)
    assert a != b
    # Same script, different draws: the same tasks get done, with different timing and stand-by points.
    assert a[-1].tasks_done == b[-1].tasks_done == 4
    assert {o.standby for o in a} != {o.standby for o in b}


def test_two_instances_are_independent(fmu: Path) -> None:
    """Interleaved stepping of two instances gives what each gives alone (no shared PRNG)."""
    alone = _trace(fmu, 5)
    plan = dict(PLAN)
    with HumanFMU(fmu, "x", {"seed": 5}) as x, HumanFMU(fmu, "y", {"seed": 99}) as y:
        got = []
        for n in range(N):
            if n in plan:
                x.set_inputs(**plan[n])
                y.set_inputs(**plan[n])
            y.do_step(n * H, H)
            x.do_step(n * H, H)
            y.outputs()
            got.append(x.outputs())
    assert got == alone


@pytest.mark.parametrize("branch_at", [200, 450, 1120])
def test_get_set_state_reproduces_continuation(fmu: Path, branch_at: int) -> None:
    with HumanFMU(fmu, "s", {"seed": 3}) as h:
        _run(h, 0, branch_at)
        snap = h.get_state()
        first = _run(h, branch_at, N)
        # A different branch in between must not leak into the replay.
        h.set_state(snap)
        h.set_inputs(command=2)
        _run(h, branch_at, branch_at + 50)
        h.set_state(snap)
        again = _run(h, branch_at, N)
    assert again == first


def test_serialised_state_restores_in_fresh_instance(fmu: Path) -> None:
    with HumanFMU(fmu, "orig", {"seed": 8}) as h:
        _run(h, 0, 600)
        blob = h.serialize()
        expected = _run(h, 600, N)
    assert isinstance(blob, bytes) and len(blob) > 100
    with HumanFMU(fmu, "fresh", {"seed": 1234}) as g:  # other seed: everything comes from the blob
        g.set_state(blob)
        assert _run(g, 600, N) == expected


def test_serialise_a_stored_snapshot(fmu: Path) -> None:
    with HumanFMU(fmu, "s", {"seed": 2}) as h:
        _run(h, 0, 300)
        snap = h.get_state()
        assert isinstance(snap, FMUState)
        _run(h, 300, 500)
        blob = h.serialize(snap)
        h.set_state(h.deserialize(blob))
        assert h.get("hand_x") == [_restore_and_read(fmu, blob)]


def _restore_and_read(fmu: Path, blob: bytes) -> float:
    with HumanFMU(fmu, "r") as g:
        g.set_state(blob)
        return g.outputs().hand_x


def test_corrupt_blob_is_refused(fmu: Path) -> None:
    with HumanFMU(fmu, "c") as h:
        blob = bytearray(h.serialize())
        blob[0] ^= 0xFF
        with pytest.raises(HumanFMUError, match="fmi2DeSerializeFMUstate.*not a human_motion state"):
            h.set_state(bytes(blob))
        with pytest.raises(HumanFMUError, match="wrong size"):
            h.set_state(bytes(blob[:-1]))
        h.do_step(0.0, 0.1)  # still usable


def test_adapter_errors_name_the_call(fmu: Path) -> None:
    with pytest.raises(HumanFMUError, match="unknown parameter 'hand_sped'"):
        HumanFMU(fmu, "p", {"hand_sped": 0.2})
    with pytest.raises(HumanFMUError, match="fmi2ExitInitializationMode.*sr2 must be >= sr1"):
        HumanFMU(fmu, "p", {"sr1": 0.3, "sr2": 0.2})
    h = HumanFMU(fmu, "p")
    with pytest.raises(HumanFMUError, match="fmi2DoStep.*does not continue"):
        h.do_step(5.0, 0.1)
    with pytest.raises(HumanFMUError, match="unknown input 'speed'"):
        h.set_inputs(speed=1.0)
    h.terminate()
    h.terminate()  # idempotent
    # After terminate the library may be unloaded: every call is an error, never a crash.
    for call in (lambda: h.do_step(0.0, 0.1), h.outputs, lambda: h.set_inputs(robot_x=0.1), h.get_state):
        with pytest.raises(HumanFMUError, match="after terminate"):
            call()


def test_outputs_type(fmu: Path) -> None:
    with HumanFMU(fmu, "o", {"x0": 0.5, "y0": 0.1, "z0": 0.2}, start_time=3.0) as h:
        h.do_step(3.0, 0.5)
        o = h.outputs()
        d = h.outputs_dict(o)
    assert o.hand == (0.5, 0.1, 0.2) and o.state == 0 and o.safety_range == 0.15
    assert np.isfinite(o.hand_speed_now)
    assert list(d) == list(HumanOutputs._fields) and d["hand_x"] == 0.5 and isinstance(d["state"], int)
