"""Golden runs: the deterministic summaries of every shipped scenario and the per-topic MCAP hashes of three.

    python benchmarks/golden.py --write tests/twin/data/golden.json   # record (after a deliberate change)
    python benchmarks/golden.py --check tests/twin/data/golden.json   # compare; exit 1 naming the first difference

48 summaries (12 shipped scenarios x greedy-v1 / rhc-v1 x event-driven / lock-step) and, for toybox, hdd and
product_c, the SHA-256 of each MCAP topic's messages (log time and payload, in file order). A refactor of the
core must leave all of them as they are; ``tests/twin/test_golden.py`` holds it to the recorded file.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PLANNERS = ("greedy-v1", "rhc-v1")
MCAP_SCENARIOS = ("toybox", "hdd", "product_c")


def shipped() -> list[str]:
    return sorted(p.stem for p in (ROOT / "twin" / "scenarios").glob("*.toml"))


def summary(scenario: str, planner: str, lockstep: bool) -> dict:
    from twin.core.config import resolve
    from twin.core.metrics import deterministic_view
    from twin.core.orchestrator import Twin

    sc, cfg = resolve(scenario, planner=planner, lockstep=lockstep, logging=False, rerun=False)
    s = Twin(sc, cfg, run_id=f"{scenario}-{planner}").run()
    return deterministic_view(s)


def topic_hashes(scenario: str, planner: str = "greedy-v1") -> dict[str, str]:
    from mcap.reader import make_reader

    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    with tempfile.TemporaryDirectory() as tmp:
        sc, cfg = resolve(scenario, planner=planner, logging=True, rerun=False)
        Twin(sc, cfg, Path(tmp), run_id=f"{scenario}-{planner}").run()
        hashes: dict[str, hashlib._Hash] = {}
        with open(Path(tmp) / "run.mcap", "rb") as f:
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
                hsh = hashes.setdefault(channel.topic, hashlib.sha256())
                hsh.update(message.log_time.to_bytes(8, "little"))
                hsh.update(bytes(message.data))
        return {topic: h.hexdigest() for topic, h in sorted(hashes.items())}


def record(progress: bool = True) -> dict:
    runs = {}
    names = shipped()
    for sc in names:
        for planner in PLANNERS:
            for lockstep in (False, True):
                key = f"{sc}/{planner}/{'lockstep' if lockstep else 'event'}"
                if progress:
                    print(key, file=sys.stderr, flush=True)
                runs[key] = summary(sc, planner, lockstep)
    mcap = {sc: topic_hashes(sc) for sc in MCAP_SCENARIOS}
    return {"summaries": runs, "mcap_topics": mcap}


def first_difference(a, b, path: str = "") -> str | None:
    """The first place where ``a`` (recorded) and ``b`` (now) differ, as a path, else None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}/{k}: {'missing now' if k not in b else 'new'}"
            d = first_difference(a[k], b[k], f"{path}/{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} entries recorded, {len(b)} now"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: recorded {a!r}, now {b!r}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    args = ap.parse_args(argv)
    now = json.loads(json.dumps(record()))  # the JSON round trip the recorded file went through
    if args.write:
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {args.write}: {len(now['summaries'])} summaries, {len(now['mcap_topics'])} MCAP files")
        return 0
    diff = first_difference(json.loads(args.check.read_text()), now)
    print(diff or f"identical: {len(now['summaries'])} summaries, {len(now['mcap_topics'])} MCAP files")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
