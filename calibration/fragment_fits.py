"""Fragment size distributions (§3.5.4): cumulative mass Q(s) of fragments smaller than the normalised
size s = size / largest size, fitted with the exponential (Eq. 3-12), Voronoi (Eq. 3-13) and Weibull
(Eq. 3-14) laws."""
from __future__ import annotations

import numpy as np
from scipy.optimize import curve_fit

LAWS = {
    "exponential": lambda s, sc: 1.0 - np.exp(-s / sc),
    "voronoi": lambda s, sc: 1.0 - (1.0 + s / sc) * np.exp(-s / sc),
    "weibull": lambda s, sc, k: 1.0 - np.exp(-(s / sc) ** k),
}


def cumulative_mass(sizes: np.ndarray, masses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, Q): normalised sizes sorted ascending and the mass fraction of fragments of size <= s."""
    size, mass = np.asarray(sizes, float), np.asarray(masses, float)
    if size.size < 2 or size.size != mass.size or np.any(size <= 0) or np.any(mass < 0):
        raise ValueError("sizes and masses: >= 2 fragments, sizes > 0, masses >= 0, equal lengths")
    o = np.argsort(size)
    return size[o] / size.max(), np.cumsum(mass[o]) / mass.sum()


def fit_laws(sizes: np.ndarray, masses: np.ndarray) -> dict:
    """Least-squares fits of Q(s): {'exponential': {'s_c', 'rms'}, 'voronoi': ..., 'weibull': {'s_c', 'k', 'rms'}}."""
    s, q = cumulative_mass(sizes, masses)
    out = {}
    for name, fn in LAWS.items():
        p0 = [0.5, 2.0] if name == "weibull" else [0.5]
        lo = [1e-6, 0.05] if name == "weibull" else [1e-6]
        try:
            p, _ = curve_fit(fn, s, q, p0=p0, bounds=(lo, [100.0, 50.0][: len(p0)]), maxfev=20000)
        except RuntimeError:
            out[name] = {"s_c": None, "rms": None}
            continue
        rec = {"s_c": float(p[0]), "rms": float(np.sqrt(np.mean((fn(s, *p) - q) ** 2)))}
        if name == "weibull":
            rec["k"] = float(p[1])
        out[name] = rec
    return out
