"""Command line: python -m database {run,table,collect,info} ... (see database/README.md)."""
from __future__ import annotations

import argparse
import collections
import signal
import sys
from pathlib import Path

import numpy as np

from .executors import CollectExecutor, DaskExecutor, LocalExecutor
from .runner import ENV_COMMAND, ImpactCommand
from .spec import SpecError, SweepSpec, load_spec
from .spool import SpoolError
from .store import StoreError, check_store, read_frame
from .sweep import run_sweep, spool_dir, sweep_running
from .batch_table import table_text


def _interrupt(signum, frame):
    raise KeyboardInterrupt      # SIGTERM (e.g. a batch system's): store what is done, then stop


def _summary(s) -> str:
    state = "complete" if s.complete else "incomplete: run again to resume"
    return f"{s.n_ok + s.n_failed}/{s.n_points} points stored ({s.n_ok} ok, {s.n_failed} failed; " \
           f"{s.n_run} run now) -- {state}"


def cmd_run(a) -> int:
    spec = load_spec(a.spec)
    command = ImpactCommand.from_text(a.impact_cmd, a.timeout)
    ex = DaskExecutor(a.jobs, a.scheduler) if a.executor == "dask" else LocalExecutor(a.jobs)
    s = run_sweep(spec, a.out, ex, command, a.checkpoint, progress=not a.quiet, retry_failed=a.retry_failed)
    print(f"{a.out}: {_summary(s)}")
    return 0


def cmd_collect(a) -> int:
    spec = load_spec(a.spec)
    s = run_sweep(spec, a.out, CollectExecutor(a.results), ImpactCommand.from_text(),
                  progress=not a.quiet)
    print(f"{a.out}: {_summary(s)}")
    return 0


def cmd_table(a) -> int:
    spec = load_spec(a.spec)
    results = a.results or f"out/{spec.name}-batch"
    text = table_text(spec, results)
    if a.output:
        Path(a.output).parent.mkdir(parents=True, exist_ok=True)
        Path(a.output).write_text(text)
        print(f"{a.output}: {spec.n_points} rows; jobs write {results}/p*.json", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def spec_info(spec: SweepSpec) -> str:
    lines = [f"spec {spec.name}: {spec.design}, {spec.n_points} impacts, hash {spec.hash[:12]}",
             f"  packing seed: {spec.seed_policy} {spec.seed}"]
    for ax in spec.axes:
        if spec.design == "grid":
            lines.append(f"  {ax.name}: {len(ax.grid_levels())} levels {[float(f'{v:.6g}') for v in ax.grid_levels()]}")
        else:
            lines.append(f"  {ax.name}: {ax.scale} in [{ax.low:g}, {ax.high:g}]")
    lines += [f"  fixed {k} = {v!r}" for k, v in spec.fixed.items()]
    return "\n".join(lines)


def store_info(path: Path) -> str:
    info = check_store(path)
    df = read_frame(path)
    lines = [f"{path}: impact database of spec {info.spec_name!r} (hash {info.spec_hash[:12]})",
             f"  {info.n_stored}/{info.n_points_total} points stored: {info.n_ok} ok, {info.n_failed} failed"
             f" -- {'complete' if info.complete else 'incomplete'}"]
    running = sweep_running(path)
    if running:
        lines.append("  a sweep is writing it now")
    sp = spool_dir(path)
    if sp.exists():
        lines.append(f"  {sum(1 for _ in sp.glob('p*.json'))} results spooled, not yet merged "
                     f"({'at the next checkpoint' if running else 'run the sweep again to merge them'})")
    ok = df[df.status == "ok"]
    if len(ok):
        nf = ok.n_fragments.to_numpy(dtype=float)
        lines.append(f"  fragments per impact: median {np.median(nf):g}, max {nf.max():g}; "
                     f"broken (> 1 fragment) in {np.mean(nf > 1):.0%}")
    for msg, n in collections.Counter(df.error[df.status != "ok"]).most_common(5):
        lines.append(f"  failed x{n}: {msg}")
    return "\n".join(lines)


def cmd_info(a) -> int:
    p = Path(a.path)
    print(spec_info(load_spec(p)) if p.suffix in (".toml", ".json") else store_info(p))
    return 0


def cmd_plot(a) -> int:
    from .plots import plot_store
    for f in plot_store(a.store, a.out):
        print(f)
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m database", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    cmd_help = f"impact command prefix ({{repo}}, {{python}} expand; default ${ENV_COMMAND} or the YADE impact scene)"

    r = sub.add_parser("run", help="run (or resume) a sweep into an HDF5 store")
    r.add_argument("spec")
    r.add_argument("--out", required=True, help="HDF5 store (created, or resumed if it exists)")
    r.add_argument("-j", "--jobs", type=int, default=1, help="concurrent impacts (one core each)")
    r.add_argument("--executor", choices=("local", "dask"), default="local")
    r.add_argument("--scheduler", help="Dask scheduler address (default: a LocalCluster of -j workers)")
    r.add_argument("--impact-cmd", help=cmd_help)
    r.add_argument("--timeout", type=float, help="seconds per impact before it is killed and recorded failed")
    r.add_argument("--checkpoint", type=float, default=60.0, help="seconds between store rewrites")
    r.add_argument("--retry-failed", action="store_true", help="run the stored failed points again")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    t = sub.add_parser("table", help="write the yade-batch parameter table of a spec")
    t.add_argument("spec")
    t.add_argument("-o", "--output", help="table file (default: stdout)")
    t.add_argument("--results", help="directory the jobs write their JSON to (default out/<spec name>-batch)")
    t.set_defaults(func=cmd_table)

    c = sub.add_parser("collect", help="store the JSON results of a yade-batch run")
    c.add_argument("spec")
    c.add_argument("--results", required=True)
    c.add_argument("--out", required=True)
    c.add_argument("--quiet", action="store_true")
    c.set_defaults(func=cmd_collect)

    i = sub.add_parser("info", help="summary of a store (.h5) or a spec (.toml/.json)")
    i.add_argument("path")
    i.set_defaults(func=cmd_info)

    pl = sub.add_parser("plot", help="overview plots of a store")
    pl.add_argument("store")
    pl.add_argument("--out", required=True, help="directory for the PNG files")
    pl.set_defaults(func=cmd_plot)
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return a.func(a)
    except (SpecError, StoreError, SpoolError, ValueError, RuntimeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished impacts are stored; run the same command again to resume", file=sys.stderr)
        return 130
