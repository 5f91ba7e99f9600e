"""Suites on a cluster (``reactive-nav suite --cluster ADDRESS``,
deploy/README.md#suites-on-a-cluster): each run handed to Dask distributed instead of the
suite's own thread pool.

Why Dask: its scheduler is a Python process any host can start (``dask scheduler``, then
``dask worker tcp://SCHEDULER:8786`` on each machine), it ships plain Python callables with
their arguments, and it reschedules the tasks of a worker that dies on the others. Ray does the
same, but brings its own object store and a larger runtime; a run here is one function call
that returns one dict, which is what Dask's futures are for.

Each run stays self-contained on its worker: its own router, port and processes, as in a
local suite (:func:`deploy.run.run_scenario`); the services exit with the worker that started
them (``--exit-with-parent``). Its metrics come back as the future's result into the same
``suite.json``; its record (report, trace) is written on the worker, under the same path, so a
cluster without a shared file system keeps those on its workers.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from deploy.run import RunConfig, run_scenario

LOCAL = "local"  # --cluster local: a LocalCluster on this machine, one worker per job
RETRIES = 2  # a run that raised is tried again this many times (a lost worker's runs always are)


@contextmanager
def client_for(address: str, jobs: int) -> Iterator[Any]:
    """A Dask client: of a LocalCluster of ``jobs`` single-threaded worker processes for
    ``local``, else of the scheduler at ``address`` (``tcp://HOST:8786``)."""
    from distributed import Client, LocalCluster  # only a cluster suite needs Dask

    logging.getLogger("distributed").setLevel(max(logging.WARNING, logging.root.level))
    if address == LOCAL:
        with (
            LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.WARNING,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client
    else:
        with Client(address) as client:
            yield client


def run_on_cluster(
    client: Any, configs: Sequence[tuple[str, RunConfig]]
) -> Iterator[tuple[str, dict[str, Any]]]:
    """Submit every run now; then (scenario, metrics) of each as it completes. A run is a task
    keyed by its namespace; a worker that dies has its tasks rescheduled on the others by the
    scheduler, and a run that raised is retried ``RETRIES`` times."""
    from distributed import as_completed

    futures = {
        client.submit(run_scenario, config, key=config.namespace, pure=False, retries=RETRIES): (
            scenario
        )
        for scenario, config in configs
    }
    return ((futures[future], future.result()) for future in as_completed(futures))
