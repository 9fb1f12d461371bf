"""Input rasters of a run, loaded and checked against the DTM: terrain, sources and ground properties."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import RunConfig
from .errors import RockfallInputError
from .terrain import Grid, Terrain, read_raster

GROUND_RANGES = {"cor_n": (0.0, 1.0), "cor_t": (0.0, 1.0), "rolling_friction": (0.0, 10.0), "young": (1e-300, 1e13)}


@dataclass
class Scene:
    terrain: Terrain
    cor_n: np.ndarray              # (ny, nx) per raster cell
    cor_t: np.ndarray
    rolling_friction: np.ndarray
    young: np.ndarray              # Pa
    sources: np.ndarray            # (n, 2) start points (x, y), one row per block

    @property
    def grid(self) -> Grid:
        return self.terrain.grid


def _co_registered(path: Path, name: str, grid: Grid) -> np.ndarray:
    values, g = read_raster(path, name)
    if (g.ny, g.nx) != (grid.ny, grid.nx):
        raise RockfallInputError(f"{name}: raster '{path}' has shape {g.ny} x {g.nx}, "
                                 f"the DTM has {grid.ny} x {grid.nx}")
    if not g.same_as(grid) or (g.crs and grid.crs and g.crs != grid.crs):
        raise RockfallInputError(f"{name}: raster '{path}' has a different georeferencing from the DTM "
                                 f"(origin {g.x0 - g.h / 2:.3f}, {g.y0 - g.h / 2:.3f}, cell {g.h} m vs "
                                 f"{grid.x0 - grid.h / 2:.3f}, {grid.y0 - grid.h / 2:.3f}, cell {grid.h} m)")
    return values


def _ground_layer(value: float | Path, name: str, grid: Grid, dtm_ok: np.ndarray) -> np.ndarray:
    lo, hi = GROUND_RANGES[name]
    arr = np.full((grid.ny, grid.nx), float(value)) if isinstance(value, float) \
        else _co_registered(Path(value), f"ground.{name}", grid)
    if np.isnan(arr[dtm_ok]).any():
        raise RockfallInputError(f"ground.{name}: nodata where the DTM has data")
    vals = arr[dtm_ok]
    if vals.size and (vals.min() < lo or vals.max() > hi):
        raise RockfallInputError(f"ground.{name}: values {vals.min():g} .. {vals.max():g} are outside the "
                                 f"allowed range [{lo:g}, {hi:g}]")
    return arr


def load_scene(cfg: RunConfig) -> Scene:
    z, grid = read_raster(cfg.dtm, "terrain.dtm")
    ok = np.isfinite(z)
    counts = _co_registered(cfg.sources, "sources.raster", grid)
    counts = np.nan_to_num(counts, nan=0.0)
    if (counts < 0).any() or (counts != np.round(counts)).any():
        raise RockfallInputError("sources.raster: block counts must be non-negative integers")
    if (counts[~ok] > 0).any():
        iy, ix = np.argwhere((counts > 0) & ~ok)[0]
        xs, ys = grid.node_xy()
        raise RockfallInputError(f"sources.raster: source cell at x = {xs[ix]:.2f} m, y = {ys[iy]:.2f} m "
                                 "lies outside the DTM (nodata)")
    if counts.sum() == 0:
        raise RockfallInputError("sources.raster: no source cell (all counts are zero)")
    iy, ix = np.nonzero(counts)
    reps = counts[iy, ix].astype(np.int64)
    xs, ys = grid.node_xy()
    sources = np.repeat(np.stack([xs[ix], ys[iy]], axis=1), reps, axis=0)
    layers = {k: _ground_layer(getattr(cfg, k), k, grid, ok) for k in GROUND_RANGES}
    return Scene(terrain=Terrain(z, grid), sources=sources, **layers)
