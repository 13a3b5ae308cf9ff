"""Draw the operator's body as the human-motion FMU poses it, for fmus/README.md.

Three panels: (a) the stick figure from above at four instants (upright at the start, leaning toward a far
task, leaning and stepping toward a task far along the edge, and stretched toward a task out of reach), with
the table and the robot base; (b) the same instants seen from the side (along the table's y axis);
(c) the trunk lean, the step along the edge and the reach deficit over the run.

Usage: ``python fmus/plot_body.py [--out fmus/body.png]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from twin.core.components.human import BODY_POINTS, HumanFMU  # noqa: E402

H = 0.02
P = {name: k for k, name in enumerate(BODY_POINTS)}
# (command time, target, label): each one a reach to the task and work on it
TASKS = [
    (1.0, (0.35, 0.10, 0.00), "lean"),
    (12.0, (0.25, 0.90, 0.00), "lean + step"),
    (26.0, (0.05, -0.80, 0.05), "out of reach"),
]
STOP = 48.0
SEGMENTS = [
    ("pelvis", "chest"),
    ("chest", "neck"),
    ("neck", "head"),
    ("left_shoulder", "right_shoulder"),
    *((f"{s}_shoulder", f"{s}_elbow") for s in ("left", "right")),
    *((f"{s}_elbow", f"{s}_wrist") for s in ("left", "right")),
    *((f"{s}_wrist", f"{s}_hand") for s in ("left", "right")),
]
COLOURS = ["tab:gray", "tab:blue", "tab:green", "tab:red"]


def _run() -> dict:
    n_steps = round(STOP / H)
    at = {round(t / H): (p, label) for t, p, label in TASKS}
    rows, snaps = [], []
    with HumanFMU(None, "plot-body", {"seed": 3}) as human:
        anthro = human.anthropometry()
        snaps.append(("start", human.body(), human.posture(), human.outputs().hand))
        arrive = None
        for n in range(n_steps):
            if n in at:
                target, label = at[n]
                human.set_inputs(target=target, command=1, work_time=4.0)
                arrive = label
            human.do_step(n * H, H)
            out, posture = human.outputs(), human.posture()
            if arrive and out.state == 2:  # arrived: the posture while working
                snaps.append((arrive, human.body(), posture, out.hand))
                arrive = None
            rows.append([(n + 1) * H, posture.lean, posture.stance_now_y, posture.reach_deficit])
    return {"anthro": anthro, "snaps": snaps, "trace": np.array(rows)}


def _legs(body: np.ndarray, hip_width: float, floor: float = -0.75) -> list[np.ndarray]:
    """Hips (across the pelvis, parallel to the shoulder line seen from above) down to the feet on the floor."""
    lat = body[P["left_shoulder"], :2] - body[P["right_shoulder"], :2]
    lat /= np.linalg.norm(lat)
    pelvis = body[P["pelvis"], :3]
    legs = []
    for s in (1.0, -1.0):
        hip = pelvis + np.array([*(s * 0.5 * hip_width * lat), 0.0])
        foot = np.array([hip[0], hip[1], floor])
        legs.append(np.array([pelvis, hip, foot]))
    return legs


def plot(out: Path) -> Path:
    """Write the three-panel figure to ``out`` and return it."""
    r = _run()
    fig, ax = plt.subplots(1, 3, figsize=(16, 6.4), gridspec_kw={"width_ratios": [1.1, 1.1, 1.0]})
    top, side, tl = ax
    top.add_patch(plt.Rectangle((0.0, -0.6), 1.0, 1.2, fc="0.93", ec="0.5", label="table"))
    side.add_patch(plt.Rectangle((0.0, -0.04), 1.0, 0.04, fc="0.85", ec="0.5"))
    side.plot([0.05, 0.05], [-0.75, -0.04], color="0.6")
    side.plot([0.95, 0.95], [-0.75, -0.04], color="0.6")
    side.axhline(-0.75, color="0.4", lw=1)
    for a in (top, side):
        a.plot(0.0, 0.0, "ks", ms=9, label="robot base" if a is top else None)
    for (label, body, posture, hand), colour in zip(r["snaps"], COLOURS, strict=False):
        for a, (i, j) in ((top, (0, 1)), (side, (0, 2))):
            for p, q in SEGMENTS:
                a.plot(*([body[P[p], i], body[P[q], i]], [body[P[p], j], body[P[q], j]]), color=colour, lw=2)
            a.plot(body[P["head"], i], body[P["head"], j], "o", color=colour, ms=9)
            for leg in _legs(body, r["anthro"]["hip_width"]):
                a.plot(leg[:, i], leg[:, j], color=colour, lw=1.2, alpha=0.6)
            a.plot(hand[i], hand[j], "x", color=colour, ms=8, mew=2)
        text = f"{label}: lean {np.degrees(posture.lean):.0f} deg, step {posture.stance_now_y:+.2f} m"
        if not posture.reachable:
            text += f", {100 * posture.reach_deficit:.0f} cm short"
        top.plot([], [], color=colour, lw=2, label=text)
    top.set(xlabel="x (m)", ylabel="y (m)", title="(a) from above (x: the hand, here the task)", aspect="equal")
    top.set_xlim(-0.15, 1.45)
    top.set_ylim(-1.0, 1.0)
    top.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=8, ncol=1)
    side.set(xlabel="x (m)", ylabel="z (m)", title="(b) from the side: table top z = 0, floor z = -0.75", aspect="equal")
    side.set_xlim(-0.15, 1.45)
    t = r["trace"]
    tl.plot(t[:, 0], np.degrees(t[:, 1]), label="lean (deg)")
    tl.plot(t[:, 0], 100 * t[:, 2], label="step along the edge (cm, +y)")
    tl.plot(t[:, 0], 100 * t[:, 3], label="reach deficit (cm)")
    for tc, _, label in TASKS:
        tl.axvline(tc, color="0.7", ls=":")
        tl.annotate(label, (tc, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -12),
                    textcoords="offset points", fontsize=8)
    tl.set(xlabel="t (s)", title="(c) posture over the run (default parameters)")
    tl.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "body.png")
    args = parser.parse_args(argv)
    print(plot(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
