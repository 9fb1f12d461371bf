"""Deformability calibration (§3.4.2): rational forms of Eqs. 3-7 and 3-8 fitted to a non-failing sweep.

The reference writes E = a E_c (b + c r)/(1 + d r) and nu = e (g + h r)/(1 + k r), r = K_s/K_n; the
leading factors are redundant with the numerators, so the fit uses E/E_c = (p0 + p1 r)/(1 + p2 r) and
nu = (q0 + q1 r)/(1 + q2 r) (the granite fit of the reference is p = 0.744, 2.426, 1.380 and
q = 0.345, 0.104, 3.732).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq, curve_fit

#: The granite coefficients of Eqs. 3-7 and 3-8 (2,500-sphere packing of the reference) in this form.
REFERENCE_GRANITE = {"p": (0.937 * 0.794, 0.937 * 2.589, 1.380), "q": (0.544 * 0.634, 0.544 * 0.192, 3.732)}


def _rational(r: np.ndarray, c0: float, c1: float, c2: float) -> np.ndarray:
    return (c0 + c1 * r) / (1.0 + c2 * r)


@dataclass(frozen=True)
class DeformabilityFit:
    p: tuple[float, float, float]      # E / E_c = (p0 + p1 r) / (1 + p2 r)
    q: tuple[float, float, float]      # nu = (q0 + q1 r) / (1 + q2 r)
    r_range: tuple[float, float]       # K_s/K_n range of the sweep (the fit is not extrapolated)
    e_rel_rms: float                   # rms relative residual of E
    nu_abs_rms: float                  # rms residual of nu
    n_points: int

    def young(self, young_c: np.ndarray | float, ks_kn: np.ndarray | float) -> np.ndarray:
        """Macro Young's modulus E (Pa) predicted by Eq. 3-7."""
        return np.asarray(young_c, float) * _rational(np.asarray(ks_kn, float), *self.p)

    def poisson(self, ks_kn: np.ndarray | float) -> np.ndarray:
        """Macro Poisson's ratio nu predicted by Eq. 3-8."""
        return _rational(np.asarray(ks_kn, float), *self.q)

    def solve(self, young: float, poisson: float,
              r_range: tuple[float, float] | None = None) -> tuple[float, float]:
        """(E_c, K_s/K_n) giving the target E (Pa) and nu: Eq. 3-8 solved for r, then Eq. 3-7 for E_c.
        With `r_range` (K_s/K_n held in [lo, hi], e.g. fixed by a database): the r in it whose nu is nearest
        the target (nu is then missed by what the range costs), and E_c for the target E at that r."""
        q0, q1, q2 = self.q
        denom = poisson * q2 - q1
        r = (q0 - poisson) / denom if denom != 0 else np.nan
        lo, hi = self.r_range
        if r_range is not None:
            grid = np.linspace(r_range[0], r_range[1], 2001)
            r = float(grid[np.argmin(np.abs(self.poisson(grid) - poisson))])
            return float(young / _rational(r, *self.p)), r
        nu_lo, nu_hi = sorted(float(self.poisson(x)) for x in (lo, hi))
        if not np.isfinite(r) or not (lo <= r <= hi):
            raise ValueError(f"target Poisson's ratio {poisson} is outside what the sweep reaches: "
                             f"nu in [{nu_lo:.3f}, {nu_hi:.3f}] for K_s/K_n in [{lo}, {hi}]")
        young_c = young / _rational(r, *self.p)
        return float(young_c), float(r)

    def as_dict(self) -> dict:
        return asdict(self)


def fit_deformability(young_c: np.ndarray, ks_kn: np.ndarray, young: np.ndarray,
                      poisson: np.ndarray) -> DeformabilityFit:
    """Fit Eqs. 3-7, 3-8 to sweep results: inputs E_c (Pa), K_s/K_n; outputs E (Pa), nu. Needs >= 4 points
    with at least 3 distinct K_s/K_n values."""
    ec, r, e, nu = (np.asarray(a, float).ravel() for a in (young_c, ks_kn, young, poisson))
    if not (ec.size == r.size == e.size == nu.size):
        raise ValueError("young_c, ks_kn, young and poisson must have the same length")
    if np.unique(r).size < 3 or ec.size < 4:
        raise ValueError("the sweep needs >= 4 points and >= 3 distinct K_s/K_n values to fit Eqs. 3-7, 3-8")
    if np.any(ec <= 0) or np.any(r < 0) or np.any(e <= 0):
        raise ValueError("young_c and young must be > 0 and ks_kn >= 0")
    ratio = e / ec                           # E is proportional to E_c (Fig. 3-11)
    p, _ = curve_fit(_rational, r, ratio, p0=REFERENCE_GRANITE["p"], maxfev=20000)
    q, _ = curve_fit(_rational, r, nu, p0=REFERENCE_GRANITE["q"], maxfev=20000)
    e_res = (ec * _rational(r, *p) - e) / e
    nu_res = _rational(r, *q) - nu
    return DeformabilityFit(tuple(map(float, p)), tuple(map(float, q)), (float(r.min()), float(r.max())),
                            float(np.sqrt(np.mean(e_res ** 2))), float(np.sqrt(np.mean(nu_res ** 2))), int(ec.size))


def refine_deformability(fit: DeformabilityFit, observations: list[dict], young: float,
                         poisson: float, r_range: tuple[float, float] | None = None) -> tuple[float, float]:
    """(E_c, K_s/K_n) for the target E (Pa) and nu from failing runs, observations = [{young_c, ks_kn,
    young, poisson}] (the lowest-confinement run of envelopes that meet the strength targets).

    Those runs' E and nu (tangent and ratio at 50 % of the peak, bonds already breaking) differ from the
    non-failing sweep's. Model: nu_fail(r) = nu_fit(r) + d(r), d linear in r through the observations
    (the latest one's offset while they span less than 10 % in r, or when the linear model has no root:
    nu depends on the strengths too, so observations can disagree), and E_fail = kappa E_fit, kappa their
    mean ratio; solved for the targets, the root nearest the last observation's r. With `r_range` (K_s/K_n
    held in [lo, hi]) and no root in it: the r of the range whose corrected nu is nearest the target."""
    if not observations:
        raise ValueError("refine_deformability needs at least one observation")
    r_obs = np.array([o["ks_kn"] for o in observations], float)
    d = np.array([o["poisson"] for o in observations], float) - fit.poisson(r_obs)
    models = [(0.0, float(d[-1]))]                     # fallback: the latest observation's offset
    if np.ptp(r_obs) > 0.1 * r_obs.mean():
        models.insert(0, tuple(np.polyfit(r_obs, d, 1)))
    lo, hi = fit.r_range if r_range is None else r_range
    grid = np.linspace(lo, hi, 4001)
    for slope, icpt in ([] if lo == hi else models):
        g = fit.poisson(grid) + slope * grid + icpt - poisson
        roots = [brentq(lambda x: float(fit.poisson(x) + slope * x + icpt - poisson), a, b)
                 for a, b, ga, gb in zip(grid[:-1], grid[1:], g[:-1], g[1:]) if ga * gb <= 0]
        if roots:
            break
    else:
        if r_range is None:
            raise ValueError(f"no K_s/K_n in [{lo}, {hi}] gives nu = {poisson} with the observed corrections")
        slope, icpt = models[0]
        roots = [float(grid[np.argmin(np.abs(fit.poisson(grid) + slope * grid + icpt - poisson))])]
    r = min(roots, key=lambda x: abs(x - r_obs[-1]))
    kappa = float(np.mean([o["young"] / fit.young(o["young_c"], o["ks_kn"]) for o in observations]))
    return float(young / (kappa * _rational(r, *fit.p))), float(r)
