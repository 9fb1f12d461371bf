"""Tensile-strength and fracture-toughness scenes: the Brazilian disc and the notched three-point-bend beam.

Brazilian (ISRM 1978 suggested method, flat platens): a bonded disc of diameter D and thickness t (a cylinder
packing, axis z) compressed across a diameter (x) by two rigid platens, the lower one fixed; the indirect
tensile strength is σ_t = 2 P_max / (π D t).

Notched beam (single-edge-notched bend, SE(B), ASTM E399 Annex A3 with span S = 4W): a bonded box of depth W
(z), thickness B (y) and length L (x) on two supports at x = ±S/2 under the bottom face, loaded at x = 0 on
the top face. The notch is a straight-through crack of depth a from the bottom face at x = 0: the bonds whose
centre segment crosses the plane x = 0 below z_bottom + a are broken from the start (a fracture disc of radius
1,000 W centred below the beam, so that its edge inside the beam is straight to 1e-4 of B). Supports and load
are particle groups rather than rollers: the particles within one mean diameter of the support or load line
and of the face have their z velocity prescribed (0 at the supports, −v at the load; the left support also
holds x and y against rigid-body drift). The load P is the z force the bonds put on the load group, the
deflection δ the load group's travel. Mode-I toughness from the peak load by LEFM (ASTM E399 Eq. A3.1,
Srawley 1976, Int. J. Fract. 12:475):

    K_Ic = P_max S / (B W^1.5) · f(a/W),
    f(α) = 3 α^½ [1.99 − α(1 − α)(2.15 − 3.93 α + 2.7 α²)] / [2 (1 + 2α)(1 − α)^1.5].

Closed forms the scene is checked against (tests/core/test_tensile_scenes.py): the un-notched beam's midspan
compliance C_0 = S³/(48 E I) + S/(4 κ G B W) (Timoshenko, κ = 5/6, I = B W³/12, G = E/(2(1 + ν))), and the
notch's added compliance from the energy release rate G = K²/E = (P²/2B) dC/da:
ΔC(α) = 2 S² / (E B W²) ∫₀^α f(α')² dα' (plane stress).
"""
from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np
from scipy.integrate import quad

from rockfrag.quantities import Q
from rockfrag.validation import check_number

from .lab import Curve, bonded_cylinder, platen_stiffness, platens, run_record
from .packing import POROSITY, RADIUS_RATIO, PackingSpec, make_packing
from .params import Micro
from .results import BrazilianResult, SenbResult
from .specimen import FractureDisc, Specimen, run_steps

SPAN_PER_DEPTH = 4.0          # S/W of the SE(B) formula
LENGTH_PER_DEPTH = 4.5        # L/W: 0.25 W beyond each support
NOTCH_DISC = 1000.0           # notch disc radius / W
RISE_DEFLECTION = 2e-4        # velocity mode: the load point's speed ramps up over this deflection / W
GROUP_HALF_WIDTH = 0.5        # support and load groups: particles within this many mean diameters of their line


def senb_factor(alpha: float) -> float:
    """f(a/W) of the SE(B) specimen with S = 4W (ASTM E399 Eq. A3.1)."""
    check_number("notch_ratio", alpha, 0, 1, hi_open=True)
    a = float(alpha)
    return (3.0 * math.sqrt(a) * (1.99 - a * (1.0 - a) * (2.15 - 3.93 * a + 2.7 * a * a))
            / (2.0 * (1.0 + 2.0 * a) * (1.0 - a) ** 1.5))


def senb_toughness(peak_load: float, depth: float, thickness: float, notch_ratio: float) -> float:
    """K_Ic (Pa·m^½) of an SE(B) beam with S = 4W from its peak load (N)."""
    span = SPAN_PER_DEPTH * depth
    return peak_load * span / (thickness * depth ** 1.5) * senb_factor(notch_ratio)


def beam_compliance(young: float, poisson: float, depth: float, thickness: float) -> float:
    """Midspan compliance (m/N) of a simply supported rectangular beam of span 4W under a central load:
    bending plus Timoshenko shear (κ = 5/6)."""
    span = SPAN_PER_DEPTH * depth
    inertia = thickness * depth ** 3 / 12.0
    shear = young / (2.0 * (1.0 + poisson))
    return span ** 3 / (48.0 * young * inertia) + span / (4.0 * (5.0 / 6.0) * shear * thickness * depth)


def notch_compliance(young: float, depth: float, thickness: float, notch_ratio: float) -> float:
    """Compliance (m/N) a notch of depth a = notch_ratio·W adds to an SE(B) beam (LEFM, plane stress)."""
    span = SPAN_PER_DEPTH * depth
    integral = quad(lambda a: senb_factor(a) ** 2, 0.0, notch_ratio)[0]
    return 2.0 * span ** 2 / (young * thickness * depth ** 2) * integral


def _slope(x: np.ndarray, y: np.ndarray, band: tuple[float, float]) -> float:
    """Least-squares dy/dx over the pre-peak points whose y lies in `band` of the peak (the loading stiffness)."""
    ip = int(np.argmax(y))
    pre = np.arange(ip + 1)
    sel = pre[(y[pre] >= band[0] * y[ip]) & (y[pre] <= band[1] * y[ip])]
    if sel.size < 2 or np.ptp(x[sel]) == 0:
        return float("nan")
    return float(np.polyfit(x[sel], y[sel], 1)[0])


class BrazilianDisc:
    """A bonded disc between two rigid platens normal to x."""

    def __init__(self, micro: Micro, radius: float, thickness: float, n_particles: int, seed: int = 0,
                 damping: float = 0.7, dt_safety: float = 0.5, porosity: float = POROSITY,
                 softening: Optional[float] = None, radius_ratio: float = RADIUS_RATIO) -> None:
        from yade import O
        check_number("thickness", thickness, 0, 10, lo_open=True)
        self.t0 = time.time()
        self.micro, self.radius, self.thickness = micro, float(radius), float(thickness)
        self.packing, self.spec = bonded_cylinder(micro, radius, thickness, n_particles, seed=seed, damping=damping,
                                                  dt_safety=dt_safety, porosity=porosity, radius_ratio=radius_ratio,
                                                  softening=softening)
        sph = self.packing.spheres
        self.left, self.right = platens(micro, float((sph[:, 0] - sph[:, 3]).min()),
                                        float((sph[:, 0] + sph[:, 3]).max()), 0,
                                        micro.friction_deg * micro.residual_ratio)
        self.dt_crit = self.spec.critical_time_step(platen_stiffness(micro, sph[:, 3]))
        O.dt = dt_safety * self.dt_crit
        self.d0 = self.diameter()
        self.curve = Curve(keys=("time", "step", "displacement", "load", "load_left", "load_right",
                                 "cracks_tensile", "cracks_shear"))

    def diameter(self) -> float:
        return float(self.right.state.pos[0] - self.left.state.pos[0])

    def record(self) -> None:
        from yade import O
        # compressive: the disc pushes the left platen towards −x and the right one towards +x
        f_left, f_right = -float(O.forces.f(self.left.id)[0]), float(O.forces.f(self.right.id)[0])
        c = self.spec.cracks()
        self.curve.add(O.time, O.iter, self.d0 - self.diameter(), 0.5 * (f_left + f_right), f_left, f_right,
                       c["tensile"], c["shear"])

    def compress(self, strain_rate: float = 1.0, post_peak_drop: float = 0.3, max_strain: float = 0.02,
                 record_every: int = 20) -> BrazilianResult:
        """The right platen moves at ε̇·D towards the left one until, bonds having broken, the load has fallen by
        post_peak_drop of its peak (or the diametral strain reaches max_strain)."""
        check_number("strain_rate", strain_rate, 0, 1e5, lo_open=True)
        self.right.state.vel = (-strain_rate * self.d0, 0, 0)
        self.record()
        peak, stop = 0.0, "max_strain"
        while (self.d0 - self.diameter()) / self.d0 < max_strain:
            run_steps(record_every)
            self.record()
            p = self.curve.rows[-1][3]
            peak = max(peak, p)
            # past the peak once bonds have broken (a coarse disc's load swings with the platen's first waves)
            if peak > 0 and p < (1.0 - post_peak_drop) * peak and sum(self.spec.cracks().values()):
                stop = "post_peak_drop"
                break
        self.right.state.vel = (0, 0, 0)
        load = self.curve.array("load")
        disp = self.curve.array("displacement")
        p_max = float(load.max())
        return BrazilianResult(tensile_strength=2.0 * p_max / (math.pi * 2.0 * self.radius * self.thickness),
                               test="brazilian", peak_load=p_max,
                               displacement_at_peak=float(disp[int(np.argmax(load))]),
                               stiffness=_slope(disp, load, (0.2, 0.6)), diameter=2.0 * self.radius,
                               thickness=self.thickness,
                               **run_record(self.spec, self.packing, self.curve, stop, self.t0, self.dt_crit))


class NotchedBeam:
    """A bonded SE(B) beam (S = 4W) with a straight-through notch of depth notch_ratio·W (0: un-notched)."""

    def __init__(self, micro: Micro, depth: float, thickness: float, n_particles: int, notch_ratio: float = 0.5,
                 seed: int = 0, damping: float = 0.7, dt_safety: float = 0.5, porosity: float = POROSITY,
                 softening: Optional[float] = None, radius_ratio: float = RADIUS_RATIO) -> None:
        from yade import O
        check_number("depth", depth, 0, 10, lo_open=True)
        check_number("thickness", thickness, 0, 10, lo_open=True)
        check_number("notch_ratio", notch_ratio, 0, 0.8)
        check_number("dt_safety", dt_safety, 0, 1, lo_open=True)
        self.t0 = time.time()
        self.micro, self.depth, self.thickness, self.notch_ratio = micro, float(depth), float(thickness), \
            float(notch_ratio)
        self.span = SPAN_PER_DEPTH * self.depth
        size = (LENGTH_PER_DEPTH * self.depth, self.thickness, self.depth)
        self.packing = make_packing(PackingSpec("box", 0.0, 0.0, int(n_particles), porosity=porosity,
                                                radius_ratio=radius_ratio, seed=seed, size=size))
        sph = self.packing.spheres
        z_lo, z_hi = float((sph[:, 2] - sph[:, 3]).min()), float((sph[:, 2] + sph[:, 3]).max())
        notch = self.notch_ratio * self.depth
        fractures = [] if notch == 0 else [FractureDisc(centre=(0.0, 0.0, z_lo + notch - NOTCH_DISC * self.depth),
                                                        normal=(1.0, 0.0, 0.0), radius=NOTCH_DISC * self.depth,
                                                        friction_deg=micro.friction_deg * micro.residual_ratio)]
        self.spec = Specimen.build(sph, micro, seed=seed, damping=damping, fractures=fractures)
        if softening is not None:
            Q["softening"].check(softening)
            self.spec.soften(softening)
        ids, x, z, r = self.spec.ids, sph[:, 0], sph[:, 2], sph[:, 3]
        d = 2.0 * self.packing.mean_radius
        bottom, top = z - r <= z_lo + d, z + r >= z_hi - d
        self.left = ids[bottom & (np.abs(x + 0.5 * self.span) <= GROUP_HALF_WIDTH * d)]
        self.right = ids[bottom & (np.abs(x - 0.5 * self.span) <= GROUP_HALF_WIDTH * d)]
        self.load_group = ids[top & (np.abs(x) <= GROUP_HALF_WIDTH * d)]
        if not (len(self.left) and len(self.right) and len(self.load_group)):
            raise ValueError(f"n_particles = {n_particles}: too few particles for the supports and the load "
                             f"of a beam of depth {depth:g} m")
        for group, dofs in ((self.left, "xyz"), (self.right, "z"), (self.load_group, "z")):
            for i in group:
                b = O.bodies[int(i)]
                b.state.blockedDOFs = dofs
                b.state.vel = (0, 0, 0)
        self.dt_crit = self.spec.critical_time_step()
        O.dt = dt_safety * self.dt_crit
        self.z0 = self._load_height()
        self.curve = Curve(keys=("time", "step", "deflection", "load", "reaction", "cracks_tensile",
                                 "cracks_shear"))

    def _load_height(self) -> float:
        from yade import O
        return float(np.mean([O.bodies[int(i)].state.pos[2] for i in self.load_group]))

    def record(self) -> None:
        from yade import O
        load = float(sum(O.forces.f(int(i))[2] for i in self.load_group))
        reaction = -float(sum(O.forces.f(int(i))[2] for i in np.r_[self.left, self.right]))
        c = self.spec.cracks()
        self.curve.add(O.time, O.iter, self.z0 - self._load_height(), load, reaction, c["tensile"], c["shear"])

    def bend(self, strain_rate: float = 1.0, mode: str = "velocity", post_peak_drop: float = 0.3,
             max_deflection: float = 0.01, increment: float = 5e-5, balance: float = 0.02,
             max_hold_steps: int = 20000, record_every: int = 20) -> SenbResult:
        """The load group moves down until the load has fallen by post_peak_drop of its peak (or the deflection
        reaches max_deflection·W). mode 'velocity': at ε̇·W throughout (a fracture test: a bond's failure
        opening is a fraction of a µm, so the load must rise smoothly, not in steps). mode 'incremental'
        (§3.3.3's procedure, for elastic stiffness): steps of increment·W at ε̇·W, each held until the load and
        the supports' reaction agree within `balance` and the load is steady; a beam loaded at a constant rate
        rings on its bending mode, so its early stiffness depends on the rate (±20 % here)."""
        from yade import O
        if mode not in ("velocity", "incremental"):
            raise ValueError(f"mode = {mode!r}, allowed: 'velocity', 'incremental'")
        check_number("strain_rate", strain_rate, 0, 1e5, lo_open=True)
        check_number("increment", increment, 0, 0.1, lo_open=True)
        v = strain_rate * self.depth
        n_move = max(1, int(round(increment * self.depth / v / O.dt))) if mode == "incremental" else record_every
        self.record()
        peak, stop = 0.0, "max_deflection"
        held_rows = [0]                        # the equilibrium states (incremental: the ends of the holds)
        t0, rise = O.time, RISE_DEFLECTION * self.depth / v
        while self.curve.rows[-1][2] < max_deflection * self.depth:
            # velocity mode: the speed ramps up over the first RISE_DEFLECTION·W (a sudden start rings)
            w = v * min(1.0, (O.time - t0) / rise) if mode == "velocity" else increment * self.depth / (n_move * O.dt)
            for i in self.load_group:
                O.bodies[int(i)].state.vel = (0, 0, -w)
            run_steps(n_move)
            if mode == "incremental":
                for i in self.load_group:
                    O.bodies[int(i)].state.vel = (0, 0, 0)
                held, last = 0, None
                while held < max_hold_steps:
                    run_steps(record_every)
                    held += record_every
                    self.record()
                    p, r = self.curve.rows[-1][3], self.curve.rows[-1][4]
                    scale = balance * max(abs(p), abs(r), 1e-12)
                    # balanced and steady: load and reaction agree, and the load no longer moves
                    if abs(p - r) <= scale and last is not None and abs(p - last) <= 0.25 * scale:
                        break
                    last = p
            else:
                self.record()
            held_rows.append(len(self.curve.rows) - 1)
            p = self.curve.rows[-1][3]
            peak = max(peak, p)
            # past the peak once bonds have broken (not a dip of the elastic response)
            if peak > 0 and p < (1.0 - post_peak_drop) * peak and sum(self.spec.cracks().values()):
                stop = "post_peak_drop"
                break
        for i in self.load_group:
            O.bodies[int(i)].state.vel = (0, 0, 0)
        load, defl = self.curve.array("load"), self.curve.array("deflection")
        p_max = float(load.max())
        stiffness = _slope(defl[held_rows], load[held_rows], (0.0, 0.6) if mode == "incremental" else (0.2, 0.6))
        return SenbResult(test="senb", peak_load=p_max, deflection_at_peak=float(defl[int(np.argmax(load))]),
                          stiffness=stiffness, compliance=1.0 / stiffness if stiffness > 0 else float("nan"),
                          held_records=held_rows,
                          k_ic=senb_toughness(p_max, self.depth, self.thickness, self.notch_ratio)
                          if self.notch_ratio > 0 else None,
                          depth=self.depth, thickness=self.thickness, span=self.span,
                          notch_ratio=self.notch_ratio, support_particles=int(len(self.left) + len(self.right)),
                          load_particles=int(len(self.load_group)),
                          **run_record(self.spec, self.packing, self.curve, stop, self.t0, self.dt_crit))
