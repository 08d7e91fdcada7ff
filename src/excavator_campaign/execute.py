"""Running a sweep's runs: one function per run, and the executors that fan them out.

:func:`execute` turns a :class:`~excavator_campaign.spec.RunSpec` into its results row, on
whatever machine it lands: everything it needs travels with it, and a run that fails becomes a
row with its error, never an exception. :class:`LocalPool` runs them in a process pool on this
machine (default: one worker per core), :class:`RayExecutor` on a Ray cluster (``pip install
'.[cluster]'``); both yield rows as runs finish, and a row does not depend on who computed it.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import traceback
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

from excavator_batch.config import stack_config
from excavator_batch.metrics import run_metrics
from excavator_batch.runner import BatchRun
from excavator_campaign.spec import RunSpec

RAY_HINT = "install Ray with `.venv/bin/pip install '.[cluster]'`"


def execute(run: RunSpec) -> dict[str, Any]:
    """Run one batch run; its row: run index, key, axis values, status (ok|failed), error, metrics."""
    row = _row(run, "ok")
    try:
        config = stack_config(run.parameters, f"run {run.index}")
        batch = BatchRun(config, waypoints=run.waypoints if run.job != "arm" else None,
                         arm_goal="dig" if run.job != "base" else None, arm_placement=config.arm.placement,
                         bag_path=Path(run.bag_path) if run.bag_path else None, max_duration_s=run.max_duration_s)
        row.update(run_metrics(batch.run()))
    except Exception as exc:  # noqa: BLE001 -- a failed run is a row of the table, never the end of the sweep
        last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {Path(last.filename).name}:{last.lineno})" if last else ""
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}{where}"[:500])
    return row


class Executor(Protocol):
    """Runs rows out of run specs; ``name`` says where (for the progress line)."""

    name: str
    workers: int

    def rows(self, runs: Sequence[RunSpec]) -> Iterator[dict[str, Any]]: ...

    def close(self, at_once: bool = False) -> None:
        """Release the workers; ``at_once``: stop the runs in flight instead of letting them end."""


def _ignore_interrupts() -> None:
    """Workers leave Ctrl-C to the sweep, which stops them cleanly."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool:
    """Worker processes on this machine (fresh interpreters, as a cluster's workers are). As many
    runs are in flight as there are workers, so a worker that dies (a crash in native code) costs
    only the runs it may have held: they become failed rows and a new pool takes the rest."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.name = f"local pool, {self.workers} worker{'s' if self.workers > 1 else ''}"
        self._pool = self._new_pool()

    def _new_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        return concurrent.futures.ProcessPoolExecutor(
            self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_interrupts)

    def rows(self, runs: Sequence[RunSpec]) -> Iterator[dict[str, Any]]:
        queue = list(reversed(runs))
        pending: dict[concurrent.futures.Future[dict[str, Any]], RunSpec] = {}
        while queue or pending:
            while queue and len(pending) < self.workers:
                run = queue.pop()
                pending[self._pool.submit(execute, run)] = run
            done, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            broken = None
            for future in done:
                run = pending.pop(future)
                try:
                    yield future.result()
                except concurrent.futures.process.BrokenProcessPool as exc:
                    broken = exc
                    yield _row(run, "failed", f"its worker process died ({exc})")
            if broken is not None:
                for run in pending.values():
                    yield _row(run, "failed", f"its worker process died ({broken})")
                pending.clear()
                self._pool.shutdown(wait=False)
                self._pool = self._new_pool()

    def close(self, at_once: bool = False) -> None:
        if at_once:
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


def _row(run: RunSpec, status: str, error: str = "") -> dict[str, Any]:
    """The leading columns of a run's row: index, key, axis values, status, error."""
    return {"run": run.index, "key": run.key, **dict(run.values), "status": status, "error": error}


class RayExecutor:
    """Runs on a Ray cluster: ``address`` as ``ray.init`` takes it (``auto``, ``HOST:PORT`` of a
    head node, ``ray://HOST:10001`` for Ray Client, or ``local`` for a cluster of this machine
    only). Every worker needs this package installed (the same version); parameters and missions
    travel with the runs, bags are written on the worker's disk."""

    def __init__(self, address: str, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError as exc:
            raise RuntimeError(f"--ray needs Ray: {RAY_HINT}") from exc
        self._ray = ray
        ray.init(address=None if address == "local" else address, num_cpus=workers if address == "local" else None,
                 include_dashboard=False, log_to_driver=False, configure_logging=False)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(workers, cpus) if workers else cpus)
        self.name = f"Ray cluster {address}, {self.workers} CPU{'s' if self.workers > 1 else ''}"
        self._remote = ray.remote(num_cpus=1, max_retries=1)(execute)

    def rows(self, runs: Sequence[RunSpec]) -> Iterator[dict[str, Any]]:
        ray = self._ray
        queue = list(reversed(runs))
        pending: dict[Any, RunSpec] = {}
        try:
            while queue or pending:
                while queue and len(pending) < 2 * self.workers:      # a bounded backlog: ETA stays honest
                    run = queue.pop()
                    pending[self._remote.remote(run)] = run
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    run = pending.pop(ref)
                    try:
                        yield ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        yield _row(run, "failed", f"Ray could not run it: {type(exc).__name__}: {str(exc)[:300]}")
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self, at_once: bool = False) -> None:
        self._ray.shutdown()      # the runs still in flight were cancelled when rows() ended
