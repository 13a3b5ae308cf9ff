"""Fork determinism: a run restored from a snapshot goes on exactly as the uninterrupted run.

On every shipped scenario with greedy-v1 and rhc-v1, the run is forked before three rounds (a quarter, half and
three quarters of the way through its rounds); each fork records from its snapshot on (its sinks first hear the
recording up to the fork) and its MCAP equals the uninterrupted run's topic by topic, payload and log time. The
run that was forked also runs on past its second fork point, is restored there in place and must end with the
uninterrupted run's summary.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import golden  # noqa: E402

from twin.core.config import resolve  # noqa: E402
from twin.core.context import ForkError  # noqa: E402
from twin.core.metrics import deterministic_view  # noqa: E402
from twin.core.orchestrator import Twin  # noqa: E402
from twin.core.recorder.memory import MemorySink  # noqa: E402


def topic_hashes(path: Path) -> dict[str, str]:
    from mcap.reader import make_reader

    out: dict[str, hashlib._Hash] = {}
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            h = out.setdefault(channel.topic, hashlib.sha256())
            h.update(m.log_time.to_bytes(8, "little"))
            h.update(bytes(m.data))
    return {k: v.hexdigest() for k, v in out.items()}


@pytest.mark.parametrize("planner", golden.PLANNERS)
@pytest.mark.parametrize("scenario", golden.shipped())
def test_fork_continues_as_the_uninterrupted_run(scenario, planner, tmp_path):
    sc, cfg = resolve(scenario, planner=planner, rerun=False)
    ref = Twin(sc, cfg, tmp_path / f"{planner}-ref", run_id="r").run()
    ref_topics = topic_hashes(tmp_path / f"{planner}-ref" / "run.mcap")
    n_rounds = len(ref["rounds"])
    points = sorted({max(1, round(n_rounds * f)) for f in (0.25, 0.5, 0.75)})
    memory = MemorySink()
    run = Twin(sc, cfg, None, run_id="r", sinks=[memory])
    run.pause_at_round = points[0]
    forks: list[tuple[int, Twin]] = []
    in_place: dict = {}

    def on_pause(tw):
        if "snap" in in_place and not in_place.get("done"):
            tw.restore(in_place["snap"])  # back to the second fork point after running on
            memory.rewind(in_place["mark"])
            in_place["done"] = True
            tw.pause_at_round = next((p for p in points if p > tw.state.round + 1), None)
            return
        snap = tw.snapshot()
        k = tw.state.round + 1
        forks.append((k, tw.fork(snap, out_dir=tmp_path / f"{planner}-fork{k}", prefix=memory.mark(), run_id="r")))
        later = [p for p in points if p > k]
        if k == points[len(points) // 2] and "snap" not in in_place:
            in_place["snap"], in_place["mark"] = snap, memory.mark()
            tw.pause_at_step = tw.n + 150
        else:
            tw.pause_at_round = later[0] if later else None

    end = run.run(on_pause=on_pause)
    assert deterministic_view(end) == deterministic_view(ref), f"{scenario}/{planner}: in-place restore"
    assert in_place.get("done"), f"{scenario}/{planner}: the in-place restore did not happen"
    assert [k for k, _ in forks] == points
    for k, fork in forks:
        fork.run()
        got = topic_hashes(tmp_path / f"{planner}-fork{k}" / "run.mcap")
        differ = sorted(t for t in set(ref_topics) | set(got) if ref_topics.get(t) != got.get(t))
        assert not differ, f"{scenario}/{planner} forked before round {k}: topics {differ} differ"


def test_a_planner_without_snapshot_is_refused_in_one_line():
    from planner.baselines import GreedyPlanner

    class NoState(GreedyPlanner):
        snapshot = None  # type: ignore[assignment]

    sc, cfg = resolve("toybox", logging=False, rerun=False)
    tw = Twin(sc, cfg, components={"planner": NoState()})
    try:
        with pytest.raises(ForkError, match=r"^planner greedy-v1: it has no snapshot\(\)/restore\(\)"):
            tw.snapshot()
    finally:
        tw.close()


def test_a_snapshot_of_another_scenario_does_not_fit(tmp_path):
    a = Twin(*resolve("toybox", logging=False, rerun=False))
    b = Twin(*resolve("hdd", logging=False, rerun=False))
    try:
        with pytest.raises(ForkError, match="does not fit"):
            b.restore(a.snapshot())
    finally:
        a.close()
        b.close()


def test_reset_by_restore_gives_the_runs_a_new_twin_gives(tmp_path):
    """One twin built once, its snapshot before the first step restored for each next episode (a sweep's
    scenario and seed with several planners): the same summaries and the same logs as newly built twins."""
    sc, cfg = resolve("hdd", planner="greedy-v1", rerun=False)
    tw = Twin(sc, cfg, tmp_path / "a0", run_id="e")
    tw.keep_open = True
    initial = tw.snapshot()
    try:
        runs = [("greedy-v1", tw.run())]
        for k, planner in enumerate(("rhc-v1", "greedy-v1", "rhc-v1"), 1):
            tw.rearm(initial, out_dir=tmp_path / f"a{k}", run_id="e", planner=planner)
            runs.append((planner, tw.run()))
    finally:
        tw.close()
    for k, (planner, got) in enumerate(runs):
        sc, cfg = resolve("hdd", planner=planner, rerun=False)
        fresh = Twin(sc, cfg, tmp_path / f"b{k}", run_id="e").run()
        assert deterministic_view(got) == deterministic_view(fresh), (k, planner)
        assert topic_hashes(tmp_path / f"a{k}" / "run.mcap") == topic_hashes(tmp_path / f"b{k}" / "run.mcap"), k


def test_a_closed_twin_cannot_be_rearmed():
    tw = Twin(*resolve("toybox", logging=False, rerun=False))
    snap = tw.snapshot()
    tw.run()  # not kept open: it closes at the end
    with pytest.raises(ForkError, match="closed"):
        tw.rearm(snap)


def test_a_sweep_worker_reuses_its_twin_across_planners(tmp_path):
    from twin.experiment.episode import KEPT, run_episode
    from twin.experiment.sweep import Episode

    def episode(planner, out):
        return Episode(id=f"toybox_{planner}_s0", engine="twin", scenario="toybox", scenario_ref="toybox",
                       planner=planner, seed=0, params={}, mcap=False, rerun=False, max_sim_time=600.0,
                       failures=False, out_dir=str(out)).to_dict()

    KEPT.release()
    try:
        assert run_episode(episode("greedy-v1", tmp_path / "a"))["status"] == "done"
        first = KEPT.twin
        assert run_episode(episode("rhc-v1", tmp_path / "b"))["status"] == "done"
        assert KEPT.twin is first  # restored, not rebuilt
    finally:
        KEPT.release()
    import json

    got = json.loads((tmp_path / "b" / "summary.json").read_text())
    sc, cfg = resolve("toybox", planner="rhc-v1", logging=False, rerun=False)
    fresh = Twin(sc, cfg, run_id="toybox_rhc-v1_s0").run()
    assert deterministic_view({k: v for k, v in got.items() if k not in ("episode", "engine")}) == \
        deterministic_view(fresh)


@pytest.mark.parametrize("planner", golden.PLANNERS)
@pytest.mark.parametrize("scenario", golden.shipped())
def test_a_fork_between_rounds_continues_exactly(scenario, planner, tmp_path):
    """Forked at a macro step in the middle of the run, wherever the arm and the hand are (mid-move, mid-job):
    the fork's log is the uninterrupted run's, topic by topic."""
    sc, cfg = resolve(scenario, planner=planner, rerun=False)
    ref = Twin(sc, cfg, tmp_path / "ref", run_id="r").run()
    memory = MemorySink()
    run = Twin(sc, cfg, None, run_id="r", sinks=[memory])
    run.pause_at_step = int(round(0.6 * ref["sim_time_s"] / cfg.macro_step))
    forks = []
    run.run(on_pause=lambda tw: forks.append(tw.fork(tw.snapshot(), out_dir=tmp_path / "fork", prefix=memory.mark(),
                                                      run_id="r")))
    assert len(forks) == 1
    forks[0].run()
    assert topic_hashes(tmp_path / "fork" / "run.mcap") == topic_hashes(tmp_path / "ref" / "run.mcap")
