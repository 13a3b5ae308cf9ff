"""One driver test class, run against every bus type this machine allows (python-can's back-to-back pattern).

- ``virtual``: always; the emulator runs its real-time loop in a thread of this process.
- ``udp_multicast``: driver and emulator in two processes inside a private network namespace
  (``unshare -n``, loopback with a multicast route), exactly the cross-process path a docker
  service uses. Skipped, with the reason, only where the namespace cannot be made.
- ``socketcan``: a ``vcan0`` made inside a private namespace; skipped where the kernel has no vcan.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import sd_b2b

from drivers.screwdriver import codec

HERE = Path(__file__).resolve().parent
NETNS_SETUP = "ip link set lo up; ip link set lo multicast on; ip route add 239.0.0.0/8 dev lo"
VCAN_SETUP = "ip link add dev vcan0 type vcan && ip link set up vcan0"
GROUP = "239.74.163.2"


def _netns(setup: str, command: str, timeout: float = 90.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["unshare", "-n", "sh", "-c", f"{setup}; {command}" if command else setup],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _netns_problem(setup: str) -> str | None:
    """None when a namespace with ``setup`` can be made here, else why not."""
    for tool, pkg in (("unshare", "util-linux"), ("ip", "iproute2")):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (install {pkg})"
    probe = _netns(f"set -e; {setup}", "", timeout=20)
    if probe.returncode != 0:
        why = probe.stderr.strip() or f"exit {probe.returncode}"
        if "Unknown device type" in why:
            why += " (this kernel has no vcan module)"
        return f"cannot make the network namespace ({setup}): {why}"
    return None


def _suite_in_netns(setup: str, bus: str, channel: str, out: Path) -> dict[str, Any]:
    cmd = f"{sys.executable} {HERE / 'sd_b2b.py'} --bus {bus} --channel {channel} --out {out} --emulator process"
    res = _netns(f"set -e; {setup}", cmd)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="class", params=["virtual", "udp_multicast", "socketcan"])
def suite(request, tmp_path_factory) -> dict[str, Any]:
    kind = request.param
    out = tmp_path_factory.mktemp(f"b2b-{kind}")
    if kind == "virtual":
        return sd_b2b.run_suite("virtual", "b2b-virtual", out, emulator="thread")
    setup = NETNS_SETUP if kind == "udp_multicast" else VCAN_SETUP
    problem = _netns_problem(setup)
    if problem is not None:
        pytest.skip(f"{kind}: {problem}")
    return _suite_in_netns(setup, kind, GROUP if kind == "udp_multicast" else "vcan0", out)


class TestDriverOnBus:
    def test_normal_screw_done(self, suite):
        r = suite["normal"]
        assert r["status"] == "done" and r["fault"] == "NONE", r
        assert r["turns"] == pytest.approx(1.0, abs=0.1)
        assert 0.25 < r["duration_s"] < 1.0  # one turn at 200 rpm is 0.3 s
        assert r["stats"]["wrong_length"] == r["stats"]["unknown_id"] == r["stats"]["out_of_range"] == 0

    def test_rusted_screw_fails_on_torque_limit(self, suite):
        # The emulator's default condition is normal: it only knows the screw is rusted from SD_Engage.
        r = suite["rusted"]
        assert (r["status"], r["fault"]) == ("failed", "TORQUE_LIMIT"), r
        assert r["peak_torque_nm"] == pytest.approx(5.0)

    def test_bus_off_is_communication_loss_within_timeout(self, suite):
        r = suite["bus_off"]
        assert (r["fault"], r["detail"]) == ("COMMUNICATION_LOSS", "no heartbeat for 0.35 s"), r
        assert r["duration_s"] < 0.6 + 0.35 + 0.1 + 0.2  # switch + timeout + last heartbeat + slack
        assert r["stats"]["heartbeat_losses"] == 1

    def test_stuck_device_is_communication_loss_within_timeout(self, suite):
        r = suite["stuck"]
        assert r["fault"] == "COMMUNICATION_LOSS" and "alive counter frozen" in r["detail"], r
        assert r["duration_s"] < 0.6 + 0.35 + 0.1 + 0.2

    def test_request_response(self, suite):
        r = suite["normal"]
        assert r["ping_answered"] == 20 and r["ping_median_us"] < 50_000

    def test_emulator_exits_cleanly(self, suite):
        assert all(suite[name]["emulator_rc"] == 0 for name in sd_b2b.SCENARIOS)

    def test_logs_decode_with_the_dbc(self, suite):
        """``cantools decode`` (the CLI) reads both nodes' candump logs with the DBC, every line."""
        text = "".join(Path(p).read_text() for p in suite["normal"]["logs"])
        res = subprocess.run(
            [sys.executable, "-m", "cantools", "decode", "--single-line", str(codec.DBC_PATH)],
            input=text,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert res.returncode == 0, res.stderr
        lines = res.stdout.splitlines()
        assert len(lines) == len(text.splitlines()) > 20
        assert all("::" in ln and "Unknown frame id" not in ln for ln in lines)
        assert any("SD_Status(State: done" in ln for ln in lines)
        assert any("SD_Command(Enable: 1, Direction: loosen, Start: 1" in ln for ln in lines)
        assert any("SD_Engage(ScrewKey: " in ln for ln in lines)
