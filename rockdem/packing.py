"""Radius-expansion packing (§2.2) of a sphere, a cylinder or a box, seeded and cached on disk.

Radii are Gaussian with the lower/upper radius at mean ∓ 1σ; the mean radius follows from the target
porosity n (Eq. 2-1: N·(4/3)π·E[r³] = (1 − n)·V). Shrunk spheres are placed at random, their radii are
multiplied by m = ((1 − n)/(1 − n0))^(1/3) in stages (Eq. 2-2), and after each stage a frictionless
overlap-relaxation (a quasi-static DEM without inertia) pushes overlapping pairs apart inside the rigid
boundary. When the target porosity cannot be reached without overlaps, radii are shrunk until the packing
is overlap-free within `overlap_tol`; the achieved porosity and mean radius are returned with the packing.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from . import ROOT
from rockfrag.validation import check_number

ALGORITHM_VERSION = 2

#: the packing's defaults: target porosity n (0.30, chosen by the structure study: docs/decisions/dem.md, D-083)
#: and upper / lower radius (mean ± 1σ)
POROSITY = 0.3
RADIUS_RATIO = 1.66


@dataclass(frozen=True)
class PackingSpec:
    shape: str                    # 'sphere', 'cylinder' or 'box'
    radius: float                 # block or cylinder radius, m (ignored for a box)
    height: float                 # cylinder height, m (0 for a sphere; ignored for a box)
    n_particles: int
    porosity: float = POROSITY
    radius_ratio: float = RADIUS_RATIO
    seed: int = 0
    overlap_tol: float = 1e-3     # max overlap / mean radius at the end
    size: Optional[tuple] = None  # box edge lengths (x, y, z), m, centred at the origin; only for a box

    def __post_init__(self) -> None:
        if self.shape not in ("sphere", "cylinder", "box"):
            raise ValueError(f"shape = {self.shape!r} must be 'sphere', 'cylinder' or 'box'")
        if self.shape == "box":
            if not isinstance(self.size, tuple) or len(self.size) != 3:
                raise ValueError(f"size = {self.size!r} must be the box's edge lengths (x, y, z) in m")
            for axis, v in zip("xyz", self.size):
                check_number(f"size_{axis}", v, 0, 100, lo_open=True)
        else:
            if self.size is not None:
                raise ValueError(f"size = {self.size!r} is for a box only (shape {self.shape!r})")
            check_number("radius", self.radius, 0, 100, lo_open=True)
        if self.shape == "cylinder":
            check_number("height", self.height, 0, 100, lo_open=True)
        check_number("n_particles", self.n_particles, 2, 1e6)
        check_number("porosity", self.porosity, 0.2, 1, hi_open=True)
        check_number("radius_ratio", self.radius_ratio, 1, 10)

    @property
    def volume(self) -> float:
        if self.shape == "sphere":
            return 4.0 / 3.0 * np.pi * self.radius ** 3
        if self.shape == "box":
            return float(np.prod(self.size))
        return np.pi * self.radius ** 2 * self.height


@dataclass
class Packing:
    spheres: np.ndarray           # (N, 4): x, y, z, r
    porosity: float               # achieved
    mean_radius: float
    iterations: int

    def info(self) -> dict:
        return {"n_particles": int(len(self.spheres)), "porosity": self.porosity,
                "mean_radius": self.mean_radius, "relaxation_iterations": self.iterations}


def _cache_dir() -> Path:
    return Path(os.environ.get("ROCKDEM_CACHE", ROOT / ".cache")) / "packings"


def _draw_radii(spec: PackingSpec, rng: np.random.Generator) -> np.ndarray:
    s = (spec.radius_ratio - 1.0) / (spec.radius_ratio + 1.0)          # σ / mean
    # Eq. 2-1 with E[r³] = μ³(1 + 3 s²) for a Gaussian
    mean = ((1.0 - spec.porosity) * spec.volume
            / (spec.n_particles * 4.0 / 3.0 * np.pi * (1.0 + 3.0 * s * s))) ** (1.0 / 3.0)
    r = rng.normal(mean, s * mean, spec.n_particles)
    return np.clip(r, mean * (1 - 2 * s), mean * (1 + 2 * s))


def _random_points(spec: PackingSpec, rng: np.random.Generator, n: int) -> np.ndarray:
    if spec.shape == "sphere":
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1)[:, None]
        return v * spec.radius * rng.random(n)[:, None] ** (1.0 / 3.0)
    if spec.shape == "box":
        return (rng.random((n, 3)) - 0.5) * np.asarray(spec.size)
    phi = rng.random(n) * 2 * np.pi
    rho = spec.radius * np.sqrt(rng.random(n))
    z = (rng.random(n) - 0.5) * spec.height
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def _wall_push(spec: PackingSpec, x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """Displacement that puts every sphere back inside the rigid boundary; max wall overlap."""
    push = np.zeros_like(x)
    if spec.shape == "sphere":
        d = np.linalg.norm(x, axis=1)
        over = d + r - spec.radius
        out = over > 0
        push[out] = -x[out] / d[out, None] * over[out, None]
        return push, float(over.max(initial=0.0))
    if spec.shape == "box":
        half = 0.5 * np.asarray(spec.size)
        over_hi = x + r[:, None] - half
        over_lo = -half - (x - r[:, None])
        push = np.where(over_lo > 0, over_lo, 0.0) - np.where(over_hi > 0, over_hi, 0.0)
        return push, float(max(over_hi.max(initial=0), over_lo.max(initial=0)))
    rho = np.linalg.norm(x[:, :2], axis=1)
    over_r = rho + r - spec.radius
    out = over_r > 0
    push[out, :2] = -x[out, :2] / rho[out, None] * over_r[out, None]
    half = spec.height / 2
    over_top = x[:, 2] + r - half
    over_bot = -half - (x[:, 2] - r)
    push[:, 2] -= np.where(over_top > 0, over_top, 0.0)
    push[:, 2] += np.where(over_bot > 0, over_bot, 0.0)
    return push, float(max(over_r.max(initial=0), over_top.max(initial=0), over_bot.max(initial=0)))


def _relax(spec: PackingSpec, x: np.ndarray, r: np.ndarray, tol: float, max_iter: int) -> tuple[int, float]:
    """Jacobi overlap removal in place; returns iterations and the final max overlap / mean radius."""
    rmean = r.mean()
    reach = 2.0 * r.max()
    worst = np.inf
    for it in range(1, max_iter + 1):
        pairs = cKDTree(x).query_pairs(reach, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        dx = x[j] - x[i]
        d = np.linalg.norm(dx, axis=1)
        over = r[i] + r[j] - d
        hit = over > 0
        i, j, dx, d, over = i[hit], j[hit], dx[hit], d[hit], over[hit]
        n = dx / np.maximum(d, 1e-300)[:, None]
        disp = np.zeros_like(x)
        # heavier spheres move less: split each overlap in proportion to the other's volume
        wi = r[j] ** 3 / (r[i] ** 3 + r[j] ** 3)
        np.add.at(disp, i, -(0.55 * over * wi)[:, None] * n)
        np.add.at(disp, j, (0.55 * over * (1 - wi))[:, None] * n)
        x += disp
        push, wall = _wall_push(spec, x, r)
        x += push
        worst = max(over.max(initial=0.0), wall) / rmean
        if worst < tol:
            return it, worst
    return max_iter, worst


def _generate(spec: PackingSpec) -> Packing:
    rng = np.random.default_rng(spec.seed)
    r_final = _draw_radii(spec, rng)
    x = _random_points(spec, rng, spec.n_particles)
    n0 = 0.9                                              # initial porosity of the shrunk cloud
    stages = 12
    total = 0
    for k in range(1, stages + 1):
        nk = n0 + (spec.porosity - n0) * k / stages
        m = ((1.0 - nk) / (1.0 - spec.porosity)) ** (1.0 / 3.0)  # Eq. 2-2, relative to the final radii
        it, _ = _relax(spec, x, r_final * m, tol=0.05, max_iter=200)
        total += it
    r = r_final.copy()
    for _ in range(60):                                   # final equilibrium, shrinking when jammed
        it, worst = _relax(spec, x, r, tol=spec.overlap_tol, max_iter=400)
        total += it
        if worst < spec.overlap_tol:
            break
        r *= 0.995
    else:
        raise RuntimeError(f"packing did not reach overlap_tol={spec.overlap_tol} (max overlap {worst:.2e})")
    solid = np.sum(4.0 / 3.0 * np.pi * r ** 3)
    spheres = np.column_stack([x, r])
    return Packing(spheres, float(1.0 - solid / spec.volume), float(r.mean()), total)


def make_packing(spec: PackingSpec, use_cache: bool = True) -> Packing:
    """Packing for spec, read from the on-disk cache when it was made before with the same parameters."""
    fields = {k: v for k, v in asdict(spec).items() if not (k == "size" and v is None)}   # keys before boxes kept
    key = hashlib.sha256(json.dumps({**fields, "v": ALGORITHM_VERSION}, sort_keys=True)
                         .encode()).hexdigest()[:20]
    path = _cache_dir() / f"{spec.shape}-{spec.n_particles}-{key}.npz"
    if use_cache and path.exists():
        with np.load(path) as z:
            return Packing(z["spheres"], float(z["porosity"]), float(z["mean_radius"]), int(z["iterations"]))
    pk = _generate(spec)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, spheres=pk.spheres, porosity=pk.porosity, mean_radius=pk.mean_radius,
                 iterations=pk.iterations)
        os.replace(tmp, path)
    return pk


def pack_sphere(block_radius: float, n_particles: int, seed: int = 0, **kw) -> np.ndarray:
    """(N, 4) spheres filling a spherical block centred at the origin."""
    return make_packing(PackingSpec("sphere", block_radius, 0.0, n_particles, seed=seed, **kw)).spheres


def pack_cylinder(radius: float, height: float, n_particles: int, seed: int = 0, **kw) -> np.ndarray:
    """(N, 4) spheres filling a cylinder of axis z from -height/2 to height/2."""
    return make_packing(PackingSpec("cylinder", radius, height, n_particles, seed=seed, **kw)).spheres
