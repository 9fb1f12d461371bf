"""Objective of the strength calibration (Eq. 3-9)."""
from __future__ import annotations

import numpy as np


def envelope_misfit(sigma1_exp: np.ndarray, sigma1_sim: np.ndarray) -> float:
    """f = sqrt(mean(((sigma1_exp - sigma1_sim) / sigma1_exp)^2)) over the n envelope points (Eq. 3-9)."""
    exp = np.asarray(sigma1_exp, dtype=float)
    sim = np.asarray(sigma1_sim, dtype=float)
    if exp.shape != sim.shape or exp.ndim != 1 or exp.size == 0:
        raise ValueError(f"sigma1_exp and sigma1_sim must be equal-length 1-D arrays, got {exp.shape}, {sim.shape}")
    if np.any(exp <= 0) or not np.all(np.isfinite(exp)):
        raise ValueError("sigma1_exp must be finite and > 0 (Pa)")
    if not np.all(np.isfinite(sim)):
        raise ValueError("sigma1_sim contains non-finite values (a failed simulation)")
    return float(np.sqrt(np.mean(((exp - sim) / exp) ** 2)))
