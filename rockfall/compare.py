"""Invasion areas of two runs of one scene (without and with fragmentation) and their difference."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from .errors import RockfallInputError  # noqa: E402
from .terrain import Terrain, read_raster, write_raster  # noqa: E402


def compare_runs(without: Path, with_frag: Path, out_dir: Path, dtm: Path | None = None) -> dict:
    """difference = invasion(with) - invasion(without): +1 reached only with fragmentation, -1 only without."""
    for d in (without, with_frag):
        if not (d / "summary.json").is_file():
            raise RockfallInputError(f"compare: '{d}' is not a finished rockfall run directory (no summary.json)")
    a, ga = read_raster(without / "rasters" / "invasion.tif", "invasion (without fragmentation)")
    b, gb = read_raster(with_frag / "rasters" / "invasion.tif", "invasion (with fragmentation)")
    if not ga.same_as(gb):
        raise RockfallInputError("compare: the two runs are on different grids")
    a, b = np.nan_to_num(a), np.nan_to_num(b)
    diff = b - a
    out_dir.mkdir(parents=True, exist_ok=True)
    for ext in (".tif", ".asc"):
        write_raster(out_dir / f"invasion_difference{ext}", diff, ga)
    cell = ga.h ** 2
    res = {"invasion_area_without_m2": float(a.sum() * cell), "invasion_area_with_m2": float(b.sum() * cell),
           "only_with_fragmentation_m2": float((diff > 0).sum() * cell),
           "only_without_fragmentation_m2": float((diff < 0).sum() * cell)}
    res["area_ratio_with_over_without"] = res["invasion_area_with_m2"] / max(res["invasion_area_without_m2"], cell)
    for label, d in (("without", without), ("with", with_frag)):
        s = json.loads((d / "summary.json").read_text())
        res[f"summary_{label}"] = {k: s[k] for k in ("name", "totals", "runout_m", "max_speed_m_s", "max_height_m",
                                                    "fragmentation")}
    designs = {label: d / "barrier_design.csv" for label, d in (("without fragmentation", without),
                                                                  ("with fragmentation", with_frag))}
    if all(f.is_file() for f in designs.values()):
        import pandas as pd

        from .plots import barrier_design_plot
        tables = {k: pd.read_csv(f) for k, f in designs.items()}
        a_d, b_d = tables.values()
        merged = a_d.merge(b_d, on=["chainage_from_m", "chainage_to_m"], suffixes=("_without", "_with"))
        merged.to_csv(out_dir / "barrier_design_comparison.csv", index=False)
        barrier_design_plot(out_dir / "barrier_design_comparison.png", tables, "barrier")
        res["barrier_design"] = {k: {"energy_p95_J_max_along_line": float(t["energy_p95_J"].max()),
                                     "height_p95_m_max_along_line": float(t["height_p95_m"].max()),
                                     "passages_per_released_block": float(t["passages_per_released_block"].sum())}
                                 for k, t in tables.items()}
    (out_dir / "comparison.json").write_text(json.dumps(res, indent=2))
    if dtm is not None:
        from .plots import hillshade
        z, g = read_raster(dtm, "terrain.dtm")
        fig, ax = plt.subplots(figsize=(8, 8))
        hillshade(ax, Terrain(z, g))
        cls = np.where(diff > 0, 3, np.where(diff < 0, 1, np.where(a > 0, 2, 0))).astype(float)
        ext = [g.x0 - g.h / 2, g.x0 + (g.nx - 0.5) * g.h, g.y0 - g.h / 2, g.y0 + (g.ny - 0.5) * g.h]
        cmap = ListedColormap(["tab:blue", "tab:green", "tab:red"])
        ax.imshow(np.ma.masked_equal(cls, 0), origin="lower", extent=ext, cmap=cmap, vmin=0.5, vmax=3.5, alpha=0.7)
        handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.7) for c in ("tab:green", "tab:red", "tab:blue")]
        ax.legend(handles, [f"both ({(cls == 2).sum() * cell:.0f} m²)",
                            f"only with fragmentation ({res['only_with_fragmentation_m2']:.0f} m²)",
                            f"only without ({res['only_without_fragmentation_m2']:.0f} m²)"], loc="upper right")
        ax.set_title("Invasion area: with vs without fragmentation")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        fig.tight_layout()
        fig.savefig(out_dir / "comparison.png", dpi=130)
        plt.close(fig)
    return res
