"""Elastic half-space ground (§4.2): a Python engine with Richart's spring-dashpot under each particle.

The ground is the plane z = 0 of the local impact frame (normal +z). A particle i whose sphere penetrates it,
δ_i = r_i − z_i > 0, gets a normal and a tangential spring-dashpot of a rigid disk of its radius r₀ on an
elastic half-space (Eqs. 4-1, 4-2): k_n = 4 G r₀/(1−ν), k_s = 32(1−ν)/(7−8ν) G r₀, c_n = 3.4 r₀² √(ρG)/(1−ν),
c_s = 18.4(1−ν)/(7−8ν) r₀² √(ρG). No pull: the normal force is max(0, k_n δ + c_n δ̇). No coupling between
particles. The tangential force acts at the particle's centre (no torque on the particle: a bonded block still
turns through the lever arms between its particles); with `friction` set it is limited to friction·F_n.

Cost: a C++ bounding box (utils.aabbExtrema) says whether any particle is near the ground; only then are the
positions of the particles within reach read in bulk (utils.coordsAndDisplacements with a box); velocities
come from the position difference of consecutive steps (exactly the leapfrog mid-step velocity), and Python
touches only the particles in contact (forces via O.forces.addF).
"""
from __future__ import annotations

import math

import numpy as np

from .params import Ground


def richart_constants(g: Ground, r0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """k_n, k_s, c_n, c_s of Eqs. 4-1, 4-2 for disks of radii r0."""
    G, nu = g.shear_modulus, g.poisson
    root = math.sqrt(g.density * G)
    kn = 4.0 * G * r0 / (1.0 - nu)
    ks = 32.0 * (1.0 - nu) / (7.0 - 8.0 * nu) * G * r0
    cn = 3.4 * r0 ** 2 * root / (1.0 - nu)
    cs = 18.4 * (1.0 - nu) / (7.0 - 8.0 * nu) * r0 ** 2 * root
    return kn, ks, cn, cs


class GroundEngine:
    """Holds the per-particle ground springs; `step()` is called by a PyRunner every step."""

    def __init__(self, ground: Ground, ids: np.ndarray, radius: np.ndarray, dt: float, v_max: float) -> None:
        """v_max: a bound on any particle's speed (the near-ground zone is 3 steps at v_max deep)."""
        from yade import O, Vector3, utils
        if not np.array_equal(ids, np.arange(len(ids))):
            raise ValueError("GroundEngine needs the particles to be bodies 0..N-1 and nothing else")
        self.g = ground
        self.r = radius
        self.kn, self.ks, self.cn, self.cs = richart_constants(ground, radius)
        self.dt = dt
        self.reach = float(radius.max() + 3.0 * v_max * dt)
        self._utils = utils
        # refPos.x = id lets a filtered bulk read (coordsAndDisplacements) tell which bodies it returned
        for i in ids.tolist():
            O.bodies[i].state.refPos = Vector3(i, 0, 0)
        n = len(ids)
        self.prev = np.zeros((n, 3))          # positions of the previous step, valid where `near`
        self.near = np.zeros(n, bool)
        self.u_t = np.zeros((n, 2))          # tangential spring elongation (incremental)
        self.f_dash = np.zeros((n, 3))        # dashpot forces applied in the previous step (for E_D)
        self.contact = np.zeros(n, bool)
        self.strain = 0.0                     # E_S of the ground springs now
        self.damping = 0.0                    # E_D, Eq. 4-7
        self.friction = 0.0                   # E_F of ground slip (only with a Coulomb limit)
        self.n_contacts = 0
        self.ever_touched = False
        self.last_contact_time = -np.inf
        self.first_contact_time = np.inf
        self.max_normal_stress = 0.0          # max over particles of F_n / (π r²)
        self.total_force = 0.0                # Σ F_n now
        self.impulse = 0.0                    # ∫ Σ F_n dt: the momentum the ground has given the block
        self.peak_total_force = 0.0

    def _read_near(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids and positions of the particles whose centre is within `reach` of the ground."""
        u = self._utils
        if u.aabbExtrema()[0][2] > self.reach:
            return np.zeros(0, int), np.zeros((0, 3))
        box = ((-1e30, -1e30, -1e30), (1e30, 1e30, self.reach))
        xs, dxs = u.coordsAndDisplacements(0, box)
        ids = np.rint(np.subtract(xs, dxs)).astype(int)
        x = np.column_stack([xs, u.coordsAndDisplacements(1, box)[0], u.coordsAndDisplacements(2, box)[0]])
        return ids, x

    def _release(self, mask: np.ndarray) -> None:
        """Particles that lost grip: the tangential spring's energy stays in the ground."""
        if mask.any():
            self.damping += float(np.sum(0.5 * self.ks[mask, None] * self.u_t[mask] ** 2))
            self.u_t[mask] = 0.0

    def step(self) -> None:
        from yade import O, Vector3
        ids, x = self._read_near()
        # a particle entering the zone cannot touch before its next step: its first read sets prev
        fresh = ~self.near[ids]
        self.prev[ids[fresh]] = x[fresh]
        dx = x - self.prev[ids]
        self.prev[ids] = x
        self.near[:] = False
        self.near[ids] = True
        # work of last step's dashpot forces over the displacement they acted on (Eq. 4-7)
        if self.n_contacts:
            self.damping -= float(np.sum(self.f_dash[ids] * dx))
            self.f_dash[:] = 0.0
        pen = self.r[ids] - x[:, 2]
        hit = pen > 0
        idx, d, dxc = ids[hit], pen[hit], dx[hit]
        dt = self.dt
        kn, ks, cn, cs = self.kn[idx], self.ks[idx], self.cn[idx], self.cs[idx]
        f_spring_n = kn * d
        fn = np.maximum(0.0, f_spring_n + cn * (-dxc[:, 2] / dt))     # no pull at separation
        active = np.zeros_like(self.contact)
        active[idx[fn > 0]] = True
        self._release(self.contact & ~active)
        self.contact = active
        self.n_contacts = int(active.sum())
        if not len(idx):
            self.strain = 0.0
            self.total_force = 0.0
            return
        if self.n_contacts:
            self.ever_touched = True
            self.first_contact_time = min(self.first_contact_time, O.time)
            self.last_contact_time = O.time
        grip = (fn > 0)[:, None]
        vt = dxc[:, :2] / dt * grip
        self.u_t[idx] += dxc[:, :2] * grip
        f_spring_t = -ks[:, None] * self.u_t[idx]
        if self.g.friction is not None:
            lim = self.g.friction * fn
            mag = np.linalg.norm(f_spring_t, axis=1)
            slip = mag > lim
            if slip.any():
                f_new = f_spring_t[slip] * (lim[slip] / mag[slip])[:, None]
                du = self.u_t[idx[slip]] + f_new / ks[slip, None]
                self.friction += float(np.sum(np.linalg.norm(du, axis=1) * lim[slip]))
                self.u_t[idx[slip]] = -f_new / ks[slip, None]
                f_spring_t[slip] = f_new
        f_dash_t = -cs[:, None] * vt
        ft = f_spring_t + f_dash_t
        self.f_dash[idx, 2] = fn - f_spring_n
        self.f_dash[idx, :2] = f_dash_t
        self.strain = float(np.sum(0.5 * kn * d * d) + np.sum(0.5 * ks[:, None] * self.u_t[idx] ** 2))
        self.total_force = float(fn.sum())
        self.impulse += self.total_force * dt
        self.peak_total_force = max(self.peak_total_force, self.total_force)
        self.max_normal_stress = max(self.max_normal_stress, float(np.max(fn / (math.pi * self.r[idx] ** 2))))
        addF = O.forces.addF
        on = fn > 0
        for i, fx, fy, fz in zip(idx[on].tolist(), ft[on, 0].tolist(), ft[on, 1].tolist(), fn[on].tolist()):
            addF(i, Vector3(fx, fy, fz))
