"""Elastic half-space ground (§4.2): a Python engine with Richart's spring-dashpot under each particle.

The ground is the plane z = 0 of the local impact frame (normal +z). A particle i whose sphere penetrates it,
δ_i = r_i − z_i > 0, gets a normal and a tangential spring-dashpot of a rigid disk of its radius r₀ on an
elastic half-space (Eqs. 4-1, 4-2): k_n = 4 G r₀/(1−ν), k_s = 32(1−ν)/(7−8ν) G r₀, c_n = 3.4 r₀² √(ρG)/(1−ν),
c_s = 18.4(1−ν)/(7−8ν) r₀² √(ρG). No pull: the normal force is max(0, k_n δ + c_n δ̇). No coupling between
particles. By default the tangential force acts at the particle's centre, as in the reference's equations of
motion (no torque on the particle: a bonded block still turns through the lever arms between its particles);
`tangential_at = "contact"` applies it at the contact point with its moment. With `friction` set it is
limited to friction·F_n (Coulomb slip, its work in E_F).

The ground acts on every particle that penetrates the half-space, however deep: a soft ground under a fast
block deforms by several particle radii (about 5 cm for a 0.1 m block at 60 m/s on 0.1 GPa), so a sphere can
lie wholly below z = 0.

Cost: YADE's collider finds the particles entering the ground in C++. A wall at z = 0 with a null-stiffness,
frictionless material (Law2_ScGeom_FrictPhys_CundallStrack, which erases the contact once the sphere leaves)
has a real interaction exactly with the spheres crossing z = 0; a sphere can reach z < −r only by crossing
it (a step moves a particle by far less than its radius), so the engine keeps the particles that penetrated
in the previous step and each step touches only those and the crossing ones: position and velocity (the
leapfrog mid-step velocity, whose ·Δt is the step's displacement) and one O.forces.addF each.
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

    def __init__(self, ground: Ground, ids: np.ndarray, radius: np.ndarray, dt: float) -> None:
        """ids, radius: the particles (body ids and radii); dt: the time step."""
        import yade
        from yade import O, utils
        n = int(np.max(ids)) + 1
        self.g = ground
        self.r = np.zeros(n)
        self.r[ids] = radius
        self.kn, self.ks, self.cn, self.cs = richart_constants(ground, self.r)
        self.inv_area = np.zeros(n)                                   # 1/(π r²), for the contact stress
        self.inv_area[ids] = 1.0 / (math.pi * np.asarray(radius) ** 2)
        self.dt = dt
        # the contact detector: null stiffness (1e-30 Pa, energies ~1e-40 J), no friction
        mat = O.materials.append(yade.FrictMat(young=1e-30, poisson=0.3, frictionAngle=0.0, density=1.0,
                                               label="groundDetector"))
        self.wall = O.bodies.append(utils.wall(0.0, axis=2, sense=1, material=mat))
        self._O, self._Vector3 = O, yade.Vector3
        self.u_t = np.zeros((n, 2))           # tangential spring elongation (incremental)
        self.f_dash = np.zeros((n, 3))        # dashpot forces applied in the previous step (for E_D)
        self.active = np.zeros(0, np.intp)    # particles with a ground force in the previous step
        self.inside = np.zeros(0, np.intp)    # particles penetrating the ground in the previous step
        self.max_penetration = 0.0            # deepest δ = r − z of any particle so far, m
        self._flag = np.zeros(n, bool)        # scratch: membership of `active`
        self.strain = 0.0                     # E_S of the ground springs now
        self.damping = 0.0                    # E_D, Eq. 4-7
        self.friction = 0.0                   # E_F of ground slip (only with a Coulomb limit)
        self.n_contacts = 0
        self.ever_touched = False
        self.last_contact_time = -np.inf
        self.first_contact_time = np.inf
        self.max_normal_stress = 0.0          # max over particles of F_n / (π r²)
        self.total_force = 0.0                # Σ F_n now
        self.peak_total_force = 0.0
        self.impulse = 0.0                    # ∫ Σ F_n dt: the momentum the ground has given the block


    def _release(self, ids: np.ndarray) -> None:
        """Particles that lost grip: the tangential spring's energy stays in the ground."""
        if len(ids):
            self.damping += float(np.sum(0.5 * self.ks[ids, None] * self.u_t[ids] ** 2))
            self.u_t[ids] = 0.0

    def step(self) -> None:
        O = self._O
        wall = self.wall
        touching = [I.id1 + I.id2 - wall for I in O.interactions.withBody(wall)]
        if not touching and not len(self.inside) and not len(self.active):
            return
        prev, prev_inside = self.active, self.inside
        # candidates: the particles crossing z = 0 now, those inside the ground or with a ground force in the
        # previous step (a particle below z = −r has no wall interaction but is still in the ground)
        need = list(dict.fromkeys(touching + self.inside.tolist() + prev.tolist()))   # unique, in order
        bodies = O.bodies
        states = [bodies[i].state for i in need]
        v = np.array([tuple(st.vel) for st in states]).reshape(-1, 3)
        need = np.array(need, np.intp)
        z = np.array([st.pos[2] for st in states])
        at_contact = self.g.tangential_at == "contact"
        if at_contact:
            # the contact point lies at the ground surface below the centre, arm (0, 0, −z): it moves with
            # v + ω × arm = (v_x − z ω_y, v_y + z ω_x, v_z)
            w = np.array([tuple(st.angVel) for st in states]).reshape(-1, 3)
            v = v.copy()
            v[:, 0] -= z * w[:, 1]
            v[:, 1] += z * w[:, 0]
        dt = self.dt
        # work of last step's dashpot forces over this step's displacement v·Δt (Eq. 4-7)
        if len(prev):
            self.damping -= float(np.sum(self.f_dash[need] * v)) * dt
            self.f_dash[prev] = 0.0
        depth = self.r[need] - z
        inside = depth > 0
        idx = need[inside]
        self.inside = idx
        k = len(idx)
        d = depth[inside]
        vc = v[inside]
        if k:
            self.max_penetration = max(self.max_penetration, float(d.max()))
        kn, ks, cn, cs = self.kn[idx], self.ks[idx], self.cn[idx], self.cs[idx]
        f_spring_n = kn * d
        fn = np.maximum(0.0, f_spring_n - cn * vc[:, 2])                 # no pull at separation
        grip = fn > 0
        active = idx[grip]
        # the tangential spring is forgotten when grip is lost, or (history "contact") only on leaving
        keep, held = (active, prev) if self.g.tangential_history == "grip" else (idx, prev_inside)
        flag = self._flag
        flag[keep] = True
        self._release(held[~flag[held]])
        flag[keep] = False
        self.active = active
        self.n_contacts = len(active)
        if not k:
            self.strain = 0.0
            self.total_force = 0.0
            return
        if self.n_contacts:
            self.ever_touched = True
            self.first_contact_time = min(self.first_contact_time, O.time)
            self.last_contact_time = O.time
        vt = vc[:, :2] * grip[:, None]
        self.u_t[idx] += vt * dt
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
        self.max_normal_stress = max(self.max_normal_stress, float(np.max(fn * self.inv_area[idx])))
        addF, vec = O.forces.addF, self._Vector3
        for i, fx, fy, fz in zip(active.tolist(), ft[grip, 0].tolist(), ft[grip, 1].tolist(), fn[grip].tolist()):
            addF(i, vec(fx, fy, fz))
        if at_contact:
            # moment of the tangential force about the centre: (0, 0, −z) × (F_x, F_y, 0) = (z F_y, −z F_x, 0)
            zc = (self.r[idx] - d)[grip]
            addT = O.forces.addT
            for i, mx, my in zip(active.tolist(), (zc * ft[grip, 1]).tolist(), (-zc * ft[grip, 0]).tolist()):
                addT(i, vec(mx, my, 0.0))
