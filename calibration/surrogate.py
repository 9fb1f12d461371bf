"""Calibration on a structure's dimensionless design (docs/decisions.md D-075).

A bonded packing's quasi-static response is homogeneous: strengths × λ and σ3 × λ give σ1 × λ, and E ∝ E_c. One
design over the dimensionless micro-parameters (c/T, φ, K_s/K_n [, the softening ratio]) at E_c = 50 GPa,
T = 20 MPa, each point run at σ3 = 0, 0.05, 0.15, 0.4 × its UCS and in direct tension, therefore serves every
material of that structure: quadratic least squares of UCS/T, σt/T, ν, E/E_c and the envelope's shape propose a
material's point of least normalised miss m = max(|ΔE|/tol_E, |Δν|/tol_ν, f/tol_f, |Δσt/σt|/tol_σt); the DEM
verifies it at the material's own E_c, c, T, at most three times, each verification correcting the next
proposal. A material then costs at most three envelopes instead of a search.

    python -m calibration design --interaction-range 1.2 --out D          # D/design.json, runs cached in D/cache
    python -m calibration run M.toml --design D/design.json --out OUT     # OUT/result.json
"""
from __future__ import annotations

import math
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from rockfrag.validation import InputError, read_json

from rockdem.packing import PackingSpec

from .cache import EvaluationCache
from .objective import envelope_misfit
from .simulator import SCENES, YadeScene, scene_version

Simulate = Callable[[dict], dict]

YOUNG_C, TENSILE = 50e9, 20e6          # the design's stiffness and tensile strength (the responses scale)
LEVELS = (0.05, 0.15, 0.4)             # σ3 / UCS of a design point's confined runs
TENSION_RATE = 0.3587                  # 1/s: 9.84 MPa against 9.79 at ten times slower (D-075)
TOL = {"young": 0.05, "poisson": 0.02, "f": 0.05, "tensile": 0.15}
VERIFICATIONS = 3
DESIGN_FORMAT = "rockfrag calibration design 1"
PACKING_DEFAULTS = {f.name: f.default for f in fields(PackingSpec) if f.name in ("porosity", "radius_ratio")}


@dataclass(frozen=True)
class Structure:
    """What is fixed before a material is calibrated: interaction range, a tension-softening branch whose ratio
    is then a calibrated parameter, the packing's target porosity and radius ratio (rockdem.packing)."""
    interaction_range: float = 1.2
    softening: bool = False
    porosity: float = PACKING_DEFAULTS["porosity"]
    radius_ratio: float = PACKING_DEFAULTS["radius_ratio"]

    def scene(self) -> dict:
        """The structure's keys of a scene spec (the softening ratio is a micro-parameter)."""
        return {"interaction_range": self.interaction_range, "porosity": self.porosity,
                "radius_ratio": self.radius_ratio}

    @property
    def dims(self) -> int:
        return 4 if self.softening else 3


# ---------------------------------------------------------------------- the design's coordinates
def micro_of(u: np.ndarray, structure: Structure, young_c: float = YOUNG_C, tensile: float = TENSILE) -> dict:
    """Micro-parameters of a point u of the unit cube: c/T in [1, 30] (log), φ in [10, 75]°, K_s/K_n in
    [0.08, 0.6], the softening ratio in [0.5, 5] (log)."""
    m = {"young_c": float(young_c), "tensile": float(tensile), "cohesion": float(tensile * 30.0 ** u[0]),
         "friction_deg": float(10.0 + 65.0 * u[1]), "ks_kn": float(0.08 + 0.52 * u[2])}
    if structure.softening:
        m["softening"] = float(0.5 * 10.0 ** u[3])
    return m


def unit_of(micro: dict, structure: Structure) -> np.ndarray:
    u = [np.log(micro["cohesion"] / micro["tensile"]) / np.log(30.0), (micro["friction_deg"] - 10.0) / 65.0,
         (micro["ks_kn"] - 0.08) / 0.52]
    if structure.softening:
        u.append(np.log10(micro["softening"] / 0.5))
    return np.array(u)


def sobol_points(structure: Structure) -> np.ndarray:
    """16 points (24 with the softening ratio) of a scrambled Sobol sequence, seed 0."""
    with warnings.catch_warnings():                # 24 is not a power of 2: the balance warning is known
        warnings.simplefilter("ignore", UserWarning)
        return qmc.Sobol(structure.dims, scramble=True, seed=0).random(24 if structure.softening else 16)


# ---------------------------------------------------------------------- the scenes
class CachedScene:
    """The lab scenes behind an on-disk cache (one JSON per simulation in `directory`, keyed with the model
    version): a killed design or calibration resumes where it stopped. `scene`: the simulator (default YADE)."""

    def __init__(self, directory: str | Path, scene: Simulate | None = None):
        self.cache = EvaluationCache(directory, scene_version("yade"))
        self.scene = scene or YadeScene()

    def __call__(self, spec: dict) -> dict:
        return self.cache.get_or_run(spec, self.scene)


def compression(base: dict, micro: dict, sigma3: float) -> dict:
    return {**base, **micro, "scene": "triaxial", "confinement": float(f"{sigma3:.4g}")}


def tension(base: dict, micro: dict) -> dict:
    spec = {k: v for k, v in {**base, **micro}.items() if k not in SCENES["tension"]}
    return {**spec, "scene": "tension", "strain_rate": TENSION_RATE}


def dimensionless(micro: dict, runs: list[dict], sigma3: list[float], ten: dict) -> dict:
    """A point's responses relative to its own T and E_c: UCS/T, σt/T, ν, E/E_c, σ1/UCS − 1 at σ3/UCS, and the
    envelope's shape a, b of σ1/UCS = 1 + a s + b s² (s = σ3/UCS) when it has ≥ 2 confined runs reaching
    s ≥ 0.1."""
    i0 = int(np.argmin(sigma3))
    ucs = float(runs[i0]["peak_stress"])
    s = np.array([x / ucs for k, x in enumerate(sigma3) if k != i0])
    g = np.array([runs[k]["peak_stress"] / ucs - 1.0 for k in range(len(sigma3)) if k != i0])
    young = runs[i0].get("young")
    rec = {"micro": micro, "u": ucs / micro["tensile"], "t": float(ten["tensile_strength"]) / micro["tensile"],
           "nu": runs[i0].get("poisson"), "e": (np.nan if young is None else young) / micro["young_c"],
           "s": s.tolist(), "g": g.tolist(),
           "bonds_per_particle": 2.0 * runs[i0]["n_bonds"] / runs[i0]["n_particles"],
           "porosity": runs[i0]["porosity"]}
    if s.size >= 2 and s.max() >= 0.1:
        a, b = np.linalg.lstsq(np.column_stack([s, s * s]), g, rcond=None)[0]
        rec.update(a=float(a), b=float(b))
    return rec


def run_design_point(run: Simulate, base: dict, micro: dict) -> dict:
    ucs = run(compression(base, micro, 0.0))
    sigma3 = [0.0] + [s * ucs["peak_stress"] for s in LEVELS]
    runs = [ucs] + [run(compression(base, micro, x)) for x in sigma3[1:]]
    return dimensionless(micro, runs, [float(f"{x:.4g}") for x in sigma3], run(tension(base, micro)))


def make_design(run: Simulate, structure: Structure, specimen: dict, workers: int = 1,
                report: Callable[[str], None] = print) -> dict:
    """The structure's design on `specimen` (a material's scene spec without micro-parameters); a point whose
    scene crashes is reported and left out. A cached scene's maker (the model version) is recorded in it."""
    base = {**specimen, **structure.scene()}

    def one(micro: dict) -> dict | None:
        try:
            rec = run_design_point(run, base, micro)
        except RuntimeError as exc:
            report(f"design point {micro} failed: {exc}")
            return None
        report(f"c/T {micro['cohesion'] / micro['tensile']:.2f} phi {micro['friction_deg']:.1f} ks/kn "
               f"{micro['ks_kn']:.3f}: UCS/T {rec['u']:.2f} sigma_t/T {rec['t']:.3f} nu {rec['nu']:.3f}")
        return rec

    with ThreadPoolExecutor(max_workers=workers) as pool:
        records = [r for r in pool.map(one, [micro_of(u, structure) for u in sobol_points(structure)])
                   if r is not None]
    made_by = getattr(getattr(run, "cache", None), "made_by", None)
    return {"format": DESIGN_FORMAT, "structure": asdict(structure), "specimen": base, "records": records,
            **({"made_by": made_by} if made_by else {})}


def read_design(d: dict, where: str = "design", made_by: dict | None = None) -> tuple[Structure, dict, list[dict]]:
    """(structure, specimen, records) of a design file's content; refuses another format, and a design that records
    another maker than `made_by` (the model version of this checkout's scenes; a design that records none, made
    before designs recorded it, is taken: docs/decisions/dem.md D-084)."""
    if not isinstance(d, dict) or d.get("format") != DESIGN_FORMAT:
        raise InputError(f"{where}: not a calibration design (format {DESIGN_FORMAT!r}; made by "
                         f"`python -m calibration design`)")
    mine, theirs = (made_by or {}).get("source"), (d.get("made_by") or {}).get("source")
    if mine and theirs and mine != theirs:
        raise InputError(f"{where}: made by model version {theirs!r}, this checkout's scenes are {mine!r}; "
                         f"make the design again (`python -m calibration design`)")
    return Structure(**d["structure"]), d["specimen"], d["records"]


# ---------------------------------------------------------------------- the fit and the proposal
def features(x: np.ndarray) -> np.ndarray:
    """Quadratic terms of points x (n, d) in [-1, 1]^d: 1, x_i, x_i x_j (i ≤ j)."""
    x = np.atleast_2d(x)
    d = x.shape[1]
    cols = [np.ones(len(x))] + [x[:, i] for i in range(d)] + [x[:, i] * x[:, j] for i in range(d)
                                                               for j in range(i, d)]
    return np.column_stack(cols)


OUTPUTS = {"log_u": lambda r: np.log(r["u"]), "log_t": lambda r: np.log(r["t"]), "nu": lambda r: r["nu"],
           "log_e": lambda r: np.log(r["e"]), "a": lambda r: r.get("a", np.nan), "b": lambda r: r.get("b", np.nan)}


class Surrogate:
    """Least-squares quadratics of the dimensionless responses over the unit cube (mapped to [-1, 1])."""

    def __init__(self, records: list[dict], structure: Structure):
        self.structure = structure
        x = np.array([2.0 * unit_of(r["micro"], structure) - 1.0 for r in records])
        self.coef, self.rms = {}, {}
        for name, get in OUTPUTS.items():
            y = np.array([get(r) if get(r) is not None else np.nan for r in records], float)
            ok = np.isfinite(y)
            a = features(x[ok])
            if ok.sum() < a.shape[1]:
                raise ValueError(f"{name}: {ok.sum()} usable points for {a.shape[1]} coefficients")
            self.coef[name] = np.linalg.lstsq(a, y[ok], rcond=None)[0]
            self.rms[name] = float(np.sqrt(np.mean((a @ self.coef[name] - y[ok]) ** 2)))

    def predict(self, x: np.ndarray) -> dict:
        f = features(x)
        return {k: f @ c for k, c in self.coef.items()}


@dataclass
class Target:
    """A material's targets as the design's calibration sees them; tensile None: reported, not a target."""
    name: str
    young: float
    poisson: float
    sigma3: np.ndarray
    sigma1: np.ndarray
    tensile: float | None
    tensile_source: str
    tol: dict = field(default_factory=lambda: dict(TOL))


def misses(tg: Target, sigma1: np.ndarray, tensile: float, poisson: float | None, young: float | None) -> dict:
    """Each target's miss over its tolerance and m, their maximum (D-075); no E or ν read counts as a miss."""
    gaps = {"young": np.nan if young is None else young / tg.young - 1.0,
            "poisson": np.nan if poisson is None else poisson - tg.poisson,
            "f": envelope_misfit(tg.sigma1, sigma1)}
    if tg.tensile is not None:
        gaps["tensile"] = tensile / tg.tensile - 1.0
    norm = {k: abs(v) / tg.tol[k] if np.isfinite(v) else np.inf for k, v in gaps.items()}
    return {"gaps": gaps, "normalised": norm, "m": max(norm.values()), "met": max(norm.values()) <= 1.0}


def predicted(sur: Surrogate, x: np.ndarray, level: float, tg: Target, bias: dict | None = None) -> dict:
    """Misses of the fit at x with UCS = level × the target's UCS (E is met by E_c); `bias`: the fit's miss at
    the last verified point (see `bias_at`), added to the prediction."""
    p = {k: float(v[0]) for k, v in sur.predict(x[None, :]).items()}
    b = bias or {}
    for k in ("log_u", "log_t", "nu", "log_e"):
        p[k] += b.get(k, 0.0)
    ucs = level * float(tg.sigma1[np.argmin(tg.sigma3)])
    s = tg.sigma3 / ucs
    sigma1 = ucs * (1.0 + p["a"] * s + p["b"] * s * s) * b.get("shape", 1.0)
    return {**misses(tg, sigma1, ucs * np.exp(p["log_t"] - p["log_u"]), p["nu"], tg.young), "fit": p, "ucs": ucs}


def bias_at(sur: Surrogate, verified: dict, tg: Target) -> dict:
    """The fit's miss at a verified point: observed minus predicted UCS/T, σt/T (logs), ν, E/E_c (log), and the
    observed over the predicted σ1/UCS at each of the material's envelope points. The next proposal is
    corrected by it, so that a quadratic's local error (rms 0.01-0.04 in the logs) does not use up the
    verifications."""
    rec = verified["record"]
    x = 2.0 * unit_of(rec["micro"], sur.structure) - 1.0
    p = {k: float(v[0]) for k, v in sur.predict(x[None, :]).items()}
    obs = {k: OUTPUTS[k](rec) for k in ("log_u", "log_t", "nu", "log_e")}
    ucs = rec["u"] * rec["micro"]["tensile"]
    s = tg.sigma3 / ucs
    shape = (np.asarray(verified["sigma1"]) / ucs) / (1.0 + p["a"] * s + p["b"] * s * s)
    return {**{k: obs[k] - p[k] for k in obs}, "shape": shape}


def propose(sur: Surrogate, tg: Target, bias: dict | None = None) -> tuple[dict, dict]:
    """The micro-parameters of least predicted m inside the design box, and the prediction there."""
    d = sur.structure.dims

    def m(z: np.ndarray) -> float:
        return predicted(sur, z[:d], float(np.exp(z[d])), tg, bias)["m"]

    # m matters to about 1e-3 of a tolerance; an absolute stop keeps a met point (m near 0) from running on
    res = differential_evolution(m, [(-1.0, 1.0)] * d + [(-0.5, 0.5)], seed=0, tol=1e-3, atol=1e-3, maxiter=300,
                                 polish=False)
    x, level = res.x[:d], float(np.exp(res.x[d]))
    pred = predicted(sur, x, level, tg, bias)
    tensile = pred["ucs"] / np.exp(pred["fit"]["log_u"])
    micro = micro_of((x + 1.0) / 2.0, sur.structure, young_c=tg.young / np.exp(pred["fit"]["log_e"]),
                     tensile=tensile)
    return micro, pred


def verify_point(run: Simulate, base: dict, micro: dict, tg: Target) -> dict:
    """The material's envelope points and its direct tension at `micro`: misses and the dimensionless record."""
    runs = [run(compression(base, micro, x)) for x in tg.sigma3]
    ten = run(tension(base, micro))
    i0 = int(np.argmin(tg.sigma3))
    sim = np.array([r["peak_stress"] for r in runs])
    out = misses(tg, sim, float(ten["tensile_strength"]), runs[i0].get("poisson"), runs[i0].get("young"))
    return {**out, "micro": micro, "sigma1": sim.tolist(), "tensile_strength": float(ten["tensile_strength"]),
            "young": runs[i0].get("young"), "poisson": runs[i0].get("poisson"),
            "failure_strain": runs[i0].get("failure_strain"),
            "record": dimensionless(micro, runs, list(tg.sigma3), ten)}


def verify(run: Simulate, structure: Structure, base: dict, records: list[dict], tg: Target,
           verifications: int = VERIFICATIONS) -> list[dict]:
    """At most `verifications` proposals, each verified point added to the fit (and the fit's miss there
    added to the next prediction) before the next; stops when met."""
    base, chain = {**base, **structure.scene()}, []
    for _ in range(verifications):
        sur = Surrogate(records + [c["record"] for c in chain], structure)
        micro, pred = propose(sur, tg, bias_at(sur, chain[-1], tg) if chain else None)
        v = verify_point(run, base, micro, tg)
        chain.append({**v, "predicted": {k: pred[k] for k in ("gaps", "m")}, "fit_rms": sur.rms})
        if v["met"]:
            break
    return chain


def target_of(mat: dict) -> Target:
    """A loaded material file's targets (calibration.materials.load_material) and its tolerances."""
    t = mat["resolved_targets"]
    d = mat.get("deformability", {})
    tol = {"young": float(d.get("young_tol", TOL["young"])), "poisson": float(d.get("poisson_tol", TOL["poisson"])),
           "f": float(mat.get("strength", {}).get("tol", TOL["f"])),
           "tensile": float(mat.get("tolerances", {}).get("tensile_strength", TOL["tensile"]))}
    if t.tensile is not None and t.tensile_test != "direct":
        raise InputError(f"[targets] tensile_test = {t.tensile_test!r}: a design calibrates on direct tension "
                         f"(give the direct tensile strength, or calibrate without --design)")
    return Target(mat["name"], t.young, t.poisson, np.array(t.sigma3), np.array(t.sigma1), t.tensile,
                  "material file" if t.tensile is not None else "none", tol)


#: what a geometrically similar specimen may change (quasi-static stresses are scale-free under similarity at the
#: same platen speed, the calibration card): its size, its strain rate and its density
SIMILAR = ("radius", "height", "strain_rate", "density")


def similar_specimen(specimen: dict, radius: float, density: float) -> dict:
    """The design's specimen scaled to `radius` (the same slenderness, particles and platen speed ε̇·H)."""
    s = radius / specimen["radius"]
    return {**specimen, "radius": radius, "height": specimen["height"] * s,
            "strain_rate": float(f"{specimen['strain_rate'] / s:.6g}"), "density": density}


def check_specimen(specimen: dict, material_base: dict) -> dict:
    """The specimen to verify on: the design's specimen, scene and structure must be the material file's (every
    key but the micro-parameters; a softening ratio is one), or a geometrically similar specimen (SIMILAR), which
    is then the one returned."""
    mine = {"porosity": PACKING_DEFAULTS["porosity"], "radius_ratio": PACKING_DEFAULTS["radius_ratio"],
            **{k: v for k, v in material_base.items() if k != "softening"}}
    like = similar_specimen(specimen, mine["radius"], mine["density"])
    if math.isclose(mine["height"], like["height"], rel_tol=1e-6) and \
            math.isclose(mine["strain_rate"], like["strain_rate"], rel_tol=1e-3):
        specimen = {**specimen, **{k: mine[k] for k in SIMILAR}}
    diff = sorted(k for k in set(mine) | set(specimen) if mine.get(k) != specimen.get(k))
    if diff:
        raise InputError("the material's [specimen] or [scene] differs from the design's in " + ", ".join(
            f"{k} ({mine.get(k)!r} here, {specimen.get(k)!r} in the design)" for k in diff)
            + f" (a similar specimen of radius {mine['radius']:g} has height {like['height']:.6g} and strain_rate "
              f"{like['strain_rate']:.6g})")
    return specimen


def read_design_file(path: str | Path) -> tuple[Structure, dict, list[dict]]:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--design = {str(path)!r}: no such file")
    return read_design(read_json("--design", p, "design JSON"), f"--design {p.name}", scene_version("yade"))
