"""Picture of the screwdriver model: breakaway draws against the tool's limit, and torque traces.

    python -m drivers.screwdriver.plot OUT.png [--seed N]

Left: breakaway torque of 2000 drawn normal and rusted screws with the 5 Nm tool maximum
(001 Sec. 3.1.1: the cobot fails on most rusted screws). Right: the torque the driver saw in
SD_Status during one normal and one rusted unscrew, run driver-against-emulator on a virtual
bus in simulated time.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drivers.screwdriver import codec
from drivers.screwdriver.bus import open_bus
from drivers.screwdriver.codec import Condition
from drivers.screwdriver.driver import ScrewdriverDriver
from drivers.screwdriver.emulator import ScrewdriverEmulator
from drivers.screwdriver.loosening import draw_screw

H = 0.01


def _trace(seed: int, screw_id: str, condition: str) -> tuple[list[tuple[float, float, float, float]], str]:
    channel = f"plot-{seed}-{screw_id}"
    a, b = open_bus("virtual", channel), open_bus("virtual", channel)
    emu, drv = ScrewdriverEmulator(b, seed=seed), ScrewdriverDriver(a)
    emu.engage(screw_id, condition)
    job = drv.begin_unscrew(screw_id, 5.0, 3.0, 0.0)
    n = 0
    while job.outcome is None:
        n += 1
        drv.step(n * H)
        emu.step(n * H)
    a.shutdown()
    b.shutdown()
    return job.trace, f"{job.outcome.status} ({job.outcome.fault.name.lower()})"


def plot(path: str | Path, seed: int = 0) -> Path:
    """Write the figure to ``path`` and return it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for cond, colour in ((Condition.NORMAL, "tab:green"), (Condition.RUSTED, "tab:red")):
        draws = [draw_screw(seed, k, cond).breakaway_nm for k in range(2000)]
        share = sum(d <= codec.TORQUE_MAX_NM for d in draws) / len(draws)
        ax1.hist(
            draws,
            bins=60,
            range=(0, 20),
            alpha=0.6,
            color=colour,
            label=f"{cond.name.lower()}: {share:.1%} within 5 Nm",
        )
    ax1.axvline(codec.TORQUE_MAX_NM, color="k", ls="--", label="tool maximum 5 Nm")
    ax1.set(xlabel="breakaway torque [Nm]", ylabel="screws", title="Drawn breakaway torque")
    ax1.legend()
    rusted = next(
        f"r{i}" for i in range(100) if draw_screw(seed, codec.screw_key(f"r{i}"), Condition.RUSTED).breakaway_nm > 6
    )
    for sid, cond, colour in (("n1", "normal", "tab:green"), (rusted, "rusted", "tab:red")):
        trace, result = _trace(seed, sid, cond)
        ax2.plot([p[0] for p in trace], [p[1] for p in trace], color=colour, label=f"{cond} screw: {result}")
    ax2.axhline(codec.TORQUE_MAX_NM, color="k", ls="--")
    ax2.set(xlabel="simulated time [s]", ylabel="torque in SD_Status [Nm]", title="Unscrew, 3 turns at 200 rpm")
    ax2.legend()
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m drivers.screwdriver.plot",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(plot(args.out, args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
