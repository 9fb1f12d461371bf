"""Rolling stiffness of the improved model (§6.5.1, Eqs. 6-6, 6-7) on YADE's built-in CohFrict moment law.

The reference resists the rotation θ of each particle in the global frame, M_r = −K_r θ, elastic up to a
limit rotation θ_lim and constant (perfectly plastic) beyond. Eq. 6-6 prints K_r = a·K_s·r, which is not a
rotational stiffness (N, not N·m/rad); we read it as Iwashita and Oda's form K_r = a·K_s·r² with a
dimensionless a, K_s the mean shear stiffness of the particle's initial bonds and r its radius.

Realisation without a C++ plugin: one fixed, unbounded "anchor" facet far above the specimen carries one
CohFrictPhys interaction per particle (Law2_ScGeom6D_CohFrictPhys_CohesionMoment, incremental form). Its
normal and shear springs are null, so only the moment law acts: with the anchor still, the relative rotation
is the particle's own rotation, the bending part (⊥ to the anchor normal ≈ z) and the twist part (∥ z) both
get K_r, so M = −K_r θ. The plastic cap of that law is maxRollPl·|F_n|: a vanishing, constant normal force
F₀ (kn·distance, 1e-20 N) sets maxRollPl = K_r θ_lim / F₀. The cap applies to the bending and the twist
parts separately (so |M| ≤ √2 K_r θ_lim when both are at their limit); the anchor's distance L makes the
normal change by less than |Δx|/L, 1e-4 rad for particles moving 1 m with L = 1e4 m.
The moment law is C++; Python touches the anchors only at set-up and when energies are sampled.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

ANCHOR_DISTANCE = 1e4      # m above the specimen: the anchor normal stays vertical
ANCHOR_FORCE = 1e-20       # N, the vanishing normal force that scales the plastic cap


class RollingResistance:
    """Per-particle rotational springs K_r (Eqs. 6-6, 6-7) attached to one anchor body."""

    def __init__(self, ids: np.ndarray, radius: np.ndarray, ks_mean: np.ndarray, a: float,
                 limit_deg: Optional[float]) -> None:
        """ids, radius, ks_mean: particles, their radii and the mean K_s of their bonds; a: Eq. 6-6's
        coefficient; limit_deg: θ_lim in degrees (None: elastic without limit)."""
        import yade
        from yade import O, utils
        self.ids = np.asarray(ids, int)
        self.kr = a * ks_mean * radius ** 2          # K_r per particle (also used for the critical time step)
        self.limit = None if limit_deg is None else math.radians(limit_deg)
        mat = O.materials.append(yade.CohFrictMat(young=1.0, density=1.0, label="rollingAnchor"))
        tri = [(0.0, 0.0, 0.0), (1e-3, 0.0, 0.0), (0.0, 1e-3, 0.0)]
        self.anchor = O.bodies.append(utils.facet(tri, fixed=True, material=mat))
        body = O.bodies[self.anchor]
        body.bounded = False               # never seen by the collider
        self.inters = []
        pos = [O.bodies[int(i)].state.pos for i in self.ids]
        top = max(p[2] for p in pos)
        centre = np.mean(np.array([tuple(p) for p in pos]), axis=0)
        for i, p, r, kr in zip(self.ids.tolist(), pos, radius.tolist(), self.kr.tolist()):
            # the facet-sphere geometry is created only for an overlap (and a normal needs the centre off
            # the plane): create it just under the particle, move the anchor away afterwards
            body.state.pos = (p[0], p[1], p[2] - 0.5 * r)
            I = utils.createInteraction(self.anchor, i)
            distance = ANCHOR_DISTANCE + top - p[2]
            kn = ANCHOR_FORCE / distance
            I.phys = yade.CohFrictPhys(
                kn=kn, ks=0.0, kr=kr, ktw=kr, tangensOfFrictionAngle=0.0, normalAdhesion=1e30,
                shearAdhesion=0.0, fragile=False, cohesionBroken=False, momentRotationLaw=True,
                maxRollPl=-1.0 if self.limit is None else kr * self.limit / ANCHOR_FORCE,
                maxTwistPl=-1.0 if self.limit is None else kr * self.limit / ANCHOR_FORCE)
            self.inters.append(I)
        body.state.pos = (float(centre[0]), float(centre[1]), top + ANCHOR_DISTANCE)

    @staticmethod
    def law():
        """The moment law to add to the InteractionLoop (incremental form: needed for the plastic cap)."""
        import yade
        return yade.Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, label="rollingLaw")

    def strain_energy(self) -> float:
        """Elastic energy of the rotational springs, Σ ½ |M|²/K_r."""
        e = 0.0
        for I in self.inters:
            p = I.phys
            if p.kr > 0:
                e += 0.5 * (p.moment_bending.squaredNorm() + p.moment_twist.squaredNorm()) / p.kr
        return e

    @staticmethod
    def plastic_dissipation() -> float:
        """Work dissipated beyond θ_lim (YADE's bendingDissip + twistDissip of the moment law)."""
        from yade import O
        keys = O.energy.keys()
        return float(sum(O.energy[k] for k in ("bendingDissip", "twistDissip") if k in keys))
