"""`twin run --external-emulator`: waits for the emulator's heartbeat, else one line and exit 2."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TWIN = [sys.executable, "-m", "twin.cli"]


def _group() -> str:
    # A group of our own: another emulator on this host (a parallel test, compose) must not answer for us.
    r = random.Random(os.getpid() ^ time.time_ns())
    return f"239.{r.randrange(100, 250)}.{r.randrange(1, 250)}.{r.randrange(1, 250)}"


def _twin(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TWIN, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def _udp_ok(group: str) -> str | None:
    from drivers.screwdriver.bus import BusConfigError, open_bus

    try:
        open_bus("udp_multicast", group).shutdown()
    except BusConfigError as exc:
        return str(exc)
    return None


def test_virtual_bus_with_external_emulator_is_refused(tmp_path) -> None:
    r = _twin("run", "-s", "toybox", "--bus", "virtual", "--external-emulator", "--no-log", "-q",
              "--out", str(tmp_path / "run"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin: --external-emulator: the virtual bus"), r.stderr
    assert not (tmp_path / "run").exists()


def test_no_emulator_is_one_line_after_the_timeout(tmp_path) -> None:
    group = _group()
    if (why := _udp_ok(group)) is not None:
        pytest.skip(f"udp_multicast unavailable here: {why}")
    t0 = time.monotonic()
    r = _twin("run", "-s", "toybox", "--bus", "udp_multicast", "--channel", group, "--external-emulator",
              "--emulator-timeout", "0.5", "--no-log", "-q", "--out", str(tmp_path / "run"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"twin: --external-emulator: no heartbeat from the screwdriver emulator on "
                               f"udp_multicast {group} within 0.5 s"), lines[0]
    assert "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 100  # not 30 simulated minutes of failed jobs in real time


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "1e9"])
def test_emulator_timeout_range(value: str) -> None:
    r = _twin("run", "-s", "toybox", "--bus", "udp_multicast", "--external-emulator", "--emulator-timeout", value,
              "--no-log", "-q")
    assert r.returncode == 2 and r.stderr.startswith("twin: --emulator-timeout: must be"), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_runs_once_the_emulator_is_up(tmp_path) -> None:
    group = _group()
    if (why := _udp_ok(group)) is not None:
        pytest.skip(f"udp_multicast unavailable here: {why}")
    emu = subprocess.Popen([sys.executable, "-m", "drivers.screwdriver.emulator", "--bus", "udp_multicast",
                            "--channel", group], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        r = _twin("run", "-s", "toybox", "--bus", "udp_multicast", "--channel", group, "--external-emulator",
                  "--emulator-timeout", "20", "--no-log", "-q", "--max-sim-time", "2", "--out", str(tmp_path / "r"))
    finally:
        emu.terminate()
        emu.wait(timeout=20)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode in (0, 3), r.stderr
    assert (tmp_path / "r" / "summary.json").is_file()
