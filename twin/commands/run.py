"""``twin run``: the co-simulated twin, end to end."""

from __future__ import annotations

import math
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run_cmd(
        scenario: str = typer.Option(..., "--scenario", "-s", help="Shipped scenario name or TOML file."),
        planner: str | None = typer.Option(None, "--planner", "-p", help="Planner id (default: the scenario's)."),
        plan: Path | None = typer.Option(None, "--plan", help="Execute a plan file (fixed-plan-v1)."),
        allow_partial: bool = typer.Option(False, "--allow-partial", help="With --plan: run a plan that leaves "
                                           "tasks undone; the summary says plan_partial and lists them."),
        predictor: str | None = typer.Option(None, "--predictor", help="none, rule-v1 or cnn-v1."),
        seed: int | None = typer.Option(None, "--seed", help="Seed for every random draw of the run."),
        out: Path | None = typer.Option(None, "--out", help="Run folder (default logs/<run-id>/); the only way "
                                        "to write elsewhere."),
        overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder whole "
                                       "(without it an existing folder is refused and left as it is)."),
        mode: str | None = typer.Option(None, "--mode", help="parallel or sequential (default: the scenario's)."),
        horizon: int | None = typer.Option(None, "--horizon", help="Receding horizon N (rhc-v1)."),
        param: list[str] = typer.Option([], "--param", "-P",
                                        help="Planner configuration KEY=VALUE (VALUE as JSON, else text); "
                                             "repeatable, e.g. -P handover_after=2."),
        bus: str = typer.Option("virtual", "--bus", help="CAN bus: virtual, udp_multicast or socketcan."),
        channel: str | None = typer.Option(None, "--channel", help="CAN channel (bus-specific)."),
        external_emulator: bool = typer.Option(False, "--external-emulator",
                                               help="Use a screwdriver emulator running as its own process "
                                                    "(udp_multicast or socketcan bus)."),
        emulator_timeout: float = typer.Option(10.0, "--emulator-timeout",
                                               help="With --external-emulator: seconds to wait for the emulator's "
                                                    "first heartbeat before refusing to run."),
        no_log: bool = typer.Option(False, "--no-log", help="Write summary.json only (no MCAP/Rerun)."),
        no_rerun: bool = typer.Option(False, "--no-rerun", help="Skip the Rerun recording."),
        max_sim_time: float = typer.Option(1800.0, "--max-sim-time", help="Stop after this many simulated seconds."),
        watchdog: float = typer.Option(30.0, "--watchdog",
                                       help="Simulated seconds without progress before a stall is handled "
                                            "(step aside, re-plan, else end as deadlock)."),
        failure_cap: int = typer.Option(3, "--failure-cap",
                                        help="Failures of one task by one worker before that pairing is blocked."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
        lockstep: bool = typer.Option(False, "--lockstep",
                                      help="Step every component every 10 ms (the reference for the "
                                           "event-driven master; same decisions, slower)."),
        record_body: Path | None = typer.Option(None, "--record-body",
                                                help="Write the human's body track (every body point, every FMU "
                                                     "output, each step) to FILE.csv: [human] track replays it."),
        live: bool = typer.Option(False, "--live", help="Serve the run live over the Foxglove WebSocket protocol "
                                                        "(and Rerun gRPC) with supervisor controls."),
        bind: str = typer.Option("127.0.0.1", "--bind", help="--live: address to serve on (loopback by default)."),
        port: int = typer.Option(8765, "--port", help="--live: Foxglove WebSocket port (0: any free port)."),
        speed: float = typer.Option(1.0, "--speed", help="--live: simulated seconds per wall second (0: unpaced)."),
        supervise: bool = typer.Option(False, "--supervise", help="--live: every decision waits for approval."),
        supervise_timeout: float = typer.Option(30.0, "--supervise-timeout",
                                                help="--supervise: wall seconds to wait for a verdict."),
        supervise_default: str = typer.Option("approve", "--supervise-default",
                                              help="--supervise: approve or veto when the wait expires."),
        veto_window: float = typer.Option(0.0, "--veto-window",
                                          help="--live without --supervise: wall seconds to veto a decision."),
        rerun_port: int = typer.Option(9876, "--rerun-port", help="--live: Rerun gRPC port for a live viewer (0: off)."),
        control_token: str | None = typer.Option(None, "--control-token",
                                                 help="--live beyond loopback (shared read-only otherwise): a "
                                                      "client steers after /supervisor/login with this token "
                                                      "(>= 16 characters; 'generate': a random one, printed once; "
                                                      "default $HRC_TWIN_CONTROL_TOKEN)."),
    ) -> None:
        """Co-simulate the cell: MuJoCo UR5, human FMU, CAN screwdriver; write MCAP, Rerun and summary.json."""
        from twin.apps.runner import parse_params, run_twin
        from twin.core import options
        from twin.errors import fail

        if plan is not None and planner not in (None, "fixed-plan-v1"):
            fail("--plan and --planner: give one of them (a plan runs with fixed-plan-v1)")
        options.mode(mode)
        bus, channel = options.bus(bus, channel, external_emulator)
        if horizon is not None:
            options.horizon(horizon)
        if seed is not None:
            options.seed(seed)
        if predictor is not None:
            options.predictor(predictor)
        options.max_sim_time(max_sim_time)
        options.emulator_timeout(emulator_timeout)
        if not (math.isfinite(watchdog) and watchdog > 0):
            fail(f"--watchdog: must be a finite number of seconds > 0, got {watchdog}")
        if failure_cap < 1:
            fail(f"--failure-cap: must be >= 1, got {failure_cap}")
        live_opts = None
        if live:
            from twin.live import LiveOptions

            if not 0 <= port <= 65535:
                fail(f"--port: expected 0..65535, got {port}")
            if not 0 <= rerun_port <= 65535:
                fail(f"--rerun-port: expected 0..65535, got {rerun_port}")
            if not speed >= 0:
                fail(f"--speed: expected a number >= 0, got {speed}")
            if not supervise_timeout > 0:
                fail(f"--supervise-timeout: expected seconds > 0, got {supervise_timeout}")
            if supervise_default not in ("approve", "veto"):
                fail(f"--supervise-default: expected approve or veto, got {supervise_default!r}")
            if not veto_window >= 0:
                fail(f"--veto-window: expected seconds >= 0, got {veto_window}")
            from twin.live.access import control_token_option

            live_opts = LiveOptions(bind=bind, port=port, speed=speed, supervise=supervise,
                                    timeout_s=supervise_timeout, default_action=supervise_default,
                                    veto_window_s=veto_window, rerun_port=rerun_port,
                                    control_token=control_token_option(control_token, generate=True))
        elif supervise or veto_window:
            fail("--supervise / --veto-window: need --live")
        elif control_token is not None:
            fail("--control-token: needs --live")
        run_twin(live=live_opts, scenario=scenario, planner=planner, plan=plan, allow_partial=allow_partial,
                 predictor=predictor, seed=seed, out=out,
                 overwrite=overwrite,
                 mode=mode, horizon=horizon, params=parse_params(param), bus=bus, channel=channel, external_emulator=external_emulator,
                 emulator_timeout=emulator_timeout,
                 logging=not no_log, rerun=not no_rerun, max_sim_time=max_sim_time, quiet=quiet,
                 watchdog_s=watchdog, failure_cap=failure_cap, lockstep=lockstep or None,
                 **_record_body(record_body, fail))


def _record_body(path: Path | None, fail) -> dict[str, str]:
    """``--record-body FILE.csv`` as the TwinConfig field (twin.core.shadow.RecordingHuman), checked."""
    if path is None:
        return {}
    if path.suffix.lower() != ".csv":
        fail(f"--record-body: {path}: expected a .csv file")
    if not path.parent.is_dir():
        fail(f"--record-body: {path.parent}: no such directory")
    return {"record_body": str(path)}
