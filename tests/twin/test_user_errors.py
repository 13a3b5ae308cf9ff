"""Every bad input is one line on stderr, ``twin: <file/field/problem>``, exit 2, never a traceback.

One test per case found by trying the project as a new user would (see docs/ARCHITECTURE.md, "Errors").
Most cases call ``twin.cli.main`` in-process (the same code path as the console script, much faster); a few
go through the installed ``twin`` script to prove the whole path.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from twin.cli import main
from twin.core.scenario import MAX_TASKS, find_cycle, from_dict

sys.path.insert(0, str(Path(__file__).parent))
from cli_lines import one_line  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TWIN = str(Path(sys.executable).with_name("twin"))
TOYBOX = ROOT / "twin" / "scenarios" / "toybox.toml"


def _toybox(tmp_path: Path, old: str = "", new: str = "", name: str = "t.toml") -> Path:
    import re

    text = TOYBOX.read_text()
    if old.startswith("re:"):
        text, n = re.subn(old[3:], new, text, count=1, flags=re.M)
        assert n == 1
    elif old:
        assert old in text
        text = text.replace(old, new, 1)
    p = tmp_path / name
    p.write_text(text)
    return p


def _product(n: int, chain_reversed: bool = False) -> str:
    lines = ['[product]\nname = "big"\n[cell]\nproduct_pose = [0.45, 0.0, 0.0, 0.0]\n']
    side = int(n ** 0.5) + 1
    for i in range(n):
        x, y = -0.1 + 0.2 * (i % side) / side, -0.1 + 0.2 * (i // side) / side
        lines.append(f'[[task]]\nid = "t{i}"\nname = "s{i}"\nkind = "screw"\nposition = [{x:.4f}, {y:.4f}, 0.05]\n'
                     "human_time = 1.0\nrobot_time = 1.0")
        if chain_reversed and i < n - 1:
            lines.append(f'after = ["t{i + 1}"]')  # t0 after t1 after t2 ...: the deepest search order
    return "\n".join(lines) + "\n"


# --- files that are not UTF-8 text ----------------------------------------------------------------

@pytest.mark.parametrize("encoding", ["binary", "utf-16"])
def test_scenario_not_utf8(capsys, tmp_path, encoding: str) -> None:
    p = tmp_path / "s.toml"
    p.write_bytes(bytes(range(256)) if encoding == "binary" else TOYBOX.read_text().encode("utf-16"))
    one_line(capsys, ["validate", str(p)], f"twin: {p}: file: not UTF-8 text")


def test_plan_not_utf8(capsys, tmp_path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_bytes(json.dumps({"sequence": [{"task": "1", "worker": "human"}]}).encode("utf-16"))
    one_line(capsys, ["run", "-s", "toybox", "--plan", str(plan), "--no-log", "-q", "--out", str(tmp_path / "r")],
             f"twin: {plan}: file: not UTF-8 text")
    assert not (tmp_path / "r").exists()


def test_state_not_utf8(capsys, tmp_path) -> None:
    state = tmp_path / "state.json"
    state.write_bytes(b"\xff\xfe\x00garbage\x80\x81")
    one_line(capsys, ["evolve", "-s", "product_a", "-k", "1", "--state", str(state), "--out", str(tmp_path / "o")],
             f"twin: {state}: file: not UTF-8 text")


def test_sweep_not_utf8(capsys, tmp_path) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_bytes('name = "x"\nplanners = ["greedy-v1"]\nscenarios = ["toybox"]\nseeds = [0]\n'.encode("utf-16"))
    one_line(capsys, ["experiment", str(sweep), "--logs", str(tmp_path / "logs")],
             f"twin: {sweep}: file: not UTF-8 text")


# --- products the components would refuse later ---------------------------------------------------

def test_long_reversed_chain_validates(capsys, tmp_path) -> None:
    """A chain of MAX_TASKS tasks listed in reverse order: the cycle search is iterative (was RecursionError)."""
    p = tmp_path / "chain.toml"
    p.write_text(_product(MAX_TASKS, chain_reversed=True))
    assert main(["validate", str(p)]) == 0, capsys.readouterr().err


def test_cycle_search_is_iterative() -> None:
    from planner.domain import Task

    n = 50_000
    tasks = [Task(id=f"t{i}", name="", kind="screw", position=(0, 0, 0), human_time=1, robot_time=1,
                  after=(f"t{i + 1}",) if i < n - 1 else ("t0",)) for i in range(n)]
    cyc = find_cycle(tasks)
    assert cyc is not None and cyc[0] == cyc[-1] and len(cyc) == n + 1
    tasks[-1] = Task(id=f"t{n - 1}", name="", kind="screw", position=(0, 0, 0), human_time=1, robot_time=1)
    assert find_cycle(tasks) is None


@pytest.mark.parametrize("n", [1500, 10_000])
def test_task_count_limit(capsys, tmp_path, n: int) -> None:
    p = tmp_path / "big.toml"
    p.write_text(_product(n, chain_reversed=n == 1500))
    one_line(capsys, ["validate", str(p)], f"twin: {p}: file.task: {n} tasks: at most {MAX_TASKS} per product")


@pytest.mark.parametrize(("old", "new", "needle"), [
    ("human_time = 6.0", "human_time = 1e308", "1.human_time: must be <= 86400"),
    ("tau = 0.02", "tau = 0.02\nhand_speed = 1e-300", "cell.hand_speed: must be >= 1e-06"),
    ("tau = 0.02", "tau = 0.02\nhand_speed = 1e300", "cell.hand_speed: must be <= 10"),
    ("tau = 0.02", "tau = 0.02\nsr1 = 6.0", "cell.sr1: must be <= 5"),
    (r"re:^human_start = .*$", "human_start = [0.62, 0.08, -1.0]", "cell.human_start: must lie in"),
    ('source = "000 Sec. II-1, Fig. 1, Fig. 11"', 'source = "x"\n[run]\nseed = -5', "run.seed: must be an integer in"),
    ('source = "000 Sec. II-1, Fig. 1, Fig. 11"', 'source = "x"\n[run]\nmacro_step = 1e-9',
     "run.macro_step: must be in [0.002, 0.1] s"),
    ('source = "000 Sec. II-1, Fig. 1, Fig. 11"', 'source = "x"\n[run]\nmacro_step = 100',
     "run.macro_step: must be in [0.002, 0.1] s"),
    ('source = "000 Sec. II-1, Fig. 1, Fig. 11"', 'source = "x"\n[run]\nmacro_step = 0.003',
     "run.macro_step: must be a whole number of MuJoCo steps"),
    ('source = "000 Sec. II-1, Fig. 1, Fig. 11"', 'source = "x"\n[run]\npredictor = "psychic"',
     "run.predictor: unknown predictor 'psychic'"),
])
def test_scenario_values_in_component_ranges(capsys, tmp_path, old, new, needle) -> None:
    """Refused by `twin validate` (and so by every command), not later by the FMU, np.arange or MuJoCo."""
    p = _toybox(tmp_path, old, new)
    one_line(capsys, ["validate", str(p)], f"twin: {p}: ", needle)
    one_line(capsys, ["plan", "-s", str(p)], f"twin: {p}: ", needle)


# --- command-line values -------------------------------------------------------------------------

RUN = ["run", "-s", "toybox", "--no-log", "-q"]


@pytest.mark.parametrize(("args", "start"), [
    (["--seed", "-1"], "twin: --seed: must be an integer in [0, 2**63 - 1], got -1"),
    (["--predictor", "psychic"], "twin: --predictor: unknown predictor 'psychic'; known: none, rule-v1, cnn-v1"),
    (["--bus", "socketcan"], "twin: --channel: no network interface 'vcan0' on this machine"),
    (["--bus", "udp_multicast", "--channel", "not-an-ip"], "twin: --channel: udp_multicast needs a multicast IP"),
    (["--bus", "udp_multicast", "--channel", "10.0.0.1"], "twin: --channel: 10.0.0.1 is not a multicast address"),
    (["--bus", "pcan"], "twin: --bus: expected virtual, udp_multicast or socketcan, got 'pcan'"),
    (["--max-sim-time", "nan"], "twin: --max-sim-time: must be a finite number of seconds > 0, got nan"),
    (["--max-sim-time", "inf"], "twin: --max-sim-time: must be a finite number of seconds > 0, got inf"),
    (["--max-sim-time", "-1"], "twin: --max-sim-time: must be a finite number of seconds > 0, got -1.0"),
    (["--horizon", "0"], "twin: --horizon: must be an integer >= 1, got 0"),
    (["--mode", "both"], "twin: --mode: expected parallel or sequential, got 'both'"),
    (["-P", "speed=3"], "twin: -P speed: unknown key for greedy-v1 (keys: seed, predictor;"),
    (["-p", "rhc-v1", "-P", "horizon=0"], "twin: -P horizon: must be an integer in [1, 50], got 0 (rhc-v1)"),
    (["-p", "fdsp-v1", "-P", "mc_samples=many"], "twin: -P mc_samples: expected an integer, got 'many' (fdsp-v1)"),
    (["-p", "fdsp-v1", "-P", "pass_factor=2"], "twin: -P pass_factor: must be a number in [0, 1], got 2"),
    (["-P", "novalue"], "twin: --param 'novalue': expected KEY=VALUE"),
    (["-p", "nope-v9"], "twin: --planner: unknown planner 'nope-v9'; known:"),
    (["--allow-partial"], "twin: --allow-partial: only with --plan"),
    (["--bus", "virtual", "--external-emulator"], "twin: --external-emulator: the virtual bus lives inside"),
    (["--bogus"], "twin: No such option: --bogus"),
])
def test_run_options(capsys, tmp_path, args, start) -> None:
    one_line(capsys, [*RUN, "--out", str(tmp_path / "r"), *args], start)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("args", "start"), [
    (["--seed", "-1"], "twin: --seed: must be an integer in [0, 2**63 - 1], got -1"),
    (["--predictor", "psychic"], "twin: --predictor: unknown predictor 'psychic'"),
    (["-p", "nope-v9"], "twin: unknown planner 'nope-v9'"),
])
def test_plan_options(capsys, args, start) -> None:
    one_line(capsys, ["plan", "-s", "toybox", *args], start)


@pytest.mark.parametrize("cmd", [["evolve", "-s", "product_a", "-k", "1"], ["optimize", "-s", "toybox"],
                                 ["train-predictor"]])
def test_other_seeds(capsys, cmd) -> None:
    one_line(capsys, [*cmd, "--seed", "-3"], "twin: --seed: must be an integer in [0, 2**63 - 1], got -3")


def test_missing_option_is_one_line(capsys) -> None:
    one_line(capsys, ["run"], "twin: Missing option '--scenario'")


def test_planners_json_lists_keys(capsys) -> None:
    assert main(["planners", "--json"]) == 0
    rows = {r["id"]: r for r in json.loads(capsys.readouterr().out)}
    keys = {k["name"]: k for k in rows["rhc-v1"]["keys"]}
    assert keys["horizon"] == {"name": "horizon", "type": "int", "default": 3, "range": [1, 50],
                               "help": keys["horizon"]["help"]}
    assert {"seed", "predictor"} <= set(keys)
    assert "mc_samples" in {k["name"] for k in rows["fdsp-v1"]["keys"]}
    assert all(r["keys"] is not None for r in rows.values()), "every built-in declares its keys"


# --- plan files must cover the product ------------------------------------------------------------

def _partial_plan(tmp_path: Path) -> Path:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "hrc-twin-plan/1", "scenario": "toybox", "sequence": [
        {"task": "1", "worker": "human"}, {"task": "2", "worker": "human"}, {"task": "3", "worker": "human"}]}))
    return plan


def test_plan_missing_tasks_is_refused(capsys, tmp_path) -> None:
    plan = _partial_plan(tmp_path)
    line = one_line(capsys, [*RUN, "--plan", str(plan), "--out", str(tmp_path / "r")],
                    f"twin: {plan}: sequence: covers 3 of 7 tasks of toybox; missing '4', '5', '6', '7'")
    assert "--allow-partial" in line


def test_allow_partial_runs_and_says_so(tmp_path) -> None:
    plan = _partial_plan(tmp_path)
    out = tmp_path / "r"
    r = subprocess.run([TWIN, *RUN, "--no-rerun", "--plan", str(plan), "--allow-partial", "--out", str(out),
                        "--max-sim-time", "120"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert "Traceback" not in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["plan_partial"] is True and s["plan_missing"] == ["4", "5", "6", "7"]
    assert s["tasks_done"] <= 3


def test_full_plan_has_no_missing(tmp_path) -> None:
    from planner import plan_file
    from twin.core.scenario import load

    p = load("toybox").product
    seq = [(t, "human" if t != "7" else "robot") for t in ("1", "2", "3", "4", "5", "6", "7")]
    plan = plan_file.read({"sequence": [{"task": t, "worker": w} for t, w in seq]}, p)
    assert plan_file.missing(plan, p) == []


# --- sweeps ---------------------------------------------------------------------------------------

def test_sweep_grid_cap(capsys, tmp_path) -> None:
    """120 M episodes: one line before anything is expanded (was: memory past 2.6 GB)."""
    sweep = tmp_path / "big.toml"
    sweep.write_text('name = "big"\nplanners = ["greedy-v1", "random-v1"]\nscenarios = ["toybox"]\n'
                     f"seeds = {list(range(60_000))}\n[grid]\nhorizon = {list(range(1, 1001))}\n")
    one_line(capsys, ["experiment", str(sweep), "--logs", str(tmp_path / "logs")],
             f"twin: {sweep}: grid: 120000000 episodes (planners x scenarios x seeds x grid axes) exceed the cap "
             "of 10000")
    one_line(capsys, ["experiment", str(sweep), "--max-episodes", "0", "--logs", str(tmp_path / "logs")],
             f"twin: {sweep}: --max-episodes: expected an integer in [1, 10000000], got 0")


def test_many_seeds_validate_in_linear_time(tmp_path) -> None:
    """100 000 seeds with one duplicate: found, named with its first index (was a quadratic scan, 61 s)."""
    from twin.experiment.sweep import SweepError
    from twin.experiment.sweep import from_dict as sweep_from_dict

    seeds = list(range(100_000)) + [99_999]
    data = {"name": "s", "engine": "evaluator", "planners": ["greedy-v1"], "scenarios": ["toybox"], "seeds": seeds}
    with pytest.raises(SweepError) as exc:
        sweep_from_dict(data, "s.toml", tmp_path / "s.toml", max_episodes=200_000)
    assert exc.value.problems == ["s.toml: seeds[100000]: duplicate seed 99999 (also seeds[99999])"]
    data["seeds"] = seeds[:-1]
    sw = sweep_from_dict(data, "s.toml", tmp_path / "s.toml", max_episodes=200_000)
    assert len(sw.seeds) == 100_000


# --- the whole path, through the console script ---------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["run", "-s", "toybox", "--seed", "-1", "--no-log"],
    ["run", "-s", "toybox", "--max-sim-time", "nan", "--no-log"],
    ["validate", str(ROOT / "pyproject.toml"), "--help-me"],
])
def test_console_script(argv) -> None:
    r = subprocess.run([TWIN, *argv], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("twin: "), r.stderr


def test_unexpected_errors_keep_their_traceback(tmp_path) -> None:
    """A bug is not bad input: it still shows its traceback (and is not exit 2)."""
    code = ("import sys, twin.cli as c\n"
            "from twin.errors import UserError\n"
            "@c.app.command('boom')\n"
            "def boom():\n"
            "    raise RuntimeError('a bug')\n"
            "sys.exit(c.main(['boom']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode not in (0, 2) and "Traceback" in r.stderr and "RuntimeError: a bug" in r.stderr


def test_every_user_error_derives_from_the_root() -> None:
    from drivers.screwdriver.bus import BusConfigError
    from hrc_errors import HrcTwinError, UserError
    from planner.config_keys import PlannerConfigError
    from planner.fdsp import StateFileError
    from planner.mohgwo.model import ModelError
    from planner.mohgwo.pick import PickError
    from planner.plan_file import PlanError
    from planner.predictor import PredictorError
    from planner.registry import PlannerError
    from twin.apps.predictor_data import DataError
    from twin.core.orchestrator import EmulatorUnavailable, TwinError
    from twin.core.runfolder import DiskFull, RunFolderError
    from twin.core.scenario import ScenarioError
    from twin.errors import UsageError
    from twin.experiment.backends import BackendError
    from twin.experiment.sweep import SweepError
    from twin.review.log import ReviewError

    for cls in (BusConfigError, PlannerConfigError, StateFileError, ModelError, PickError, PlanError,
                PredictorError, PlannerError, UsageError, BackendError, SweepError, EmulatorUnavailable, TwinError,
                DataError, ReviewError, DiskFull, RunFolderError, ScenarioError):
        assert issubclass(cls, UserError) and issubclass(cls, HrcTwinError), cls


def test_scenario_from_dict_keeps_problem_lines() -> None:
    with pytest.raises(Exception) as exc:
        from_dict({"product": {"name": "x"}, "task": []}, "x.toml")
    assert exc.value.lines() == ["x.toml: file.task: expected at least one [[task]] table"]
