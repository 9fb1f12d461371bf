"""A resumable sweep: run the points a store lacks, spool each result, rewrite the store in canonical order.

Kill it at any moment (SIGKILL included) and start it again: finished impacts are in the spool or the store,
the ones that were running are run again, and the final store holds every point exactly once -- the same
bytes as an uninterrupted sweep except the measured wall times (store group timing/).
"""
from __future__ import annotations

import fcntl
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from .executors import Executor
from .runner import ImpactCommand
from .spec import SweepSpec
from .spool import Spool
from .store import check_store, load_records, write_store


@dataclass(frozen=True)
class SweepSummary:
    n_points: int
    n_run: int          # impacts run by this call
    n_ok: int
    n_failed: int

    @property
    def complete(self) -> bool:
        return self.n_ok + self.n_failed == self.n_points


def spool_dir(out: Path) -> Path:
    return out.with_name(out.name + ".spool")


class _Lock:
    """One writer per store: an flock on a side file (released by the kernel even on SIGKILL)."""

    def __init__(self, out: Path):
        self.out, self.path = out, out.with_name(f".{out.name}.lock")

    def __enter__(self):
        self.fd = open(self.path, "w")
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fd.close()
            raise RuntimeError(f"{self.out}: another sweep is writing it") from None
        return self

    def __exit__(self, *exc):
        self.fd.close()


def sweep_running(out: Path) -> bool:
    """True while a sweep holds the store's writer lock."""
    lock = out.with_name(f".{out.name}.lock")
    if not lock.exists():
        return False
    with open(lock) as fd:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        return False


def run_sweep(spec: SweepSpec, out: str | Path, executor: Executor, command: ImpactCommand,
              checkpoint_s: float = 60.0, progress: bool = True, retry_failed: bool = False) -> SweepSummary:
    """Run what is missing from `out` (and its failed points if retry_failed); rewrite the store at most every
    checkpoint_s seconds and at the end."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _Lock(out):
        records = {}
        if out.exists():
            check_store(out, spec)                 # refuses truncated, foreign or other-spec files
            records = load_records(out)
        spool = Spool(spool_dir(out), spec.hash)
        unmerged = spool.load_into(records)
        if unmerged:
            write_store(out, spec, records)
            spool.remove(unmerged)
        redo = {i for i, r in records.items() if r["status"] != "ok"} if retry_failed else set()
        pending = [p for p in spec.points() if p.index not in records or p.index in redo]
        n_run = 0
        bar = tqdm(total=spec.n_points, initial=len(records) - len(redo), unit="impact", disable=not progress,
                   dynamic_ncols=True, smoothing=0.05, desc=spec.name)
        last = time.monotonic()
        n_failed = sum(r["status"] != "ok" for i, r in records.items() if i not in redo)
        try:
            for rec in (executor.run(pending, command) if pending else ()):
                spool.put(rec)
                records[rec["index"]] = rec
                unmerged.append(rec["index"])
                n_run += 1
                bar.update(1)
                rate = bar.format_dict["rate"]
                n_failed += rec["status"] != "ok"
                bar.set_postfix(failed=n_failed, per_hour=f"{3600 * rate:.0f}" if rate else "?", refresh=False)
                if time.monotonic() - last >= checkpoint_s:
                    write_store(out, spec, records)
                    spool.remove(unmerged)
                    unmerged, last = [], time.monotonic()
        finally:
            bar.close()
            unmerged = spool.load_into(records)    # also a result spooled just before an interrupt
            if unmerged:
                write_store(out, spec, records)
                spool.remove(unmerged)
        n_ok = sum(r["status"] == "ok" for r in records.values())
        return SweepSummary(spec.n_points, n_run, n_ok, len(records) - n_ok)
