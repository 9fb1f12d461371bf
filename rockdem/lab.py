"""Laboratory scenes on a bonded cylinder (§3.3–§3.5): compression (UCS, triaxial), direct tension,
dynamic compression and SHPB, with their recorders and the derived macro-properties.

The cylinder's axis is z, from −H/2 to H/2. Compression: rigid platens (YADE walls with a FrictMat)
at both ends, the bottom one fixed; stresses σ_top, σ_bot = end-platen force / initial cross-section.
Tension and SHPB grip the end layers of particles instead (a "strong interface", §3.4.4).
Lateral strain is the mean relative radial displacement of the membrane boundary particles.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from .fragments import sieve_size
from .membrane import Membrane, RigidSleeve, install
from .packing import POROSITY, RADIUS_RATIO, PackingSpec, make_packing
from rockfrag.quantities import Q, deprecated_options
from rockfrag.yade import batch_argv
from rockfrag.validation import check_number

from .params import Micro
from .results import CompressionResult, DynamicResult, LabResult, ShpbResult, TensionResult
from .specimen import Specimen, run_steps

CONFINEMENTS = ("membrane", "rigid")
#: dynamic compression: the two end stresses must agree within this fraction before the peak (SHPB practice
#: asks for about 5 %; a coarse packing's stress noise is of that order)
EQUILIBRIUM_TOL = 0.1


def macro_properties(eps_a: np.ndarray, eps_l: np.ndarray, sigma1: np.ndarray, sigma3: float = 0.0,
                     band: tuple[float, float] = (0.4, 0.6)) -> dict:
    """E (tangent at 50 % of the peak deviator), ν (dε_lat/dε_ax there; compression and lateral
    expansion positive),
    peak σ1 and the axial strain at the peak, from a compression curve (compression positive).

    The tangent is the least-squares slope over the pre-peak points whose deviator lies in `band` of
    the peak; with fewer than 3 such points the two points bracketing 50 % are used.
    """
    ea, el, s1 = (np.asarray(a, float) for a in (eps_a, eps_l, sigma1))
    if not (ea.size == el.size == s1.size) or ea.size < 3:
        raise ValueError("eps_a, eps_l and sigma1 must be equal-length arrays of >= 3 points")
    q = s1 - sigma3
    ip = int(np.argmax(q))
    qp = q[ip]
    pre = np.arange(ip + 1)
    sel = pre[(q[pre] >= band[0] * qp) & (q[pre] <= band[1] * qp)]
    if sel.size < 3:
        k = int(np.searchsorted(q[pre], 0.5 * qp)) if np.all(np.diff(q[pre]) >= 0) else \
            int(np.argmax(q[pre] >= 0.5 * qp))
        sel = pre[max(k - 1, 0): k + 1]
    if sel.size < 2 or np.ptp(ea[sel]) == 0:
        young = poisson = float("nan")
    else:
        young = float(np.polyfit(ea[sel], q[sel], 1)[0])
        poisson = float(np.polyfit(ea[sel], el[sel], 1)[0])
    return {"young": young, "poisson": poisson, "peak_stress": float(s1[ip]), "peak_deviator": float(qp),
            "failure_strain": float(ea[ip])}


@dataclass
class Curve:
    """Time series recorded during a scene (SI units; compression and contraction as stated per key)."""
    rows: list = field(default_factory=list)
    keys: tuple = ("time", "step", "eps_axial", "eps_lateral", "sigma_top", "sigma_bottom", "sigma_axial",
                   "confinement", "cracks_tensile", "cracks_shear")

    def add(self, *values) -> None:
        self.rows.append(tuple(float(v) for v in values))

    def array(self, key: str) -> np.ndarray:
        return np.array([r[self.keys.index(key)] for r in self.rows])

    def as_dict(self) -> dict:
        return {k: self.array(k).tolist() for k in self.keys}


def platens(micro: Micro, lo: float, hi: float, axis: int, friction_deg: float) -> tuple:
    """Two rigid platens (YADE walls with a FrictMat of the bonds' contact stiffness) normal to `axis` at
    coordinates lo (facing +) and hi (facing −); returns their bodies (lower, upper)."""
    import yade
    from yade import O, utils
    mat = O.materials.append(yade.FrictMat(young=math.pi * micro.young_c / 2.0, poisson=micro.ks_kn,
                                           frictionAngle=math.radians(friction_deg), density=7800, label="platen"))
    return (O.bodies[O.bodies.append(utils.wall(lo, axis=axis, sense=1, material=mat))],
            O.bodies[O.bodies.append(utils.wall(hi, axis=axis, sense=-1, material=mat))])


def platen_stiffness(micro: Micro, radii: np.ndarray) -> np.ndarray:
    """Per particle: the stiffness a platen contact may add (two platens' K_n + K_s of Eq. 3-6 at D_eq = 2r), for
    the critical time step."""
    return 2.0 * math.pi * micro.young_c * (2 * radii) / 4.0 * (1.0 + micro.ks_kn)


def bonded_cylinder(micro: Micro, radius: float, length: float, n_particles: int, *, seed: int, damping: float,
                    dt_safety: float, porosity: float, radius_ratio: float,
                    softening: Optional[float] = None) -> tuple:
    """The bonded specimen of a lab scene: a packed cylinder (radius, length along z) and its bonds (softened when
    `softening` is given). Returns (packing, Specimen)."""
    check_number("radius", radius, 0, 10, lo_open=True)
    check_number("dt_safety", dt_safety, 0, 1, lo_open=True)
    packing = make_packing(PackingSpec("cylinder", radius, length, int(n_particles), porosity=porosity,
                                       radius_ratio=radius_ratio, seed=seed))
    spec = Specimen.build(packing.spheres, micro, seed=seed, damping=damping)
    if softening is not None:
        Q["softening"].check(softening)
        spec.soften(softening)
    return packing, spec


def run_record(spec: Specimen, packing, curve: Curve, stop: str, t0: float, dt_crit: float) -> dict:
    """The fields of rockdem.results.LabResult every scene shares: how it ran, and its recorder."""
    from yade import O
    return {"stop_reason": stop, "steps": int(O.iter), "dt": float(O.dt), "dt_critical": dt_crit,
            "n_particles": int(len(spec.ids)), "porosity": packing.porosity, "mean_radius": packing.mean_radius,
            "n_bonds": int(spec.n_bonds_initial), "cracks": spec.cracks(),
            # E_C: the broken bonds' elastic energy at failure plus a softening branch's damage work
            "cracking_energy": spec.cracking_energy(),
            "softening": spec.softening.record() if spec.softening else None,
            "wall_time_s": time.time() - t0, "curve": curve.as_dict()}


class Lab:
    """A bonded cylinder in YADE with the engines and recorders of the laboratory scenes."""

    def __init__(self, micro: Micro, radius: float, height: float, n_particles: int, seed: int = 0,
                 damping: float = 0.7, dt_safety: float = 0.5, porosity: float = POROSITY,
                 platen_friction_deg: Optional[float] = None, grip: bool = False,
                 softening: Optional[float] = None, radius_ratio: float = RADIUS_RATIO):
        """softening: (δ_u − δ_p)/δ_p of a tension-softening branch on every bond (rockdem/softening.py);
        None: brittle bonds (the default). porosity, radius_ratio: the packing's target porosity and upper/lower
        radius (rockdem.packing.PackingSpec)."""
        from yade import O
        check_number("height", height, 0, 10, lo_open=True)
        self.micro, self.radius, self.seed = micro, float(radius), int(seed)
        self.packing, self.spec = bonded_cylinder(micro, radius, height, n_particles, seed=seed, damping=damping,
                                                  dt_safety=dt_safety, porosity=porosity, radius_ratio=radius_ratio,
                                                  softening=softening)
        sph = self.packing.spheres
        self.ids = self.spec.ids
        self.radii = sph[:, 3].copy()
        self.area = math.pi * radius ** 2                             # initial cross-section
        self.z_lo = float((sph[:, 2] - sph[:, 3]).min())
        self.z_hi = float((sph[:, 2] + sph[:, 3]).max())
        self.h0 = self.z_hi - self.z_lo
        self.curve = Curve()
        self.membrane = Membrane(self.ids, self.radii, radius, self.h0, 0.0)   # also the lateral-strain gauge
        self._membrane_runner = install(self.membrane, self.spec.add_engine)
        self.sleeve: Optional[RigidSleeve] = None
        self.top = self.bottom = None
        self.grip_top = self.grip_bottom = np.empty(0, np.int64)
        if grip:
            self._grip()
        else:
            self._platens(micro.friction_deg * micro.residual_ratio if platen_friction_deg is None
                          else platen_friction_deg)
        self.dt_crit = self.spec.critical_time_step(platen_stiffness(micro, self.radii))
        O.dt = dt_safety * self.dt_crit
        self.confinement = 0.0
        self.rho_ref = np.hypot(sph[:, 0], sph[:, 1])
        self.h_ref = self.height()
        self.wall_time0 = time.time()

    # ------------------------------------------------------------------ boundaries
    def _platens(self, friction_deg: float) -> None:
        self.bottom, self.top = platens(self.micro, self.z_lo, self.z_hi, 2, friction_deg)

    def _grip(self) -> None:
        """Grip the particles within one largest diameter of each end: they move with their end."""
        from yade import O
        sph = self.packing.spheres
        d = 2 * self.radii.max()
        self.grip_bottom = self.ids[sph[:, 2] - sph[:, 3] <= self.z_lo + d]
        self.grip_top = self.ids[sph[:, 2] + sph[:, 3] >= self.z_hi - d]
        for i in np.r_[self.grip_bottom, self.grip_top]:
            b = O.bodies[int(i)]
            b.state.blockedDOFs = "xyzXYZ"
            b.state.vel = (0, 0, 0)
            b.state.angVel = (0, 0, 0)

    def confine(self, kind: str, pressure: float, interval: int = 100, ramp_steps: int = 2000,
                tol: float = 0.01, max_steps: int = 200000, depth: float = 2.0) -> None:
        """All-round pressure p to equilibrium (§3.3.3): lateral p by the membrane or the rigid sleeve,
        axial p by a stress-controlled top platen, until both end stresses are within tol of p."""
        from yade import O
        if kind not in CONFINEMENTS:
            raise ValueError(f"confinement = {kind!r}, allowed: {CONFINEMENTS}")
        check_number("confinement", pressure, 0, 1e9)
        self.membrane.depth = float(depth)
        if kind == "membrane":
            self.membrane.set_interval(interval)
            self._membrane_runner.iterPeriod = self.membrane.period
        else:
            self.sleeve = RigidSleeve(self.ids, self.radii, self.micro.young_c, self.radius, self.height, 0.0)
            install(self.sleeve, self.spec.add_engine)
        if pressure == 0:
            return
        e_guess = self.micro.young_c
        done = 0
        while done < max_steps:
            frac = min(1.0, (done + 1) / ramp_steps)
            p = frac * pressure
            if kind == "membrane":
                self.membrane.pressure = p
            else:
                self.sleeve.pressure = p
            s_top, s_bot = self.end_stresses()
            # stress-controlled top platen: move by a fraction of the strain that restores p axially
            v = 0.01 * (s_top - p) / e_guess * self.height() / O.dt
            self.top.state.vel = (0, 0, float(v))
            run_steps(10)
            done += 10
            if frac == 1.0 and abs(s_top - pressure) < tol * pressure and abs(s_bot - pressure) < tol * pressure:
                break
        self.top.state.vel = (0, 0, 0)
        self.confinement = pressure
        self._reset_reference()

    def _reset_reference(self) -> None:
        pos = self.membrane.positions()
        self.rho_ref = np.hypot(pos[:, 0], pos[:, 1])
        self.h_ref = self.height()

    # ------------------------------------------------------------------ measurements
    def height(self) -> float:
        """Platen distance, or for gripped ends the distance between the grips' mean heights."""
        if self.top is not None:
            return float(self.top.state.pos[2] - self.bottom.state.pos[2])
        from yade import O
        zt = np.mean([O.bodies[int(i)].state.pos[2] for i in self.grip_top])
        zb = np.mean([O.bodies[int(i)].state.pos[2] for i in self.grip_bottom])
        return float(zt - zb)

    def end_stresses(self) -> tuple[float, float]:
        """Compressive stresses on the top and bottom ends (Pa; tension negative)."""
        from yade import O
        if self.top is not None:
            return (float(O.forces.f(self.top.id)[2]) / self.area, -float(O.forces.f(self.bottom.id)[2]) / self.area)
        ft = sum(O.forces.f(int(i))[2] for i in self.grip_top)       # grip-internal forces cancel
        fb = sum(O.forces.f(int(i))[2] for i in self.grip_bottom)
        return float(ft) / self.area, -float(fb) / self.area

    def lateral_strain(self) -> float:
        b = self.membrane.boundary
        if b.size == 0:
            return 0.0
        pos = self.membrane.positions(b)
        # relative radial displacement: unbiased also for boundary particles inside the outer layer,
        # which the cell rule of §3.3.1 selects at coarse resolutions (few particles across the radius)
        ref = self.rho_ref[b]
        ok = ref > 0.25 * self.radius
        return float(np.mean(np.hypot(pos[ok, 0], pos[ok, 1]) / ref[ok] - 1.0))

    def record(self) -> None:
        from yade import O
        s_top, s_bot = self.end_stresses()
        c = self.spec.cracks()
        p = self.confinement
        self.curve.add(O.time, O.iter, (self.h_ref - self.height()) / self.h_ref, self.lateral_strain(),
                       s_top, s_bot, 0.5 * (s_top + s_bot), p, c["tensile"], c["shear"])

    # ------------------------------------------------------------------ loading
    def compress(self, strain_rate: float = 1.0, mode: str = "velocity", increment: float = 2e-5,
                 balance: float = 0.01, max_strain: float = 0.03, post_peak_drop: float = 0.2,
                 post_peak_strain: float = 0.002, record_every: int = 20, max_hold_steps: int = 5000,
                 progress: Optional[Callable[[str], None]] = None) -> CompressionResult:
        """Axial loading by the top platen, bottom fixed, until the deviator has fallen by post_peak_drop
        of its peak (or post_peak_strain past the peak, or max_strain).

        mode 'velocity': constant platen velocity ε̇·H. mode 'incremental' (§3.3.3): increments of axial
        strain `increment`, applied at ε̇·H, each held until the two end stresses agree within `balance`.
        """
        from yade import O
        if mode not in ("velocity", "incremental"):
            raise ValueError(f"mode = {mode!r}, allowed: 'velocity', 'incremental'")
        check_number("strain_rate", strain_rate, 0, 1e5, lo_open=True)
        p = self.confinement
        v = strain_rate * self.h_ref
        self.record()
        peak, peak_eps, last_msg = -np.inf, 0.0, time.time()
        eps = 0.0
        stop = "max_strain"
        while eps < max_strain:
            if mode == "velocity":
                self.top.state.vel = (0, 0, -v)
                run_steps(record_every)
            else:
                n_move = max(1, int(round(increment * self.h_ref / v / O.dt)))
                self.top.state.vel = (0, 0, -increment * self.h_ref / (n_move * O.dt))
                run_steps(n_move)
                self.top.state.vel = (0, 0, 0)
                held = 0
                while held < max_hold_steps:
                    run_steps(record_every)
                    held += record_every
                    s_t, s_b = self.end_stresses()
                    if abs(s_t - s_b) <= balance * max(abs(s_t), abs(s_b), 1.0):
                        break
            self.record()
            row = self.curve.rows[-1]
            eps, q = row[2], row[6] - p
            if q > peak:
                peak, peak_eps = q, eps
            if peak > 0 and q < (1.0 - post_peak_drop) * peak:
                stop = "post_peak_drop"
                break
            if peak > 0 and eps > peak_eps + post_peak_strain:
                stop = "post_peak_strain"
                break
            if progress and time.time() - last_msg > 10:
                progress(f"step {O.iter}: eps_a={eps:.5f} sigma1={row[6] / 1e6:.2f} MPa peak q={peak / 1e6:.2f} MPa")
                last_msg = time.time()
        self.top.state.vel = (0, 0, 0)
        return self._summary(stop, p)

    def dynamic(self, strain_rate: float, rise_time: float, duration: Optional[float] = None,
                post_peak_drop: float = 0.5, max_strain: float = 0.03, hold_time: Optional[float] = None,
                record_every: int = 5, equilibrium_tol: float = EQUILIBRIUM_TOL) -> DynamicResult:
        """Dynamic compression with a shaped pulse (SHPB-like, §3.5.3): both platens move towards each other,
        each at ½ε̇H, their speed rising over `rise_time` on a half-cosine ramp (pulse shaping: a sudden step
        puts the two ends out of equilibrium by ρcv), until the stress has fallen by post_peak_drop of its
        peak, the strain reaches max_strain or the loading has lasted `duration` (the pulse; None: no limit).
        Then the platens stop and the specimen is followed for `hold_time` (default: rise_time) before its
        fragments are taken.

        Stress equilibrium: the largest |σ_top − σ_bottom| / σ_mean over the points before the peak whose mean
        stress is at least half the peak (`equilibrium_error`), held against equilibrium_tol.
        """
        from yade import O
        check_number("strain_rate", strain_rate, 0, 1e5, lo_open=True)
        check_number("rise_time", rise_time, 0, 1)
        if duration is not None:
            check_number("duration", duration, 0, 10, lo_open=True)
        v = 0.5 * strain_rate * self.h_ref
        t0 = O.time
        ramp = lambda t: 1.0 if t >= rise_time else 0.5 - 0.5 * math.cos(math.pi * t / rise_time)
        self.record()
        peak, stop = -np.inf, "max_strain"
        while self.curve.rows[-1][2] < max_strain:
            t = O.time - t0
            if duration is not None and t >= duration:
                stop = "end_of_pulse"
                break
            w = v * ramp(t)
            self.top.state.vel, self.bottom.state.vel = (0, 0, -w), (0, 0, w)
            run_steps(record_every)
            self.record()
            s = self.curve.rows[-1][6]
            peak = max(peak, s)
            if peak > 0 and s < (1.0 - post_peak_drop) * peak:
                stop = "post_peak_drop"
                break
        self.top.state.vel = self.bottom.state.vel = (0, 0, 0)
        t_load = O.time - t0
        hold = rise_time if hold_time is None else hold_time
        run_steps(int(math.ceil(hold / O.dt)))
        self.record()
        c = self.curve
        s_mean, s_top, s_bot = c.array("sigma_axial"), c.array("sigma_top"), c.array("sigma_bottom")
        ip = int(np.argmax(s_mean))
        pre = np.arange(ip + 1)
        pre = pre[s_mean[pre] >= 0.5 * s_mean[ip]]
        err = float(np.max(np.abs(s_top[pre] - s_bot[pre]) / s_mean[pre]))
        t_peak = float(c.array("time")[ip] - t0)
        pos, _, mass, rad = self.spec.particle_arrays()
        index = {int(b): k for k, b in enumerate(self.ids)}
        frags = [{"mass": f.mass, "n_particles": f.n_particles,
                  "sieve_size": sieve_size(pos[[index[int(i)] for i in f.ids]], rad[[index[int(i)] for i in f.ids]])}
                 for f in self.spec.fragments()]
        return self._summary(stop, 0.0, DynamicResult, strain_rate=strain_rate,
                             strain_rate_at_peak=strain_rate * ramp(t_peak), rise_time=rise_time, peak_time=t_peak,
                             loading_time=t_load, equilibrium_error=err, equilibrium_tolerance=equilibrium_tol,
                             in_equilibrium=bool(err <= equilibrium_tol),
                             largest_fraction=frags[0]["mass"] / float(np.sum(mass)), fragment_sizes=frags,
                             block_mass=float(np.sum(mass)))

    def pull(self, strain_rate: float = 1.0, max_strain: float = 0.01, post_peak_drop: float = 0.5,
             record_every: int = 20) -> TensionResult:
        """Direct tension (§3.4.4): the top grip moves up at ε̇·H, the bottom grip is fixed."""
        from yade import O
        v = strain_rate * self.h_ref
        for i in self.grip_top:
            O.bodies[int(i)].state.vel = (0, 0, v)
        self.record()
        peak, stop = 0.0, "max_strain"
        while True:
            run_steps(record_every)
            self.record()
            row = self.curve.rows[-1]
            t = -row[6]
            peak = max(peak, t)
            if peak > 0 and t < (1 - post_peak_drop) * peak:
                stop = "post_peak_drop"
                break
            if -row[2] > max_strain:
                break
        return self._summary(stop, 0.0, TensionResult)

    def drive(self, times: np.ndarray, v_bottom: np.ndarray, v_top: np.ndarray,
              record_every: int = 5) -> ShpbResult:
        """SHPB (§3.5.3.2): the two end platens follow prescribed axial velocity histories (m/s, +z up; the
        input end is the bottom, moving +z, the output end the top). Stress by Eq. 3-11 (the printed
        F_output + F_output is read as F_input + F_output): σ_s = (F_in + F_out)/(2 A_s); strain from the
        platens' distance, i.e. the integral of the strain rate (V_in − V_out)/l_s."""
        from yade import O
        self.record()
        t_end = float(times[-1])
        while O.time < t_end:
            self.bottom.state.vel = (0, 0, float(np.interp(O.time, times, v_bottom)))
            self.top.state.vel = (0, 0, float(np.interp(O.time, times, v_top)))
            run_steps(record_every)
            self.record()
        self.bottom.state.vel = self.top.state.vel = (0, 0, 0)
        return self._summary("end_of_history", 0.0, ShpbResult,
                             velocity_history=np.column_stack([times, v_bottom, v_top]).tolist())

    # ------------------------------------------------------------------ results
    def _summary(self, stop: str, p: float, kind: type[LabResult] = CompressionResult, **extra) -> LabResult:
        """The scene's result of type `kind`: the curve's macro-properties, the run, and `extra` fields."""
        c = self.curve
        ea, el, s1 = c.array("eps_axial"), c.array("eps_lateral"), c.array("sigma_axial")
        if kind is TensionResult:
            props = macro_properties(-ea, -el, -s1, 0.0)
            props = {"tensile_strength": props["peak_stress"], "young": props["young"],
                     "poisson": props["poisson"], "failure_strain": props["failure_strain"]}   # elongation
        else:
            props = macro_properties(ea, el, s1, p)
        return kind(**props, confinement=p, boundary_particles=int(self.membrane.boundary.size),
                    **run_record(self.spec, self.packing, c, stop, self.wall_time0, self.dt_crit), **extra)

    def transit_time(self, young: float) -> float:
        """Time a P wave of speed sqrt(young / bulk density) takes along the specimen (bulk density: the particles'
        density times the packing's solid fraction)."""
        return self.h_ref / math.sqrt(young / (self.micro.density * (1.0 - self.packing.porosity)))

    def boundary_pressures(self) -> dict:
        """Per-particle confining pressure F_i/(π R_i²) and positions (z, ρ) of the boundary particles
        (Figs. 3-6, 3-7) for the active confinement."""
        b = self.membrane.boundary
        pos = self.membrane.positions(b)
        if self.sleeve is not None:
            pres = self.sleeve.particle_pressure(b)
        else:
            pres = self.membrane.particle_pressure()
        return {"z": pos[:, 2].tolist(), "rho": np.hypot(pos[:, 0], pos[:, 1]).tolist(), "pressure": pres.tolist()}


# ---------------------------------------------------------------------- command line of the scene scripts
def synthetic_pulse(strain_rate: float = 53.4, length: float = 13.1e-3, rise: float = 30e-6,
                    duration: float = 400e-6, transmitted: float = 0.2, n: int = 801) -> np.ndarray:
    """Default SHPB histories (the measured ones exist only as figures, Figs. 3-35, 3-36): columns
    time (s), input-end velocity, output-end velocity (m/s, along +z). The input end accelerates with a
    smooth ramp of `rise` to a plateau; the output end follows at `transmitted` times that, delayed by
    the specimen's wave transit time, so that (V_in − V_out)/l_s ≈ strain_rate on the plateau."""
    t = np.linspace(0.0, duration, n)
    v0 = strain_rate * length / (1.0 - transmitted)
    ramp = lambda tt: np.where(tt <= 0, 0.0, np.where(tt >= rise, 1.0, 0.5 - 0.5 * np.cos(np.pi * tt / rise)))
    delay = length / 3000.0
    return np.column_stack([t, v0 * ramp(t), transmitted * v0 * ramp(t - delay)])


def _parser(kind: str):
    import argparse
    ap = argparse.ArgumentParser(prog=f"{kind}.py", description=f"{kind} scene of the bonded DEM rock (§3.3–§3.5)")
    g = ap.add_argument_group("micro-parameters (SI, degrees)")
    g.add_argument("--young-c", type=float, default=27.2e9)
    g.add_argument("--ks-kn", type=float, default=0.098)
    g.add_argument("--cohesion", type=float, default=385e6)
    g.add_argument("--friction-deg", type=float, default=60.0)
    g.add_argument("--tensile", type=float, default=110.2e6)
    g.add_argument("--density", type=float, default=2600.0)
    g.add_argument("--interaction-range", type=float, default=1.1)
    g.add_argument("--rolling-a", type=float, default=0.0, help="K_r = a·K_s·r² (Eq. 6-6); 0 = off")
    g.add_argument("--rolling-limit-deg", type=float, default=None, help="θ_lim of Eq. 6-7, degrees")
    g.add_argument("--weibull-k", type=float, default=None, help="Weibull shape of the strength disorder (Eq. 6-8)")
    g.add_argument("--softening", type=float, default=None,
                   help="(δ_u − δ_p)/δ_p of a tension-softening branch (rockdem/softening.py), > 0; default: brittle")
    g = ap.add_argument_group("specimen")
    shpb = kind == "shpb"
    if kind == "senb":
        g.add_argument("--depth", type=float, default=0.04, help="beam depth W, m (span 4W, length 4.5W)")
        g.add_argument("--thickness", type=float, default=0.02, help="beam thickness B, m")
        g.add_argument("--notch-ratio", type=float, default=0.5, help="notch depth / W, in [0, 0.8]")
    else:
        g.add_argument("--radius", type=float, default=10.8e-3 if shpb else 25e-3, help="m")
    if kind == "brazilian":
        g.add_argument("--thickness", type=float, default=25e-3, help="disc thickness, m")
    elif kind != "senb":
        g.add_argument("--height", type=float, default=13.1e-3 if shpb else 100e-3, help="m")
    g.add_argument("--n-particles", type=int, default=600)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--damping", type=float, default=0.0 if kind in ("dynamic", "shpb") else 0.7)
    g.add_argument("--dt-safety", type=float, default=0.5)
    g.add_argument("--porosity", type=float, default=POROSITY, help="the packing's target porosity (rockdem.packing)")
    g.add_argument("--radius-ratio", type=float, default=RADIUS_RATIO, help="the packing's upper / lower radius (mean ± 1σ)")
    g = ap.add_argument_group("loading")
    g.add_argument("--strain-rate", type=float, default=1.0, help="1/s")
    if kind in ("brazilian", "senb"):
        g.add_argument("--post-peak-drop", type=float, default=0.3)
    if kind == "dynamic":
        g.add_argument("--rise-time", type=float, default=None,
                       help="s, the pulse's rise (half-cosine); default: 4 transits of a wave at sqrt(E_c / bulk "
                            "density), about 2.5-3 transits of the specimen's own P wave")
        g.add_argument("--duration", type=float, default=None, help="s, the loading pulse; default: no limit")
        g.add_argument("--hold-time", type=float, default=None, help="s after the loading; default: the rise time")
        g.add_argument("--max-strain", type=float, default=0.03)
        g.add_argument("--post-peak-drop", type=float, default=0.5)
    if kind in ("triaxial", "ucs"):
        g.add_argument("--mode", choices=("velocity", "incremental"), default="velocity")
        g.add_argument("--increment", type=float, default=2e-5, help="axial strain per increment (incremental)")
        g.add_argument("--max-strain", type=float, default=0.03)
        g.add_argument("--post-peak-drop", type=float, default=0.2)
        g.add_argument("--post-peak-strain", type=float, default=0.002)
    if kind == "triaxial":
        g.add_argument("--confinement", type=float, default=10e6, help="Pa")
        g.add_argument("--boundary", choices=CONFINEMENTS, default="membrane")
        g.add_argument("--interval", type=int, default=100, help="membrane re-identification, steps")
        g.add_argument("--membrane-depth", type=float, default=2.0,
                       help="pipe thickness of the cell grid in largest diameters (2 in the reference)")
    if shpb:
        g.add_argument("--velocities", help="CSV: time, input-end velocity, output-end velocity (SI); "
                                           "default: a synthetic pulse")
        g.add_argument("--pulse-rate", type=float, default=53.4, help="strain rate of the synthetic pulse")
    ap.add_argument("--fragments", action="store_true", help="report the fragments at the end")
    ap.add_argument("--out", required=True, help="result JSON")
    ap.add_argument("--plots", help="directory for the plots")
    return ap


def _plot(c: dict, outdir: str, title: str) -> None:
    import os
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(outdir, exist_ok=True)
    ea, el = np.array(c["eps_axial"]) * 100, np.array(c["eps_lateral"]) * 100
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(ea, np.array(c["sigma_top"]) / 1e6, lw=0.8, label="top end")
    ax[0].plot(ea, np.array(c["sigma_bottom"]) / 1e6, lw=0.8, label="bottom end")
    ax[0].plot(ea, np.array(c["sigma_axial"]) / 1e6, "k", lw=1.2, label="mean (σ1)")
    ax[0].plot(el, np.array(c["sigma_axial"]) / 1e6, "g--", lw=1, label="vs lateral strain")
    ax[0].set_xlabel("strain (%)"); ax[0].set_ylabel("axial stress (MPa)"); ax[0].legend(); ax[0].set_title(title)
    ax[1].plot(ea, c["cracks_tensile"], label="tensile")
    ax[1].plot(ea, c["cracks_shear"], label="shear")
    ax[1].set_xlabel("axial strain (%)"); ax[1].set_ylabel("broken bonds"); ax[1].legend()
    ax[1].set_title("crack history (Fig. 3-18)")
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "curve_cracks.png"), dpi=120)
    plt.close(fig)


def _run_scene(kind: str, args, micro: Micro) -> tuple[LabResult, Specimen]:
    """Build and load the scene of yade_scripts/<kind>.py; its result and its specimen."""
    import sys
    common = dict(seed=args.seed, damping=args.damping, dt_safety=args.dt_safety, softening=args.softening,
                  porosity=args.porosity, radius_ratio=args.radius_ratio)
    if kind in ("brazilian", "senb"):
        from .tensile import BrazilianDisc, NotchedBeam
        check_number("post_peak_drop", args.post_peak_drop, 0, 1, lo_open=True, hi_open=True)
        if kind == "brazilian":
            disc = BrazilianDisc(micro, args.radius, args.thickness, args.n_particles, **common)
            return disc.compress(args.strain_rate, post_peak_drop=args.post_peak_drop), disc.spec
        beam = NotchedBeam(micro, args.depth, args.thickness, args.n_particles, notch_ratio=args.notch_ratio, **common)
        return beam.bend(args.strain_rate, post_peak_drop=args.post_peak_drop), beam.spec
    if kind not in ("triaxial", "ucs", "dynamic", "tension", "shpb"):
        raise ValueError(f"scene kind {kind!r} unknown")
    lab = Lab(micro, args.radius, args.height, args.n_particles, grip=kind == "tension", **common)
    if kind == "tension":
        return lab.pull(args.strain_rate), lab.spec
    if kind == "dynamic":
        rise = 4.0 * lab.transit_time(micro.young_c) if args.rise_time is None else args.rise_time
        return lab.dynamic(args.strain_rate, rise, duration=args.duration, post_peak_drop=args.post_peak_drop,
                           max_strain=args.max_strain, hold_time=args.hold_time), lab.spec
    if kind == "shpb":
        if args.velocities:
            hist = np.loadtxt(args.velocities, delimiter=",", comments="#", ndmin=2)
            if hist.shape[1] != 3 or np.any(np.diff(hist[:, 0]) <= 0):
                raise ValueError("--velocities: need 3 columns (time, v_input, v_output) with increasing time")
        else:
            hist = synthetic_pulse(args.pulse_rate, length=args.height)
        return lab.drive(hist[:, 0], hist[:, 1], hist[:, 2]), lab.spec
    if kind == "triaxial":
        lab.confine(args.boundary, args.confinement, interval=args.interval, depth=args.membrane_depth)
    res = lab.compress(args.strain_rate, mode=args.mode, increment=args.increment, max_strain=args.max_strain,
                       post_peak_drop=args.post_peak_drop, post_peak_strain=args.post_peak_strain,
                       progress=lambda m: print(m, file=sys.stderr, flush=True))
    if kind == "triaxial":
        res = replace(res, boundary=args.boundary, boundary_pressures=lab.boundary_pressures())
    return res, lab.spec


def main(kind: str, argv: Optional[list] = None) -> int:
    """Entry point of yade_scripts/<kind>.py: run one scene, write the JSON (and plots)."""
    import json
    import os
    import sys
    from . import code_version
    parser = _parser(kind)
    args = parser.parse_args(deprecated_options(batch_argv(parser, sys.argv[1:] if argv is None else argv)))
    try:
        micro = Micro(young_c=args.young_c, ks_kn=args.ks_kn, cohesion=args.cohesion, friction_deg=args.friction_deg,
                      tensile=args.tensile, density=args.density, interaction_range=args.interaction_range,
                      rolling_a=args.rolling_a, rolling_limit_deg=args.rolling_limit_deg, weibull_k=args.weibull_k)
        check_number("n_particles", args.n_particles, 50, 1e6)
        check_number("damping", args.damping, 0, 1, hi_open=True)
        res, spec = _run_scene(kind, args, micro)
        res = replace(res, fragments=[f.record() for f in spec.fragments()] if args.fragments else None,
                      scene=kind, parameters=vars(args), seed=args.seed, code_version=code_version())
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(res.to_json(), fh)
    os.replace(tmp, args.out)
    if args.plots and "sigma_axial" in res.curve:
        _plot(res.curve, args.plots, kind)
    return 0
