"""Draw what the human-motion FMU does, for fmus/README.md.

Three panels: (a) the hand's path over three tasks with the robot tool and the
stand-by points; (b) the hand speed against the minimum-jerk peak 1.875 x
hand_speed; (c) how far the stand-by direction lands from the sector the
000 Sec. III-A rules intend, over 400 seeded tasks at the default noise.

Usage: ``python fmus/plot_behaviour.py [--out fmus/behaviour.png]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from twin.core.components.human import HumanFMU  # noqa: E402

H = 0.01
START = (0.75, 0.0)
TASKS = [  # (time, target, rusted, work_time, hint, robot tool)
    (0.5, (0.45, 0.12, 0.02), 0, 2.0, (0.0, -1.0), (0.50, 0.02, 0.15)),  # robot close: 000 Case I
    (9.0, (0.62, -0.20, 0.03), 1, 3.0, (-0.6, 0.8), (0.20, -0.35, 0.30)),  # robot far: Case II, hint
    (18.0, (0.35, 0.05, 0.02), 0, 1.5, (0.0, 0.0), (0.42, -0.05, 0.15)),  # last task, robot close
]


def _script(seed: int = 4) -> dict[str, np.ndarray]:
    rows = []
    with HumanFMU(None, "plot", {"seed": seed}) as h:
        k = 0
        for n in range(2600):
            if k < len(TASKS) and n == round(TASKS[k][0] / H):
                _, p, c, w, hint, robot = TASKS[k]
                h.set_inputs(target=p, condition=c, work_time=w, hint=hint, robot=robot, command=1)
                k += 1
            h.do_step(n * H, H)
            o = h.outputs()
            rows.append([(n + 1) * H, *o.hand, o.hand_speed_now, o.state, o.safety_range, *o.standby])
    a = np.array(rows)
    keys = ["t", "x", "y", "z", "v", "state", "sr", "sx", "sy", "sz"]
    return {k: a[:, i] for i, k in enumerate(keys)}


def _direction_errors(n_tasks: int = 400, seed: int = 2024) -> np.ndarray:
    rng = np.random.default_rng(seed)
    errors = []
    with HumanFMU(None, "stats", {"seed": seed}) as h:
        for k in range(n_tasks):
            target = (rng.uniform(0.2, 0.9), rng.uniform(-0.4, 0.4), 0.02)
            robot = (rng.uniform(0.0, 1.0), rng.uniform(-0.5, 0.5), rng.uniform(0.1, 0.3))
            a = rng.uniform(-math.pi, math.pi)
            h.set_inputs(target=target, robot=robot, hint=(math.cos(a), math.sin(a)), command=1, work_time=0.5)
            h.do_step(k * 20.0, 20.0)
            o = h.outputs()
            errors.append((o.standby_direction - o.standby_intended + 4) % 8 - 4)
    return np.array(errors)


def plot(out: Path) -> Path:
    """Write the three-panel figure to ``out`` and return it."""
    r = _script()
    err = _direction_errors()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    sc = ax[0].scatter(r["x"], r["y"], c=r["state"], s=3, cmap="viridis", vmin=0, vmax=3)
    ax[0].plot(*START, "kD", ms=6, label="start")
    for i, (_, p, c, _, hint, robot) in enumerate(TASKS):
        ax[0].plot(p[0], p[1], "ko" if not c else "k^", ms=7)
        ax[0].plot(robot[0], robot[1], "rs", ms=8, label="robot tool" if i == 0 else None)
        ax[0].annotate(f"R{i + 1}", robot[:2], textcoords="offset points", xytext=(6, -10), color="r")
        ax[0].annotate(f"task {i + 1}{' (rusted)' if c else ''}", p[:2], textcoords="offset points", xytext=(6, 6))
        if any(hint):
            ax[0].annotate(
                "",
                xy=(p[0] + 0.08 * hint[0], p[1] + 0.08 * hint[1]),
                xytext=p[:2],
                arrowprops={"arrowstyle": "->", "color": "gray", "ls": "--"},
            )
    changed = np.flatnonzero(np.diff(r["sx"]) != 0) + 1
    ax[0].plot(r["sx"][changed], r["sy"][changed], "bx", ms=8, label="stand-by points")
    ax[0].set(xlabel="x (m)", ylabel="y (m)", title="(a) hand path, colour = state (001 Table 1)", aspect="equal")
    fig.colorbar(sc, ax=ax[0], ticks=[0, 1, 2, 3], label="0 stand-by, 1 moving, 2 working, 3 finished")
    ax[0].legend(loc="upper right", fontsize=7, title="dashed: hint (Case II)", title_fontsize=7)

    ax[1].plot(r["t"], r["v"], label="hand_speed_now")
    ax[1].axhline(1.875 * 0.10, color="r", ls="--", label="min-jerk peak 1.875 x 0.10 m/s")
    ax[1].plot(r["t"], r["sr"], color="tab:orange", label="safety_range (m)")
    ax[1].set(xlabel="t (s)", ylabel="m/s, m", title="(b) speed and safety range")
    ax[1].legend(fontsize=8)

    bins = np.arange(-4, 5) - 0.5
    ax[2].hist(err, bins=bins, rwidth=0.8)
    frac = float(np.mean(err == 0))
    ax[2].set(
        xlabel="actual - intended sector (000 Fig. 5b)",
        ylabel="tasks",
        title=f"(c) stand-by sector error, {len(err)} tasks: {frac:.1%} exact",
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "behaviour.png")
    args = parser.parse_args(argv)
    print(plot(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
