"""The container topology, checked without a Docker engine.

(a) ``docker-compose config`` (Debian's docker-compose 1.29.2) validates
``docker-compose.yml``, and every service's command -- entrypoint plus
command, as compose expands it -- exists in the CLI here: ``<cmd> --help``
runs natively and lists every option the service passes.

(b) The services' own command lines run natively in the topology compose
gives them: the screwdriver emulator and the twin as two processes on a
``udp_multicast`` CAN bus inside a private network namespace (``unshare -n``,
loopback with a multicast route -- one network shared by exactly these
processes, as the compose network is), the emulator's healthcheck against the
running emulator, then the Rerun web viewer serving the run's recording.
This file is also the script run inside the namespace::

    python tests/twin/test_compose.py topology OUT_DIR
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker-compose.yml"
BIN = Path(sys.executable).parent
TINY = ROOT / "sweeps" / "scenarios" / "screws3.toml"
NETNS_SETUP = "ip link set lo up; ip link set lo multicast on; ip route add 239.0.0.0/8 dev lo"
IMAGE_ENTRYPOINT = ["twin"]  # the Dockerfile's ENTRYPOINT
SERVICES = {"screwdriver", "twin", "viewer", "ray-head", "ray-worker"}


def _load() -> dict[str, Any]:
    import yaml

    return yaml.safe_load(COMPOSE.read_text())


_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def _expand(s: str, env: dict[str, str]) -> str:
    """Compose's variable substitution (``${VAR}``, ``${VAR:-default}``), as ``docker-compose config`` does it."""
    return _VAR.sub(lambda m: env.get(m.group(1)) or (m.group(2) or ""), str(s))


def service_argv(compose: dict[str, Any], name: str, env: dict[str, str] | None = None) -> list[str]:
    """Entrypoint + command of a service, variables expanded (defaults where ``env`` lacks them)."""
    svc = compose["services"][name]
    env = env or {}
    entry = svc.get("entrypoint", IMAGE_ENTRYPOINT)
    entry = entry.split() if isinstance(entry, str) else list(entry)
    cmd = svc.get("command", [])
    cmd = cmd.split() if isinstance(cmd, str) else list(cmd)
    return [_expand(x, env) for x in entry + cmd]


def native(argv: list[str]) -> list[str]:
    """The same command line on this machine: the image's venv tools are this venv's."""
    exe = argv[0]
    if exe == "python":
        return [sys.executable, *argv[1:]]
    return [str(BIN / exe), *argv[1:]]


def command_path(argv: list[str]) -> list[str]:
    """The program and its subcommands: everything before the first option (``python -m MODULE`` whole)."""
    if argv[0] == "python":
        return argv[:3]
    path = [argv[0]]
    for tok in argv[1:]:
        if tok.startswith("-"):
            break
        path.append(tok)
    if argv[0] == "rerun":  # rerun takes recordings as positional arguments, not subcommands
        path = path[:1]
    return path


# --- (a) the file and the CLI -----------------------------------------------------------------

def test_compose_config_validates() -> None:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose not installed (.ci/run installs Debian's docker-compose)")
    r = subprocess.run([exe, "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, timeout=60,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([exe, "-f", str(COMPOSE), "--profile", "cluster", "config", "--services"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert set(r.stdout.split()) == SERVICES
    r = subprocess.run([exe, "-f", str(COMPOSE), "config"], capture_output=True, text=True, timeout=60, cwd=ROOT,
                       env={**os.environ, "SCENARIO": "toybox", "RUN": "x"})
    import yaml

    resolved = yaml.safe_load(r.stdout)
    # Our expansion is the one compose applies.
    assert resolved["services"]["twin"]["command"] == service_argv(_load(), "twin", {"SCENARIO": "toybox",
                                                                                    "RUN": "x"})[1:]


def test_topology_is_declared() -> None:
    c = _load()
    svcs = c["services"]
    assert set(svcs) == SERVICES
    twin = service_argv(c, "twin")
    emu = service_argv(c, "screwdriver")
    assert twin[:2] == ["twin", "run"] and "--external-emulator" in twin
    assert twin[twin.index("--bus") + 1] == "udp_multicast" == emu[emu.index("--bus") + 1]
    assert twin[twin.index("--channel") + 1] == emu[emu.index("--channel") + 1]
    assert set(svcs["twin"]["networks"]) & set(svcs["screwdriver"]["networks"])
    # The twin waits for the emulator's heartbeat itself (--external-emulator): it depends on the emulator's
    # container being started, never on a healthcheck (podman runs none without systemd).
    assert svcs["twin"]["depends_on"] == ["screwdriver"]
    assert "--emulator-timeout" in twin
    assert "healthcheck" in svcs["screwdriver"]
    for name, svc in svcs.items():
        deps = svc.get("depends_on", {})
        if isinstance(deps, dict):
            assert all(d.get("condition") != "service_healthy" for d in deps.values()), name
    assert svcs["viewer"]["depends_on"]["twin"]["condition"] == "service_completed_successfully"
    # The twin writes its run where the viewer reads it, on the mounted ./logs; the viewer only reads.
    out = twin[twin.index("--out") + 1]
    assert service_argv(c, "viewer")[-1] == f"{out}/run.rrd"
    for name in ("twin", "screwdriver", "ray-head", "ray-worker"):
        assert "./logs:/app/logs" in svcs[name]["volumes"], name
    assert svcs["viewer"]["volumes"] == ["./logs:/app/logs:ro"]
    for name in ("ray-head", "ray-worker"):
        assert svcs[name]["profiles"] == ["cluster"]
    for name in ("screwdriver", "twin", "viewer"):
        assert "profiles" not in svcs[name], f"{name} must start with a plain `docker compose up`"


def test_hardening_is_declared() -> None:
    c = _load()
    for name, svc in c["services"].items():
        assert svc["cap_drop"] == ["ALL"], name
        assert "no-new-privileges:true" in svc["security_opt"], name
    # The CAN bus and the cluster have no route out; published ports bind the loopback unless told otherwise.
    assert c["networks"]["canbus"]["internal"] is True and c["networks"]["cluster"]["internal"] is True
    ports = c["services"]["viewer"]["ports"]
    assert ports and all(_expand(p, {}).startswith("127.0.0.1:") for p in ports), ports
    assert all(_expand(p, {"PUBLISH_ADDRESS": "0.0.0.0"}).startswith("0.0.0.0:") for p in ports)
    assert any(_expand(p, {}).endswith(":9090") for p in ports)
    for name, svc in c["services"].items():
        assert "ports" not in svc or name == "viewer", f"{name} publishes a port"


@pytest.mark.parametrize("name", sorted(SERVICES))
def test_service_command_exists(name: str) -> None:
    argv = service_argv(_load(), name)
    if argv[0] == "ray" and not (BIN / "ray").exists():
        pytest.skip("ray not installed here (optional extra: pip install 'hrc-twin[ray]')")
    path = command_path(argv)
    r = subprocess.run(native(path) + ["--help"], capture_output=True, text=True, timeout=60, cwd=ROOT,
                       env={**os.environ, "XDG_CONFIG_HOME": str(ROOT / ".venv" / "xdg"), "COLUMNS": "200"})
    assert r.returncode == 0, (path, r.stdout[-2000:], r.stderr[-2000:])
    helptext = r.stdout + r.stderr
    for tok in argv:
        if tok.startswith("--"):
            assert re.search(rf"{re.escape(tok)}\b", helptext), f"{name}: {' '.join(path)} has no option {tok}"


def test_sweep_command_in_cluster_docs() -> None:
    """The cluster route the compose file documents is a real command line."""
    text = COMPOSE.read_text()
    line = next(ln for ln in text.splitlines() if "exec ray-head twin experiment" in ln)
    argv = line.split("exec ray-head ", 1)[1].split()
    assert (ROOT / argv[2]).is_file(), argv
    r = subprocess.run([str(BIN / "twin"), "experiment", "--help"], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 0
    for tok in argv:
        if tok.startswith("--"):
            assert tok in r.stdout, tok


def _dockerfile_stages() -> dict[str, list[str]]:
    text = (ROOT / "Dockerfile").read_text()
    code = "\n".join(ln for ln in text.splitlines() if not ln.strip().startswith("#"))
    lines = [ln.strip() for ln in code.replace("\\\n", " ").splitlines() if ln.strip()]
    stages: dict[str, list[str]] = {"": []}
    name = ""
    for ln in lines:
        if ln.startswith("FROM "):
            parts = ln.split()
            name = parts[3] if len(parts) > 3 and parts[2].upper() == "AS" else f"#{len(stages)}"
            stages[name] = []
        stages[name].append(ln)
    return stages


def test_dockerfile() -> None:
    stages = _dockerfile_stages()
    assert stages[""] == ["ARG BASE_IMAGE=python:3.11-slim"]
    assert stages["builder"][0] == stages["runtime"][0].replace(" AS runtime", " AS builder") == \
        "FROM ${BASE_IMAGE} AS builder"
    # The builder compiles (gcc) and makes the wheel; the runtime stage copies the venv and installs nothing.
    assert any("gcc" in ln for ln in stages["builder"] if ln.startswith("RUN"))
    assert any("pip wheel" in ln for ln in stages["builder"])
    runtime = stages["runtime"]
    assert not any("gcc" in ln or "build-essential" in ln or "pip install" in ln for ln in runtime)
    # The only package the runtime stage may add is the OpenMP runtime pinocchio links against.
    for ln in runtime:
        if "apt-get install" in ln:
            assert ln.split("apt-get install", 1)[1].split("&&")[0].split()[-1] == "libgomp1", ln
    assert "COPY --from=builder /opt/hrc-twin /opt/hrc-twin" in runtime
    text = (ROOT / "Dockerfile").read_text()
    assert "[dev" not in text and ".[ray]" not in text, "no dev extras in an image"
    users = [ln.split()[1] for ln in runtime if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert 'ENTRYPOINT ["twin"]' in runtime
    # The Ray image is the runtime image plus the ray extra, and ends as the same user.
    ray = stages["ray"]
    assert ray[0] == "FROM runtime AS ray" and ray[-1] == f"USER {users[-1]}"
    assert any("ray-requirements.txt" in ln and "pip install" in ln for ln in ray)
    # A plain `docker build .` gives the runtime image.
    assert list(stages.values())[-1] == ["FROM runtime"]
    # The offline/corporate hooks: pip's index settings as build arguments, a CA bundle as a build secret.
    for arg in ("PIP_INDEX_URL", "PIP_EXTRA_INDEX_URL", "PIP_FIND_LINKS"):
        assert f"ARG {arg}" in stages["builder"] and f"ARG {arg}" in ray
    assert sum("--mount=type=secret,id=pip_cert" in ln for ln in text.splitlines()) == 2
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".venv", "logs", ".git", "fmus/build"} <= set(ignored)


# --- (b) the services' commands, natively, in one private network ---------------------------------

def _netns_problem() -> str | None:
    for tool, pkg in (("unshare", "util-linux"), ("ip", "iproute2")):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (install {pkg})"
    r = subprocess.run(["unshare", "-n", "sh", "-c", f"set -e; {NETNS_SETUP}"], capture_output=True, text=True,
                       timeout=20)
    if r.returncode != 0:
        return f"cannot make the network namespace ({NETNS_SETUP}): {r.stderr.strip() or r.returncode}"
    return None


@pytest.fixture(scope="module")
def topology(tmp_path_factory) -> dict[str, Any]:
    problem = _netns_problem()
    if problem is not None:
        pytest.skip(f"udp_multicast topology: {problem}")
    out = tmp_path_factory.mktemp("compose")
    cmd = f"set -e; {NETNS_SETUP}; {sys.executable} {Path(__file__).resolve()} topology {out}"
    r = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    res["dir"] = out
    return res


def test_twin_against_emulator_process(topology) -> None:
    t = topology
    assert t["healthcheck_rc"] == 0, "the screwdriver's healthcheck sees its frames on the bus"
    assert t["twin_rc"] == 0, t["twin_stderr"]
    run = Path(t["dir"]) / "logs" / t["run"]
    s = json.loads((run / "summary.json").read_text())
    assert s["finished"] and s["tasks_done"] == 3 and s["violations"] == []
    # Screw 3 is hazardous: the cobot did it, with the screwdriver in the other process.
    assert [a["worker"] for a in s["assignments"] if a["task"] == "3"] == ["robot"]
    assert s["can_stats"]["rx"] > 0 and s["can_stats"]["tx"] > 0
    # Paced to the emulator's wall clock: the run took about its simulated time.
    assert s["wall_s"] >= 0.8 * s["sim_time_s"]
    # The frames crossed processes both ways: the emulator logged the twin's SD_Command (0x200) as received,
    # and the twin logged the emulator's SD_Status (0x210) as received.
    emu_log = (Path(t["dir"]) / "logs" / f"{t['run']}.emulator-can.log").read_text().splitlines()
    assert any(" 200#" in ln and ln.endswith(" R") for ln in emu_log)
    assert any(" 210#" in ln and ln.endswith(" T") for ln in emu_log)
    assert "1/1 jobs done" in t["emulator_stderr"]
    assert t["emulator_rc"] == 0
    assert (run / "run.mcap").stat().st_size > 0 and (run / "run.rrd").stat().st_size > 0


def test_viewer_serves_the_recording(topology) -> None:
    t = topology
    assert t["viewer_http"] == 200, t.get("viewer_log")
    assert "rerun" in t["viewer_page"].lower()
    assert "run.rrd" in t["viewer_log"]


@pytest.mark.slow
@pytest.mark.ray
def test_cluster_profile_runs_a_sweep(tmp_path) -> None:
    """The `cluster` profile natively: ray-head and ray-worker from their compose command lines, in a private
    network, then the documented `twin experiment ... --backend ray --address auto` on the head."""
    pytest.importorskip("ray", reason="optional extra: pip install 'hrc-twin[ray]'")
    problem = _netns_problem()
    if problem is not None:
        pytest.skip(f"cluster profile: {problem}")
    c = _load()
    env = {"RAY_HEAD_CPUS": "1", "RAY_WORKER_CPUS": "1"}
    head = native(service_argv(c, "ray-head", env))
    worker = native(service_argv(c, "ray-worker", env))
    # `--block` keeps a container's process in the foreground; natively the nodes run as daemons.
    head.remove("--block")
    worker.remove("--block")
    ray_tmp = Path(tempfile.mkdtemp(prefix="rc", dir="/tmp"))  # short: Ray's socket paths live under it
    head += ["--temp-dir", str(ray_tmp)]
    worker += ["--temp-dir", str(ray_tmp)]
    worker[worker.index("--address") + 1] = "127.0.0.1:6379"  # the head's service name, on this network
    (tmp_path / "sweep.toml").write_text(
        'name = "cluster"\nengine = "evaluator"\nplanners = ["greedy-v1", "random-v1"]\n'
        'scenarios = ["toybox", "hdd"]\nseeds = [0, 1]\n')
    auth = c["services"]["ray-head"]["environment"]["RAY_AUTH_MODE"]
    q = " ".join
    script = "; ".join([
        NETNS_SETUP, f"export RAY_AUTH_MODE={_expand(auth, {})}",
        f"{q(head)} > head.log 2>&1", f"{q(worker)} > worker.log 2>&1",
        # The head's status lags a joining node by a few seconds.
        f"for i in $(seq 40); do {BIN / 'ray'} status > status.log 2>&1; "
        "[ $(grep -c node_ status.log) -ge 2 ] && break; sleep 1; done",
        f"{BIN / 'twin'} experiment sweep.toml --backend ray --address auto --logs logs --quiet --no-plots "
        "> experiment.log 2>&1; echo $? > experiment.rc",
        f"{BIN / 'ray'} stop --force > /dev/null 2>&1",
    ])
    try:
        r = subprocess.run(["unshare", "-n", "sh", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                           timeout=300, env={**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"})
    finally:
        _wait_gone(str(ray_tmp))
        shutil.rmtree(ray_tmp, ignore_errors=True)
    logs = {n: (tmp_path / n).read_text()[-1500:] for n in ("head.log", "worker.log", "experiment.log")
            if (tmp_path / n).exists()}
    assert r.returncode == 0, (r.stderr[-2000:], logs)
    assert (tmp_path / "experiment.rc").read_text().strip() == "0", logs
    assert (tmp_path / "status.log").read_text().count("node_") == 2, "head and worker both joined"
    import pandas as pd

    from twin.experiment import deterministic_columns, run_sweep

    table = pd.read_parquet(tmp_path / "logs" / "cluster" / "results.parquet")
    local = run_sweep(tmp_path / "sweep.toml", logs=tmp_path / "local", workers=2, progress=False, plots=False)
    cols = deterministic_columns(local.table)
    pd.testing.assert_frame_equal(table[cols], local.table[cols])


def _wait_gone(marker: str, timeout: float = 30.0) -> None:
    """Wait until no process of this test (its command line names ``marker``) is left; `ray stop` returns
    before the head's GCS has exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = False
        for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
            try:
                if marker.encode() in cmdline.read_bytes():
                    alive = True
                    break
            except OSError:
                continue
        if not alive:
            return
        time.sleep(0.5)


# --- the script run inside the namespace -----------------------------------------------------------

def _topology(out: Path) -> dict[str, Any]:
    compose = _load()
    env = {"SCENARIO": str(TINY), "PLANNER": "greedy-v1", "SEED": "0", "RUN": "compose-test"}
    (out / "logs").mkdir(parents=True, exist_ok=True)
    penv = {**os.environ, "XDG_CONFIG_HOME": str(out / "xdg"), "PYTHONPATH": str(ROOT)}
    res: dict[str, Any] = {"run": env["RUN"]}
    emu = subprocess.Popen(native(service_argv(compose, "screwdriver", env)), cwd=out, env=penv,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        assert emu.stderr is not None
        first = emu.stderr.readline()  # "emulator ready ..."
        if "ready" not in first:
            raise RuntimeError(f"emulator did not start: {first}")
        hc = compose["services"]["screwdriver"]["healthcheck"]["test"]
        res["healthcheck_rc"] = subprocess.run(native(hc[1:]), cwd=out, env=penv, timeout=30).returncode
        twin = subprocess.run(native(service_argv(compose, "twin", env)), cwd=out, env=penv, capture_output=True,
                              text=True, timeout=max(10.0, deadline - time.monotonic()) + 150)
        res["twin_rc"] = twin.returncode
        res["twin_stderr"] = twin.stderr[-2000:]
    finally:
        emu.send_signal(signal.SIGTERM)  # the service's stop_signal
        _, err = emu.communicate(timeout=30)
        res["emulator_rc"] = emu.returncode
        res["emulator_stderr"] = first + err
    viewer_log = out / "viewer.log"
    with viewer_log.open("w") as log:
        # Its own process group: the `rerun` entry point execs a child binary that must go down with it.
        viewer = subprocess.Popen(native(service_argv(compose, "viewer", env)), cwd=out, env=penv, stdout=log,
                                  stderr=subprocess.STDOUT, start_new_session=True)
        try:
            res["viewer_http"], res["viewer_page"] = None, ""
            for _ in range(60):
                time.sleep(0.5)
                try:
                    with urllib.request.urlopen("http://127.0.0.1:9090/", timeout=5) as resp:
                        res["viewer_http"] = resp.status
                        res["viewer_page"] = resp.read(4000).decode("utf-8", "replace")
                        break
                except OSError:
                    continue
        finally:
            os.killpg(viewer.pid, signal.SIGTERM)
            try:
                viewer.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(viewer.pid, signal.SIGKILL)
                viewer.wait()
    res["viewer_log"] = viewer_log.read_text()[-3000:]
    return res


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "topology":
        print(json.dumps(_topology(Path(sys.argv[2]))))
    else:
        sys.exit("usage: python tests/twin/test_compose.py topology OUT_DIR")
