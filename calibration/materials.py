"""Material input files (TOML): targets, published micro-parameters, specimen, scene, sweep, optimiser."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import hoek_brown

MATERIALS_DIR = Path(__file__).resolve().parent / "materials"
SECTIONS = ("targets", "specimen", "scene", "deformability", "strength")


@dataclass
class Targets:
    young: float
    poisson: float
    sigma3: list[float]
    sigma1: list[float]
    origin: str                   # 'points', 'hoek_brown' or 'mohr_coulomb'
    notes: dict
    tensile: float | None = None  # direct-tension strength sigma_t (Pa), an optional term of Eq. 3-9


def _need(d: dict, key: str, where: str):
    if key not in d:
        raise ValueError(f"[{where}] {key} is missing")
    return d[key]


def resolve_targets(t: dict) -> Targets:
    """Envelope points given directly, or from Hoek–Brown (Eqs. 6-1…6-5), or from Mohr–Coulomb (q_u, φ)."""
    notes: dict = {}
    poisson = float(_need(t, "poisson", "targets"))
    if not 0.0 < poisson < 0.5:
        raise ValueError(f"[targets] poisson = {poisson} outside (0, 0.5)")
    if "hoek_brown" in t:
        hb = t["hoek_brown"]
        s3 = [float(x) for x in _need(hb, "sigma3", "targets.hoek_brown")]
        pts = hoek_brown.envelope_points(hb["sigma_ci"], hb["m_i"], hb["gsi"], s3)
        young = float(t.get("young", hoek_brown.rock_mass_modulus(hb["e_i"], hb["gsi"], hb.get("d", 0.0))))
        origin = "hoek_brown"
        notes["hoek_brown"] = dict(hb, **hoek_brown.rock_mass(hb["sigma_ci"], hb["m_i"], hb["gsi"]).__dict__,
                                   young_rm=hoek_brown.rock_mass_modulus(hb["e_i"], hb["gsi"], hb.get("d", 0.0)))
        s1 = [p[1] for p in pts]
    elif "mohr_coulomb" in t:
        mc = t["mohr_coulomb"]
        s3 = [float(x) for x in _need(mc, "sigma3", "targets.mohr_coulomb")]
        sn = np.sin(np.radians(mc["friction_deg"]))
        s1 = [float(mc["ucs"] + x * (1 + sn) / (1 - sn)) for x in s3]
        young, origin = float(_need(t, "young", "targets")), "mohr_coulomb"
    else:
        s3 = [float(x) for x in _need(t, "sigma3", "targets")]
        s1 = [float(x) for x in _need(t, "sigma1", "targets")]
        young, origin = float(_need(t, "young", "targets")), "points"
    if len(s3) != len(s1) or not s3:
        raise ValueError("[targets] sigma3 and sigma1 must be non-empty and of equal length")
    if any(x < 0 for x in s3) or any(y <= 0 for y in s1):
        raise ValueError("[targets] sigma3 must be >= 0 and sigma1 > 0 (Pa)")
    if not 1e6 <= young <= 1e12:
        raise ValueError(f"[targets] young = {young} outside [1e6, 1e12] Pa")
    if "hoek_brown_check" in t:
        hb = t["hoek_brown_check"]
        stated = hoek_brown.rock_mass(hb["sigma_ci"], hb["m_i"], hb["gsi"])
        notes["hoek_brown_check"] = {
            "stated_gsi": hb["gsi"], "ucs_at_stated_gsi": stated.ucs,
            "gsi_fitting_the_points": hoek_brown.fit_gsi(np.array(s3), np.array(s1), hb["sigma_ci"], hb["m_i"]),
            "young_rm_eq_6_1": hoek_brown.rock_mass_modulus(hb["e_i"], hb["gsi"], hb.get("d", 0.0))}
    tensile = t.get("tensile_strength")
    if tensile is not None and not 0 < float(tensile) < 1e10:
        raise ValueError(f"[targets] tensile_strength = {tensile} must be in (0, 1e10) Pa")
    return Targets(young, poisson, s3, s1, origin, notes, None if tensile is None else float(tensile))


def load_material(path: str | Path) -> dict:
    p = Path(path)
    if not p.exists() and (MATERIALS_DIR / f"{path}.toml").exists():
        p = MATERIALS_DIR / f"{path}.toml"
    with open(p, "rb") as fh:
        d = tomllib.load(fh)
    missing = [s for s in SECTIONS if s not in d]
    if missing:
        raise ValueError(f"{p}: sections {missing} are missing (needed: {list(SECTIONS)})")
    d["resolved_targets"] = resolve_targets(d["targets"])
    d.setdefault("name", p.stem)
    d["path"] = str(p)
    return d
