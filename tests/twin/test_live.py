"""Live supervision over the Foxglove WebSocket protocol: a real server, a real client, the run's MCAP after."""

from __future__ import annotations

import base64
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader

from twin.live.client import FoxgloveClient, ProtocolError
from twin.live.params import check
from twin.live.policy import PolicyError, load_policy, plan_requests, policy_from_dict

sys.path.insert(0, str(Path(__file__).parent))
from live_wait import approve_rest, start_live, stop  # noqa: E402
from live_wait import next_pending as _next_pending  # noqa: E402
from mcap_log import events, messages, metadata  # noqa: E402

TWIN = [sys.executable, "-m", "twin.cli"]
ROOT = Path(__file__).resolve().parents[2]


def _start_live(out: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    return start_live(out, *extra)


def _mcap_schemas(path: Path) -> dict[str, tuple[str, str, str, bytes]]:
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    return {c.topic: (c.message_encoding, s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding,
                      s.schemas[c.schema_id].data) for c in s.channels.values()}


@pytest.fixture(scope="module")
def supervised_run(tmp_path_factory):
    """A person-like client supervising toybox: veto, pause/resume, SR1, refusals; then the run's folder."""
    out = tmp_path_factory.mktemp("live") / "run"
    proc, url = _start_live(out, "--speed", "0", "--supervise", "--supervise-timeout", "120", "--max-sim-time", "40")
    seen: set[int] = set()
    got: dict = {"replies": {}}
    try:
        c = FoxgloveClient(url, name="test-supervisor")
        got["server_info"] = c.server_info
        c.subscribe("/tf", "/planner/decision", "/supervisor/pending")
        got["channels"] = {ch["topic"]: ch for ch in c.channels.values()}
        r = got["replies"]
        # round 1: parameters first (one out of range), then approve
        p = _next_pending(c, seen)
        got["p1"] = p
        r["bad_param"] = c.set_parameters({"SR1": 5.0})
        r["bad_param_service"] = c.call("/supervisor/param", {"name": "T_r", "value": -1})
        r["sr1"] = c.set_parameters({"SR1": 0.2})
        r["approve1"] = c.call("/supervisor/approve", {"round": p["round"]})
        # round 2: veto
        p = _next_pending(c, seen)
        got["p2"] = p
        r["veto"] = c.call("/supervisor/veto", {"round": p["round"], "task": p["assignments"][0]["task"]})
        # the re-plan: a new round at once; the vetoed task goes to the other worker in a later round
        vetoed = p["assignments"][0]
        while True:
            p = _next_pending(c, seen)
            assert p is not None, "the run ended before the vetoed task came back"
            a = p["assignments"][0]
            if a["task"] == vetoed["task"]:
                break
            r.setdefault("approve_more", []).append(c.call("/supervisor/approve", {"round": p["round"]}))
        got["p_again"] = p
        # a reassign the rules forbid: the task is now marked hazardous, so the operator may not take it
        r["hazard"] = c.call("/supervisor/hazard", {"task": a["task"]})
        r["bad_reassign"] = c.call("/supervisor/reassign", {"round": p["round"], "task": a["task"], "worker": "human"})
        r["approve_again"] = c.call("/supervisor/approve", {"round": p["round"]})
        # pause, 1.5 s of wall clock (a paused unpaced run keeps the wall clock), resume
        r["pause"] = c.call("/supervisor/pause", {})
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            c.pump(0.05)
        r["resume"] = c.call("/supervisor/resume", {})
        got["tf"] = [m for m in c.inbox if m[0] == "/tf"][:3]
        got["decisions"] = [m for m in c.inbox if m[0] == "/planner/decision"]
        approve_rest(c, seen)  # until the run ends
        got["services"] = set(c.services)
        c.close()
        proc.wait(120)
    finally:
        stop(proc)
    got["rc"] = proc.returncode
    got["stderr"] = proc.stderr.read()
    got["out"] = out
    return got


def test_live_client_receives_the_mcap_topics(supervised_run) -> None:
    g = supervised_run
    assert g["rc"] in (0, 3), g["stderr"]
    assert {"clientPublish", "parameters", "services", "time"} <= set(g["server_info"]["capabilities"])
    assert {f"/supervisor/{op}" for op in ("approve", "veto", "reassign", "pause", "resume", "hazard", "param")} \
        <= g["services"]
    # the same topics, encodings and schemas as the MCAP
    mcap = _mcap_schemas(g["out"] / "run.mcap")
    for topic, (enc, name, schema_enc, data) in mcap.items():
        ch = g["channels"][topic]
        assert (ch["encoding"], ch["schemaName"], ch.get("schemaEncoding")) == (enc, name, schema_enc), topic
        served = base64.b64decode(ch["schema"]) if schema_enc == "protobuf" else ch["schema"].encode()
        assert served == data, topic
    assert {"/tf", "/scene", "/planner/decision", "/supervisor", "/kpi"} <= set(mcap)
    # /tf decodes as foxglove.FrameTransforms with the robot's links and the hand
    assert g["tf"], "no /tf message received"
    tf = FrameTransforms.FromString(g["tf"][0][2])
    assert {"hand", "tcp"} <= {t.child_frame_id for t in tf.transforms}
    assert g["decisions"] and all("decision" in json.loads(d) for _, _, d in g["decisions"])


def test_refusals_come_back_to_the_client(supervised_run) -> None:
    r = supervised_run["replies"]
    assert r["bad_param"]["SR1"] == pytest.approx(0.15)  # unchanged: 5 m is out of range
    assert r["bad_param_service"]["ok"] is False and "out of range" in r["bad_param_service"]["detail"]
    assert r["sr1"]["SR1"] == pytest.approx(0.2)
    assert r["veto"]["ok"] and r["hazard"]["ok"] and r["approve_again"]["ok"]
    assert r["bad_reassign"]["ok"] is False
    assert "rules forbid" in r["bad_reassign"]["detail"] and "hazardous" in r["bad_reassign"]["detail"]
    assert r["pause"]["ok"] and r["resume"]["ok"]


def test_the_mcap_shows_every_intervention(supervised_run) -> None:
    g = supervised_run
    path = g["out"] / "run.mcap"
    sup = [json.loads(d) for _, _, d in messages(path, ["/supervisor"])]
    assert all(s["client_id"] >= 1 for s in sup)
    by = {(s["action"], s["accepted"]): s for s in sup}
    veto = by[("veto", True)]
    vetoed = g["p2"]["assignments"][0]
    assert (veto["task"], veto["worker"], veto["client"]) == (vetoed["task"], vetoed["worker"], "test-supervisor")
    ev = events(path)
    # the re-plan: a new round at the next macro step, and the vetoed task started later by the other worker
    assert any(e["kind"] == "round_started" and veto["t_s"] < e["t_s"] <= veto["t_s"] + 0.0101
               and e["round"] == veto["round"] + 1 for e in ev)
    starts = [e for e in ev if e["kind"] == "task_started" and e["task"] == vetoed["task"]]
    assert starts and all(e["worker"] != vetoed["worker"] for e in starts), starts
    # refused: out-of-range parameters and the forbidden reassign
    refused = [s for s in sup if not s["accepted"]]
    assert any(s["action"] == "param" and s["value"] == 5.0 for s in refused)
    assert any(s["action"] == "param" and "T_r" in s["detail"] for s in refused)
    assert any(s["action"] == "reassign" and "forbid" in s["detail"] for s in refused)
    # the pause: simulated time passes, nothing is dispatched and the robot holds (once its jerk-limited
    # override has ramped down, about 0.6 s, twin.core.cell.motion.OverrideLimits)
    t0, t1 = by[("pause", True)]["t_s"], by[("resume", True)]["t_s"]
    assert t1 > t0 + 1.0
    assert not [e for e in ev if e["kind"] in ("round_started", "task_started") and t0 < e["t_s"] < t1]
    tcp = [(t / 1e9, next(x.translation for x in FrameTransforms.FromString(d).transforms if x.child_frame_id == "tcp"))
           for _, t, d in messages(path, ["/tf"])]
    held = [(p.x, p.y, p.z) for t, p in tcp if t0 + 0.8 < t < t1]
    assert held and max(abs(a - b) for p in held for a, b in zip(p, held[0], strict=True)) < 1e-4
    # the new SR1 in force: the monitor keeps the robot's surface at least SR1 + Z from the hand once it is set
    t_sr1 = next(s["t_s"] for s in sup if s["action"] == "param" and s["accepted"] and s["detail"].startswith("SR1 ="))
    kpi = [json.loads(d) for _, _, d in messages(path, ["/kpi"])]
    before = [k["hand_stop_distance_m"] for k in kpi if "hand_stop_distance_m" in k and k["t_s"] <= t_sr1]
    after = [k["hand_stop_distance_m"] for k in kpi if "hand_stop_distance_m" in k and k["t_s"] > t_sr1 + 0.02]
    assert after and min(after) >= 0.2 + 0.02 - 1e-9
    assert not before or min(before) < 0.2 + 0.02
    # counted in summary.json; wall clock only in metadata
    summary = json.loads((g["out"] / "summary.json").read_text())
    s = summary["supervisor"]
    assert s["interventions"] == sum(1 for x in sup if x["accepted"])
    assert s["refused"] == len(refused) and s["by_action"]["veto"] == 1 and s["by_action"]["pause"] == 1
    wall = json.loads(metadata(path)["supervisor_wall_clock"]["actions"])
    assert len(wall) >= len(sup) - 1 and all("wall_s" in w for w in wall)
    assert not any("wall" in k for x in sup for k in x)


def test_review_shows_the_interventions(supervised_run, tmp_path) -> None:
    out = supervised_run["out"]
    res = subprocess.run([*TWIN, "review", str(out), "--out", str(tmp_path / "review")], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "supervisor" in text.lower() and "veto" in text and "refused" in text
    html = next((tmp_path / "review").glob("*.html")).read_text()
    assert "Supervisor interventions" in html


def test_loopback_by_default() -> None:
    from twin.live import LiveOptions, Supervision
    from twin.live.server import LiveServer

    opts = LiveOptions(port=0)
    assert opts.bind == "127.0.0.1"
    server = LiveServer(Supervision(opts), host=opts.bind, port=0, name="loopback-test")
    try:
        FoxgloveClient(f"ws://127.0.0.1:{server.port}").close()
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.connect(("192.0.2.1", 9))  # no packet is sent: only picks the outward interface
            outward = probe.getsockname()[0]
        except OSError:
            outward = None
        finally:
            probe.close()
        if outward and not outward.startswith("127."):
            with pytest.raises(OSError):
                socket.create_connection((outward, server.port), timeout=2).close()
    finally:
        server.stop()
    res = subprocess.run([*TWIN, "run", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert "127.0.0.1" in res.stdout


def test_rerun_grpc_serves_loopback_beside_the_file(tmp_path) -> None:
    from twin.core.recorder.rerun_sink import RerunSink

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sink = RerunSink(tmp_path / "run.rrd", "grpc-test", {"a": (0.4, 0.0, 0.1)}, serve=("127.0.0.1", port))
    try:
        sink.start({})
        end = time.monotonic() + 10
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < end, "no Rerun gRPC server on loopback"
                time.sleep(0.1)
        assert sink.grpc.uri.startswith("rerun+http://127.0.0.1:")
    finally:
        sink.close()
    assert (tmp_path / "run.rrd").stat().st_size > 0


def _supervised_mcap(out: Path, policy: Path) -> list[tuple[str, int, bytes]]:
    proc, url = _start_live(out, "--speed", "0", "--supervise", "--supervise-timeout", "120", "--max-sim-time", "25",
                            "--seed", "3")
    try:
        sup = subprocess.run([*TWIN, "supervise", "--url", url, "--policy", str(policy)], cwd=ROOT,
                             capture_output=True, text=True, timeout=300)
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert sup.returncode == 0, sup.stderr
    assert "veto task=2" in sup.stdout and "pause for_s=2.0" in sup.stdout and "refused" in sup.stdout
    return messages(out / "run.mcap")


def test_scripted_supervisor_is_deterministic(tmp_path) -> None:
    policy = ROOT / "sweeps" / "policies" / "demo.toml"
    a = _supervised_mcap(tmp_path / "a", policy)
    b = _supervised_mcap(tmp_path / "b", policy)
    sup = [json.loads(d) for t, _, d in a if t == "/supervisor"]
    assert {s["action"] for s in sup} >= {"veto", "pause", "resume", "param", "approve"}
    assert a == b  # every payload on every topic, byte for byte


def test_policy_rules() -> None:
    pol = policy_from_dict({"default": "approve", "rule": [
        {"when": "robot_near_hand", "distance_m": 0.3, "then": "veto"},
        {"when": "separation_below", "value_m": 0.25, "then": "pause", "for_s": 1.0, "once": True}]}, "p.toml")
    pending = {"round": 4, "hand": [0.5, 0.0, 0.1], "tool": [0.4, 0.0, 0.1], "separation_m": 0.1,
               "assignments": [{"task": "a", "worker": "robot", "position": [0.5, 0.1, 0.1], "decided": False},
                               {"task": "b", "worker": "human", "position": [0.9, 0.0, 0.1], "decided": False}]}
    fired: set[int] = set()
    reqs = [(s, r) for s, r, _ in plan_requests(pol, pending, fired)]
    assert reqs == [("/supervisor/pause", {"for_s": 1.0}), ("/supervisor/veto", {"round": 4, "task": "a"}),
                    ("/supervisor/approve", {"round": 4, "task": "b"})]  # cell actions before the verdicts
    assert [s for s, _, _ in plan_requests(pol, pending, fired)].count("/supervisor/pause") == 0  # once
    far = {**pending, "hand": [2.0, 2.0, 0.0], "separation_m": 1.0}
    assert [s for s, _, _ in plan_requests(pol, far, set())] == ["/supervisor/approve"] * 2
    for bad in ({"rule": [{"when": "sometimes", "then": "veto"}]}, {"default": "maybe"},
                {"rule": [{"when": "round", "then": "veto"}]},
                {"rule": [{"when": "always", "then": "param", "name": "X", "value": 1}]}):
        with pytest.raises(PolicyError):
            policy_from_dict(bad, "bad.toml")
    for f in (ROOT / "sweeps" / "policies").glob("*.toml"):
        load_policy(f)


def test_parameter_ranges() -> None:
    cur = {"T_r": 0.1, "T_s": 0.15, "C": 0.05, "Z": 0.02, "SR1": 0.15, "SR2": 0.25}
    assert check("SR1", 0.2, cur) == (0.2, "")
    assert check("SR1", 0.3, cur)[0] is None  # above SR2 (001 Eq. 1)
    assert check("SR2", 0.1, cur)[0] is None
    assert check("T_s", 0.0, cur)[0] is None and check("T_s", 2.5, cur)[0] is None
    assert check("C", True, cur)[0] is None and check("Q", 1.0, cur)[0] is None


def test_bad_live_options_exit_2(tmp_path) -> None:
    for args, needle in ((["--live", "--speed", "-1"], "--speed"), (["--supervise"], "--live"),
                         (["--live", "--supervise-default", "maybe"], "--supervise-default")):
        res = subprocess.run([*TWIN, "run", "-s", "toybox", "--out", str(tmp_path / "x"), *args], cwd=ROOT,
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 2 and needle in res.stderr and "Traceback" not in res.stderr, res.stderr
    res = subprocess.run([*TWIN, "supervise", "--url", "ws://127.0.0.1:9", "--policy",
                          str(ROOT / "sweeps" / "policies" / "approve-all.toml"), "--connect-timeout", "0.5"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "cannot connect" in res.stderr and "Traceback" not in res.stderr


def test_client_reports_a_missing_server() -> None:
    with pytest.raises((OSError, ProtocolError)):
        FoxgloveClient("ws://127.0.0.1:9", timeout=0.5)


def _policy_sweep(tmp_path: Path, supervisors: list[str], seed: int, max_sim_time: float) -> Path:
    """A one-seed toybox/greedy-v1 sweep with a ``supervisor`` grid axis, run with `twin experiment`; its folder."""
    sweep = tmp_path / "sup.toml"
    axis = ", ".join(f'"{x}"' for x in supervisors)
    sweep.write_text(f'''name = "sup"
engine = "twin"
planners = ["greedy-v1"]
scenarios = ["toybox"]
seeds = [{seed}]
mcap = true
max_sim_time = {max_sim_time}
[grid]
supervisor = [{axis}]
''')
    res = subprocess.run([*TWIN, "experiment", str(sweep), "--logs", str(tmp_path / "logs"), "--workers", "1"],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode in (0, 3), res.stderr
    return tmp_path / "logs" / "sup"


def test_a_sweep_runs_a_policy_per_episode(tmp_path) -> None:
    folder = _policy_sweep(tmp_path, ["none", str(ROOT / "sweeps" / "policies" / "demo.toml")], 0, 12.0)
    plain = json.loads((folder / "toybox_greedy-v1_s0_supervisor=none" / "summary.json").read_text())
    sup = json.loads((folder / "toybox_greedy-v1_s0_supervisor=demo" / "summary.json").read_text())
    assert "supervisor" not in plain
    assert sup["supervisor"]["by_action"]["veto"] == 1 and sup["supervisor"]["refused"] == 1
    actions = [json.loads(d)["action"] for _, _, d in
               messages(folder / "toybox_greedy-v1_s0_supervisor=demo" / "run.mcap", ["/supervisor"])]
    assert "veto" in actions and "pause" in actions
    assert "supervisor_interventions" in (folder / "results.csv").read_text().splitlines()[0]


def test_a_sweep_checks_its_policies(tmp_path) -> None:
    from twin.experiment.sweep import SweepError, load_sweep

    bad = tmp_path / "p.toml"
    bad.write_text('default = "maybe"\n')
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nplanners = ["greedy-v1"]\nscenarios = ["toybox"]\nseeds = [0]\n'
                     '[grid]\nsupervisor = ["none", "p.toml", "missing.toml"]\n')
    with pytest.raises(SweepError) as err:
        load_sweep(sweep)
    text = "\n".join(err.value.problems)
    assert "default" in text and "missing.toml: no such policy file" in text


def test_a_vetoed_pairing_is_not_asked_again_at_every_step(tmp_path) -> None:
    """cautious.toml vetoes the last robot task while the resting hand stays near it: the pairing stays out of
    the rounds for VETO_HOLD_S (not re-proposed every 10 ms), and the deadlock names the supervisor."""
    from twin.core.orchestrator import VETO_HOLD_S

    folder = _policy_sweep(tmp_path, [str(ROOT / "sweeps" / "policies" / "cautious.toml")], 3, 200.0)
    (run,) = folder.glob("toybox_greedy-v1_s3_*")
    s = json.loads((run / "summary.json").read_text())
    vetoes = s["supervisor"]["by_action"].get("veto", 0)
    assert vetoes >= 2, s["supervisor"]
    t_vetoes = [json.loads(d)["t_s"] for _, _, d in messages(run / "run.mcap", ["/supervisor"])
                if json.loads(d)["action"] == "veto"]
    gaps = [b - a for a, b in zip(t_vetoes, t_vetoes[1:], strict=False) if b - a > 0]
    assert gaps and min(gaps) >= VETO_HOLD_S - 1e-6, t_vetoes  # at most one question per hold, never per step
    assert s["end_reason"] == "deadlock" and s["deadlock"]["blocker"] == "supervisor", s.get("deadlock")
