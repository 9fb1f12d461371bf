"""Cheap analytic stand-in for the triaxial simulator: same spec in, same `peak_stress` out.

Used to test the optimiser layer and to dry-run a calibration (`--simulator analytic`).  Its envelope is
sigma_1 = sigma_3 N_phi + UCS, UCS a soft minimum of a tension-controlled 3 T and a shear-controlled
c cos(phi)/(1 - sin(phi)), N_phi = (1 + sin phi)/(1 - sin phi) — not a DEM result, only a smooth
three-parameter black box with the same orders of magnitude.
"""
from __future__ import annotations

import numpy as np


def standin_peak(cohesion: float, friction_deg: float, tensile: float, confinement: float) -> float:
    s = np.sin(np.radians(friction_deg))
    q_t = 3.0 * tensile
    q_s = cohesion * np.cos(np.radians(friction_deg)) / (1.0 - s)
    ucs = (q_t ** -4 + q_s ** -4) ** -0.25
    return float(confinement * (1.0 + s) / (1.0 - s) + ucs)


def standin_simulator(spec: dict) -> dict:
    """A triaxial scene's peak stress; the breakage scenes' values proportional to T (direct and Brazilian
    tension: σt = T; the notched beam: K_Ic = T × 0.01 m^½), so that a material with breakage targets dry-runs."""
    if spec.get("scene", "triaxial") in ("tension", "brazilian"):
        return {"tensile_strength": float(spec["tensile"])}
    if spec.get("scene") == "senb":
        return {"k_ic": 0.01 * float(spec["tensile"])}
    return {"peak_stress": standin_peak(spec["cohesion"], spec["friction_deg"], spec["tensile"],
                                        spec["confinement"])}
