"""Crossings of trajectories with a barrier polyline: what a barrier designer needs, intact and fragments apart."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .terrain import Terrain

PERCENTILES = (50, 95, 99)


def crossings(points: dict[str, np.ndarray], blocks: dict[str, np.ndarray], polyline: list[list[float]],
              terrain: Terrain) -> pd.DataFrame:
    """Every crossing of a trajectory chord (consecutive points of one block) with the polyline; values
    interpolated linearly along the chord (chords are at most half a cell long)."""
    blk = points["block"].astype(np.int64)
    same = blk[1:] == blk[:-1]
    i = np.flatnonzero(same)
    px, py = points["x"][i], points["y"][i]
    qx, qy = points["x"][i + 1], points["y"][i + 1]
    rows = []
    pl = np.asarray(polyline, dtype=float)
    for a, b in zip(pl[:-1], pl[1:]):
        ex, ey = b - a
        dx, dy = qx - px, qy - py
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            s = ((a[0] - px) * ey - (a[1] - py) * ex) / den      # along the chord
            r = ((a[0] - px) * dy - (a[1] - py) * dx) / den      # along the barrier segment
        hit = (den != 0) & (s >= 0) & (s < 1) & (r >= 0) & (r <= 1)
        rows.append((i[hit], s[hit]))
    k = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, dtype=np.int64)
    s = np.concatenate([r[1] for r in rows]) if rows else np.zeros(0)

    def lerp(name: str) -> np.ndarray:
        return points[name][k] * (1 - s) + points[name][k + 1] * s

    x, y, z = lerp("x"), lerp("y"), lerp("z")
    vx, vy, vz = lerp("vx"), lerp("vy"), lerp("vz")
    b = blk[k]
    speed = np.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
    ground = terrain.height(x, y) if len(x) else np.zeros(0)
    df = pd.DataFrame({"block": b, "generation": blocks["generation"][b], "mass": blocks["mass"][b],
                       "t": lerp("t"), "x": x, "y": y, "z": z, "speed": speed,
                       "energy": 0.5 * blocks["mass"][b] * speed ** 2, "height": np.maximum(z - ground, 0.0)})
    return df.sort_values(["block", "t"]).reset_index(drop=True)


def _stats(v: np.ndarray) -> dict[str, float]:
    if v.size == 0:
        return {}
    d = {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES}
    d.update(mean=float(v.mean()), max=float(v.max()))
    return d


def crossing_summary(df: pd.DataFrame) -> dict[str, dict]:
    """Crossing count, blocks crossing, energy (J), height above ground (m) and speed (m/s) statistics."""
    out = {}
    for label, sel in (("all", np.ones(len(df), bool)), ("intact", df["generation"].to_numpy() == 0),
                       ("fragments", df["generation"].to_numpy() > 0)):
        part = df[sel]
        out[label] = {"crossings": int(len(part)), "blocks": int(part["block"].nunique()),
                      "energy_J": _stats(part["energy"].to_numpy()), "height_m": _stats(part["height"].to_numpy()),
                      "speed_m_s": _stats(part["speed"].to_numpy())}
    return out
