"""The narrow port a supervisor acts through: what a human on the loop may do to a running twin.

A supervisor (``twin.live.Supervision``) gets this port, never the twin: it may emit an event onto the run's
stream, read and set the cell's supervised parameters (the SSM's T_r, T_s, C, Z and the safety ranges SR1/SR2;
which range applies stays the rule book's, ``planner.rules.safety_range``), hold or release the robot, read
the pose (hand and tool), tap the recorded messages, write a metadata record, ask what-if questions of the
pending decision (``whatif``) and answer an interrupt. Everything else of the run stays private to it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

# Supervised parameter -> (object, field): the SSM monitor's configuration or the cell's safety ranges.
_SSM_FIELDS = {"t_react", "t_stop", "intrusion", "uncertainty"}
_RANGE_FIELDS = {"sr1", "sr2"}


class SupervisorPort:
    def __init__(self, twin) -> None:
        self._twin = twin

    # -- reading -----------------------------------------------------------------------------
    @property
    def product(self):
        return self._twin.product

    @property
    def done(self) -> frozenset[str]:
        """The tasks done so far."""
        return frozenset(self._twin.state.done)

    def pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(hand, tool) positions now, m."""
        tw = self._twin
        return tuple(float(x) for x in tw.human.hand), tuple(float(x) for x in tw.robot.tcp())

    def parameter(self, field_: str) -> float:
        tw = self._twin
        if field_ in _RANGE_FIELDS:
            return float(getattr(tw.safety.sr_cell, field_))
        if field_ in _SSM_FIELDS:
            return float(getattr(tw.safety.monitor.config, field_))
        raise KeyError(field_)

    # -- acting ------------------------------------------------------------------------------
    def emit(self, t: float, record) -> None:
        """One record onto the run's event stream (the recorder's sinks)."""
        self._twin._emit(t, record)

    def set_parameter(self, field_: str, value: float) -> None:
        """A supervised parameter, checked by the caller against ``twin.live.params``."""
        safety = self._twin.safety
        if field_ in _RANGE_FIELDS:
            safety.sr_cell = replace(safety.sr_cell, **{field_: value})
        elif field_ in _SSM_FIELDS:
            safety.monitor.config = replace(safety.monitor.config, **{field_: value})
        else:
            raise KeyError(field_)

    def hold_still(self, t: float) -> None:
        """A pause: the cell standing still is what was asked for, not a stall for the liveness watchdog."""
        hand, tool = self.pose()
        self._twin.liveness.watchdog.reset(t, hand, tool)

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        rec = self._twin.recorder
        if rec is not None:
            rec.metadata(name, data)

    def tap(self, callback) -> bool:
        """Mirror every recorded message to ``callback(topic, log_time_ns, data)`` through the sinks that
        offer a tap (``tap`` attribute, the MCAP sink); False when nothing is recorded."""
        rec = self._twin.recorder
        if rec is None:
            return False
        tapped = False
        for sink in rec.sinks:
            if hasattr(sink, "tap"):
                sink.tap = callback
                tapped = True
        return tapped

    def check_interrupt(self) -> None:
        self._twin.check_interrupt()

    def keep_round_snapshots(self) -> None:
        """Snapshot the run before every round, so a pending decision can be forked (``whatif``)."""
        self._twin.keep_round_snapshot = True

    def whatif(self, alternatives, horizon_s: float | None = None) -> list[dict[str, Any]]:
        """Each alternative decision for the pending round rolled forward in a fork of the run, recording
        off (:func:`twin.core.branch.branch_kpis`)."""
        from twin.core.branch import branch_kpis

        return branch_kpis(self._twin, alternatives, horizon_s)
