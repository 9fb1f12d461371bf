"""Hoek–Brown rock-mass targets (§6.2.2, Eqs. 6-1…6-5), implemented exactly as written in the reference.

Eqs. 6-3 and 6-4 as printed carry no disturbance factor D (the generalised criterion of Hoek et al. 2002
has one); D enters only Eq. 6-1.  Stresses in Pa, GSI and m_i dimensionless.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

GSI_RANGE = (0.0, 100.0)
D_RANGE = (0.0, 1.0)


def _check(name: str, value: float, lo: float, hi: float) -> None:
    if not (lo <= value <= hi) or not np.isfinite(value):
        raise ValueError(f"{name} = {value!r} outside the allowed range [{lo}, {hi}]")


@dataclass(frozen=True)
class HoekBrown:
    """Rock-mass constants of Eq. 6-2: sigma_1 = sigma_3 + sigma_ci (m_b sigma_3/sigma_ci + s)^a."""
    sigma_ci: float
    m_b: float
    s: float
    a: float

    def sigma1(self, sigma3: np.ndarray | float) -> np.ndarray:
        """Major principal stress at failure (Eq. 6-2) for minor principal stress sigma3 (Pa)."""
        s3 = np.asarray(sigma3, dtype=float)
        base = self.m_b * s3 / self.sigma_ci + self.s
        if np.any(base < 0):
            raise ValueError("sigma3 below the tensile limit of the envelope: m_b*sigma3/sigma_ci + s < 0")
        return s3 + self.sigma_ci * base ** self.a

    @property
    def ucs(self) -> float:
        """Rock-mass uniaxial compressive strength sigma_ci * s^a."""
        return float(self.sigma_ci * self.s ** self.a)


def rock_mass(sigma_ci: float, m_i: float, gsi: float) -> HoekBrown:
    """m_b (Eq. 6-3), s and a (Eq. 6-4 for GSI >= 25, Eq. 6-5 below; the reference leaves GSI = 25
    to neither, Eq. 6-4 is used there)."""
    _check("sigma_ci", sigma_ci, 1e3, 1e10)
    _check("m_i", m_i, 1.0, 50.0)
    _check("GSI", gsi, *GSI_RANGE)
    m_b = m_i * np.exp((gsi - 100.0) / 28.0)
    if gsi >= 25.0:
        s, a = np.exp((gsi - 100.0) / 9.0), 0.5
    else:
        s, a = 0.0, 0.65 - gsi / 200.0
    return HoekBrown(float(sigma_ci), float(m_b), float(s), float(a))


def rock_mass_modulus(e_i: float, gsi: float, d: float = 0.0) -> float:
    """Deformation modulus E_rm (Eq. 6-1, Hoek and Diederichs 2006) from the intact modulus E_i (Pa)."""
    _check("E_i", e_i, 1e6, 1e12)
    _check("GSI", gsi, *GSI_RANGE)
    _check("D", d, *D_RANGE)
    return float(e_i * (0.02 + (1.0 - d / 2.0) / (1.0 + np.exp((60.0 + 15.0 * d - gsi) / 11.0))))


def envelope_points(sigma_ci: float, m_i: float, gsi: float, sigma3: list[float]) -> list[tuple[float, float]]:
    """(sigma_3, sigma_1) target points of the rock-mass envelope at the given confinements (Pa)."""
    hb = rock_mass(sigma_ci, m_i, gsi)
    s3 = np.asarray(sigma3, dtype=float)
    return list(zip(s3.tolist(), hb.sigma1(s3).tolist()))


def fit_gsi(sigma3: np.ndarray, sigma1: np.ndarray, sigma_ci: float, m_i: float) -> float:
    """GSI whose envelope (Eqs. 6-2…6-4) best fits given (sigma_3, sigma_1) points in the least-squares
    relative sense; used to check published envelope points against their stated GSI."""
    s3, s1 = np.asarray(sigma3, float), np.asarray(sigma1, float)

    def misfit(g: float) -> float:
        return float(np.sum(((rock_mass(sigma_ci, m_i, g).sigma1(s3) - s1) / s1) ** 2))

    return float(minimize_scalar(misfit, bounds=(25.0, 100.0), method="bounded",
                                 options={"xatol": 1e-6}).x)
