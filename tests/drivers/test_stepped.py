"""Driver against the emulator on the virtual bus, stepped on the twin's simulated clock."""

from __future__ import annotations

import can
import pytest
from sd_harness import H, make_cell

from drivers.screwdriver import codec
from drivers.screwdriver.codec import FaultCode
from drivers.screwdriver.emulator import FaultInjection
from drivers.screwdriver.loosening import draw_screw

HEARTBEAT_TIMEOUT = 0.35
HEARTBEAT_PERIOD = 0.1


def test_normal_screw_is_done(cell_factory):
    c = cell_factory(seed=3)
    out = c.unscrew("s1", "normal", torque_limit=5.0, turns=6.0, speed_rpm=200.0)
    assert out.ok and out.fault == FaultCode.NONE
    assert out.turns == pytest.approx(6.0, abs=0.1)  # 6 turns after breakaway plus a few degrees of wind-up
    assert out.duration_s == pytest.approx(6 / (200 / 60), abs=0.1)
    breakaway = c.emulator.screw_model("s1", "normal").breakaway_nm
    assert 0.2 * breakaway < out.peak_torque_nm <= breakaway + 1e-3
    torques = [tr[1] for tr in c.driver._job.trace]
    assert max(torques) == out.peak_torque_nm and len(torques) > 100
    assert c.driver.stats.bad_frames == 0 and c.emulator.stats.jobs_done == 1


def test_normal_screws_usually_succeed_rusted_usually_fail():
    done = {"normal": 0, "rusted": 0}
    faults: dict[str, set] = {"normal": set(), "rusted": set()}
    seeds = range(40)
    for seed in seeds:
        for cond in done:
            c = make_cell(seed=seed)
            out = c.unscrew(f"screw-{seed}", cond, turns=0.5, speed_rpm=340.0)
            c.close()
            done[cond] += out.ok
            if not out.ok:
                faults[cond].add(out.fault)
    assert done["normal"] >= 38  # ~0.3 % of normal screws break away above 5 Nm
    assert done["rusted"] <= 12  # ~9 % of rusted screws break away within 5 Nm (001 Sec. 3.1.1)
    assert faults["rusted"] == {FaultCode.TORQUE_LIMIT}


def test_rusted_failure_is_the_torque_limit(cell_factory):
    seed = next(s for s in range(50) if draw_screw(s, codec.screw_key("r1"), codec.Condition.RUSTED).breakaway_nm > 6)
    c = cell_factory(seed=seed)
    out = c.unscrew("r1", "rusted", torque_limit=5.0)
    assert not out.ok and out.fault == FaultCode.TORQUE_LIMIT
    assert out.peak_torque_nm == pytest.approx(5.0)
    assert out.turns < 0.1 and out.duration_s < 0.2  # it never broke loose: a few degrees of wind-up
    # A lower torque limit stops even a normal screw, at that limit.
    c2 = cell_factory(seed=seed)
    out2 = c2.unscrew("n1", "normal", torque_limit=0.15)
    assert out2.fault == FaultCode.TORQUE_LIMIT and out2.peak_torque_nm == pytest.approx(0.15)


def test_the_same_screw_keeps_its_breakaway(cell_factory):
    c = cell_factory(seed=11)
    a = c.emulator.screw_model("k", "rusted")
    first = c.unscrew("k", "rusted")
    second = c.unscrew("k", "rusted")  # the retry starts with a fault reset
    assert first.status == second.status and c.emulator.screw_model("k", "rusted") == a
    assert c.driver.frames[-1].t <= c.t


def test_drop_frames_still_done_with_retries(cell_factory):
    # Heavy loss towards the device (commands are repeated), light loss from it: three lost
    # heartbeats in a row would rightly be a communication loss.
    c = cell_factory(seed=2, faults=FaultInjection(drop_tx=0.1, drop_rx=0.5))
    outs = [c.unscrew(f"s{i}", "normal", turns=1.0) for i in range(6)]
    assert all(o.ok for o in outs), outs
    assert c.emulator.stats.dropped_rx > 0 and c.emulator.stats.dropped_tx > 0
    assert sum(o.retries for o in outs) > 0 and c.driver.stats.retries == sum(o.retries for o in outs)


def test_small_delay_still_done_large_delay_is_communication_loss(cell_factory):
    ok = cell_factory(seed=1, faults=FaultInjection(delay_s=0.05)).unscrew("s1", "normal", turns=1.0)
    assert ok.ok
    late = cell_factory(seed=1, faults=FaultInjection(delay_s=0.5)).unscrew("s1", "normal", turns=1.0)
    assert late.fault == FaultCode.COMMUNICATION_LOSS and "not acknowledged" in late.detail
    assert late.duration_s <= 0.25 + 2 * H


def _switch_at(t_on: float, name: str, value):
    def on_step(cell):
        if cell.n == round(t_on / H):
            setattr(cell.emulator.faults, name, value)

    return on_step


@pytest.mark.parametrize(
    ("name", "value", "fault", "detail", "within"),
    [
        ("stuck", True, FaultCode.COMMUNICATION_LOSS, "alive counter frozen", HEARTBEAT_TIMEOUT + HEARTBEAT_PERIOD),
        ("bus_off", True, FaultCode.COMMUNICATION_LOSS, "no heartbeat", HEARTBEAT_TIMEOUT + HEARTBEAT_PERIOD),
        ("jam", True, FaultCode.STALL, "device fault stall", 0.2 + 0.05),
        ("drop_rx", 1.0, FaultCode.COMMUNICATION_LOSS, "device fault communication_loss", 0.3 + 0.1),
    ],
)
def test_fault_mid_job(cell_factory, name, value, fault, detail, within):
    """A fault switched on 0.5 s into a 1.8 s job ends it with the documented outcome in time."""
    c = cell_factory(seed=5)
    out = c.unscrew("s1", "normal", turns=6.0, on_step=_switch_at(0.5, name, value))
    assert not out.ok and out.fault == fault and detail in out.detail, out
    assert 0.5 < out.duration_s <= 0.5 + within + 2 * H, out


def test_bus_off_from_the_start_is_unacknowledged(cell_factory):
    c = cell_factory(seed=0, faults=FaultInjection(bus_off=True))
    out = c.unscrew("s1", "normal")
    assert out.fault == FaultCode.COMMUNICATION_LOSS and out.retries >= 3
    assert c.emulator.stats.tx == 0


def test_slow_motor_times_out(cell_factory):
    # The driver's deadline (2 x nominal + 2 s) comes before the device's watchdog.
    c = cell_factory(seed=0, faults=FaultInjection(slow=0.1))
    out = c.unscrew("s1", "normal", turns=3.0, speed_rpm=200.0)
    assert out.fault == FaultCode.TIMEOUT and "driver" in out.detail
    assert out.duration_s == pytest.approx(2 * 3 / (200 / 60) + 2, abs=2 * H)
    # With a shorter device watchdog the device reports the timeout itself.
    c2 = cell_factory(seed=0, faults=FaultInjection(slow=0.1), emulator_kw={"job_timeout_s": 1.0})
    out2 = c2.unscrew("s1", "normal", turns=3.0)
    assert out2.fault == FaultCode.TIMEOUT and out2.detail == "device fault timeout"
    assert 1.0 < out2.duration_s <= 1.0 + 4 * H  # watchdog tick, next status, next driver step


def test_bad_frames_are_counted_and_skipped(cell_factory):
    c = cell_factory(seed=4)
    bus = c.emulator.bus  # inject from the device's side of the bus
    job = c.driver.begin_unscrew("s1", t=0.0, turns=1.0)
    bus.send(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
    bus.send(can.Message(arbitration_id=codec.STATUS_ID, data=bytes(5), is_extended_id=False))
    bus.send(can.Message(arbitration_id=codec.STATUS_ID, data=bytes([0x3F, 0, 0, 0, 0, 0, 0, 0]), is_extended_id=False))
    c.emulator.engage("s1", "normal")
    out = c.run(job)
    s = c.driver.stats
    assert (s.unknown_id, s.wrong_length, s.out_of_range) == (1, 1, 1) and s.bad_frames == 3
    assert out.ok


def test_busy_driver_refuses_a_second_job_and_bad_values(cell_factory):
    c = cell_factory()
    with pytest.raises(codec.OutOfRange, match="TorqueLimit"):
        c.driver.begin_unscrew("s1", torque_limit=6.0)
    assert not c.driver.busy
    c.driver.begin_unscrew("s1")
    with pytest.raises(RuntimeError, match="busy with s1"):
        c.driver.begin_unscrew("s2")


def _frames(seed: int, cond: str = "normal", faults: FaultInjection | None = None):
    c = make_cell(seed=seed, faults=faults)
    outs = [c.unscrew(f"s{i}", cond, turns=2.0) for i in range(3)]
    c.close()
    return (
        [(r.t, r.id, r.data, r.direction) for r in c.driver.frames],
        [(r.t, r.id, r.data, r.direction) for r in c.emulator.frames],
        outs,
    )


def test_same_seed_same_frames():
    a = _frames(7, faults=FaultInjection(drop_tx=0.2, drop_rx=0.2))
    b = _frames(7, faults=FaultInjection(drop_tx=0.2, drop_rx=0.2))
    assert a == b and len(a[0]) > 150
    # Timestamps are simulated steps t = n*h, not wall time.
    assert all(abs(t / H - round(t / H)) < 1e-9 for t, *_ in a[0])
    other = _frames(8, faults=FaultInjection(drop_tx=0.2, drop_rx=0.2))
    assert other[0] != a[0]


def test_blocking_unscrew_on_a_simulated_clock():
    """The blocking call with an injected clock and the emulator stepped in the same thread."""
    c = make_cell(seed=3)
    n = [0]

    def clock() -> float:
        n[0] += 1
        return n[0] * H

    c.emulator.engage("s1", "normal")
    out = c.driver.unscrew("s1", turns=1.0, clock=clock, poll_s=0.0, tick=c.emulator.step)
    assert out.ok and out.duration_s == pytest.approx(60 / 200, abs=0.05)
    # A dead device: the hard deadline (in clock seconds) ends the call.
    c.emulator.faults.stuck = True
    out = c.driver.unscrew("s2", turns=1.0, clock=clock, poll_s=0.0, tick=c.emulator.step, deadline_s=0.2)
    assert out.fault == FaultCode.TIMEOUT and "hard deadline" in out.detail
    c.close()


def test_a_new_driver_does_not_reuse_the_devices_last_counter(cell_factory):
    """A long-lived device keeps its last SeqEcho; a restarted driver must not reuse it."""
    from drivers.screwdriver.driver import ScrewdriverDriver

    c = cell_factory(seed=6)
    assert c.unscrew("s1", "normal", turns=1.0).ok
    c.driver = ScrewdriverDriver(c.driver.bus)  # the cobot program restarts; the device does not
    for _ in range(3):
        c.step()  # it hears the device's status (SeqEcho 1, state done) before starting
    out = c.unscrew("s2", "normal", turns=1.0)
    assert out.ok and out.duration_s == pytest.approx(0.3, abs=0.05) and out.turns == pytest.approx(1.0, abs=0.1)
    assert c.emulator.stats.jobs_started == 2


def test_engage_refuses_an_unknown_condition(cell_factory):
    c = cell_factory()
    with pytest.raises(ValueError, match="condition 'corroded': must be 'normal' or 'rusted'"):
        c.emulator.engage("s1", "corroded")
    with pytest.raises(ValueError, match="condition 'corroded'"):
        c.driver.send_engage("s1", "corroded")
