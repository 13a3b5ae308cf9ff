"""The reference TypeScript client against a live run: @foxglove/ws-protocol's FoxgloveClient under node.

``tests/twin/ts_client/`` pins the package and the ``ws`` WebSocket it runs on (package-lock.json); the module
installs them with ``npm ci`` into ``tests/twin/ts_client/node_modules`` (ignored by git; installed again only
when the lock changes) and runs ``client.js``, which prints a JSON line for everything it got. The module is
skipped, with the reason, where ``node`` or ``npm`` is missing, node is older than 20, or the npm registry cannot
be reached for a first install.

``ts_client(url, steps)`` runs the script with a list of steps (client.js's header lists them); a service the
twin gains later is one more step, ``{"call": "/supervisor/whatif", "request": {...}}``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from live_wait import start_live  # noqa: E402
from mcap_log import messages  # noqa: E402

TWIN = [sys.executable, "-m", "twin.cli"]
ROOT = Path(__file__).resolve().parents[2]
CLIENT = Path(__file__).parent / "ts_client"
STAMP = CLIENT / "node_modules" / ".hrc-twin-installed"
OPS = ("approve", "veto", "reassign", "pause", "resume", "hazard", "param")
# npm's words for a registry it could not reach (a DNS failure, a refused or reset connection, a timeout).
OFFLINE = re.compile(r"ENOTFOUND|EAI_AGAIN|ECONNREFUSED|ECONNRESET|ETIMEDOUT|ENETUNREACH|EHOSTUNREACH|"
                     r"socket hang up|network|request to \S+ failed", re.IGNORECASE)
NPM_ENV = {"npm_config_update_notifier": "false", "npm_config_fund": "false", "npm_config_audit": "false"}


def _node_problem() -> str | None:
    for tool in ("node", "npm"):
        if shutil.which(tool) is None:
            return f"`{tool}` not found"
    version = subprocess.run(["node", "--version"], capture_output=True, text=True, timeout=30).stdout.strip()
    m = re.match(r"v(\d+)\.", version)
    if not m or int(m.group(1)) < 20:
        return f"node {version or '?'} is older than 20 (tests/twin/ts_client/package.json)"
    return None


def _lock_digest() -> str:
    return hashlib.sha256((CLIENT / "package.json").read_bytes() + (CLIENT / "package-lock.json").read_bytes()
                          ).hexdigest()


@pytest.fixture(scope="module")
def ts_client_installed() -> Path:
    """tests/twin/ts_client with its node_modules as the lock says (``npm ci``, from npm's cache when it can)."""
    why = _node_problem()
    if why is not None:
        pytest.skip(f"the TypeScript client needs node >= 20 and npm: {why}")
    digest = _lock_digest()
    if STAMP.exists() and STAMP.read_text().strip() == digest:
        return CLIENT
    cmd = ["npm", "ci", "--prefer-offline", "--no-audit", "--no-fund", "--loglevel=error",
           "--fetch-timeout=30000", "--fetch-retries=1"]
    try:
        res = subprocess.run(cmd, cwd=CLIENT, capture_output=True, text=True, timeout=300,
                             env={**os.environ, **NPM_ENV})
    except subprocess.TimeoutExpired:
        pytest.skip("`npm ci` in tests/twin/ts_client did not finish within 300 s: the npm registry is unreachable")
    if res.returncode != 0:
        text = res.stdout + res.stderr
        if OFFLINE.search(text):
            said = next((line.strip() for line in text.splitlines() if OFFLINE.search(line)), "")
            pytest.skip(f"the npm registry is unreachable for `npm ci` in tests/twin/ts_client: {said}")
        pytest.fail(f"`npm ci` in tests/twin/ts_client failed ({res.returncode}):\n{text}")
    STAMP.write_text(digest + "\n")
    return CLIENT


def ts_client(url: str, steps: list[dict], *args: str, timeout: float = 300.0) -> tuple[int, list[dict], str]:
    """Run client.js against ``url`` with ``steps``: (exit status, the JSON lines it printed, its stderr)."""
    res = subprocess.run(["node", str(CLIENT / "client.js"), "--url", url, "--timeout", f"{timeout:g}", *args,
                          json.dumps(steps)], cwd=CLIENT, capture_output=True, text=True, timeout=timeout + 60)
    lines = [json.loads(x) for x in res.stdout.splitlines() if x.startswith("{")]
    return res.returncode, lines, res.stderr


def _one(lines: list[dict], event: str, **match) -> dict:
    found = [x for x in lines if x["event"] == event and all(x.get(k) == v for k, v in match.items())]
    assert len(found) == 1, (event, match, lines)
    return found[0]


# What a supervisor does from a tool built on the reference client: parameters (the param service, read back,
# setParameters, one out of range), a what-if of the pending decision, a veto, an approve, a request the server
# cannot read, then approve the rest.
STEPS = [
    {"pending": True},
    {"call": "/supervisor/param", "request": {"name": "SR1", "value": 0.2}},
    {"getParameters": ["SR1", "SR2"]},
    {"setParameters": {"SR2": 0.3}},
    {"call": "/supervisor/param", "request": {"name": "SR1", "value": 5.0}},
    {"call": "/supervisor/approve", "request": {"round": "$round"}},
    {"pending": True},
    {"call": "/supervisor/whatif", "request": {"round": "$round", "horizon_s": 5.0}},
    {"call": "/supervisor/veto", "request": {"round": "$round", "task": "$task"}},
    {"call": "/supervisor/approve", "request": [1]},
    {"approveUntilEnd": True},
]


@pytest.fixture(scope="module")
def ts_run(ts_client_installed, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("live-ts") / "run"
    proc, url = start_live(out, "--speed", "0", "--supervise", "--supervise-timeout", "120", "--max-sim-time", "20")
    try:
        rc, lines, err = ts_client(url, STEPS, "--subscribe", "/kpi,/tf", "--name", "ts-client")
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return {"rc": rc, "lines": lines, "stderr": err, "twin_rc": proc.returncode, "twin_stderr": proc.stderr.read(),
            "out": out}


def test_the_reference_client_connects_lists_and_subscribes(ts_run) -> None:
    g = ts_run
    assert g["rc"] == 0, (g["lines"], g["stderr"])
    assert g["twin_rc"] in (0, 3), g["twin_stderr"]
    lines = g["lines"]
    assert _one(lines, "open")["protocol"] == "foxglove.sdk.v1"
    info = _one(lines, "serverInfo")
    assert {"clientPublish", "parameters", "services", "time"} <= set(info["capabilities"])
    assert {f"/supervisor/{op}" for op in OPS} | {"/supervisor/login"} <= set(_one(lines, "services")["names"])
    assert _one(lines, "subscribed", topic="/kpi")["encoding"] == "json"
    assert _one(lines, "subscribed", topic="/tf")["schemaName"] == "foxglove.FrameTransforms"
    kpi = _one(lines, "message", topic="/kpi")
    assert isinstance(kpi["json"], dict) and "t_s" in kpi["json"]
    assert _one(lines, "message", topic="/tf")["bytes"] > 0
    summary = _one(lines, "summary")
    assert summary["messages"]["/kpi"] > 1 and summary["messages"]["/tf"] > 1
    assert summary["timeNs"] is not None and int(summary["timeNs"]) > 0
    assert _one(lines, "closed") and _one(lines, "approvedUntilEnd")["rounds"] >= 1


def test_the_reference_client_calls_the_supervisor_services(ts_run) -> None:
    lines = ts_run["lines"]
    calls = [x for x in lines if x["event"] == "call"]
    sr1, params_get, params_set, bad, approve, whatif, veto, unreadable = (
        calls[0], *[x for x in lines if x["event"] == "parameters"], *calls[1:])
    assert sr1["ok"] and sr1["response"]["ok"] and sr1["response"]["detail"] == "SR1 = 0.2 m", sr1
    assert params_get["values"] == {"SR1": pytest.approx(0.2), "SR2": pytest.approx(0.25)}
    assert params_set["values"]["SR2"] == pytest.approx(0.3) and params_set["values"]["SR1"] == pytest.approx(0.2)
    assert bad["ok"] and bad["response"]["ok"] is False and "out of range" in bad["response"]["detail"]
    assert approve["ok"] and approve["response"]["ok"], approve
    pending = [x for x in lines if x["event"] == "pending"]
    assert len(pending) == 2 and pending[0]["round"] < pending[1]["round"]
    undecided = next(a for a in pending[1]["assignments"] if not a["decided"])
    assert veto["request"] == {"round": pending[1]["round"], "task": undecided["task"], "client": "ts-client"}
    assert veto["ok"] and veto["response"]["ok"], veto
    # the what-if: one branch as proposed and one per assignment left out, each with its KPIs
    branches = whatif["response"]["branches"]
    assert whatif["ok"] and whatif["response"]["ok"], whatif
    assert len(branches) == 1 + len(pending[1]["assignments"])
    assert {"makespan_to_go_s", "protective_stops", "time_in_stop_s", "violations", "finished"} <= set(branches[0])
    # a request that is not a JSON object: a serviceCallFailure with the server's reason
    assert unreadable["ok"] is False and "must be a JSON object" in unreadable["failure"], unreadable
    assert not [x for x in lines if x["event"] in ("approveRefused", "fatal", "clientError")]


def test_the_mcap_records_what_the_reference_client_did(ts_run) -> None:
    out = ts_run["out"]
    sup = [json.loads(d) for _, _, d in messages(out / "run.mcap", ["/supervisor"])]
    params = [s for s in sup if s["action"] == "param"]
    assert [(s["accepted"], s["detail"].split(" ")[0], s["value"]) for s in params] == [
        (True, "SR1", 0.2), (True, "SR2", 0.3), (False, "SR1", 5.0)], params
    assert params[0]["client"] == "ts-client" and params[0]["origin"] == "loopback"
    pending = [x for x in ts_run["lines"] if x["event"] == "pending"]
    (veto,) = [s for s in sup if s["action"] == "veto"]
    task = next(a for a in pending[1]["assignments"] if not a["decided"])
    assert (veto["accepted"], veto["round"], veto["task"], veto["worker"], veto["client"]) == (
        True, pending[1]["round"], task["task"], task["worker"], "ts-client")
    summary = json.loads((out / "summary.json").read_text())["supervisor"]
    assert summary["by_action"]["veto"] == 1 and summary["by_action"]["param"] == 2
    assert summary["refused_by_action"] == {"param": 1}


def test_the_reference_client_needs_the_sdk_subprotocol(ts_client_installed) -> None:
    """@foxglove/ws-protocol's FoxgloveClient runs on the WebSocket its caller opens. Offered alone, the package's
    SUPPORTED_SUBPROTOCOL (the classic foxglove.websocket.v1, as its README's client template offers it) is
    refused with HTTP 400; offering foxglove.sdk.v1 beside it connects."""
    from twin.live import LiveOptions, Supervision
    from twin.live.server import LiveServer

    server = LiveServer(Supervision(LiveOptions(port=0)), host="127.0.0.1", port=0, name="ts-subprotocol")
    try:
        url = f"ws://127.0.0.1:{server.port}"
        rc, lines, err = ts_client(url, [], "--subprotocols", "SUPPORTED_SUBPROTOCOL", timeout=30)
        assert rc == 2, (lines, err)
        refused = _one(lines, "error")
        assert refused["supportedSubprotocol"] == "foxglove.websocket.v1"
        assert refused["offered"] == ["foxglove.websocket.v1"]
        assert refused["message"] == "Unexpected server response: 400"
        rc, lines, err = ts_client(url, [], "--subprotocols", "foxglove.sdk.v1,SUPPORTED_SUBPROTOCOL", timeout=30)
        assert rc == 0, (lines, err)
        opened = _one(lines, "open")
        assert opened["protocol"] == "foxglove.sdk.v1"
        assert opened["offered"] == ["foxglove.sdk.v1", "foxglove.websocket.v1"]
        assert _one(lines, "serverInfo")["name"] == "ts-subprotocol"
    finally:
        server.stop()
