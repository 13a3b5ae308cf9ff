"""``twin run``: the co-simulated twin, end to end."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run_cmd(
        scenario: str = typer.Option(..., "--scenario", "-s", help="Shipped scenario name or TOML file."),
        planner: str | None = typer.Option(None, "--planner", "-p", help="Planner id (default: the scenario's)."),
        plan: Path | None = typer.Option(None, "--plan", help="Execute a plan file (fixed-plan-v1)."),
        predictor: str | None = typer.Option(None, "--predictor", help="none, rule-v1 or cnn-v1."),
        seed: int | None = typer.Option(None, "--seed", help="Seed for every random draw of the run."),
        out: Path | None = typer.Option(None, "--out", help="Run folder (default logs/<run-id>/)."),
        mode: str | None = typer.Option(None, "--mode", help="parallel or sequential (default: the scenario's)."),
        horizon: int | None = typer.Option(None, "--horizon", help="Receding horizon N (rhc-v1)."),
        param: list[str] = typer.Option([], "--param", "-P",
                                        help="Planner configuration KEY=VALUE (VALUE as JSON, else text); "
                                             "repeatable, e.g. -P handover_after=2."),
        bus: str = typer.Option("virtual", "--bus", help="CAN bus: virtual, udp_multicast or socketcan."),
        channel: str | None = typer.Option(None, "--channel", help="CAN channel (bus-specific)."),
        external_emulator: bool = typer.Option(False, "--external-emulator",
                                               help="Use a screwdriver emulator running as its own process."),
        no_log: bool = typer.Option(False, "--no-log", help="Write summary.json only (no MCAP/Rerun)."),
        no_rerun: bool = typer.Option(False, "--no-rerun", help="Skip the Rerun recording."),
        max_sim_time: float = typer.Option(1800.0, "--max-sim-time", help="Stop after this many simulated seconds."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
        lockstep: bool = typer.Option(False, "--lockstep",
                                      help="Step every component every 10 ms (the reference for the "
                                           "event-driven master; same decisions, slower)."),
    ) -> None:
        """Co-simulate the cell: MuJoCo UR5, human FMU, CAN screwdriver; write MCAP, Rerun and summary.json."""
        from twin.runner import parse_params, run_twin

        # Every option is checked once, by twin.config.resolve (a bad one: one line, exit 2).
        run_twin(scenario=scenario, planner=planner, plan=plan, predictor=predictor, seed=seed, out=out,
                 mode=mode, horizon=horizon, params=parse_params(param), bus=bus, channel=channel, external_emulator=external_emulator,
                 logging=not no_log, rerun=not no_rerun, max_sim_time=max_sim_time, quiet=quiet,
                 lockstep=lockstep or None)
