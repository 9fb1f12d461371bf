"""Acceptance 4: each bad input gives a clear error naming the parameter and the allowed range."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rockfall.config import load_config
from rockfall.errors import RockfallInputError
from rockfall.run import run
from rockfall.scene import load_scene
from rockfall.terrain import Grid, read_raster, write_raster
from tests.rockfall.helpers import write_scene_files

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def files(tmp_path):
    return write_scene_files(tmp_path)


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_raster_of_different_shape(files):
    z, g = read_raster(files["cor_n"], "x")
    write_raster(files["cor_n"], z[:-1], Grid(g.nx, g.ny - 1, g.h, g.x0, g.y0))
    with pytest.raises(RockfallInputError, match=r"ground.cor_n: .* shape 49 x 60, the DTM has 50 x 60"):
        load_scene(load_config(files["config"]))


def test_raster_of_different_georeferencing(files):
    z, g = read_raster(files["sources"], "x")
    write_raster(files["sources"], z, Grid(g.nx, g.ny, g.h, g.x0 + 10.0, g.y0))
    with pytest.raises(RockfallInputError, match="sources.raster: .* different georeferencing"):
        load_scene(load_config(files["config"]))


def test_nodata_inside_area_reached(files, tmp_path):
    z, g = read_raster(files["dtm"], "x")
    z[12:17, :] = np.nan                    # a band across the runout zone, y = 25 .. 33 m
    write_raster(files["dtm"], z, g)
    cfg = load_config(files["config"])
    cfg.output.plots = False
    with pytest.raises(RockfallInputError, match=r"terrain.dtm: nodata in the area reached .* y = 3\d.\d\d m"):
        run(cfg, tmp_path / "out", progress=False)


@pytest.mark.parametrize("key,value", [("cor_t", "1.2"), ("cor_t", "-0.1")])
def test_restitution_constant_outside_range(files, key, value):
    edit(files["config"], "cor_t = 0.7", f"{key} = {value}")
    with pytest.raises(RockfallInputError, match=rf"ground.{key} = {value} is outside the allowed range \[0, 1\]"):
        load_config(files["config"])


def test_restitution_raster_outside_range(files):
    z, g = read_raster(files["cor_n"], "x")
    z[3, 3] = 1.5
    write_raster(files["cor_n"], z, g)
    with pytest.raises(RockfallInputError, match=r"ground.cor_n: values .* 1.5 are outside the allowed range \[0, 1\]"):
        load_scene(load_config(files["config"]))


def test_source_outside_dtm(files):
    z, g = read_raster(files["dtm"], "x")
    z[-3, 20] = np.nan                      # under a source cell
    write_raster(files["dtm"], z, g)
    msg = "sources.raster: source cell at x = 41.00 m, y = 95.00 m lies outside the DTM"
    with pytest.raises(RockfallInputError, match=msg):
        load_scene(load_config(files["config"]))


def test_missing_model_file_when_fragmentation_on(files):
    with open(files["config"], "a") as f:
        f.write('[fragmentation]\nenabled = true\nmodel = "no_such_model.pkl"\n')
    with pytest.raises(RockfallInputError, match="fragmentation.model: model file .*no_such_model.pkl' not found"):
        load_config(files["config"])


def test_out_of_range_and_unknown_parameters(files):
    edit(files["config"], "[output]", "[motion]\nstop_velocity = -1.0\n[output]")
    with pytest.raises(RockfallInputError, match=r"motion.stop_velocity = -1.0 is outside the allowed range \(0"):
        load_config(files["config"])
    edit(files["config"], "stop_velocity = -1.0", "stop_speed = 1.0")
    with pytest.raises(RockfallInputError, match=r"\[motion\]: unknown parameter\(s\) \['stop_speed'\]"):
        load_config(files["config"])


def test_cli_reports_error_and_exit_code(files, tmp_path):
    edit(files["config"], "cor_t = 0.7", "cor_t = 1.2")
    p = subprocess.run([sys.executable, "-m", "rockfall", "run", str(files["config"]), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2
    assert "error: ground.cor_t = 1.2 is outside the allowed range [0, 1]" in p.stderr


def test_geotiff_and_ascii_dtm_give_the_same_scene(files):
    z, g = read_raster(files["dtm"], "x")
    write_raster(files["dtm"].with_suffix(".tif"), z, g)
    a = load_scene(load_config(files["config"]))
    edit(files["config"], 'dtm = "dtm.asc"', 'dtm = "dtm.tif"')
    b = load_scene(load_config(files["config"]))
    np.testing.assert_allclose(a.terrain.z, b.terrain.z, rtol=1e-6)   # ASCII text vs float32 GeoTIFF
    assert a.grid.same_as(b.grid)
    np.testing.assert_array_equal(a.sources, b.sources)
