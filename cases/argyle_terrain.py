"""DTM of the Argyle borefield incident site (§6.4.1), built from the reference's description only: a quartzite
waste dump at 37° from its crest down to the toe at 235 m RL (the rockfall started near 280 m RL), level ground
at 235 m RL beyond the toe where the block hit a boulder, a 2.5 m tyre fence, and the Motor Control Centre
beyond it at 235 m. The fence and facility distances are not in the reference: they are parameters
(`[terrain]` of cases/argyle.toml), and the case reports which distances its answers hold for.

x runs down the dump (the block's direction of travel), y across it, z is RL in metres.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rockfall.terrain import Grid, write_raster
from rockfrag.validation import check_number

KEYS = ("cell_size", "width", "crest_rl", "toe_rl", "slope_deg", "crest_length", "runout_length",
        "impact_offset", "fence_distance", "fence_height", "facility_distance", "facility_depth",
        "facility_height")


def geometry(t: dict) -> dict:
    """Positions along x (m) of the crest edge, toe, impact point, fence and facility front."""
    for k in KEYS:
        check_number(f"terrain.{k}", t.get(k), 0.0, 1e4, lo_open=k not in ("impact_offset",))
    if t["crest_rl"] <= t["toe_rl"]:
        raise ValueError(f"terrain.crest_rl = {t['crest_rl']} must be above terrain.toe_rl = {t['toe_rl']}")
    check_number("terrain.slope_deg", t["slope_deg"], 5.0, 85.0)
    crest = t["crest_length"]
    toe = crest + (t["crest_rl"] - t["toe_rl"]) / math.tan(math.radians(t["slope_deg"]))
    impact = toe + t["impact_offset"]
    return {"crest_x": crest, "toe_x": toe, "impact_x": impact, "fence_x": impact + t["fence_distance"],
            "facility_x": impact + t["facility_distance"],
            "facility_end_x": impact + t["facility_distance"] + t["facility_depth"],
            "length": toe + t["runout_length"]}


def build(t: dict, out_dir: Path) -> dict:
    """Write dtm.asc and sources.asc (one source cell on the crest, needed by a rockfall run config)."""
    g = geometry(t)
    h = t["cell_size"]
    nx, ny = int(round(g["length"] / h)) + 1, int(round(t["width"] / h)) + 1
    grid = Grid(nx=nx, ny=ny, h=h, x0=0.0, y0=-0.5 * t["width"])
    xs, _ = grid.node_xy()
    tan = math.tan(math.radians(t["slope_deg"]))
    z1 = np.clip(t["crest_rl"] - (xs - g["crest_x"]) * tan, t["toe_rl"], t["crest_rl"])
    mcc = (xs >= g["facility_x"]) & (xs <= g["facility_end_x"])
    z1 = np.where(mcc, t["toe_rl"] + t["facility_height"], z1)
    z = np.repeat(z1[None, :], ny, axis=0)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_raster(out_dir / "dtm.asc", z, grid)
    src = np.zeros_like(z)
    src[ny // 2, int(g["crest_x"] / h) - 1] = 1.0
    write_raster(out_dir / "sources.asc", src, grid)
    return {**g, "dtm": out_dir / "dtm.asc", "sources": out_dir / "sources.asc", "grid": grid}
