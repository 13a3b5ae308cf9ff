"""A scripted multi-task scenario for the hand outputs, and its recorded reference trace.

``tests/fmus/data/hand_reference.json`` holds, per run, the SHA-256 of every output of every step (the exact
IEEE-754 bits) and every 25th step's values as ``float.hex``. It was recorded from the hand-only FMU (the
model before the whole body was added), so the hand of the body FMU is checked bit for bit against it with
``reach_model`` 0.
"""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path

from twin.core.components.human import HumanFMU, HumanOutputs

REFERENCE = Path(__file__).with_name("data") / "hand_reference.json"
SAMPLE_EVERY = 25

# (step index, inputs): reaches, a retarget mid-reach, work on normal and rusted screws, a command 2 in the
# middle of the work, step-asides (command 3, and a changed target under 3), a moving robot, hints.
PLAN: list[tuple[int, dict]] = [
    (0, dict(target=(0.45, 0.12, 0.02), command=1, work_time=2.0, condition=0, robot=(0.45, 0.20, 0.15))),
    (150, dict(target=(0.40, 0.25, 0.05))),  # retarget while reaching
    (1100, dict(target=(0.60, -0.20, 0.03), work_time=3.0, condition=1, hint=(0.0, 1.0), robot=(0.2, -0.3, 0.4))),
    (1500, dict(robot=(0.55, -0.15, 0.10))),
    (2200, dict(target=(0.30, 0.05, 0.02), work_time=6.0, condition=0, hint=(-0.6, -0.8))),
    (2800, dict(command=2)),  # abandon the work
    (3100, dict(command=3, target=(0.95, 0.40, 0.20))),  # step aside
    (3160, dict(target=(0.90, -0.45, 0.25))),  # a new step-aside target mid-move
    (3700, dict(command=1, target=(0.20, -0.50, 0.00), work_time=1.0, hint=(0.0, 0.0), robot=(0.3, -0.4, 0.1))),
    (4700, dict(command=0)),
    (4800, dict(command=1, target=(1.25, 0.85, 0.90), work_time=0.5)),  # far corner of the box
    (6600, dict(command=1, target=(-0.25, -0.85, 0.05), work_time=0.5, robot=(0.0, 0.0, 0.5))),
]
RUNS: dict[str, dict] = {
    "defaults": dict(parameters={}, h=0.01, steps=10000),
    "noisy": dict(
        parameters=dict(seed=42, hand_speed=0.15, speed_sigma=0.3, work_time_sigma=0.4, x0=0.6, y0=-0.2, z0=0.3),
        h=0.02,
        steps=4500,
    ),
}


def trace(fmu: Path, run: str, extra: dict | None = None) -> list[HumanOutputs]:
    """Every step's outputs of ``run`` (a key of ``RUNS``); ``extra`` adds parameters."""
    spec = RUNS[run]
    h = spec["h"]
    scale = 0.01 / h  # the plan is in 10 ms steps
    plan = {round(n * scale): inputs for n, inputs in PLAN}
    out = []
    with HumanFMU(fmu, f"ref-{run}", {**spec["parameters"], **(extra or {})}) as human:
        for n in range(spec["steps"]):
            if n in plan:
                human.set_inputs(**plan[n])
            human.do_step(n * h, h)
            out.append(human.outputs())
    return out


def digest(outputs: list[HumanOutputs]) -> str:
    h = hashlib.sha256()
    n_real = 9
    for o in outputs:
        h.update(struct.pack(f"<{n_real}d{len(o) - n_real}i", *o))
    return h.hexdigest()


def record(fmu: Path) -> dict:
    ref = {}
    for run in RUNS:
        outs = trace(fmu, run)
        ref[run] = {
            "sha256": digest(outs),
            "fields": list(HumanOutputs._fields),
            "samples": {
                str(n): [float(v).hex() if isinstance(v, float) else v for v in outs[n]]
                for n in range(0, len(outs), SAMPLE_EVERY)
            },
        }
    return ref


if __name__ == "__main__":  # records the reference (only ever from the hand-only model)
    import sys

    REFERENCE.parent.mkdir(exist_ok=True)
    REFERENCE.write_text(json.dumps(record(Path(sys.argv[1])), indent=0) + "\n")
