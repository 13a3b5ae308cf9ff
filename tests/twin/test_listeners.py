"""What the project starts listens on loopback: the local Ray of `twin experiment --backend ray`, the viewer."""

from __future__ import annotations

import os
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

ROOT = Path(__file__).resolve().parents[2]
TWIN = str(Path(sys.executable).with_name("twin"))


def _listeners(pids: set[int]) -> list[tuple[int, str, int]]:
    out = []
    for c in psutil.net_connections(kind="inet"):
        if c.status == psutil.CONN_LISTEN and c.pid in pids:
            out.append((c.pid, c.laddr.ip, c.laddr.port))
    return out


def _loopback(ip: str) -> bool:
    return ip in ("127.0.0.1", "::1", "::ffff:127.0.0.1") or ip.startswith("127.")


def _tree(pid: int) -> set[int]:
    try:
        p = psutil.Process(pid)
        return {pid} | {c.pid for c in p.children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_view_serves_on_loopback(tmp_path) -> None:
    run = tmp_path / "run"
    r = subprocess.run([TWIN, "run", "-s", "toybox", "-q", "--max-sim-time", "1", "--out", str(run)],
                       capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert r.returncode == 3, r.stderr  # stopped at its time limit
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([TWIN, "view", str(run)], capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stderr
    serve = next(line.strip() for line in r.stdout.splitlines() if "--serve-web" in line)
    argv = shlex.split(serve)
    assert argv[argv.index("--bind") + 1] == "127.0.0.1"
    # The printed command, on free ports (another viewer may hold 9090/9876 on this machine).
    argv[1:1] = ["--web-viewer-port", str(_free_port()), "--port", str(_free_port())]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env={**env, "XDG_CONFIG_HOME": str(tmp_path / "xdg")})
    try:
        found: list[tuple[int, str, int]] = []
        deadline = time.time() + 60
        while time.time() < deadline and len(found) < 2 and proc.poll() is None:
            time.sleep(0.5)
            found = _listeners(_tree(proc.pid))
        assert len(found) >= 2, f"the viewer did not start listening: {found}"
        assert all(_loopback(ip) for _, ip, _ in found), found
    finally:
        os.killpg(proc.pid, 15)
        proc.wait(timeout=30)


@pytest.mark.ray
def test_local_ray_listens_on_loopback(tmp_path) -> None:
    pytest.importorskip("ray", reason="optional extra: pip install 'hrc-twin[ray]'")
    code = """
import json, os, psutil
from twin.experiment import backends
spec_pids = []
def on_start():
    import ray
    me = psutil.Process()
    pids = {me.pid} | {c.pid for c in me.children(recursive=True)}
    node = ray._private.worker.global_worker.node
    session = node.get_session_dir_path()
    for p in psutil.process_iter(["pid", "cmdline"]):
        if session in " ".join(p.info["cmdline"] or []) or "gcs_server" in " ".join(p.info["cmdline"] or []) \\
                and str(node.gcs_address.split(":")[-1]) in " ".join(p.info["cmdline"] or []):
            pids.add(p.info["pid"])
    for pid in list(pids):
        try:
            pids |= {c.pid for c in psutil.Process(pid).children(recursive=True)}
        except psutil.NoSuchProcess:
            pass
    seen = [(c.pid, c.laddr.ip, c.laddr.port) for c in psutil.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN and c.pid in pids]
    print("LISTEN " + json.dumps(seen), flush=True)
for _ in backends.run_ray([], 1, None, on_start=on_start):
    pass
"""
    ray_tmp = Path("/tmp") / f"rl{os.getpid()}"  # Ray's socket paths must stay short
    env = {**os.environ, "RAY_TMPDIR": str(ray_tmp)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    import json

    seen = json.loads(next(line for line in r.stdout.splitlines() if line.startswith("LISTEN "))[7:])
    assert len(seen) >= 3, seen  # GCS, raylet, the driver's core worker at least
    assert all(_loopback(ip) for _, ip, _ in seen), seen
