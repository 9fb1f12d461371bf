"""Hazard rasters and barrier design values, checked against the trajectory points; CRS kept;
the fragmentation model's scatter is seeded (same seed, same maps; another seed, other maps)."""
import json

import numpy as np
import pandas as pd
import pytest
import rasterio

from rockfall import read_trajectories
from rockfall.config import load_config
from rockfall.run import run
from rockfall.terrain import Grid, read_raster, write_raster
from tests.rockfall.helpers import write_scene_files

CRS = rasterio.crs.CRS.from_epsg(32632)


def with_crs(paths):
    for k in ("dtm", "sources", "cor_n"):
        z, g = read_raster(paths[k], k)
        write_raster(paths[k], z, Grid(g.nx, g.ny, g.h, g.x0, g.y0, crs=CRS))


@pytest.fixture(scope="module")
def frag_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("hazard")
    paths = write_scene_files(d / "scene")
    with_crs(paths)
    cfg = load_config(paths["config"])
    cfg.fragmentation.enabled, cfg.fragmentation.backend = True, "test-double"
    cfg.output.plots = False
    cfg.barrier_bin_length = 20.0
    summary = run(cfg, d / "out", progress=False)
    return d / "out", summary, cfg


def raster(out, name):
    return read_raster(out / "rasters" / f"{name}.tif", name)


def test_hazard_rasters_from_the_points(frag_run):
    out, summary, _ = frag_run
    pts = read_trajectories(out / "trajectories.h5")
    blocks = read_trajectories(out / "trajectories.h5", "blocks")
    assert summary["totals"]["fragments"] > 0
    z, g = raster(out, "reach_probability")
    iy = np.floor((pts["y"] - g.y0) / g.h + 0.5).astype(int).clip(0, g.ny - 1)
    ix = np.floor((pts["x"] - g.x0) / g.h + 0.5).astype(int).clip(0, g.nx - 1)
    pts = pts.assign(cell=iy * g.nx + ix, root=blocks["root"].to_numpy()[pts["block"]])
    n_released = int((blocks["parent"] < 0).sum())
    reach = pts.groupby("cell")["root"].nunique() / n_released
    got = z.ravel()
    np.testing.assert_allclose(got[reach.index], reach.to_numpy(), rtol=1e-6)
    assert np.nansum(got) == pytest.approx(reach.sum(), rel=1e-6) and np.nanmax(got) <= 1.0
    passage = pts.groupby(["cell", "block"]).agg(e=("kinetic_energy", "max"), h=("height", "max"),
                                                  v=("speed", "max"))
    for name, col, fn in (("energy_p95", "e", lambda s: np.percentile(s, 95)),
                          ("height_p95", "h", lambda s: np.percentile(s, 95)),
                          ("speed_mean", "v", np.mean), ("speed_max", "v", np.max)):
        expect = passage.groupby("cell")[col].agg(fn)
        r, _ = raster(out, name)
        np.testing.assert_allclose(r.ravel()[expect.index], expect.to_numpy(), rtol=1e-5, err_msg=name)


def test_rasters_keep_the_input_crs(frag_run):
    out, _, _ = frag_run
    for ext in (".tif", ".asc"):
        with rasterio.open(out / "rasters" / f"reach_probability{ext}") as ds:
            assert ds.crs == CRS, ext


def test_barrier_design_values_along_the_line(frag_run):
    out, summary, cfg = frag_run
    cross = pd.read_csv(out / "barrier_crossings.csv")
    design = pd.read_csv(out / "barrier_design.csv")
    n_released = summary["totals"]["source_blocks"]
    assert design["crossings"].sum() == len(cross) > 0
    np.testing.assert_allclose(design["chainage_to_m"].iloc[-1], 120.0)     # the barrier is 120 m long
    assert (np.diff(design["chainage_from_m"]) == 20.0).all()
    for _, row in design.iterrows():
        part = cross[(cross["chainage"] >= row["chainage_from_m"]) & (cross["chainage"] < row["chainage_to_m"])]
        assert row["crossings"] == len(part)
        assert row["passages_per_released_block"] == pytest.approx(len(part) / n_released)
        if len(part):
            assert row["energy_p95_J"] == pytest.approx(np.percentile(part["energy"], 95))
            assert row["height_p95_m"] == pytest.approx(np.percentile(part["height"], 95))
    assert summary["barrier"]["all"]["passages_per_released_block"] == pytest.approx(len(cross) / n_released)


def test_fragment_scatter_is_seeded(tmp_path):
    """The tracer hands the model a Generator from the run seed: same seed, same map; other seed, other map."""
    paths = write_scene_files(tmp_path / "scene")
    cfg = load_config(paths["config"])
    cfg.fragmentation.enabled, cfg.fragmentation.backend = True, "test-double"
    cfg.output.plots = cfg.output.trajectories = False
    cfg.stochastic.restitution_sd = cfg.stochastic.friction_sd = cfg.stochastic.start_velocity_sd = 0.0
    cfg.stochastic.young_sd = 0.0
    cfg.block.radius_sd = 0.0

    def reach(seed, scatter=True, d="a"):
        cfg.seed, cfg.fragmentation.scatter = seed, scatter
        run(cfg, tmp_path / f"{d}{seed}{scatter}", progress=False)
        return raster(tmp_path / f"{d}{seed}{scatter}", "reach_probability")[0]

    a, b, c = reach(1), reach(1, d="b"), reach(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))
    # without scatter the model gives its median: the seed no longer matters (no other randomness is left)
    np.testing.assert_array_equal(reach(1, False), reach(2, False))


def test_model_without_rng_still_works():
    """Models whose predict() takes no rng (the older ones) are called without it."""
    from rockfall.fragmentation_double import DoubleModel
    from tests.rockfall.helpers import exact_config, plane_scene, trace

    class OldModel(DoubleModel):
        def predict(self, batch, clamp=False):
            return super().predict(batch, clamp=clamp)

    cfg = exact_config()
    cfg.fragmentation.enabled, cfg.fragmentation.max_generation = True, 1
    sc = plane_scene(a=10.0)
    res = trace(sc, cfg, [30.0, 30.0, 40.0], [0.0, 0.0, 0.0], model=OldModel())
    assert res.n_fragmenting == 1
