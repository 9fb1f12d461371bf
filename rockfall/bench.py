"""Speed benchmarks of the tracer (one process, one core): trajectories per second on the default
scene with and without fragmentation, and how the cost grows with block count and grid size.
Resolution effect (the tracer's only discretisation error) is reported beside the speed."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .config import load_config
from .fragmentation_link import load_fragmentation
from .scene import load_scene
from .scenes.quarry import make_scene
from .trajectories import runout
from .tracer import R_PIT, R_VELOCITY, Tracer


def _scene(work: Path, **geo):
    key = "_".join(f"{k}{v:g}" for k, v in sorted(geo.items())) or "default"
    paths = make_scene(work / key, **geo)
    return paths


def time_trace(paths: dict, n_blocks: int, fragmentation: bool, repeats: int, record: bool,
               batch: int = 10_000, seed: int = 0) -> dict:
    """Median wall time over repeats of tracing n_blocks source blocks drawn from the scene's sources."""
    cfg = load_config(paths["quarry_fragmentation" if fragmentation else "quarry_intact"])
    sc = load_scene(cfg)
    model, batch_cls = load_fragmentation(cfg.fragmentation)
    tracer = Tracer(sc, cfg, model, batch_cls)
    rng = np.random.default_rng(seed)
    starts = sc.sources[rng.integers(0, len(sc.sources), n_blocks)]
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        blocks = []
        for k in range(0, n_blocks, batch):
            res = tracer.trace(starts[k:k + batch], np.random.default_rng([seed, k]), record=record)
            blocks.append(res.blocks)
        times.append(time.perf_counter() - t0)
    b = {k: np.concatenate([x[k] for x in blocks]) for k in blocks[0]}
    rest = np.isin(b["reason"], (R_VELOCITY, R_PIT)) & (b["generation"] == 0)
    ro = runout(b)[rest]
    t = float(np.median(times))
    return {"n": n_blocks, "time_s": t, "blocks_per_s": n_blocks / t, "trajectories": len(b["mass"]),
            "trajectories_per_s": len(b["mass"]) / t, "runout_p50": float(np.percentile(ro, 50)) if ro.size else np.nan,
            "runout_p95": float(np.percentile(ro, 95)) if ro.size else np.nan, "grid": sc.terrain.z.shape,
            "cell": sc.grid.h}


def row(cmd: str, label: str, r: dict) -> str:
    ny, nx = r["grid"]
    return (f"| {label} | {nx}×{ny}, {r['cell']:g} m | {r['n']:,} | {r['time_s']:.2f} | {r['blocks_per_s']:,.0f} | "
            f"{r['trajectories']:,} | {r['trajectories_per_s']:,.0f} | {r['runout_p50']:.1f} / {r['runout_p95']:.1f} "
            f"| `{cmd}` |")


HEADER = ("| case | grid | source blocks | time (s, median) | source blocks/s | trajectories (incl. fragments) "
          "| trajectories/s | runout p50 / p95 of intact blocks (m) | command |\n|---|---|---|---|---|---|---|---|---|")


def run_case(case: str, work: Path, repeats: int) -> list[str]:
    cmd = f"python -m rockfall bench --case {case} --repeats {repeats}"
    rows = []
    if case == "default":
        p = _scene(work)
        for frag in (False, True):
            for rec in (False, True):
                r = time_trace(p, 2400, frag, repeats, rec)
                label = ("with fragmentation (test double)" if frag else "intact") + (", recording points" if rec else "")
                rows.append(row(cmd, f"default quarry, {label}", r))
    elif case == "blocks":
        p = _scene(work, width=500.0, length=500.0)
        for n in (100, 1_000, 10_000, 100_000):
            r = time_trace(p, n, False, repeats if n < 100_000 else 1, False)
            rows.append(row(cmd, f"intact, 500×500 m" + (" (1 run)" if n == 100_000 else ""), r))
    elif case == "grid":
        for h in (2.0, 1.0, 0.5):
            p = _scene(work, cell_size=h)
            rows.append(row(cmd, "intact, default quarry", time_trace(p, 2400, False, repeats, False)))
        p = _scene(work, width=500.0, length=500.0)
        rows.append(row(cmd, "intact, 500×500 m quarry (target ≥ 1,000/s)", time_trace(p, 10_000, False, repeats, False)))
    else:
        raise ValueError(f"--case must be default, blocks or grid, got {case!r}")
    return rows
