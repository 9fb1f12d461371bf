"""Executors: where runner.run_point is called. Each yields records as impacts finish, in any order.

The local pool uses threads, because every impact is its own process (the thread only waits for it);
Dask sends the same call to workers of a LocalCluster or of any scheduler (e.g. dask-jobqueue on SLURM/PBS).
"""
from __future__ import annotations

import logging
from pathlib import Path
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Iterable, Iterator, Protocol

from . import runner
from .batch_table import result_name
from .runner import ImpactCommand
from .spec import Point


class Executor(Protocol):
    name: str

    def run(self, points: Iterable[Point], command: ImpactCommand) -> Iterator[dict]: ...


class LocalExecutor:
    """A pool of `jobs` concurrent impact processes on this machine."""
    name = "local"

    def __init__(self, jobs: int = 1):
        if jobs < 1:
            raise ValueError(f"-j/--jobs: {jobs} must be >= 1")
        self.jobs = jobs

    def run(self, points: Iterable[Point], command: ImpactCommand) -> Iterator[dict]:
        pool = ThreadPoolExecutor(self.jobs, thread_name_prefix="impact")
        todo = iter(points)
        running = set()
        try:
            while True:
                # keep at most `jobs` impacts submitted, so an interrupt leaves no queue behind
                for p in todo:
                    running.add(pool.submit(runner.run_point, p, command))
                    if len(running) >= self.jobs:
                        break
                if not running:
                    return
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in running:
                fut.cancel()
            runner.terminate_all()
            pool.shutdown(wait=True)


class DaskExecutor:
    """Dask distributed: a scheduler address, an existing Client, or a LocalCluster of `jobs` workers."""
    name = "dask"

    def __init__(self, jobs: int = 1, scheduler: str | None = None, client=None):
        if jobs < 1:
            raise ValueError(f"-j/--jobs: {jobs} must be >= 1")
        self.jobs, self.scheduler, self.client = jobs, scheduler, client

    def run(self, points: Iterable[Point], command: ImpactCommand) -> Iterator[dict]:
        from distributed import Client, LocalCluster, as_completed

        cluster = client = None
        if self.client is not None:
            client = self.client
        elif self.scheduler:
            client = Client(self.scheduler)
        else:
            cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        futures = []
        try:
            # one task per impact; pure=False: the same point may be run again on purpose after a failure
            futures = [client.submit(runner.run_point, p, command, pure=False) for p in points]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
            if self.client is None:
                client.close()
            if cluster is not None:
                cluster.close()


class CollectExecutor:
    """Results of a yade-batch run (database/batch_table.py): the JSON files of the points that have one.

    Points without a file are left missing, so a later `run` does them (and records their failures).
    """
    name = "collect"

    def __init__(self, results_dir: str | Path):
        self.dir = Path(results_dir)

    def run(self, points: Iterable[Point], command: ImpactCommand) -> Iterator[dict]:
        for p in points:
            f = self.dir / f"{result_name(p.index)}.json"
            if f.exists():
                yield runner.record_from_json(p, f.read_text(), runner.NO_TIMING, command.code_version)
