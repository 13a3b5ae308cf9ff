"""``twin fmu``: where the human-motion FMU is, and building the per-user copy explicitly.

A run never compiles anything: a wheel carries the FMU (its build hook compiles it), ``make setup`` builds it in a
checkout, and ``twin fmu build`` compiles the installed C sources into the per-user cache for an install that
has none (a wheel built with ``HRC_TWIN_NO_FMU=1``) or after the sources changed.
"""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    fmu_app = typer.Typer(no_args_is_help=True, help="The human-motion FMU: `twin fmu path`, `twin fmu build`.")
    app.add_typer(fmu_app, name="fmu")

    @fmu_app.command("path")
    def path_cmd() -> None:
        """Print the FMU a run uses; exit 2 with the reason when there is none."""
        from twin.core.components.human import HumanFMUError, fmu_path
        from twin.errors import fail

        try:
            print(fmu_path())
        except HumanFMUError as exc:
            fail(str(exc))

    @fmu_app.command("build")
    def build_cmd(force: bool = typer.Option(False, "--force", help="Rebuild even if up to date.")) -> None:
        """Compile the installed C sources into the per-user cache (needs gcc) and print its path."""
        from twin.core.components.human import HumanFMUError, build_user_fmu
        from twin.errors import fail

        try:
            print(build_user_fmu(force=force))
        except HumanFMUError as exc:
            fail(str(exc))
