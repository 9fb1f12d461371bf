"""A complete run: batches of blocks traced and saved as they finish (resumable), then all outputs."""
from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rockfrag import code_version
from rockfrag.version import file_sha256

from .barrier import crossing_summary, crossings, design_values
from .config import RunConfig
from .fragmentation_link import load_fragmentation
from .rasters import cell_rasters, write_rasters
from .scene import Scene, load_scene
from .tracer import REASONS, R_FRAGMENTED, R_PIT, R_VELOCITY, BatchResult, Tracer
from .trajectories import runout, write_trajectories


def _save_batch(path: Path, res: BatchResult) -> None:
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **{f"b_{k}": v for k, v in res.blocks.items()}, **{f"p_{k}": v for k, v in res.points.items()},
             stats=np.array([res.n_impacts, res.n_fragmenting, res.iterations]))
    tmp.replace(path)


def _load_batch(path: Path) -> BatchResult:
    with np.load(path) as f:
        blocks = {k[2:]: f[k] for k in f.files if k.startswith("b_")}
        points = {k[2:]: f[k] for k in f.files if k.startswith("p_")}
        ni, nf, it = (int(x) for x in f["stats"])
    return BatchResult(blocks, points, ni, nf, it)


def _merge(results: list[BatchResult]) -> tuple[dict, dict, int, int]:
    """Concatenate batches, shifting block ids so they stay unique."""
    blocks, points, off = [], [], 0
    for r in results:
        b = dict(r.blocks)
        for k in ("parent",):
            b[k] = np.where(b[k] >= 0, b[k] + off, -1)
        b["root"] = b["root"] + off
        p = dict(r.points)
        p["block"] = p["block"] + off
        blocks.append(b)
        points.append(p)
        off += len(b["mass"])
    cat = lambda parts: {k: np.concatenate([d[k] for d in parts]) for k in parts[0]}  # noqa: E731
    return cat(blocks), cat(points), sum(r.n_impacts for r in results), sum(r.n_fragmenting for r in results)


def _stats(v: np.ndarray) -> dict[str, float]:
    if v.size == 0:
        return {"n": 0}
    return {"n": int(v.size), "mean": float(v.mean()), "p50": float(np.percentile(v, 50)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def trace_batches(cfg: RunConfig, scene: Scene, part: Path, progress: bool = True) -> list[BatchResult]:
    """Trace all source blocks in batches saved in `part`; a batch already saved there is reused."""
    model, batch_cls = load_fragmentation(cfg.fragmentation)
    tracer = Tracer(scene, cfg, model, batch_cls, engine=cfg.engine)
    n = len(scene.sources)
    bs = cfg.output.batch_size
    nb = -(-n // bs)
    seeds = np.random.SeedSequence(cfg.seed).spawn(nb)     # one stream per batch: resuming is exact
    part.mkdir(parents=True, exist_ok=True)
    results = []
    # the bar counts released blocks and moves while a batch runs (every PROGRESS_INTERVAL_S)
    with tqdm(total=n, desc=f"{cfg.name}: blocks", unit="block", disable=not progress) as bar:
        for k in range(nb):
            f = part / f"batch_{k:05d}.npz"
            if f.is_file():
                results.append(_load_batch(f))
                bar.update(len(scene.sources[k * bs:(k + 1) * bs]))
                continue
            res = tracer.trace(scene.sources[k * bs:(k + 1) * bs], np.random.default_rng(seeds[k]),
                               progress=bar.update if progress else None)
            _save_batch(f, res)
            results.append(res)
    return results


def run(cfg: RunConfig, out_dir: Path, progress: bool = True) -> dict:
    """Run the analysis of `cfg` into out_dir; returns the summary (also written as summary.json)."""
    from . import plots   # matplotlib only when outputs are made

    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    scene = load_scene(cfg)
    # finished batches of an interrupted run with the same configuration are kept here and reused
    key = hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True, default=str).encode()).hexdigest()[:16]
    part = out_dir / f".partial-{key}"
    results = trace_batches(cfg, scene, part, progress)
    t_trace = time.perf_counter() - t0
    blocks, points, n_imp, n_frag = _merge(results)
    version = code_version()
    n_released = int(len(scene.sources))
    meta = {"seed": cfg.seed, "config": cfg.to_dict(), "code_version": version, "name": cfg.name}
    if cfg.output.trajectories:
        write_trajectories(out_dir / "trajectories.h5", points, blocks, meta)
    rasters = cell_rasters(points, blocks, scene.grid)
    write_rasters(rasters, scene.grid, out_dir / "rasters")
    barrier = None
    if cfg.barrier:
        df = crossings(points, blocks, cfg.barrier, scene.terrain)
        df.to_csv(out_dir / "barrier_crossings.csv", index=False)
        design = design_values(df, cfg.barrier, cfg.barrier_bin_length, n_released)
        design.to_csv(out_dir / "barrier_design.csv", index=False)
        barrier = crossing_summary(df, n_released)
    gen = blocks["generation"]
    kids = blocks["parent"] >= 0
    listed = np.bincount(blocks["parent"][kids], weights=blocks["mass"][kids], minlength=len(gen))
    broken = blocks["reason"] == R_FRAGMENTED
    rest = np.isin(blocks["reason"], (R_VELOCITY, R_PIT))
    ro = runout(blocks)
    h2 = scene.grid.h ** 2
    frag_cfg = cfg.fragmentation
    uses_model = frag_cfg.enabled and frag_cfg.backend == "module"
    summary = {
        "name": cfg.name, "seed": cfg.seed, "code_version": version,
        "fragmentation": {"enabled": frag_cfg.enabled,
                          "backend": frag_cfg.backend if frag_cfg.enabled else None,
                          "model": frag_cfg.model if uses_model else None,
                          # the file's identity wherever it lies (the path is this machine's)
                          "model_sha256": file_sha256(frag_cfg.model) if uses_model else None,
                          "note": "TEST DOUBLE (rockfall.fragmentation_double), not a trained model"
                          if frag_cfg.enabled and frag_cfg.backend == "test-double" else ""},
        "totals": {"source_blocks": n_released, "trajectories": int(len(gen)),
                   "fragments": int((gen > 0).sum()), "impacts": n_imp, "fragmenting_impacts": n_frag,
                   "points": int(len(points["t"])),
                   "stop_reasons": {REASONS[i]: int((blocks["reason"] == i).sum()) for i in range(1, len(REASONS))},
                   "source_mass_kg": float(blocks["mass"][blocks["parent"] < 0].sum()),
                   # mass of broken blocks beyond the fragments the model lists (not followed)
                   "unfollowed_fragment_mass_kg": float((blocks["mass"][broken] - listed[broken]).sum()),
                   "invasion_area_m2": float(rasters["invasion"].sum() * h2)},
        "runout_m": {"intact": _stats(ro[rest & (gen == 0)]), "fragments": _stats(ro[rest & (gen > 0)])},
        "max_speed_m_s": float(np.nanmax(rasters["speed_max"])),
        "max_energy_J": float(np.nanmax(rasters["energy_max"])),
        "max_height_m": float(np.nanmax(rasters["height_max"])),
        "max_reach_probability": float(np.nanmax(rasters["reach_probability"])),
        "barrier": barrier,
        "run_time_s": {"trace": t_trace, "total": None},
        "config": cfg.to_dict(),
    }
    if cfg.output.plots:
        plots.map_plot(out_dir / "map.png", scene.terrain, rasters, points, blocks, cfg.barrier, cfg.section,
                       cfg.output.plot_trajectories, cfg.name)
        if cfg.section:
            plots.profile_plot(out_dir / "profile.png", scene.terrain, points, blocks, cfg.section, cfg.name)
        plots.hazard_plot(out_dir / "hazard.png", scene.terrain, rasters, cfg.barrier, cfg.name)
        if cfg.barrier:
            plots.barrier_plot(out_dir / "barrier_hist.png", df, cfg.name)
            plots.barrier_design_plot(out_dir / "barrier_design.png", {cfg.name: design}, cfg.name)
    summary["run_time_s"]["total"] = time.perf_counter() - t0
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    shutil.rmtree(part)
    return summary
