"""``twin generate``: a seeded product family as a valid scenario file (``twin.apps.generate``)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("generate")
    def generate_cmd(
        family: str = typer.Option(..., "--family", "-f",
                                   help="dense, hazard, dag, andor, sequential or mixed (see twin.apps.generate)."),
        tasks: int = typer.Option(..., "--tasks", "-n", help="Number of tasks, 5-60."),
        seed: int = typer.Option(0, "--seed", help="Seed of the family's draws (same seed, same file)."),
        out: Path | None = typer.Option(None, "--out", "-o", help="Scenario file to write (default: stdout)."),
    ) -> None:
        """Write a generated product (on the table, inside the UR5's reach) as a scenario TOML file."""
        from twin.apps.generate import GenerateError, generate
        from twin.errors import fail

        try:
            text = generate(family, tasks, seed)
        except GenerateError as exc:
            fail(str(exc))
        if out is None:
            typer.echo(text, nl=False)
            return
        if out.suffix != ".toml":
            fail(f"{out}: --out: expected a .toml file name")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text, encoding="utf-8")
        except OSError as exc:
            fail(f"{out}: --out: cannot write ({exc.strerror or exc})")
        typer.echo(f"wrote {out} ({family}, {tasks} tasks, seed {seed})")
