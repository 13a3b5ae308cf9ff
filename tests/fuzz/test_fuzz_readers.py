"""Fuzz the readers of user input and the CAN codec: a bad input is a ``UserError`` (or ``CodecError``), never
another exception.

CI runs a bounded budget (``HRC_FUZZ_EXAMPLES``, default 60 examples per target); ``make fuzz`` runs a longer
one. A crash prints hypothesis' falsifying example, which is then kept as a regular test.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hrc_errors import UserError

EXAMPLES = int(os.environ.get("HRC_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                            HealthCheck.function_scoped_fixture])
ROOT = Path(__file__).resolve().parents[2]
TOYBOX_TEXT = (ROOT / "twin" / "scenarios" / "toybox.toml").read_text()
TOYBOX = tomllib.loads(TOYBOX_TEXT)

# TOML's value space (no null), nested.
scalars = st.one_of(st.booleans(), st.integers(min_value=-2**63, max_value=2**63 - 1),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _mutate(base: dict, path: list[str | int], value) -> dict:
    data = json.loads(json.dumps(base))
    node = data
    for i, key in enumerate(path):
        last = i == len(path) - 1
        if isinstance(node, list):
            if not node:
                return data
            key = int(key) % len(node) if isinstance(key, int) else 0
        elif isinstance(node, dict):
            keys = list(node)
            key = keys[key % len(keys)] if isinstance(key, int) and keys else key
        else:
            return data
        if last:
            node[key] = value
        elif isinstance(node, dict) and key not in node:
            node[key] = value  # a new key, one level up: unknown keys are input too
            return data
        else:
            node = node[key]
    return data


# --- scenario files -------------------------------------------------------------------------------

@FUZZ
@given(st.binary(max_size=400))
@example(b"\xff\xfe[\x00p\x00")
@example("[product]\nname = 'x'\n".encode("utf-16"))
@example(b"a = " + b"[" * 1000 + b"]" * 1000)  # well-formed, deeper than tomllib's recursion
def test_scenario_bytes(tmp_path_factory, blob: bytes) -> None:
    from twin.core.scenario import load

    p = tmp_path_factory.mktemp("sc") / "f.toml"
    p.write_bytes(blob)
    try:
        load(p)
    except UserError as exc:
        assert exc.lines() and all("\n" not in line for line in exc.lines())


@FUZZ
@given(st.lists(st.one_of(st.integers(0, 50), st.sampled_from(["product", "cell", "run", "task", "after",
                                                                "position", "human_time", "hand_speed",
                                                                "macro_step", "seed", "contacts"])),
                min_size=1, max_size=4), values)
def test_scenario_mutations(path, value) -> None:
    from twin.core.scenario import from_dict

    try:
        from_dict(_mutate(TOYBOX, path, value), "m.toml")
    except UserError as exc:
        assert exc.lines()


# --- sweep files ----------------------------------------------------------------------------------

SWEEP = {"name": "f", "engine": "evaluator", "planners": ["greedy-v1"], "scenarios": ["toybox"], "seeds": [0, 1],
         "grid": {"mode": ["parallel"]}}


@FUZZ
@given(st.lists(st.one_of(st.integers(0, 20), st.sampled_from(list(SWEEP) + ["max_episodes", "max_sim_time",
                                                                            "mcap", "grid"])),
                min_size=1, max_size=3), values)
def test_sweep_mutations(tmp_path_factory, path, value) -> None:
    from twin.experiment.sweep import from_dict

    d = tmp_path_factory.mktemp("sw")
    try:
        from_dict(_mutate(SWEEP, path, value), "s.toml", d / "s.toml")
    except UserError as exc:
        assert exc.lines()


@FUZZ
@given(st.binary(max_size=300))
@example(b"a = " + b"[" * 1000 + b"]" * 1000)
def test_sweep_bytes(tmp_path_factory, blob: bytes) -> None:
    from twin.experiment.sweep import load_sweep

    p = tmp_path_factory.mktemp("swb") / "s.toml"
    p.write_bytes(blob)
    try:
        load_sweep(p)
    except UserError:
        pass


# --- plan files -----------------------------------------------------------------------------------

json_values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False),
                                     st.text(max_size=8)),
                           lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                   st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                           max_leaves=15)
tasks = st.sampled_from(["1", "2", "3", "4", "5", "6", "7", "8", 1, None])
items = st.one_of(st.fixed_dictionaries({"task": tasks, "worker": st.sampled_from(["human", "robot", "cobot"])}),
                  json_values)


@pytest.fixture(scope="module")
def toybox():
    from twin.core.scenario import load

    return load("toybox").product


@FUZZ
@given(st.one_of(st.fixed_dictionaries({"sequence": st.lists(items, max_size=9)},
                                       optional={"format": st.sampled_from(["hrc-twin-plan/1", "x"]),
                                                 "scenario": st.sampled_from(["toybox", "hdd", 3])}),
                 json_values),
       st.booleans())
def test_plan_values(toybox, data, allow_partial: bool) -> None:
    from planner import plan_file

    try:
        plan = plan_file.read(data, toybox, allow_partial=allow_partial) if isinstance(data, dict) else None
    except UserError:
        return
    if plan is not None and not allow_partial:
        assert plan_file.missing(plan, toybox) == []


@FUZZ
@given(st.binary(max_size=300))
@example(b"[" * 100_000)
def test_plan_bytes(tmp_path_factory, toybox, blob: bytes) -> None:
    from planner import plan_file

    p = tmp_path_factory.mktemp("pl") / "p.json"
    p.write_bytes(blob)
    try:
        plan_file.read(p, toybox)
    except UserError:
        pass


@FUZZ
@given(st.one_of(st.binary(max_size=300), json_values.map(lambda v: json.dumps(v).encode())))
@example(b"[" * 100_000)
def test_fdsp_state_bytes(tmp_path_factory, blob: bytes) -> None:
    from planner.fdsp import load_state
    from twin.core.scenario import load

    p = tmp_path_factory.mktemp("st") / "s.json"
    p.write_bytes(blob)
    try:
        load_state(p, load("product_a").product)
    except UserError:
        pass


# --- the CAN codec --------------------------------------------------------------------------------

IDS = st.one_of(st.sampled_from([0x200, 0x210, 0x220, 0x710]), st.integers(0, 0x7FF))


@FUZZ
@given(IDS, st.binary(max_size=9))
def test_codec_decode(frame_id: int, data: bytes) -> None:
    from drivers.screwdriver import codec

    try:
        m = codec.decode(frame_id, data)
    except codec.CodecError:
        return
    fid, raw = codec.encode(m)  # whatever decodes encodes back to a frame that decodes the same
    assert fid == frame_id and codec.decode(fid, raw) == m


@FUZZ
@given(st.integers(-5, 300), st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 500),
       st.floats(-100, 20_000))
def test_codec_encode_command(seq, torque, speed, angle) -> None:
    from drivers.screwdriver import codec

    try:
        fid, raw = codec.encode_command(seq=seq, torque_limit_nm=torque, speed_rpm=speed, release_angle_deg=angle)
    except codec.CodecError:
        return
    m = codec.decode(fid, raw)
    assert m.seq == seq and math.isclose(m.torque_limit_nm, torque, abs_tol=0.01)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(["task", "cell", "run", "product"]), st.integers(0, 6),
                          st.sampled_from(["id", "name", "kind", "position", "condition", "hazardous", "human_time",
                                           "robot_time", "after", "after_any", "exclusive_with", "contacts",
                                           "directions", "chance_of_failure", "robot_able", "value", "complexity",
                                           "hand_speed", "sr1", "sr2", "human_start", "product_pose", "table_size",
                                           "mode", "seed", "macro_step", "horizon", "predictor", "planner"]),
                          values), min_size=1, max_size=4))
def test_scenario_field_mutations(edits) -> None:
    """Several fields at once, at the depth where the reader's checks live (tasks, cell, run)."""
    from twin.core.scenario import from_dict

    data = json.loads(json.dumps(TOYBOX))
    for table, index, key, value in edits:
        if table == "task":
            data["task"][index % len(data["task"])][key] = value
        else:
            data.setdefault(table, {})[key] = value
    try:
        from_dict(data, "m.toml")
    except UserError as exc:
        assert exc.lines()
