"""Confinement of a cylindrical specimen (axis z through the origin) for triaxial scenes (§3.3.1, §3.3.2).

Membrane: the boundary particles are the outermost particle of each cell of a pipe-like cell grid, cells
of axial and circumferential size = the smallest sphere diameter (at the specimen radius), inner radius =
specimen radius − depth × the largest diameter (depth = 2 in the reference), no outer limit (the specimen may bulge). They are
re-identified every `interval` steps; between identifications each carries the radial inward force
F_i = π R_i² · A_b / Σ_j π R_j² · p (Eq. 3-4), A_b = 2π R H the initial lateral area, so Σ F_i = p·A_b.
The forces are YADE permanent forces (O.forces.setPermF), re-aimed at the particles' current radial
direction every `update` steps (default 10: a particle turns by far less than a degree in that time) —
a Python loop over the boundary particles every step would cost several times the DEM step itself.

RigidSleeve: the comparison boundary, a rigid cylindrical wall whose radius is servo-controlled so that
the mean wall pressure is p; particles crossing it are pushed back by a linear spring of the stiffness a
bond of the same particle would have (K_n = π E_c D/4, D = 2 R_i).

Both are callables run by a YADE PyRunner every `period` steps (`install`); positions are read in bulk
from cached State objects, forces applied on the boundary particles only.
"""
from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np

#: engines reachable from PyRunner commands (they run in YADE's __main__ namespace)
ACTIVE: dict[int, object] = {}


def _states(ids: Sequence[int]):
    from yade import O
    return [O.bodies[int(i)].state for i in ids]


def boundary_cells(pos: np.ndarray, radius: float, d_min: float, d_max: float,
                   depth: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Cell index of each particle centre in the pipe grid, and the mask of particles inside the pipe
    (radial distance >= radius - depth * d_max; the reference: "several times (twice used in the code)")."""
    rho = np.hypot(pos[:, 0], pos[:, 1])
    inside = rho >= radius - depth * d_max
    n_theta = max(3, int(math.floor(2.0 * math.pi * radius / d_min)))
    it = np.floor((np.arctan2(pos[:, 1], pos[:, 0]) + math.pi) / (2.0 * math.pi) * n_theta).astype(np.int64)
    it = np.minimum(it, n_theta - 1)
    iz = np.floor(pos[:, 2] / d_min).astype(np.int64)
    return iz * n_theta + it, inside


def outermost_per_cell(pos: np.ndarray, radius: float, d_min: float, d_max: float,
                       depth: float = 2.0) -> np.ndarray:
    """Indices (into pos) of the boundary particles: in each occupied cell the one of largest radial distance."""
    cell, inside = boundary_cells(pos, radius, d_min, d_max, depth)
    cand = np.flatnonzero(inside)
    if cand.size == 0:
        return cand
    rho = np.hypot(pos[cand, 0], pos[cand, 1])
    order = np.lexsort((rho, cell[cand]))              # by cell, then radial distance ascending
    c_sorted = cell[cand][order]
    last = np.r_[c_sorted[1:] != c_sorted[:-1], True]   # last of each cell = outermost
    return np.sort(cand[order[last]])


class Membrane:
    """Membrane boundary of §3.3.1 for the particles `ids` (body ids) of a specimen of radius R, height H."""

    def __init__(self, ids: Sequence[int], radii: np.ndarray, radius: float, height: float, pressure: float,
                 interval: int = 100, update: int = 10, depth: float = 2.0):
        if pressure < 0:
            raise ValueError(f"pressure = {pressure} must be >= 0 (Pa)")
        if interval < 1:
            raise ValueError(f"interval = {interval} must be >= 1 step")
        if update < 1:
            raise ValueError(f"update = {update} must be >= 1 step")
        if depth <= 0.0:
            raise ValueError(f"depth = {depth} must be > 0 (pipe thickness in largest diameters)")
        self.depth = float(depth)
        self.ids = np.asarray(ids, dtype=np.int64)
        self.radii = np.asarray(radii, float)
        self.radius, self.height = float(radius), float(height)
        self.d_min, self.d_max = 2.0 * self.radii.min(), 2.0 * self.radii.max()
        self.area = 2.0 * math.pi * self.radius * self.height          # A_b, initial lateral area
        self.pressure = float(pressure)
        self.set_interval(interval, update)
        self._states = _states(self.ids)
        self._calls = 0
        self._applied = np.empty(0, np.int64)                          # body ids carrying a force now
        self.boundary = np.empty(0, np.int64)                           # indices into ids
        self.identifications = 0

    def set_interval(self, interval: int, update: int = 10) -> None:
        """Re-identify every `interval` steps, re-aim the forces every min(update, interval) steps."""
        self.period = max(1, min(int(update), int(interval)))
        self.interval = int(interval)
        self._every = max(1, int(round(self.interval / self.period)))

    def positions(self, idx: Optional[np.ndarray] = None) -> np.ndarray:
        st = self._states if idx is None else [self._states[i] for i in idx]
        return np.array([tuple(s.pos) for s in st]).reshape(-1, 3)

    def identify(self) -> np.ndarray:
        self.boundary = outermost_per_cell(self.positions(), self.radius, self.d_min, self.d_max, self.depth)
        self.identifications += 1
        return self.boundary

    def force_magnitudes(self) -> np.ndarray:
        """|F_i| of Eq. 3-4 on the current boundary particles."""
        w = math.pi * self.radii[self.boundary] ** 2
        return w * self.area / w.sum() * self.pressure

    def forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Body ids and force vectors (radial, inward) on the boundary particles now."""
        pos = self.positions(self.boundary)
        rho = np.hypot(pos[:, 0], pos[:, 1])
        n = np.zeros_like(pos)
        n[:, :2] = -pos[:, :2] / np.where(rho > 0, rho, 1.0)[:, None]
        return self.ids[self.boundary], n * self.force_magnitudes()[:, None]

    def particle_pressure(self) -> np.ndarray:
        """F_i / (π R_i²) on each boundary particle (Fig. 3-7 a): the same value p·A_b/Σπ R_j² for all."""
        return self.force_magnitudes() / (math.pi * self.radii[self.boundary] ** 2)

    def __call__(self) -> None:
        from yade import O
        if self._calls % self._every == 0 or self.boundary.size == 0:
            self.identify()
        self._calls += 1
        bid, f = self.forces() if self.pressure > 0 else (np.empty(0, np.int64), np.empty((0, 3)))
        setf = O.forces.setPermF
        for i in np.setdiff1d(self._applied, bid).tolist():        # left the boundary: release
            setf(i, (0.0, 0.0, 0.0))
        for i, fi in zip(bid.tolist(), f.tolist()):
            setf(i, tuple(fi))
        self._applied = bid


class RigidSleeve:
    """Rigid cylindrical wall, radius servo-controlled to a mean wall pressure p (§3.3.2, for comparison)."""

    def __init__(self, ids: Sequence[int], radii: np.ndarray, young_c: float, radius: float,
                 height: Callable[[], float], pressure: float, gain: float = 0.2):
        if pressure < 0:
            raise ValueError(f"pressure = {pressure} must be >= 0 (Pa)")
        self.ids = np.asarray(ids, dtype=np.int64)
        self.radii = np.asarray(radii, float)
        self.k = math.pi * young_c * (2.0 * self.radii) / 4.0          # Eq. 3-6 with D = 2 R_i
        self.wall_radius = float(radius)
        self.height = height                                              # current specimen height
        self.pressure, self.gain = float(pressure), float(gain)
        self._states = _states(self.ids)
        self.last_force = np.zeros(len(self.ids))                        # |F_i| of the last step

    def stiffness(self) -> np.ndarray:
        """Spring stiffness the wall may add to each particle (for the critical time step)."""
        return self.k

    def mean_pressure(self) -> float:
        return float(self.last_force.sum() / (2.0 * math.pi * self.wall_radius * self.height()))

    def particle_pressure(self, idx: np.ndarray) -> np.ndarray:
        """F_i / (π R_i²) on particles idx (indices into ids) — Fig. 3-7 b, same normalisation as the membrane."""
        return self.last_force[idx] / (math.pi * self.radii[idx] ** 2)

    def __call__(self) -> None:
        from yade import O
        pos = np.array([tuple(s.pos) for s in self._states])
        rho = np.hypot(pos[:, 0], pos[:, 1])
        over = rho + self.radii - self.wall_radius
        hit = np.flatnonzero(over > 0)
        mag = np.zeros(len(self.ids))
        mag[hit] = self.k[hit] * over[hit]
        self.last_force = mag
        # servo: move the wall by a fraction of the displacement that would restore the mean pressure
        target = self.pressure * 2.0 * math.pi * self.wall_radius * self.height()
        k_act = self.k[hit].sum() if hit.size else self.k.mean()
        self.wall_radius += self.gain * (mag.sum() - target) / k_act
        if hit.size == 0:
            return
        f = np.zeros((hit.size, 3))
        f[:, :2] = -pos[hit, :2] / rho[hit, None] * mag[hit, None]
        add = O.forces.addF
        for i, fi in zip(self.ids[hit].tolist(), f.tolist()):
            add(i, fi)


def install(engine, add_engine: Callable) -> object:
    """Run `engine` every step through a PyRunner inserted with add_engine (e.g. Specimen.add_engine)."""
    import yade
    key = id(engine)
    ACTIVE[key] = engine
    runner = yade.PyRunner(iterPeriod=int(getattr(engine, "period", 1)), initRun=True, command=f"import rockdem.membrane as _m; _m.ACTIVE[{key}]()")
    add_engine(runner)
    return runner
