"""Frame logs in simulated time, and the emulator as its own process (--help, exit paths)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from sd_harness import H, make_cell

from drivers.screwdriver import codec
from drivers.screwdriver.bus import BusConfigError, frame_logger, open_bus

REPO = Path(__file__).resolve().parents[2]
EMULATOR = [sys.executable, "-m", "drivers.screwdriver.emulator"]


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_stepped_frames_logged_in_simulated_time(tmp_path, suffix):
    path = tmp_path / f"can{suffix}"
    logger = frame_logger(path)
    c = make_cell(seed=1)
    c.driver.listeners.append(logger)
    out = c.unscrew("s1", "normal", turns=1.0)
    logger.stop()
    c.close()
    assert out.ok
    back = list(can.LogReader(str(path)))
    assert len(back) == len(c.driver.frames) > 30
    for msg, rec in zip(back, c.driver.frames, strict=True):
        assert (msg.arbitration_id, bytes(msg.data)) == (rec.id, rec.data)
        assert msg.timestamp == pytest.approx(rec.t, abs=1e-6)
        assert abs(rec.t / H - round(rec.t / H)) < 1e-9
        assert msg.is_rx == (rec.direction == "rx")
        codec.decode(msg.arbitration_id, msg.data)  # every logged frame is a valid message


def test_open_bus_refuses_unknown_kind_and_bad_channel():
    with pytest.raises(BusConfigError, match="bus kind 'pcan': must be one of virtual, udp_multicast, socketcan"):
        open_bus("pcan")
    with pytest.raises(BusConfigError, match=r"bus socketcan:nosuchcan9: cannot open"):
        open_bus("socketcan", "nosuchcan9")


def test_help_documents_the_process():
    res = subprocess.run([*EMULATOR, "--help"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0
    for word in (
        "--bus",
        "udp_multicast",
        "--channel",
        "--seed",
        "--condition",
        "SD_Engage",
        "--duration",
        "SIGTERM",
        "--drop-tx",
        "--delay",
        "--stuck-after",
        "--bus-off-after",
        "--jam",
        "--log",
    ):
        assert word in res.stdout, word


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--drop-tx", "1.5"], "--drop-tx: 1.5 is not a probability in [0, 1]"),
        (["--bus", "pcan"], "--bus: invalid choice: 'pcan'"),
        (["--bus", "socketcan", "--channel", "nosuchcan9"], "bus socketcan:nosuchcan9: cannot open"),
        (["--duration", "-1"], "--duration: -1 must be a finite number >= 0"),
    ],
)
def test_bad_options_one_line_exit_2(args, message):
    res = subprocess.run([*EMULATOR, *args], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and message in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_duration_and_sigterm_exit_cleanly(tmp_path):
    log = tmp_path / "emu.log"
    res = subprocess.run(
        [*EMULATOR, "--bus", "virtual", "--duration", "0.3", "--log", str(log)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    frames = list(can.LogReader(str(log)))
    # 0.3 s alone on its bus: about 30 status frames and 3 heartbeats.
    ids = [m.arbitration_id for m in frames]
    assert 25 <= ids.count(codec.STATUS_ID) <= 35 and 3 <= ids.count(codec.HEARTBEAT_ID) <= 4
    for sig in (signal.SIGTERM, signal.SIGINT):
        proc = subprocess.Popen([*EMULATOR, "--bus", "virtual"], cwd=REPO, stderr=subprocess.PIPE, text=True)
        assert "ready" in proc.stderr.readline()
        time.sleep(0.1)
        proc.send_signal(sig)
        assert proc.wait(10) == 0
        assert "emulator stopped" in proc.stderr.read()
        proc.stderr.close()


def test_twin_facing_log_api(tmp_path):
    """drain_log() hands each frame over once, named and decoded; open_log() writes from now on."""
    c = make_cell(seed=2)
    c.unscrew("s1", "normal", turns=0.5)
    first = c.driver.drain_log()
    assert first == c.driver.frames and c.driver.drain_log() == []
    log = c.driver.open_log(tmp_path / "can.log")
    out = c.unscrew("s2", "normal", turns=0.5)
    log.close()
    log.close()  # idempotent
    second = c.driver.drain_log()
    c.close()
    assert out.ok and second and second[0].t >= first[-1].t
    assert len(list(can.LogReader(str(tmp_path / "can.log")))) == len(second)
    start = second[0]
    assert (start.name, start.arbitration_id, start.direction) == ("SD_Command", codec.COMMAND_ID, "tx")
    assert start.signals["Start"] == 1 and start.signals["ReleaseAngle"] == 180
    done = [f for f in second if f.name == "SD_Status" and f.signals["State"] == int(codec.DeviceState.DONE)]
    assert done, "the job's done status is among the drained frames"
    stats = dict(c.driver.stats)
    assert stats["tx"] == sum(f.direction == "tx" for f in first + second) and stats["bad_frames"] == 0


def test_model_picture(tmp_path):
    from drivers.screwdriver.plot import plot

    out = plot(tmp_path / "screwdriver.png", seed=0)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
