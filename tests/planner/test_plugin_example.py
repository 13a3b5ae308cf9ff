"""The example plugin of planner/README.md, registered and checked exactly as the README shows."""

from __future__ import annotations

import re
from pathlib import Path

from planner import registry
from planner.check import check_planner
from twin.apps.generate import generated_products
from twin.core.scenario import load, shipped_names

README = Path(__file__).resolve().parents[2] / "planner" / "README.md"


def test_readme_plugin_is_ten_lines_and_conforms(tmp_path, monkeypatch) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    plugin = blocks[0]
    body = [ln for ln in plugin.splitlines() if ln.strip() and not ln.startswith(("from ", "import "))]
    assert len(body) <= 12, body  # the class itself: about ten lines
    (tmp_path / "my_planner.py").write_text(plugin)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(registry.BUILTIN, "first-fit-v1", "my_planner:FirstFit")
    products = [load(n).product for n in shipped_names()] + generated_products()
    report = check_planner("first-fit-v1", products, seeds=(0, 1))
    assert report.runs and report.end_reasons == {"finished": report.runs}
