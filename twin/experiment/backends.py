"""Where episodes run: a local process pool (one worker per core by default) or a Ray cluster.

Both call the same ``run_episode`` on the same plain-dict specs and every
episode owns its seeded generators, so the two give identical bundles for
the same sweep; only the wall-clock figures differ.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from hrc_errors import UserError
from twin.experiment.episode import run_episode

RAY_HINT = "pip install 'hrc-twin[ray]'"


class BackendError(UserError):
    """A backend cannot be used (missing package, unreachable cluster): one line for the user."""


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_local(specs: Sequence[dict[str, Any]], workers: int) -> Iterator[dict[str, Any]]:
    """Results as they complete, from a pool of ``workers`` processes.

    Processes are *spawned*, not forked: a fork would copy the parent's
    MuJoCo, FMU and threading state into every worker.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if not specs:
        return
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(specs))), mp_context=mp.get_context("spawn"))
    try:
        futures = [pool.submit(run_episode, dict(s)) for s in specs]
        for fut in as_completed(futures):
            yield fut.result()
    except BaseException:
        # Interrupted (Ctrl-C, SIGTERM from `docker stop`): stop the running episodes too. A twin run turns
        # SIGTERM into an interrupted summary, which a later run of the sweep repeats. (No public API for
        # this before Python 3.14's terminate_workers.)
        procs = getattr(pool, "_processes", None) or {}
        for proc in list(procs.values()):
            proc.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def import_ray():
    try:
        import ray
    except ImportError:
        raise BackendError(f"--backend ray: the ray package is not installed; {RAY_HINT}") from None
    return ray


class _loopback_only:
    """Start a local Ray on 127.0.0.1 only: GCS, raylet, workers and agents then listen on loopback.

    Ray turns a node address of 127.0.0.1 into the machine's outward address (``resolve_ip_for_localhost``)
    so that a single node could be joined from outside; a local sweep instance is joined by nobody. The
    servers bind loopback when the node address they are given is 127.0.0.1.
    """

    def __init__(self, ray) -> None:
        import ray._private.services as services

        self.services = services
        self.saved = getattr(services, "resolve_ip_for_localhost", None)

    def __enter__(self) -> None:
        if self.saved is not None:
            self.services.resolve_ip_for_localhost = lambda host: host

    def __exit__(self, *exc) -> None:
        if self.saved is not None:
            self.services.resolve_ip_for_localhost = self.saved


def run_ray(specs: Sequence[dict[str, Any]], workers: int | None, address: str | None,
            on_start: Callable[[], None] | None = None) -> Iterator[dict[str, Any]]:
    """Results as they complete, from Ray tasks (one CPU each).

    Without ``address`` a local Ray instance is started with ``workers``
    CPUs and shut down afterwards; with one (``HOST:PORT`` of a head, or
    ``auto``) the sweep joins that cluster as a driver, and every node must
    see the same ``logs`` folder (a shared volume in the compose cluster).
    """
    ray = import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = workers or default_workers()
            kwargs["_node_ip_address"] = "127.0.0.1"  # a local instance stays on loopback
            kwargs["object_store_memory"] = 200 * 1024 * 1024  # specs and results are a few kB each
        try:
            if address:
                ray.init(**kwargs)
            else:
                with _loopback_only(ray):
                    ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise BackendError(f"--address {address}: cannot connect to the Ray cluster ({exc})") from None
    if on_start is not None:
        on_start()
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_episode)
        pending = [remote.remote(dict(s)) for s in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()
