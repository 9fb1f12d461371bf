"""A bonded-sphere specimen in YADE: bodies, engines and the cohesive-frictional bonds (§2.3).

How the reference's contact law is realised on YADE 2023.02a's built-in C++ laws (no plugin can be built):

- Bonds are JCFpmPhys interactions run by Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM. They are created in
  one bonding step for every pair closer than interaction_range·(R_A+R_B) (Ig2 interactionDetectionFactor and
  Bo1 aabbEnlargeFactor set for that step only). The law stores the penetration at creation as initD, so the
  force is F_n = K_n(D_eq − d) with D_eq the centre distance at bonding (Eq. 2-3): no initial stress, also
  for gap bonds. Per bond, from Python, once: K_n = π E_c D_eq / 4 (Eq. 3-6), K_s = (K_s/K_n)·K_n,
  FnMax = T·A_c and FsMax = c·A_c with A_c = π((R_A+R_B)/2)² (Eq. 2-14), tanFrictionAngle = tan φ;
  with Weibull disorder (Eq. 6-8) T, c, φ are drawn per bond.
- Tension cut-off: the law breaks a bond when its tensile force exceeds FnMax = T·A_c and erases it.
- Shear: incremental shear force rotated with the contact plane, Coulomb limit FsMax + F_n tan φ =
  c·A_c + F_n tan φ (Eq. 2-15; in tension F_n < 0 lowers it, so the tensile strength is min(T, c/tan φ)).
- After failure: a failed bond in tension is erased; a bond that fails in shear while compressed keeps the
  peak friction in JCFpm, so BondWatcher (run every step, it only reads the law's crack counter) erases it
  the step after it failed. Any pair that touches again (d < R_A+R_B) becomes a new frictional contact:
  FrictPhys with Law2_ScGeom_FrictPhys_CundallStrack, friction angle φ_r = residual_ratio·φ (the material's
  frictionAngle), K_n = 2E'R_AR_B/(R_A+R_B) with E' = πE_c/2 (equal to π E_c D_eq/4 for equal radii and
  D_eq = R_A+R_B), K_s = (K_s/K_n)·K_n. YADE tracks its elastic energy and friction dissipation in C++.
- Rolling stiffness (§6.5.1, Eqs. 6-6, 6-7), when micro.rolling_a > 0: a rotational spring per particle on
  CohFrict's moment law, see rockdem/rolling.py.
- No post-peak softening branch by default: YADE's laws have none; the reference (Fig. 2-7) used one. Breakage
  is brittle; Specimen.soften() adds a linear tension-softening branch from Python (rockdem/softening.py) to
  measure what that choice changes.
- Pre-existing fractures (§4.3.4): bonds crossing a fracture disc are broken from the start: without aperture
  they are erased and the touching pairs become FrictPhys contacts with the fracture's φ (20° by default;
  pairs that touch only later get φ_r). An aperture shortens D_eq (initD of a non-cohesive JCFpm contact
  shifted), which needs neverErase so that the open contact survives until it closes; then every broken bond
  stays a JCFpm contact, BondWatcher sets φ_r on it, and its sliding friction is not in the energy balance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .fragments import Fragment, find_fragments, fragment_labels, largest_fragments
from .params import Micro
from .rolling import RollingResistance
from .softening import TensionSoftening


def run_steps(n: int) -> None:
    """n time steps in the calling thread: YADE's O.run(n, True) costs 15-60 ms per call waiting for its worker
    thread (measured here), O.step() runs the same moveToNextTimeStep without it."""
    from yade import O
    step = O.step
    for _ in range(int(n)):
        step()


@dataclass
class FractureDisc:
    """Planar circular fracture (§4.3.4): centre, unit normal, radius (m), aperture (fraction of D_eq)."""
    centre: Sequence[float]
    normal: Sequence[float]
    radius: float
    aperture: float = 0.0
    friction_deg: float = 20.0


def weibull_factors(rng: np.random.Generator, k: Optional[float], n: int) -> np.ndarray:
    """Multipliers with mean 1 drawn from a Weibull law of shape k (Eq. 6-8; the scale makes c0 the mean)."""
    if k is None:
        return np.ones(n)
    return rng.weibull(k, n) / math.gamma(1.0 + 1.0 / k)


def bonds_crossing(pos: np.ndarray, pairs: np.ndarray, disc: FractureDisc) -> np.ndarray:
    """Mask of the bonds (pairs of particle indices) whose centre segment crosses the fracture disc."""
    nrm = np.asarray(disc.normal, float)
    nrm = nrm / np.linalg.norm(nrm)
    c = np.asarray(disc.centre, float)
    sa = (pos[pairs[:, 0]] - c) @ nrm
    sb = (pos[pairs[:, 1]] - c) @ nrm
    cross = sa * sb < 0
    t = np.where(cross, sa / np.where(cross, sa - sb, 1.0), 0.0)
    hit = pos[pairs[:, 0]] + t[:, None] * (pos[pairs[:, 1]] - pos[pairs[:, 0]])
    return cross & (np.linalg.norm(hit - c, axis=1) <= disc.radius)


@dataclass
class Specimen:
    micro: Micro
    ids: np.ndarray
    law: object
    newton: object
    n_bonds_initial: int
    neverErase: bool
    watcher: object = None
    rolling: Optional[RollingResistance] = None
    softening: Optional[TensionSoftening] = None
    hooks: list = field(default_factory=list)
    crack_history: list = field(default_factory=list)   # (time, tensile, shear) at every change
    _seen_shear: int = 0
    _seen_tens: int = 0
    _bond_keys: list = field(default_factory=list)
    _tan_residual: float = 0.0
    _fracture_friction: list = field(default_factory=list)   # ((id1, id2), tan φ) to set after the 1st step
    _clusters: Optional[tuple] = None     # (crack count, fragment label per particle, masses) of the last look

    # ---------------------------------------------------------------- construction
    @classmethod
    def build(cls, spheres: np.ndarray, micro: Micro, seed: int = 0, damping: float = 0.0,
              fractures: Sequence[FractureDisc] = (), velocity: Sequence[float] = (0, 0, 0)) -> "Specimen":
        """Reset YADE's scene, add the particles, bond them and set up the engines.

        Every particle starts with `velocity`. Walls, boxes and facets added later interact with the
        particles through FrictPhys and Law2_ScGeom_FrictPhys_CundallStrack.
        """
        import yade
        from yade import O, utils

        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping = {damping!r} is outside the allowed range [0, 1)")
        O.reset()
        phi_r = math.radians(micro.friction_deg * micro.residual_ratio)
        mat = O.materials.append(yade.JCFpmMat(
            young=math.pi * micro.young_c / 2.0, poisson=micro.ks_kn, density=micro.density,
            frictionAngle=phi_r, residualFrictionAngle=math.degrees(phi_r),
            tensileStrength=1e30, cohesion=1e30, label="rock"))
        ids = np.array(O.bodies.append([utils.sphere(tuple(s[:3]), float(s[3]), material=mat)
                                        for s in spheres]))
        for i in ids:
            O.bodies[int(i)].state.vel = tuple(velocity)

        rng_range = micro.interaction_range
        bo = yade.Bo1_Sphere_Aabb(aabbEnlargeFactor=rng_range)
        ig = yade.Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=rng_range)
        never_erase = any(f.aperture > 0 for f in fractures)
        law = yade.Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(neverErase=never_erase, label="bondLaw")
        newton = yade.NewtonIntegrator(damping=damping, label="newton")
        rolling = micro.rolling_a > 0
        # the rolling anchors are facets: their geometry must carry rotations (ScGeom6D)
        ig_facet = yade.Ig2_Facet_Sphere_ScGeom6D() if rolling else yade.Ig2_Facet_Sphere_ScGeom()
        laws = [law, yade.Law2_ScGeom_FrictPhys_CundallStrack()] + ([RollingResistance.law()] if rolling else [])
        O.engines = [
            yade.ForceResetter(),
            yade.InsertionSortCollider([bo, yade.Bo1_Facet_Aabb(), yade.Bo1_Box_Aabb(), yade.Bo1_Wall_Aabb()],
                                       label="collider"),
            yade.InteractionLoop(
                [ig, ig_facet, yade.Ig2_Box_Sphere_ScGeom(), yade.Ig2_Wall_Sphere_ScGeom()],
                [yade.Ip2_JCFpmMat_JCFpmMat_JCFpmPhys()], laws, label="interactionLoop"),
            newton,
        ]
        O.dt = 1e-12
        newton.dead = True                      # the bonding step creates interactions, moves nothing
        O.step()
        newton.dead = False
        bo.aabbEnlargeFactor = 1.0
        ig.interactionDetectionFactor = 1.0
        O.engines[2].physDispatcher.functors = [yade.Ip2_FrictMat_FrictMat_FrictPhys()]

        spec = cls(micro, ids, law, newton, 0, never_erase, _tan_residual=math.tan(phi_r))
        ks_mean = spec._set_bond_parameters(np.random.default_rng(seed), fractures)
        if rolling:
            rad = np.array([O.bodies[int(i)].shape.radius for i in ids])
            spec.rolling = RollingResistance(ids, rad, ks_mean, micro.rolling_a, micro.rolling_limit_deg)
        # one PyRunner per step runs every Python hook; its command is a bare call (compiled each step)
        import __main__
        __main__._rockdem_step = spec._run_hooks
        spec.hooks = [spec.watch]
        spec.watcher = yade.PyRunner(iterPeriod=1, command="_rockdem_step()", label="pythonHooks")
        O.engines = O.engines[:3] + [spec.watcher] + O.engines[3:]
        return spec

    def _run_hooks(self) -> None:
        if self._fracture_friction:
            self._set_fracture_friction()
        for h in self.hooks:
            h()

    def _set_fracture_friction(self) -> None:
        from yade import O
        for (a, b), tan_phi in self._fracture_friction:
            if O.interactions.has(a, b) and O.interactions[a, b].isReal:
                O.interactions[a, b].phys.tangensOfFrictionAngle = tan_phi
        self._fracture_friction = []

    def add_hook(self, fn) -> None:
        """Run fn every step after the contact laws and before NewtonIntegrator (forces go in there)."""
        self.hooks.append(fn)

    def _set_bond_parameters(self, rng: np.random.Generator, fractures: Sequence[FractureDisc]) -> np.ndarray:
        """Set every bond's stiffness and strengths; returns the mean K_s of each particle's bonds."""
        from yade import O
        m = self.micro
        inters = [i for i in O.interactions if i.isReal]
        n = len(inters)
        pairs = np.array([(i.id1, i.id2) for i in inters], int).reshape(-1, 2)
        pos = np.array([O.bodies[int(b)].state.pos for b in range(len(O.bodies))])
        rad = np.array([O.bodies[int(b)].shape.radius for b in range(len(O.bodies))])
        d_eq = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
        area = math.pi * (0.5 * (rad[pairs[:, 0]] + rad[pairs[:, 1]])) ** 2          # A_c, Eq. 2-14
        kn = math.pi * m.young_c * d_eq / 4.0                                         # Eq. 3-6
        # Eq. 6-8: independent draws for T, c, φ (order fixed for reproducibility)
        tens = m.tensile * weibull_factors(rng, m.weibull_k, n)
        coh = m.cohesion * weibull_factors(rng, m.weibull_k, n)
        phi = np.minimum(m.friction_deg * weibull_factors(rng, m.weibull_k, n), 89.0)
        frac = np.zeros(n, bool)
        aperture = np.zeros(n)
        frac_phi = np.zeros(n)
        for disc in fractures:
            hit = bonds_crossing(pos, pairs, disc) & ~frac
            frac |= hit
            aperture[hit] = disc.aperture
            frac_phi[hit] = disc.friction_deg
        for k, I in enumerate(inters):
            p = I.phys
            p.kn = float(kn[k])
            p.ks = float(m.ks_kn * kn[k])
            if frac[k]:
                p.isCohesive = False
                p.FnMax = 0.0
                p.FsMax = 0.0
                p.tanFrictionAngle = math.tan(math.radians(frac_phi[k]))
                p.initD = p.initD + float(aperture[k] * d_eq[k])      # shorter D_eq: an open fracture
            else:
                p.FnMax = float(tens[k] * area[k])
                p.FsMax = float(coh[k] * area[k])
                p.tanFrictionAngle = math.tan(math.radians(phi[k]))
        self.n_bonds_initial = int(n - frac.sum())
        self._bond_keys = [tuple(map(int, pr)) for pr in pairs[~frac]]
        if not self.neverErase and frac.any():
            # closed fractures become ordinary frictional contacts (FrictPhys, energy tracked in C++): erase
            # the pre-broken bonds; the collider re-creates the touching pairs next step, and a one-shot
            # hook gives them the fracture's friction angle
            keys = [tuple(map(int, pr)) for pr in pairs[frac]]
            tans = np.tan(np.radians(frac_phi[frac])).tolist()
            for key in keys:
                O.interactions.erase(*key)
            self._fracture_friction = list(zip(keys, tans))
        n_p = len(self.ids)
        count = np.bincount(pairs.ravel(), minlength=n_p)[:n_p]
        ks_sum = np.bincount(pairs.ravel(), weights=np.repeat(m.ks_kn * kn, 2), minlength=n_p)[:n_p]
        # a particle without bonds: K_s of Eq. 3-6 with D_eq = 2r
        return np.where(count > 0, ks_sum / np.maximum(count, 1), m.ks_kn * math.pi * m.young_c * 2 * rad[:n_p] / 4)

    # ---------------------------------------------------------------- run time
    def watch(self) -> None:
        """Every step: on a new crack, apply the residual-friction clause to the bonds that failed."""
        law = self.law
        tens = law.nbTensCracks + (self.softening.broken if self.softening else 0)
        if law.nbShearCracks == self._seen_shear and tens == self._seen_tens:
            return
        from yade import O
        if law.nbShearCracks != self._seen_shear or self.neverErase:
            self._convert_failed_bonds()
        self._seen_shear, self._seen_tens = law.nbShearCracks, tens
        self.crack_history.append((O.time, int(tens), int(law.nbShearCracks)))

    def _convert_failed_bonds(self) -> None:
        from yade import JCFpmPhys, O
        keep = []
        for key in self._bond_keys:
            I = O.interactions[key[0], key[1]] if O.interactions.has(*key) else None
            if I is None or not I.isReal or not isinstance(I.phys, JCFpmPhys):
                continue                   # erased, or already a new frictional contact
            if I.phys.isCohesive:
                keep.append(key)
            elif self.neverErase:
                I.phys.tanFrictionAngle = self._tan_residual
            else:
                # new contact at the next collision detection: FrictPhys with φ_r, energy tracked in C++
                O.interactions.erase(*key)
        self._bond_keys = keep

    def cracks(self) -> dict:
        soft = self.softening.broken if self.softening else 0
        return {"tensile": int(self.law.nbTensCracks) + soft, "shear": int(self.law.nbShearCracks)}

    def intact_bonds(self) -> np.ndarray:
        """(M, 2) body ids of the bonds still intact."""
        from yade import JCFpmPhys, O
        out = [(I.id1, I.id2) for I in O.interactions
               if I.isReal and isinstance(I.phys, JCFpmPhys) and I.phys.isCohesive]
        return np.array(out, int).reshape(-1, 2)

    def particle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (N, 3), velocities (N, 3), masses, radii of the particles."""
        from yade import O
        bodies = [O.bodies[int(i)] for i in self.ids]
        pos = np.array([tuple(b.state.pos) for b in bodies])
        vel = np.array([tuple(b.state.vel) for b in bodies])
        mass = np.array([b.state.mass for b in bodies])
        rad = np.array([b.shape.radius for b in bodies])
        return pos, vel, mass, rad

    def fragments(self) -> list[Fragment]:
        _, vel, mass, rad = self.particle_arrays()
        return find_fragments(self.ids, mass, vel, rad, self.intact_bonds())

    def fragment_outputs(self, n: int = 10) -> tuple[int, np.ndarray, np.ndarray]:
        """What the database stores, now: the fragment count and the n largest fragments' masses (n,) and
        centre-of-mass velocities (n, 3), largest first, zeros beyond the count.

        The clusters change only when a bond breaks, so they are recomputed only after a new crack; the
        velocities are read every call (one pass over the particles).
        """
        from yade import O
        cracks = sum(self.cracks().values())
        if self._clusters is None or self._clusters[0] != cracks:
            mass = np.array([O.bodies[int(i)].state.mass for i in self.ids])
            label = fragment_labels(self.ids, self.intact_bonds())
            self._clusters = (cracks, label, mass)
        _, label, mass = self._clusters
        vel = np.array([tuple(O.bodies[int(i)].state.vel) for i in self.ids])
        return largest_fragments(label, mass, vel, n)

    def bond_strain_energy(self) -> float:
        """E_S of the bonds (Eq. 4-5): Σ ½(|F_n|²/K_n + |F_s|²/K_s) over JCFpm contacts, plus the rolling
        springs' ½|M|²/K_r."""
        from yade import JCFpmPhys, O
        e = self.rolling.strain_energy() if self.rolling else 0.0
        for I in O.interactions:
            p = I.phys
            if I.isReal and isinstance(p, JCFpmPhys):
                e += 0.5 * (p.normalForce.squaredNorm() / p.kn + p.shearForce.squaredNorm() / p.ks)
        return e

    def rolling_dissipation(self) -> float:
        """Work of the rolling moment beyond θ_lim (0 without rolling stiffness)."""
        return self.rolling.plastic_dissipation() if self.rolling else 0.0

    def cracking_energy(self) -> float:
        """E_C: the elastic energy of each bond when it failed (Eq. 4-8 plus its shear spring's part), plus the
        damage work of a softening branch if one is on."""
        e = float(self.law.totalTensCracksE + self.law.totalShearCracksE)
        return e + (self.softening.dissipated if self.softening else 0.0)

    def soften(self, ratio: float) -> None:
        """Give the intact bonds a linear tension-softening branch (rockdem/softening.py)."""
        self.softening = TensionSoftening(ratio)
        self.add_hook(self.softening.step)

    def bond_stiffness_per_particle(self) -> tuple[np.ndarray, np.ndarray]:
        """Σ (K_n + K_s) and Σ K_s over the particle-particle interactions of every particle."""
        from yade import O
        n = int(self.ids.max()) + 1
        k, ks = np.zeros(n), np.zeros(n)
        for I in O.interactions:
            if I.isReal and I.id1 < n and I.id2 < n and hasattr(I.phys, "kn"):
                for b in (I.id1, I.id2):
                    k[b] += I.phys.kn + I.phys.ks
                    ks[b] += I.phys.ks
        return k[self.ids], ks[self.ids]

    def critical_time_step(self, extra_stiffness: Optional[np.ndarray] = None,
                           damping_ratio: Optional[np.ndarray] = None) -> float:
        """Leapfrog limit √2·min √(m_i/K_i) with K_i the spring stiffness on particle i (Gershgorin bound),
        for translation and for rotation (I_i = 2/5 m r², K_rot = Σ K_s r² + K_r).

        extra_stiffness: springs outside the bonds (e.g. the ground's) per particle; damping_ratio: ζ_i of a
        dashpot on particle i, which lowers its translational limit by (√(1+ζ²) − ζ).
        """
        _, _, mass, rad = self.particle_arrays()
        k, ks = self.bond_stiffness_per_particle()
        if extra_stiffness is not None:
            k = k + extra_stiffness
        # A particle without any spring (no bond, no ground yet) sets no limit: inf, not sqrt(m/inf) = 0.
        limit = np.where(k > 0, math.sqrt(2.0) * np.sqrt(mass / np.where(k > 0, k, 1.0)), np.inf)
        if damping_ratio is not None:
            limit = limit * (np.sqrt(1.0 + damping_ratio ** 2) - damping_ratio)
        k_rot = ks * rad ** 2 + (self.rolling.kr if self.rolling else 0.0)
        i_rot = 0.4 * mass * rad ** 2
        limit_rot = np.where(k_rot > 0, math.sqrt(2.0) * np.sqrt(i_rot / np.where(k_rot > 0, k_rot, 1.0)), np.inf)
        dt = float(min(np.min(limit), np.min(limit_rot)))
        if not math.isfinite(dt):
            raise ValueError("critical time step: no particle has a spring (the block has no bond)")
        return dt

    def add_engine(self, engine) -> None:
        """Insert an engine right before NewtonIntegrator."""
        from yade import O
        eng = list(O.engines)
        eng.insert(len(eng) - 1, engine)
        O.engines = eng

