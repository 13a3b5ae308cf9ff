"""The run-folder contract (twin/core/runfolder.py): never lost, never mixed, never outside where the user asked."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.core.runfolder import RunFolder, RunFolderError, safe_name

ROOT = Path(__file__).resolve().parents[2]
TWIN = str(Path(sys.executable).with_name("twin"))
FAST = ["-s", "toybox", "--no-rerun", "-q", "--max-sim-time", "3"]
UNFINISHED = 3  # FAST stops at its time limit: exit 3, a complete run folder all the same
# Runs that must still be going when another process acts on them: the event-driven twin runs toybox at a few
# hundred times real time, faster than a second process starts, so these are paced (10 simulated seconds per wall
# second, on a live server at free ports) and stop at 40 s of toybox's 59 s: 4 s of wall time, exit 3 too.
SLOW = [*FAST[:-1], "40", "--live", "--port", "0", "--rerun-port", "0", "--speed", "10"]


def _twin(*args: str, timeout: float = 180, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([TWIN, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def _one_line(r: subprocess.CompletedProcess[str], start: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert lines[0].startswith(start), lines[0]
    return lines[0]


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def _mcap_ok(path: Path) -> int:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        return sum(1 for _ in make_reader(fh).iter_messages())


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rf") / "run"
    r = _twin("run", *FAST, "--out", str(out))
    assert r.returncode == UNFINISHED, r.stderr
    return out


def _copy(good: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(good, out)
    return out


def test_rerun_with_the_same_id_is_refused_and_leaves_the_run(good_run, tmp_path) -> None:
    out = _copy(good_run, tmp_path)
    before = _digest(out)
    line = _one_line(_twin("run", *FAST, "--out", str(out)), f"twin: {out}: a run folder already exists")
    assert "--overwrite" in line
    assert _digest(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary sibling, no lock left


def test_no_log_on_an_existing_folder(good_run, tmp_path) -> None:
    out = _copy(good_run, tmp_path)
    before = _digest(out)
    _one_line(_twin("run", *FAST, "--no-log", "--out", str(out)), f"twin: {out}: a run folder already exists")
    assert _digest(out) == before
    # --overwrite replaces the folder whole: nothing of the earlier run stays beside the new summary.
    r = _twin("run", *FAST, "--no-log", "--overwrite", "--out", str(out))
    assert r.returncode == UNFINISHED, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    assert json.loads((out / "summary.json").read_text())["end_reason"].startswith("max_sim_time")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_two_concurrent_runs_with_the_same_id(tmp_path) -> None:
    out = tmp_path / "run"
    first = subprocess.Popen([TWIN, "run", *SLOW, "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not list(tmp_path.glob(".run.tmp-*")) and time.time() < deadline and first.poll() is None:
            time.sleep(0.05)
        assert first.poll() is None, "the first run ended before the second could start"
        second = _twin("run", *FAST, "--out", str(out))
        _one_line(second, f"twin: {out}: another run is writing this folder now")
    finally:
        _, err = first.communicate(timeout=180)
    assert first.returncode == UNFINISHED, err
    assert _mcap_ok(out / "run.mcap") > 0  # one writer: no trailing bytes of another run


def test_sigkill_of_a_rerun_leaves_the_earlier_run_intact(good_run, tmp_path) -> None:
    out = _copy(good_run, tmp_path)
    before = _digest(out)
    proc = subprocess.Popen([TWIN, "run", *SLOW, "--overwrite", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not list(tmp_path.glob(".run.tmp-*/run.mcap")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None
    proc.kill()
    proc.wait(timeout=30)
    assert _digest(out) == before
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is False and _mcap_ok(out / "run.mcap") > 0
    # The next run of that folder takes the lock the killed one lost and clears its temporary sibling.
    r = _twin("run", *FAST, "--no-log", "--overwrite", "--out", str(out))
    assert r.returncode == UNFINISHED, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("after_s", [0.2, 1.0])
def test_sigint_early(after_s: float, good_run, tmp_path) -> None:
    """Ctrl-C at 0.2 s (still importing) or 1.0 s (building the cell or opening the logs): one line, 130, and
    either no new folder (the earlier run as it was) or a readable one with a summary marked interrupted."""
    out = _copy(good_run, tmp_path)
    before = _digest(out)
    # Paced (a live server at free ports, 10 simulated seconds per wall second): still running at 1.0 s however fast
    # the loop is, so the signal always lands before the run could end by itself.
    proc = subprocess.Popen([TWIN, "run", "-s", "toybox", "-q", "--overwrite", "--out", str(out), "--live", "--port",
                             "0", "--rerun-port", "0", "--speed", "10"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("twin: interrupted") or "interrupted" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    if _digest(out) != before:  # the run had started: its files replaced the earlier ones, closed
        s = json.loads((out / "summary.json").read_text())
        assert s["interrupted"] is True
        if (out / "run.mcap").exists():
            _mcap_ok(out / "run.mcap")


def test_sigint_while_the_logs_open(tmp_path) -> None:
    """Interrupted as soon as the temporary folder holds the MCAP (the logs are opening): closed, summarised."""
    out = tmp_path / "run"
    proc = subprocess.Popen([TWIN, "run", "-s", "toybox", "-q", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not list(tmp_path.glob(".run.tmp-*/run.mcap")) and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "not properly shut down" not in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True
    _mcap_ok(out / "run.mcap")


def _can_mount() -> str | None:
    if shutil.which("unshare") is None:
        return "`unshare` not found (util-linux)"
    probe = Path("/tmp") / f"hrc-tmpfs-probe-{os.getpid()}"
    probe.mkdir(exist_ok=True)
    try:
        r = subprocess.run(["unshare", "-r", "-m", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {probe}"],
                           capture_output=True, text=True, timeout=20)
    finally:
        probe.rmdir()
    return None if r.returncode == 0 else f"cannot mount a tmpfs in a user namespace: {r.stderr.strip()}"


def test_disk_full_on_a_small_tmpfs(tmp_path) -> None:
    if (why := _can_mount()) is not None:
        pytest.skip(why)
    mnt = tmp_path / "small"
    mnt.mkdir()
    script = (f"mount -t tmpfs -o size=1200k tmpfs {mnt} && {TWIN} run -s toybox -q --out {mnt}/run; rc=$?; "
              f"cp -a {mnt}/run {tmp_path}/copy 2>/dev/null; exit $rc")
    r = subprocess.run(["unshare", "-r", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=240,
                       cwd=ROOT)
    line = _one_line(r, f"twin: {mnt}/run: disk full while recording")
    assert "summary is marked incomplete" in line
    copy = tmp_path / "copy"
    s = json.loads((copy / "summary.json").read_text())
    assert s["incomplete"] is True and s["finished"] is False and "disk full" in s["end_reason"]
    _mcap_ok(copy / "run.mcap")  # what was written stays readable


@pytest.mark.parametrize(("text", "expected"), [
    ("../../escaped", "escaped"), ("/etc/passwd", "etc_passwd"), ("a b/c", "a_b_c"), ("..", "run"),
    ("", "run"), ("toybox-greedy-v1-s0", "toybox-greedy-v1-s0"), (".hidden", "hidden"), ("x" * 300, "x" * 120),
])
def test_safe_name(text: str, expected: str) -> None:
    assert safe_name(text) == expected
    assert "/" not in safe_name(text) and not safe_name(text).startswith(".")


def test_product_name_cannot_escape_logs(tmp_path) -> None:
    sc = (ROOT / "twin" / "scenarios" / "toybox.toml").read_text().replace('name = "toybox"',
                                                                            'name = "../../escaped"', 1)
    (tmp_path / "evil.toml").write_text(sc)
    work = tmp_path / "cwd"
    work.mkdir()
    r = _twin("run", "-s", str(tmp_path / "evil.toml"), "--no-log", "-q", "--max-sim-time", "1", cwd=work)
    assert r.returncode == UNFINISHED, r.stderr
    made = [p for p in tmp_path.rglob("summary.json")]
    assert made == [work / "logs" / "escaped-greedy-v1-s0" / "summary.json"], made


def test_shipped_name_lookup_refuses_paths() -> None:
    r = _twin("validate", "../scenarios/toybox")
    _one_line(r, "twin: ../scenarios/toybox: scenario: no such file or shipped scenario")


def test_run_folder_unit(tmp_path) -> None:
    final = tmp_path / "r"
    with RunFolder(final) as rf:
        (rf.tmp / "a").write_text("1")
        (rf.tmp / "summary.json").write_text(json.dumps({"run_id": "r", "end_reason": "finished"}))
        with pytest.raises(RunFolderError, match="another run is writing"):
            RunFolder(final).acquire()
        rf.commit()
    assert (final / "a").read_text() == "1"
    # --overwrite replaces run folders only, never a folder of the user's files.
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(RunFolderError, match="not a run folder"):
        RunFolder(tmp_path / "mine", overwrite=True).acquire()
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
    with pytest.raises(RunFolderError, match="already exists"):
        RunFolder(final).acquire()
    with RunFolder(final, overwrite=True) as rf:
        (rf.tmp / "b").write_text("2")
        assert (final / "a").exists()  # untouched until the commit
        rf.commit()
    assert sorted(p.name for p in final.iterdir()) == ["b"]
    with RunFolder(tmp_path / "never") as rf:
        (rf.tmp / "x").write_text("x")
    assert not (tmp_path / "never").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["mine", "r"]


def test_evolve_output_name_is_sanitised(tmp_path) -> None:
    sc = (ROOT / "twin" / "scenarios" / "product_a.toml").read_text().replace('name = "product_a"',
                                                                               'name = "../../escaped"', 1)
    (tmp_path / "evil.toml").write_text(sc)
    work = tmp_path / "cwd"
    work.mkdir()
    r = _twin("evolve", "-s", str(tmp_path / "evil.toml"), "-k", "1", cwd=work)
    assert r.returncode == 0, r.stderr
    assert (work / "logs" / "evolve" / "escaped" / "report.md").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cwd", "evil.toml"]


def test_episode_ids_are_one_component() -> None:
    from twin.experiment.sweep import episode_id

    eid = episode_id("../../escaped", "greedy-v1", 0, {"horizon": 2})
    assert eid == "escaped_greedy-v1_s0_horizon=2" and "/" not in eid


def test_an_interrupt_in_the_loop_waits_for_the_next_macro_step() -> None:
    """SIGINT during the co-simulation loop is deferred to a point where no record is half written."""
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    sc, cfg = resolve("toybox", planner="greedy-v1", logging=False, rerun=False)
    twin = Twin(sc, cfg)
    try:
        with twin._interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)  # the handler only records it: nothing raised mid-"write"
            time.sleep(0.05)
            with pytest.raises(KeyboardInterrupt):
                twin.check_interrupt()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored on the way out
    finally:
        twin._release()
