"""``twin reproduce``: the papers' reported cases beside ours, one report per paper (see :mod:`twin.apps.reproduce`)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("reproduce")
    def reproduce_cmd(
        paper: str = typer.Option("all", "--paper", help="000, 001, 002, 003 or all."),
        quick: bool = typer.Option(False, "--quick", help="Short optimisation budgets for 001 Tables 10-12."),
        out: Path = typer.Option(Path("logs") / "reproduce", "--out", help="Output folder (one sub-folder per paper)."),
    ) -> None:
        """Run each paper's cases; write report.md, report.html, report.json and pictures per paper."""
        from twin.apps.reproduce import DIFFERS, NC, PAPERS, SAME, reproduce
        from twin.apps.show import console
        from twin.errors import fail

        papers = list(PAPERS) if paper == "all" else [paper]
        if any(p not in PAPERS for p in papers):
            fail(f"--paper: expected one of {', '.join(PAPERS)} or all, got {paper!r}")
        if out.exists() and not out.is_dir():
            fail(f"--out: {out} exists and is not a folder")
        reports = reproduce(papers, out, quick=quick, on_paper=lambda p: console.print(f"reproducing {p} ..."))
        for p, rep in reports.items():
            c = rep.counts()
            console.print(f"{p}: same {c[SAME]}, differs {c[DIFFERS]}, not comparable {c[NC]}  -> "
                          f"{out / p / 'report.md'}, report.html")
