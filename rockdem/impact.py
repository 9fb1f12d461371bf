"""The impact scene (§4): a bonded block hits the ground in the local impact frame of §5.5.3.

Z is the ground normal (up), X the tangential direction of the impact velocity, so fragment velocities are
what the database stores. Gravity is off during the impact (§4.3.5): it cannot act noticeably in a few ms.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from rockfrag.model_version import model_version

from . import code_version
from .ground import GroundEngine, richart_constants
from .packing import POROSITY, RADIUS_RATIO, PackingSpec, make_packing
from rockfrag.quantities import Q
from rockfrag.validation import check_number

from .params import Ground, Micro
from .results import EnergyHistory, EnergyTerms, ImpactResult
from .specimen import FractureDisc, Specimen, run_steps
from .stopping import OutputRule, Sample, StopRule

STOP_RULES = ("outputs", "strict")
FREE_FLIGHTS = ("auto", "integrated", "rigid")
BALANCE_LIMIT = 0.02          # the energy balance error the package promises (a warning above it)


def default_dt_safety(particles: int) -> float:
    """Δt / critical Δt that keeps the energy balance within 2 % at 60 m/s: 0.25 up to 1,000 spheres (600: at most
    1.69 % over 5 seeds), 0.2 above (2,500 at 0.25: 1.95-2.17 %; BENCHMARKS.md)."""
    return 0.25 if particles <= 1000 else 0.2


class BlowUp(RuntimeError):
    """The run became unstable (energy growth or NaN)."""


@dataclass
class ImpactParams:
    velocity: float = 60.0            # m/s
    incidence_deg: float = 90.0       # acute angle between velocity and ground; 90 = normal
    ground_young: float = 20e9
    ground_poisson: float = 0.3
    ground_density: float = 2650.0
    # the ground's tangential contact (VALIDATION.md, oblique impacts): Coulomb slip at μ = 0.6 (tan 31°, the basic
    # friction angle of sawn granite), the force at the contact point with its moment, the spring kept while the
    # particle is in the ground; None / "centre" / "grip" give the reference's bare equations of §4.2
    ground_friction: Optional[float] = 0.6
    ground_tangential_at: str = "contact"     # "centre" or "contact" (with its moment), see rockdem.params.Ground
    ground_tangential_history: str = "contact"   # "grip" or "contact"
    n_particles: int = 600
    block_radius: float = 0.1
    porosity: float = POROSITY
    radius_ratio: float = RADIUS_RATIO
    young_c: float = 27.2e9           # granite, Table 3-3
    ks_kn: float = 0.098
    cohesion: float = 385e6
    friction_deg: float = 60.0
    tensile: float = 110.2e6
    density: float = 2590.0
    interaction_range: float = 1.2
    residual_ratio: float = 0.5
    weibull_k: Optional[float] = None
    rolling_a: float = 0.0            # K_r = a·K_s·r² (Eq. 6-6), 0 = no rolling stiffness
    rolling_limit_deg: Optional[float] = None   # θ_lim of Eq. 6-7 (None: no limit)
    softening: Optional[float] = None  # (δ_u − δ_p)/δ_p of a tension-softening branch; None: brittle (default)
    fractures: Optional[str] = None   # JSON file: list of {centre (from the block centre), normal, radius,
    #                                   aperture, friction_deg}; see rockdem/fractures.py for the patterns
    seed: int = 0
    dt_safety: Optional[float] = None  # Δt = dt_safety × critical time step; default 0.25 up to 1,000 spheres, 0.2
    #                                    above (energy balance ≤ 2 % at 60 m/s, BENCHMARKS.md)
    time_cap: Optional[float] = None  # s; default 0.02 s × block_radius / 0.1 m
    quiet_time: Optional[float] = None  # s without ground force and new cracks before stopping;
    #                                     default 0.25 ms × block_radius / 0.1 m (times scale with size)
    samples: int = 60                 # energy samples over the run (minimum)
    stop_rule: str = "outputs"        # "outputs": stop once the stored outputs are stable (OutputRule);
    #                                   "strict": once no crack for a window (StopRule, for checks)
    stop_window: Optional[float] = None  # s, outputs rule; default 1 ms × block_radius / 0.1 m (BENCHMARKS.md)
    stop_count_tol: float = 0.02      # outputs rule: relative change of the fragment count over the window
    stop_mass_tol: float = 0.01       # outputs rule: change of each compared mass, fraction of the block's
    stop_velocity_tol: float = 0.02   # outputs rule: change of each compared velocity, fraction of |V|
    stop_compared: int = 3            # outputs rule: the largest fragments whose mass and velocity must settle
    crack_tolerance: float = 0.0      # strict rule: stop once a quiet window adds at most this fraction of cracks
    blowup_tolerance: float = 0.1     # stop when E_T grows by more than this fraction
    free_flight: str = "auto"         # the steps before any particle can reach the ground: "integrated" runs the
    #                                   contact laws in them, "rigid" moves the block without them (free_flight_steps;
    #                                   the same outputs, D-081); "auto": rigid, integrated for a block with fractures

    @property
    def rigid_flight(self) -> bool:
        """Whether the steps before the first contact move the block rigidly (free_flight resolved)."""
        return self.free_flight == "rigid" or (self.free_flight == "auto" and not self.fractures)

    def validate(self) -> tuple[Micro, Ground]:
        for name in ("velocity", "incidence_deg", "n_particles", "seed", "block_radius", "porosity",
                     "radius_ratio"):
            Q[name].check(getattr(self, name))
        if self.stop_rule not in STOP_RULES:
            raise ValueError(f"stop_rule = {self.stop_rule!r} is not one of {', '.join(STOP_RULES)}")
        if self.stop_window is not None:
            check_number("stop_window", self.stop_window, 0, 1, lo_open=True)
        check_number("stop_count_tol", self.stop_count_tol, 0, 1)
        check_number("stop_mass_tol", self.stop_mass_tol, 0, 1)
        check_number("stop_velocity_tol", self.stop_velocity_tol, 0, 10)
        check_number("stop_compared", self.stop_compared, 1, 10)
        if self.dt_safety is not None:
            Q["dt_safety"].check(self.dt_safety)
        if self.time_cap is not None:
            check_number("time_cap", self.time_cap, 0, 10, lo_open=True)
        if self.quiet_time is not None:
            check_number("quiet_time", self.quiet_time, 0, 1, lo_open=True)
        check_number("samples", self.samples, 2, 1e5)
        if self.softening is not None:
            Q["softening"].check(self.softening)
        check_number("crack_tolerance", self.crack_tolerance, 0, 1)
        check_number("blowup_tolerance", self.blowup_tolerance, -1, 10)
        if self.free_flight not in FREE_FLIGHTS:
            raise ValueError(f"free_flight = {self.free_flight!r} is not one of {', '.join(FREE_FLIGHTS)}")
        if self.free_flight == "rigid" and self.fractures:
            raise ValueError("free_flight = 'rigid' needs a block at rest inside: the pairs a closed fracture "
                             "leaves touching push in flight; use free_flight 'integrated' with fractures")
        micro = Micro(young_c=self.young_c, ks_kn=self.ks_kn, cohesion=self.cohesion,
                      friction_deg=self.friction_deg, tensile=self.tensile, density=self.density,
                      interaction_range=self.interaction_range, residual_ratio=self.residual_ratio,
                      weibull_k=self.weibull_k, rolling_a=self.rolling_a, rolling_limit_deg=self.rolling_limit_deg)
        ground = Ground(young=self.ground_young, poisson=self.ground_poisson, density=self.ground_density,
                        friction=self.ground_friction, tangential_at=self.ground_tangential_at,
                        tangential_history=self.ground_tangential_history)
        return micro, ground


def load_fractures(path: Optional[str]) -> list[FractureDisc]:
    if not path:
        return []
    with open(path) as f:
        items = json.load(f)
    discs = []
    for k, it in enumerate(items):
        try:
            disc = FractureDisc(centre=it["centre"], normal=it["normal"], radius=float(it["radius"]),
                                aperture=float(it.get("aperture", 0.0)),
                                friction_deg=float(it.get("friction_deg", 20.0)))
        except (KeyError, TypeError) as e:
            raise ValueError(f"fractures[{k}] in {path}: needs centre, normal, radius ({e})") from None
        check_number(f"fractures[{k}].aperture", disc.aperture, 0, 0.5)
        discs.append(disc)
    return discs


def free_flight_steps(spheres: np.ndarray, velocity_z: float, dt: float) -> int:
    """Leading steps in which no particle of spheres (x, y, z, r) can reach the ground moving at velocity_z.

    Before the first contact every particle has the same velocity, the bonds their bonding length and gravity
    is off: the exact motion is a rigid translation, which the steps give without the contact laws. Integrated
    with them it differs by rounding only (bond forces of ~1e-9 N from positions rounded apart shift slow
    velocity components by an ulp), the model's floating-point scatter (docs/decisions.md D-081). One step is
    kept in hand for rounding.
    """
    gap = float(np.min(spheres[:, 2] - spheres[:, 3]))
    if velocity_z >= 0.0 or gap <= 0.0:
        return 0
    return max(0, math.floor(gap / (-velocity_z * dt)) - 1)


def _energy(spec: Specimen, ground: GroundEngine) -> dict:
    from yade import O
    e = O.energy
    get = lambda k: float(e[k]) if k in e.keys() else 0.0
    kinetic = get("kinetic")
    strain = spec.bond_strain_energy() + get("elastPotential") + ground.strain
    friction = get("plastDissip") + ground.friction + spec.rolling_dissipation()
    damping = ground.damping + get("nonviscDamp")
    cracking = spec.cracking_energy()
    return {"kinetic": kinetic, "strain": strain, "friction": friction, "damping": damping,
            "cracking": cracking, "total": kinetic + strain + friction + damping + cracking}


def run_impact(p: ImpactParams, progress=None, monitor=None) -> ImpactResult:
    """Run one impact; returns its result (rockdem.results.ImpactResult; its JSON: docs/INTERFACES.md §1).

    progress(t, energies, cracks) is called at every energy sample; monitor(specimen, stopping.Sample) too,
    and its return values are kept in the record under "monitor" (diagnostics, e.g. fragments over time).
    """
    from yade import O
    micro, ground_par = p.validate()
    scale = p.block_radius / 0.1
    time_cap = p.time_cap if p.time_cap is not None else 0.02 * scale
    quiet = p.quiet_time if p.quiet_time is not None else 2.5e-4 * scale
    window = p.stop_window if p.stop_window is not None else 1e-3 * scale
    fractures = load_fractures(p.fractures)
    t0, c0 = time.time(), time.process_time()
    packing = make_packing(PackingSpec("sphere", p.block_radius, 0.0, p.n_particles, porosity=p.porosity,
                                       radius_ratio=p.radius_ratio, seed=p.seed))
    sph = packing.spheres.copy()
    lift = -np.min(sph[:, 2] - sph[:, 3]) + 0.02 * packing.mean_radius   # lowest point just above ground
    sph[:, 2] += lift
    for disc in fractures:               # fracture files give centres relative to the block centre
        disc.centre = (disc.centre[0], disc.centre[1], disc.centre[2] + lift)
    th = math.radians(p.incidence_deg)
    v0 = (p.velocity * math.cos(th), 0.0, -p.velocity * math.sin(th))
    spec = Specimen.build(sph, micro, seed=p.seed, damping=0.0, fractures=fractures, velocity=v0)
    if p.softening:
        spec.soften(p.softening)
    _, _, mass, rad = spec.particle_arrays()

    # time step against the critical one of bonds and ground springs together (a 50 GPa ground can be the
    # stiffer one); a ground dashpot of damping ratio ζ lowers the limit by (√(1+ζ²) − ζ)
    kn_g, ks_g, cn_g, _ = richart_constants(ground_par, rad)
    dt_crit = spec.critical_time_step(kn_g + ks_g, damping_ratio=cn_g / (2.0 * np.sqrt(kn_g * mass)))
    safety = p.dt_safety if p.dt_safety is not None else default_dt_safety(p.n_particles)
    dt = safety * dt_crit
    O.dt = dt
    ground = GroundEngine(ground_par, spec.ids, rad, dt)
    spec.add_hook(ground.step)
    O.trackEnergy = True
    rigid_steps = n_rigid = free_flight_steps(sph, v0[2], dt) if p.rigid_flight else 0
    contact_loop = next(e for e in O.engines if e.label == "interactionLoop")

    e0 = 0.5 * float(np.sum(mass)) * p.velocity ** 2          # E_T(0): all kinetic
    series = {k: [] for k in ("time", "kinetic", "strain", "friction", "damping", "cracking", "total")}
    monitored = []
    # sample often enough for the contact phase: about samples per expected contact+quiet time
    t_expect = min(time_cap, 4.0 * p.block_radius / max(p.velocity, 1e-9) + quiet)
    chunk = max(1, int(t_expect / dt / p.samples))
    block_mass = float(np.sum(mass))
    if p.stop_rule == "outputs":
        # four looks per window at least: the rule compares outputs one window apart
        chunk = max(1, min(chunk, int(window / 4 / dt)))
        rule = OutputRule(window, time_cap, block_mass, p.velocity, count_tol=p.stop_count_tol,
                          mass_tol=p.stop_mass_tol, velocity_tol=p.stop_velocity_tol,
                          n_compared=p.stop_compared, e0=e0)
    else:
        rule = StopRule(quiet, time_cap, e0, p.crack_tolerance)
    too_deep = 2.0 * p.block_radius
    while True:
        rigid = min(chunk, rigid_steps)       # the free flight's steps, without the contact laws
        if rigid:
            contact_loop.dead = True
            run_steps(rigid)
            contact_loop.dead = False
            rigid_steps -= rigid
        run_steps(chunk - rigid)
        t = O.time
        en = _energy(spec, ground)
        series["time"].append(t)
        for k in en:
            series[k].append(en[k])
        if not all(math.isfinite(v) for v in en.values()):
            raise BlowUp(f"NaN at t = {t:.3e} s (step {O.iter}): the time step {dt:.3e} s is unstable")
        if ground.max_penetration > too_deep:
            raise BlowUp(f"the ground is too soft for this impact: a particle is {ground.max_penetration:.3g} m "
                         f"deep in it at t = {t:.3e} s (step {O.iter}), more than the block's diameter "
                         f"{too_deep:.3g} m (ground_young = {ground_par.young:.3g} Pa, velocity = "
                         f"{p.velocity:g} m/s); a linear spring-dashpot ground does not hold so far")
        if en["total"] > (1.0 + p.blowup_tolerance) * e0:
            raise BlowUp(f"total energy grew by {100 * (en['total'] / e0 - 1):.1f} % at t = {t:.3e} s "
                         f"(step {O.iter}): reduce dt_safety (now {safety})")
        cracks = sum(spec.cracks().values())
        if progress:
            progress(t, en, cracks)
        sample = Sample(t, cracks, en["kinetic"], ground.ever_touched, ground.first_contact_time,
                        ground.last_contact_time, ground.n_contacts, ground.total_force, ground.peak_total_force)
        if p.stop_rule == "outputs" or monitor:
            sample.n_fragments, sample.mass, sample.velocity = spec.fragment_outputs()
        if monitor:
            monitored.append(monitor(spec, sample))
        stop_reason = rule.update(sample)
        if stop_reason:
            break
    fr = spec.fragments()
    totals = np.array(series["total"])
    balance = float(np.max(np.abs(totals - e0)) / e0)
    warnings = []
    if balance > BALANCE_LIMIT:
        cause = ("fractures with an aperture keep broken bonds as JCFpm contacts (neverErase), whose sliding "
                 "friction YADE does not report, so E_F misses it" if spec.neverErase else
                 f"the time step is too coarse for this block (dt_safety {safety:g}; try {0.8 * safety:.2g})")
        warnings.append(f"energy balance error {100 * balance:.2f} % is above {100 * BALANCE_LIMIT:g} %: {cause}")
    return ImpactResult(
        n_fragments=len(fr),
        n_broken_off=len(fr) - 1,
        fragments=[f.record() for f in fr],
        block_mass=float(np.sum(mass)),
        block_radius=p.block_radius,
        n_particles=int(len(mass)),
        packing=packing.info(),
        bonds_initial=spec.n_bonds_initial,
        cracks=spec.cracks(),
        crack_history={"time": [c[0] for c in spec.crack_history],
                       "tensile": [c[1] for c in spec.crack_history],
                       "shear": [c[2] for c in spec.crack_history]},
        max_ground_stress=ground.max_normal_stress,
        max_penetration=ground.max_penetration,
        ground_impulse=ground.impulse,
        ground_contact={"first": ground.first_contact_time if ground.ever_touched else None,
                        "last": ground.last_contact_time if ground.ever_touched else None},
        energy=EnergyHistory(**series, initial=e0,
                             final=EnergyTerms(**{k: series[k][-1] for k in series if k != "time"})),
        balance_error=balance,
        warnings=warnings,
        rolling_dissipation=spec.rolling_dissipation(),      # part of E_F (0 without rolling stiffness)
        softening=spec.softening.record() if spec.softening else None,
        steps=int(O.iter),
        rigid_flight_steps=n_rigid - rigid_steps,
        dt=dt,
        dt_safety=safety,
        dt_critical=dt_crit,
        wall_time_s=time.time() - t0,
        stop_reason=stop_reason,
        stop_rule=p.stop_rule,
        cpu_time_s=time.process_time() - c0,
        monitor=monitored if monitor else None,
        skipped=["gravity (impact lasts milliseconds, §4.3.5)",
                 *(["integration once the stored outputs were stable (late cracks inside flying fragments "
                    "are not followed; stop_rule 'strict' follows them)"] if p.stop_rule == "outputs" else []),
                 *([f"the contact laws in the {n_rigid - rigid_steps} steps of free flight (a rigid translation)"]
                   if n_rigid else []),
                 *(["the moment of the tangential ground force (applied at particle centres)"]
                   if ground_par.tangential_at == "centre" else [])],
        parameters=asdict(p),
        seed=p.seed,
        code_version=code_version(),
        model_version=model_version(),
    )

