"""Validated micro-parameters of the bonded rock and of the ground (SI units, angles in degrees)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional


def check_range(name: str, value: float, lo: float, hi: float, *, lo_open: bool = False,
                hi_open: bool = False) -> float:
    """Return value, or raise ValueError naming the parameter and its allowed range."""
    bad = (not isinstance(value, (int, float)) or math.isnan(value)
           or value < lo or value > hi or (lo_open and value == lo) or (hi_open and value == hi))
    if bad:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{lo:g}, {hi:g}{rb}")
    return float(value)


@dataclass(frozen=True)
class Micro:
    """Micro-parameters of the bonded-particle rock (§2.3, §6.5).

    young_c: contact modulus E_c (K_n = π E_c D_eq / 4, Eq. 3-6); ks_kn: K_s/K_n; cohesion c and
    tensile T: bond strengths over A_c = π((R_A+R_B)/2)² (Eqs. 2-14, 2-15); friction_deg: φ;
    residual_ratio: φ_r/φ after failure (0.5 in the reference); interaction_range: bonding coefficient
    (pairs closer than range·(R_A+R_B) at the end of packing are bonded); weibull_k: Weibull shape of the
    strength disorder on c, φ, T per bond (Eq. 6-8), None for a homogeneous rock; rolling_a: a of the
    rolling stiffness K_r = a·K_s·r² (Eq. 6-6, see rockdem/rolling.py), 0 = off; rolling_limit_deg: θ_lim of
    Eq. 6-7 in degrees, above which the rolling moment stays constant (None: no limit).
    """
    young_c: float = 27.2e9
    ks_kn: float = 0.098
    cohesion: float = 385e6
    friction_deg: float = 60.0
    tensile: float = 110.2e6
    density: float = 2590.0
    interaction_range: float = 1.2
    residual_ratio: float = 0.5
    weibull_k: Optional[float] = None
    rolling_a: float = 0.0
    rolling_limit_deg: Optional[float] = None

    def __post_init__(self) -> None:
        check_range("young_c", self.young_c, 0, 1e13, lo_open=True)
        check_range("ks_kn", self.ks_kn, 0, 1.0, lo_open=True)
        check_range("cohesion", self.cohesion, 0, 1e11)
        check_range("friction_deg", self.friction_deg, 0, 90, hi_open=True)
        check_range("tensile", self.tensile, 0, 1e11)
        check_range("density", self.density, 0, 1e5, lo_open=True)
        check_range("interaction_range", self.interaction_range, 1.0, 1.5)
        check_range("residual_ratio", self.residual_ratio, 0, 1)
        if self.weibull_k is not None:
            check_range("weibull_k", self.weibull_k, 0, 1e3, lo_open=True)
        check_range("rolling_a", self.rolling_a, 0, 1e3)
        if self.rolling_limit_deg is not None:
            check_range("rolling_limit_deg", self.rolling_limit_deg, 0, 180, lo_open=True)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Ground:
    """Elastic half-space ground (§4.2): Richart's spring-dashpots under every penetrating particle.

    friction: Coulomb limit |F_s| ≤ friction·F_n on the ground's tangential force; None = no limit (the
    reference states none; an elastic half-space cannot grip a block sliding at tens of m/s, so the default is
    0.6 = tan 31°, the basic friction angle of sawn granite; VALIDATION.md measures the choice).
    tangential_at: where the tangential force acts: "centre" (a force on the particle's translation only,
    the reference's equations of §4.2) or "contact" (at the contact point below the centre, with its moment;
    the spring then follows the contact point's velocity v + ω × arm).
    tangential_history: when the tangential spring's elongation is forgotten: "grip" (as soon as the normal
    force is zero, the no-pull clause) or "contact" (only when the particle leaves the ground).
    """
    young: float = 20e9
    poisson: float = 0.3
    density: float = 2650.0
    friction: Optional[float] = 0.6
    tangential_at: str = "contact"
    tangential_history: str = "contact"

    def __post_init__(self) -> None:
        check_range("ground_young", self.young, 0, 1e13, lo_open=True)
        check_range("ground_poisson", self.poisson, 0, 0.5, hi_open=True)
        check_range("ground_density", self.density, 0, 1e5, lo_open=True)
        if self.friction is not None:
            check_range("ground_friction", self.friction, 0, 10)
        if self.tangential_at not in ("centre", "contact"):
            raise ValueError(f"ground_tangential_at = {self.tangential_at!r} is not one of centre, contact")
        if self.tangential_history not in ("grip", "contact"):
            raise ValueError(f"ground_tangential_history = {self.tangential_history!r} is not one of grip, contact")

    @property
    def shear_modulus(self) -> float:
        return self.young / (2.0 * (1.0 + self.poisson))
