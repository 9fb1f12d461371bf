"""Synthetic California-like quarry scene: DTM, material rasters, sources, barrier, run configs."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from ..terrain import Grid, write_raster

PARAMS = Path(__file__).with_name("quarry.toml")
SANDSTONE, TALUS = 1, 2


def profile(geo: dict) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Elevation along the fall line: (distance from the upper edge, z), distance of the talus top and toe."""
    tf = np.tan(np.radians(geo["face_angle_deg"]))
    nf = int(geo["faces"])
    top = geo["crest_height"]
    face_h = (top - geo["talus_height"] - (nf - 1) * geo["bench_drop"]) / nf + geo["talus_height"] / nf
    s, z = [0.0, geo["plateau"]], [top + 0.03 * geo["plateau"], top]
    for k in range(nf):
        s.append(s[-1] + face_h / tf)
        z.append(z[-1] - face_h)
        if k < nf - 1:
            s.append(s[-1] + geo["bench_width"])
            z.append(z[-1] - geo["bench_drop"])
    # the talus apron leans on the last face from talus_height down to the toe at z = 0
    z_face_end = z[-1]
    s_face_end = s[-1]
    s_talus_top = s_face_end - (geo["talus_height"] - z_face_end) / tf
    s, z = [v for v in s if v < s_talus_top] + [s_talus_top], [v for v, d in zip(z, s) if d < s_talus_top]
    z.append(geo["talus_height"])
    s_toe = s_talus_top + geo["talus_height"] / np.tan(np.radians(geo["talus_angle_deg"]))
    s.append(s_toe)
    z.append(0.0)
    far = geo["length"] + 100.0
    s.append(far)
    z.append(-(far - s_toe) * np.tan(np.radians(geo["runout_slope_deg"])))
    return np.asarray(s), np.asarray(z), s_talus_top, s_toe


def make_scene(out_dir: Path, params: dict | None = None, **overrides: float) -> dict[str, Path]:
    """Write the scene rasters (ESRI ASCII; the DTM also as GeoTIFF) and two run configs into out_dir."""
    p = tomllib.loads(PARAMS.read_text()) if params is None else params
    geo = {**p["geometry"], **overrides}
    h = float(geo["cell_size"])
    nx, ny = int(round(geo["width"] / h)), int(round(geo["length"] / h))
    grid = Grid(nx=nx, ny=ny, h=h, x0=h / 2, y0=h / 2)
    xs, ys = grid.node_xy()
    X, Y = np.meshgrid(xs, ys)
    xc = 0.5 * nx * h
    # distance down the fall line, curved back at the sides (amphitheatre)
    s_dist = (ny * h - Y) - geo["bowl_depth"] * ((X - xc) / xc) ** 2
    s_prof, z_prof, s_talus_top, s_toe = profile(geo)
    z = np.interp(s_dist, s_prof, z_prof)
    rng = np.random.default_rng(int(geo["seed"]))
    if geo["roughness"] > 0:
        noise = gaussian_filter(rng.standard_normal(z.shape), 2.0 / h)
        z += geo["roughness"] * noise / noise.std()
    material = np.where(s_dist < s_talus_top, SANDSTONE, TALUS)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"dtm": out_dir / "dtm.asc", "dtm_tif": out_dir / "dtm.tif", "sources": out_dir / "sources.asc"}
    write_raster(paths["dtm"], z, grid)
    write_raster(paths["dtm_tif"], z, grid)
    src = p["sources"]
    crest = geo["plateau"]
    band = (s_dist >= crest) & (s_dist < crest + src["crest_band"]) & \
        (np.abs(X - xc) <= 0.5 * src["width_fraction"] * nx * h)
    write_raster(paths["sources"], np.where(band, float(src["blocks_per_cell"]), 0.0), grid)
    for key in ("cor_n", "cor_t", "rolling_friction", "young"):
        paths[key] = out_dir / f"{key}.asc"
        write_raster(paths[key], np.where(material == SANDSTONE, p["sandstone"][key], p["talus"][key]), grid)
    # barrier across the slope beyond the talus toe (follows the curved toe), section down the centre
    bx = np.linspace(xs[1], xs[-2], 25)
    by = ny * h - (s_toe + geo["barrier_offset"] + geo["bowl_depth"] * ((bx - xc) / xc) ** 2)
    barrier = [[float(a), float(b)] for a, b in zip(bx, by)]
    section = [[float(xc), float(ys[-2])], [float(xc), float(ys[1])]]
    for frag in (False, True):
        name = "quarry_fragmentation" if frag else "quarry_intact"
        paths[name] = out_dir / f"{name}.toml"
        paths[name].write_text(run_config_text(p["run"], p["sources"], name, frag, barrier, section))
    return paths


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def run_config_text(run: dict, src: dict, name: str, fragmentation: bool, barrier, section) -> str:
    lines = [f"# written by rockfall.scenes.quarry", f'name = "{name}"', f"seed = {run['seed']}", "",
             "[terrain]", 'dtm = "dtm.asc"', "", "[sources]", 'raster = "sources.asc"',
             f"release_height = {src['release_height']!r}", 'direction = "steepest"',
             f"start_velocity = {src['start_velocity']!r}", "", "[ground]"]
    lines += [f'{k} = "{k}.asc"' for k in ("cor_n", "cor_t", "rolling_friction", "young")]
    for table in ("block", "motion", "stochastic"):
        lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in run[table].items()]
    lines += ["", "[fragmentation]", f"enabled = {_toml_value(fragmentation)}",
              '# backend = "module" with model = "path/to/model" uses the fragmentation package',
              'backend = "test-double"']
    lines += [f"{k} = {_toml_value(v)}" for k, v in run["fragmentation"].items()]
    lines += ["", "[barrier]", f"points = {_toml_value(barrier)}", "", "[section]",
              f"points = {_toml_value(section)}", ""]
    return "\n".join(lines)
