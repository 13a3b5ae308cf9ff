"""What-if speed for ``twin bench``: the whole twin's snapshot plus restore, and a branch against bare physics.

``fork_ms`` is one snapshot and one restore of the whole run (twin.core.context), at the middle round of an hdd
run, the median of ``repeats``. ``branch_ratio`` is a branch with recording off, rolled from there to the end
(restore, then the loop), against bare lock-step physics of the same simulated span (``mj_step`` every 2 ms),
each the fastest of three in this process.
"""

from __future__ import annotations

import statistics
import time
from typing import Any


def bench_whatif(scenario: str = "hdd", planner: str = "greedy-v1", repeats: int = 200) -> dict[str, Any]:
    from twin.core.config import resolve
    from twin.core.master import PAUSED
    from twin.core.orchestrator import Twin

    sc, cfg = resolve(scenario, planner=planner, logging=False, rerun=False)
    probe = Twin(sc, cfg).run()
    mid = max(1, len(probe["rounds"]) // 2)
    tw = Twin(sc, cfg)
    tw.keep_open = True
    tw.pause_at_round = mid
    tw._begin()
    while tw._tick() is not PAUSED:
        pass
    try:
        snap = tw.snapshot()
        tw.restore(snap)
        snaps, restores = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            s = tw.snapshot()
            t1 = time.perf_counter()
            tw.restore(s)
            t2 = time.perf_counter()
            snaps.append(t1 - t0)
            restores.append(t2 - t1)
        walls = []
        span = 0.0
        for _ in range(3):
            t0 = time.perf_counter()
            tw.restore(snap)
            reason = None
            while reason is None:
                reason = tw._tick()
            walls.append(time.perf_counter() - t0)
            span = tw.n * tw.h - snap.t_s
        from twin.perf.bench import _bare_mj_step

        bare = _bare_mj_step(scenario, span)
        branch_wall = min(walls)
        return {"scenario": scenario, "planner": planner, "fork_round": mid, "fork_t_s": snap.t_s,
                "snapshot_ms": statistics.median(snaps) * 1e3, "restore_ms": statistics.median(restores) * 1e3,
                "fork_ms": statistics.median(a + b for a, b in zip(snaps, restores, strict=True)) * 1e3,
                "branch_span_s": span, "branch_wall_s": branch_wall, "branch_rtf": span / branch_wall,
                "bare_rtf": bare["rtf"], "branch_ratio": (span / branch_wall) / bare["rtf"], "end": reason}
    finally:
        tw.close()
