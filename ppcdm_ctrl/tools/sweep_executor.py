"""Run sweep tasks on Dask: a local cluster of worker processes by default, or a cluster's
scheduler (``tcp://HOST:PORT``) — the same code path, only the client differs.

Why Dask distributed rather than a process pool of our own: the same program scales from this
machine to a cluster, it restarts lost workers and reschedules their tasks, and an existing
scheduler can be shared by several engineers. Results are journalled as they arrive, so an
interrupted sweep loses nothing it finished.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ppcdm_ctrl.tools.sweep_journal import Journal
from ppcdm_ctrl.tools.sweep_plan import RunTask


@dataclass
class Execution:
    """What one invocation did."""

    ran: int = 0  # runs finished by this invocation
    skipped: int = 0  # found finished in the journal
    lost: list[str] = field(default_factory=list)  # runs the cluster could not finish, and why
    workers: int = 0
    startup_s: float = 0.0  # connecting to / starting the cluster
    elapsed_s: float = 0.0  # first submission to last result
    interrupted: bool = False

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * self.ran / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def local_cluster(n_workers: int):
    """A Dask cluster of *n_workers* processes on this machine (127.0.0.1 only)."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,  # the physics and the controller hold the GIL: one run a process
        processes=True,
        host="127.0.0.1",  # this machine only
        dashboard_address="127.0.0.1:0",  # None does not disable it (dask/distributed#8136)
        silence_logs=logging.ERROR,
    )


def open_client(scheduler: str | None, workers: int | None):
    """A Dask client: to *scheduler*, or to a new local cluster of *workers* processes."""
    from distributed import Client

    if scheduler is not None:
        return Client(scheduler, timeout="20s")
    return Client(local_cluster(workers or os.cpu_count() or 1))


class ClusterMismatchError(Exception):
    """The cluster's workers run other ppcdm code than this client: their rows would be
    journalled under this code's run ids, so the sweep refuses to start."""


def check_workers_code(client, expected: str) -> None:
    """Every worker's :func:`~ppcdm_ctrl.tools.sweep_plan.code_fingerprint` must be *expected*.

    :raises ClusterMismatchError: naming the workers that differ and what they run.
    """
    from ppcdm_ctrl.tools.sweep_plan import code_fingerprint

    found = client.run(code_fingerprint)
    other = {w: f for w, f in found.items() if f != expected}
    if other:
        lines = ", ".join(f"{w}: {f}" for w, f in sorted(other.items()))
        raise ClusterMismatchError(
            f"{len(other)} of {len(found)} workers run other ppcdm code than this client "
            f"({expected}): {lines}; install the same version on the workers"
        )


def execute(
    tasks: Sequence[RunTask],
    journal: Journal,
    scheduler: str | None = None,
    workers: int | None = None,
    show_progress: bool = True,
    run: Callable[[RunTask], dict[str, Any]] | None = None,
    expected_code: str | None = None,
) -> Execution:
    """Run every task not yet in *journal*; append each row as it finishes.

    *run* is the worker function (default :func:`ppcdm_ctrl.tools.sweep_worker.run_task`). With
    *expected_code*, a cluster whose workers run other code is refused (ClusterMismatchError).
    """
    from distributed import as_completed
    from tqdm import tqdm

    from ppcdm_ctrl.tools.sweep_worker import run_task

    run = run or run_task
    done = journal.load()
    pending = [t for t in tasks if t.run_id not in done]
    ex = Execution(skipped=len(tasks) - len(pending))
    if not pending:
        return ex
    t0 = time.perf_counter()
    client = open_client(scheduler, workers)
    futures = []
    try:
        ex.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        if expected_code is not None:
            check_workers_code(client, expected_code)
        ex.startup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        futures = [
            client.submit(run, task, key=f"ppcdm-run-{task.run_id}", pure=False) for task in pending
        ]
        by_key = {f.key: t for f, t in zip(futures, pending, strict=True)}
        with tqdm(
            total=len(tasks),
            initial=ex.skipped,
            unit="run",
            desc="sweep",
            file=sys.stderr,
            disable=not show_progress,
            mininterval=0.5 if sys.stderr.isatty() else 15.0,  # a log gets a line now and then
            dynamic_ncols=True,
        ) as bar:
            for future in as_completed(futures):
                task = by_key[future.key]
                try:
                    row = future.result()
                except Exception as exc:  # a lost worker, a crash in the run: say which
                    ex.lost.append(f"{task.scenario_name} seed {task.seed} {task.params}: {exc!r}")
                    bar.update(1)
                    continue
                journal.append(row)
                ex.ran += 1
                bar.update(1)
        ex.elapsed_s = time.perf_counter() - t1
    except KeyboardInterrupt:
        ex.interrupted = True
        ex.elapsed_s = time.perf_counter() - t0
        client.cancel(futures)
    finally:
        cluster = client.cluster
        client.close()
        if cluster is not None and scheduler is None:
            cluster.close()
    return ex
