"""Small in-memory scenes and run configs for the rockfall tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rockfall.config import RunConfig, StochasticConfig
from rockfall.scene import Scene
from rockfall.terrain import Grid, Terrain, write_raster
from rockfall.tracer import Tracer

G = 9.81


def plane_scene(nx: int = 120, ny: int = 80, h: float = 1.0, a: float = 0.0, bx: float = 0.0, by: float = 0.0,
                cor_n: float = 0.5, cor_t: float = 0.7, mu: float = 0.4, z: np.ndarray | None = None) -> Scene:
    """z = a + bx*x + by*y on the nodes (exactly planar bilinear surface), constant ground properties."""
    grid = Grid(nx=nx, ny=ny, h=h, x0=0.0, y0=0.0)
    xs, ys = grid.node_xy()
    X, Y = np.meshgrid(xs, ys)
    zz = a + bx * X + by * Y if z is None else z
    full = lambda v: np.full((ny, nx), float(v))  # noqa: E731
    return Scene(Terrain(zz, grid), full(cor_n), full(cor_t), full(mu), full(1e9), np.zeros((0, 2)))


def exact_config(**motion) -> RunConfig:
    """No stochastic variation, so closed-form answers apply."""
    cfg = RunConfig(dtm=Path("-"), sources=Path("-"), cor_n=0.5, cor_t=0.7, rolling_friction=0.4, young=1e9,
                    stochastic=StochasticConfig(0.0, 0.0, 0.0, 0.0, 0.0))
    for k, v in motion.items():
        setattr(cfg.motion, k, v)
    return cfg


def trace(scene: Scene, cfg: RunConfig, p, v, rolling: bool = False, radius: float = 0.3, model=None):
    from rockfall.fragmentation_double import ImpactBatch
    tr = Tracer(scene, cfg, model, ImpactBatch if model is not None else None)
    p, v = np.atleast_2d(np.asarray(p, float)), np.atleast_2d(np.asarray(v, float))
    return tr.trace_states(p, v, np.full(len(p), radius), np.random.default_rng(0), rolling=rolling)


def write_scene_files(d: Path, nx: int = 60, ny: int = 50, h: float = 2.0) -> dict[str, Path]:
    """A 45 m cliff under a 35 degree slope, over gently dipping ground, as raster files, and a run config."""
    grid = Grid(nx=nx, ny=ny, h=h, x0=h / 2, y0=h / 2)
    xs, ys = grid.node_xy()
    X, Y = np.meshgrid(xs, ys)
    z = np.where(Y > 55, 45 + 0.7 * (Y - 55), np.maximum(-0.1 * (50 - Y), 9.0 * (Y - 50))) + 0.02 * X
    d.mkdir(parents=True, exist_ok=True)
    paths = {k: d / f"{k}.asc" for k in ("dtm", "sources", "cor_n")}
    write_raster(paths["dtm"], z, grid)
    src = np.zeros_like(z)
    src[-3, 20:40:4] = 3.0
    write_raster(paths["sources"], src, grid)
    write_raster(paths["cor_n"], np.full_like(z, 0.5), grid)
    cfg = d / "run.toml"
    cfg.write_text(f'''name = "small"
seed = 11
[terrain]
dtm = "dtm.asc"
[sources]
raster = "sources.asc"
[ground]
cor_n = "cor_n.asc"
cor_t = 0.7
rolling_friction = 0.5
young = 1.0e9
[output]
batch_size = 7
plot_trajectories = 10
[barrier]
points = [[0.0, 35.0], [{nx * h}, 35.0]]
[section]
points = [[60.0, {ny * h - 2}], [60.0, 2.0]]
''')
    paths["config"] = cfg
    return paths
