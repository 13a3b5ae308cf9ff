"""``twin whatif``: the replay is the recording up to the fork, the branch is what its change implies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_lines import one_line
from mcap.reader import make_reader
from mcap.writer import Writer
from test_fork import topic_hashes

from twin.cli import main


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "product_c"
    assert main(["run", "-s", "product_c", "-p", "greedy-v1", "--out", str(out), "-q", "--no-rerun"]) == 0
    return out


def test_no_change_reproduces_the_recording_exactly(recorded, tmp_path, capsys):
    out = tmp_path / "w"
    assert main(["whatif", str(recorded), "--at-round", "9", "--out", str(out), "-q", "--no-rerun"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["fork"] == {"round": 9, "t_s": 52.79}
    assert report["divergence"] is None and report["baseline_reproduces_recording"]
    assert report["baseline"] == report["branch"]
    assert set(report["differences"].values()) == {0}
    # The branch's log is the recording, topic by topic (its first part replayed, the rest run from the fork).
    assert topic_hashes(out / "branch" / "run.mcap") == topic_hashes(recorded / "run.mcap")
    for name in ("report.md", "report.html", "gantt.png"):
        assert (out / name).stat().st_size > 0


def test_a_change_gives_the_branch_it_implies(recorded, tmp_path):
    """Round 14 of product_c starts S2 on the robot beside the operator's B3 and meets a protective stop; giving
    S2 to the operator instead is the branch's decision at 78.42 s, and nothing before it changes."""
    out = tmp_path / "w"
    assert main(["whatif", str(recorded), "--at-round", "14", "--assign", "S2=human", "--out", str(out), "-q",
                 "--no-rerun"]) == 0
    r = json.loads((out / "report.json").read_text())
    base, branch = r["baseline"], r["branch"]
    fork_t = r["fork"]["t_s"]
    assert r["fork"]["round"] == 14 and fork_t == 78.42
    assert branch["rounds"][13]["decision"][0] == {"task": "S2", "worker": "human"}
    assert all(d["worker"] != "human" or d["task"] != "B3" for d in branch["rounds"][13]["decision"])
    before = [a for a in base["assignments"] if a["start_s"] < fork_t]
    assert [a for a in branch["assignments"] if a["start_s"] < fork_t] == before
    s2 = next(a for a in branch["assignments"] if a["task"] == "S2")
    assert (s2["worker"], s2["start_s"]) == ("human", fork_t)
    assert r["divergence"]["t_s"] == fork_t and r["divergence"]["branch"].startswith("S2->human")
    assert r["differences"]["makespan_s"] == pytest.approx(branch["makespan_s"] - base["makespan_s"], abs=1e-6)
    # The branch's run folder is a run of its own that the review opens.
    assert main(["review", str(out / "branch"), "--out", str(tmp_path / "review")]) == 0


def test_at_time_forks_before_the_next_round(recorded, tmp_path):
    out = tmp_path / "w"
    assert main(["whatif", str(recorded), "--at-time", "50", "--out", str(out), "-q", "--no-rerun"]) == 0
    r = json.loads((out / "report.json").read_text())
    assert r["fork"] == {"round": 9, "t_s": 52.79}  # round 8 was at 46.11 s, round 9 at 52.79 s


def test_an_assignment_the_rule_book_refuses_is_one_line(recorded, tmp_path, capsys):
    line = one_line(capsys, ["whatif", str(recorded), "--at-round", "7", "--assign", "B2=robot", "--out",
                             str(tmp_path / "w"), "-q"])
    assert "refused at round 7" in line and "worker_busy" in line


def test_bad_options_are_one_line(recorded, tmp_path, capsys):
    one_line(capsys, ["whatif", str(recorded), "--out", str(tmp_path / "w")], contains="--at-round")
    one_line(capsys, ["whatif", str(recorded), "--at-round", "99", "--out", str(tmp_path / "w")],
             contains="the run has 22 rounds")
    one_line(capsys, ["whatif", str(recorded), "--at-round", "3", "--assign", "B2=dog", "--out", str(tmp_path / "w")],
             contains="TASK=human or TASK=robot")
    one_line(capsys, ["whatif", str(tmp_path / "nothing"), "--at-round", "3", "--out", str(tmp_path / "w")],
             contains="no such file")


def _rewrite(src: Path, dst: Path, change, meta_change=lambda name, md: md) -> None:
    """Copy an MCAP record by record, with ``change(topic, data) -> data`` applied to every message and
    ``meta_change(name, metadata) -> metadata`` to every metadata record."""
    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(g)
        w.start(profile=reader.get_header().profile, library="test")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {cid: w.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0),
                                               c.metadata) for cid, c in summary.channels.items()}
        for _schema, channel, m in reader.iter_messages(log_time_order=False):
            w.add_message(channel_ids[channel.id], m.log_time, change(channel.topic, bytes(m.data)), m.publish_time,
                          m.sequence)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, meta_change(md.name, dict(md.metadata)))
        w.finish()


def test_a_tampered_recording_is_refused(recorded, tmp_path, capsys):
    """The final KPI record says round 3 decided something else: the replay names the difference."""
    def change(topic, data):
        if topic != "/kpi":
            return data
        obj = json.loads(data)
        if not obj.get("final"):
            return data
        obj["rounds"][2]["decision"] = [{"task": "W2", "worker": "human"}]
        return json.dumps(obj).encode()

    bad = tmp_path / "bad"
    bad.mkdir()
    _rewrite(recorded / "run.mcap", bad / "run.mcap", change)
    line = one_line(capsys, ["whatif", str(bad), "--at-round", "5", "--out", str(tmp_path / "w"), "-q"])
    assert "the replay differs from the recording before the fork: round 3: decision" in line


def test_a_changed_scenario_source_is_refused(recorded, tmp_path, capsys):
    def meta_change(name, md):
        if name == "scenario":
            md["source"] = md["source"].replace("[product]", "[product]\n# edited", 1)
        return md

    bad = tmp_path / "bad"
    bad.mkdir()
    _rewrite(recorded / "run.mcap", bad / "run.mcap", lambda topic, data: data, meta_change)
    line = one_line(capsys, ["whatif", str(bad), "--at-round", "3", "--out", str(tmp_path / "w"), "-q"])
    assert "scenario.source: its SHA-256 is not the recorded" in line
