"""The compose stack in real containers: docker-compose 1.29 (Debian's) against podman's Docker-compatible API
socket, on the images `.ci/containers.sh` built (``$HRC_TWIN_IMAGE:latest`` and ``:ray``, default ``hrc-twin``).

(a) ``docker-compose up twin screwdriver`` on toybox: the twin and the screwdriver emulator in two containers on
the internal ``canbus`` network, over udp_multicast; the run folder lands on the host through the ./logs mount.
(b) The ``cluster`` profile: a Ray head and one worker container run a 4-episode sweep submitted with
``twin experiment --backend ray --address``; the results equal the local backend's.

Every test skips, with the reason, where podman or docker-compose cannot run here or the images are not built.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.container

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker-compose.yml"
IMAGE = os.environ.get("HRC_TWIN_IMAGE", "hrc-twin")
PROJECT = "hrctwin-ct"


def _podman_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("CONTAINERS_CONF", str(ROOT / ".ci" / "containers.conf"))
    return env


def _problem() -> str | None:
    for tool in ("podman", "docker-compose"):
        if shutil.which(tool) is None:
            return f"{tool} not installed (.ci/containers.sh installs it from Debian)"
    r = subprocess.run(["podman", "info"], capture_output=True, text=True, timeout=60, env=_podman_env())
    if r.returncode != 0:
        return f"podman cannot start here: {(r.stderr.strip().splitlines() or ['?'])[-1]}"
    for tag in ("latest", "ray"):
        r = subprocess.run(["podman", "image", "exists", f"{IMAGE}:{tag}"], env=_podman_env(), timeout=60)
        if r.returncode != 0:
            return f"image {IMAGE}:{tag} not built (bash .ci/containers.sh build)"
    return None


@pytest.fixture(scope="module")
def engine(tmp_path_factory) -> Iterator[dict[str, str]]:
    """podman's API service on a socket of its own (stopped by its PID), and the environment compose needs."""
    problem = _problem()
    if problem is not None:
        pytest.skip(problem)
    sock_dir = tmp_path_factory.mktemp("podman")
    sock = sock_dir / "podman.sock"
    log = (sock_dir / "service.log").open("w")
    service = subprocess.Popen(["podman", "system", "service", "--time=0", f"unix://{sock}"], env=_podman_env(),
                               stdout=log, stderr=subprocess.STDOUT)
    try:
        for _ in range(100):
            if sock.exists():
                break
            if service.poll() is not None:
                pytest.skip(f"podman system service exited: {(sock_dir / 'service.log').read_text()[-500:]}")
            time.sleep(0.2)
        else:
            pytest.skip("podman system service did not open its socket in 20 s")
        yield {**_podman_env(), "DOCKER_HOST": f"unix://{sock}", "IMAGE": IMAGE, "COMPOSE_PROJECT_NAME": PROJECT}
    finally:
        service.send_signal(signal.SIGTERM)
        try:
            service.wait(timeout=30)
        except subprocess.TimeoutExpired:
            service.kill()
            service.wait()
        log.close()


@pytest.fixture
def project(tmp_path: Path) -> Path:
    """A compose project folder with a ./logs the image's user (uid 1000) can write."""
    logs = tmp_path / "logs"
    logs.mkdir()
    logs.chmod(0o777)
    return tmp_path


def compose(engine: dict[str, str], project: Path, *args: str, env: dict[str, str] | None = None,
            timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["docker-compose", "-f", str(COMPOSE), "--project-directory", str(project), *args],
                          cwd=project, env={**engine, **(env or {})}, capture_output=True, text=True,
                          timeout=timeout)


def _down(engine: dict[str, str], project: Path, *profile: str) -> None:
    compose(engine, project, *profile, "down", "--volumes", "--timeout", "5", timeout=180)


def test_twin_and_screwdriver_containers_run_toybox(engine, project: Path) -> None:
    run = "ct-toybox"
    env = {"SCENARIO": "toybox", "PLANNER": "greedy-v1", "SEED": "0", "RUN": run}
    try:
        r = compose(engine, project, "up", "--no-build", "--abort-on-container-exit", "--exit-code-from", "twin",
                    "twin", "screwdriver", env=env, timeout=600)
    finally:
        ps = compose(engine, project, "ps", env=env, timeout=60)
        _down(engine, project)
    assert r.returncode == 0, (r.stdout[-4000:], r.stderr[-3000:], ps.stdout)
    out = project / "logs" / run
    s = json.loads((out / "summary.json").read_text())
    assert s["finished"] and s["end_reason"] == "finished", s.get("end_reason")
    assert s["tasks_done"] == 7 and s["violations"] == []
    # Paced to the emulator's wall clock in the other container.
    assert s["wall_s"] >= 0.8 * s["sim_time_s"]

    # run.mcap readable to its last message: the independent reader walks every record, and the run's
    # closing event is there.
    sys.path.insert(0, str(ROOT / "tests" / "twin"))
    from mcap_log import events, messages

    msgs = messages(out / "run.mcap")
    assert msgs and max(t for _, t, _ in msgs) > 0
    kinds = [e["kind"] for e in events(out / "run.mcap")]
    assert kinds[0] == "run_started" and kinds[-1] == "run_finished", kinds[-3:]

    # The emulator's frames, from the other container, in the twin's can.log (candump -L: "... ID#DATA R"):
    # SD_Status (0x210) and SD_Heartbeat (0x710) received; the twin's SD_Command (0x200) sent.
    can_log = (out / "can.log").read_text().splitlines()
    assert any(" 210#" in ln and ln.endswith(" R") for ln in can_log)
    assert any(" 710#" in ln and ln.endswith(" R") for ln in can_log)
    assert any(" 200#" in ln and ln.endswith(" T") for ln in can_log)
    # ... and the emulator's own log shows the twin's commands arriving.
    emu_log = (project / "logs" / f"{run}.emulator-can.log").read_text().splitlines()
    assert any(" 200#" in ln and ln.endswith(" R") for ln in emu_log)


SWEEP = """name = "ct-cluster"
engine = "twin"
planners = ["greedy-v1", "random-v1"]
scenarios = ["toybox"]
seeds = [0, 1]
mcap = false
"""


def test_cluster_profile_runs_a_sweep_equal_to_local(engine, project: Path, tmp_path: Path) -> None:
    (project / "logs" / "ct-sweep.toml").write_text(SWEEP)
    env = {"RAY_HEAD_CPUS": "1", "RAY_WORKER_CPUS": "1"}
    cluster = ("--profile", "cluster")
    try:
        r = compose(engine, project, *cluster, "up", "--no-build", "-d", "ray-head", "ray-worker", env=env)
        assert r.returncode == 0, r.stderr[-3000:]
        status = ""
        for _ in range(90):  # the worker joins a few seconds after the head is up
            st = compose(engine, project, *cluster, "exec", "-T", "ray-head", "ray", "status", env=env, timeout=60)
            status = st.stdout
            if status.count("node_") >= 2:
                break
            time.sleep(2)
        assert status.count("node_") == 2, ("head and worker", status[-2000:], st.stderr[-2000:])
        r = compose(engine, project, *cluster, "exec", "-T", "ray-head", "twin", "experiment", "logs/ct-sweep.toml",
                    "--backend", "ray", "--address", "ray-head:6379", "--logs", "logs", "--quiet", "--no-plots",
                    env=env, timeout=600)
        logs = compose(engine, project, *cluster, "logs", "--tail", "30", env=env, timeout=60).stdout
        assert r.returncode == 0, (r.stdout[-3000:], r.stderr[-3000:], logs[-3000:])
    finally:
        _down(engine, project, *cluster)
    import pandas as pd

    from twin.experiment import deterministic_columns, run_sweep

    table = pd.read_parquet(project / "logs" / "ct-cluster" / "results.parquet")
    assert len(table) == 4
    local = run_sweep(project / "logs" / "ct-sweep.toml", logs=tmp_path / "local", workers=1, progress=False,
                      plots=False)
    cols = deterministic_columns(local.table)
    pd.testing.assert_frame_equal(table[cols], local.table[cols])
