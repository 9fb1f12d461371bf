"""Post-processor (§5.5.4) and the physical-consistency rules shared by every prediction method.

Scaling: the database has one block (radius R_db, normally 0.1 m, SPEC §8). A fragment's mass is its
predicted mass fraction m_i / M_db times the caller's block mass, which is m_i λ³ (Eq. of §5.5.4) when the
caller's block has the database's density and keeps the caller's own mass otherwise; its radius is the
equivalent (same-density sphere) radius λ R_db (m_i / M_db)^(1/3) with λ = block_radius / R_db, so an
intact block keeps exactly its radius. The database's radius_i columns are not learned: they follow from
the mass.
"""
from __future__ import annotations

import numpy as np

from .schema import N_LARGEST


def make_consistent(fragmented: np.ndarray, n_fragments: np.ndarray, fractions: np.ndarray,
                    v_local: np.ndarray, min_fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw method output → (count, mass fractions, local velocities) that obey the physics.

    Intact rows: count ≥ 1 kept as predicted (the DEM's chips), one fragment of fraction 1 at zero velocity
    (the block itself; its rebound is the caller's). Fragmented rows: count ≥ 2; fractions at least
    `min_fraction` (the smallest fragment of the database, one particle: a listed fragment has mass) and
    sorted largest first (velocities follow their fragment); zero beyond min(count, 10); the fractions sum to
    1 when all fragments are listed (count ≤ 10: no mass can be elsewhere), to at most 1 otherwise.
    """
    fragmented = np.asarray(fragmented, dtype=bool)
    n = np.maximum(np.rint(np.nan_to_num(np.asarray(n_fragments, dtype=float), nan=1.0)), 1.0).astype(np.int64)
    n = np.where(fragmented, np.maximum(n, 2), n)
    f = np.clip(np.nan_to_num(np.asarray(fractions, dtype=float)), min_fraction, None)
    v = np.nan_to_num(np.asarray(v_local, dtype=float))
    order = np.argsort(-f, axis=1, kind="stable")
    f = np.take_along_axis(f, order, axis=1)
    v = np.take_along_axis(v, order[:, :, None], axis=1)
    listed = np.arange(N_LARGEST)[None, :] < np.minimum(n, N_LARGEST)[:, None]
    f = np.where(listed, f, 0.0)
    v = np.where(listed[:, :, None], v, 0.0)
    total = f.sum(axis=1)
    all_listed = n <= N_LARGEST
    scale = np.where(all_listed | (total > 1.0), 1.0 / np.where(total > 0, total, 1.0), 1.0)
    f = f * scale[:, None]
    intact_f = np.zeros_like(f)
    intact_f[:, 0] = 1.0
    f = np.where(fragmented[:, None], f, intact_f)
    v = np.where(fragmented[:, None, None], v, 0.0)
    return n, f, v


def _finite(a: np.ndarray) -> np.ndarray:
    """a as floats, NaN → 0 (copied only when there is one: resampled outcomes never hold one)."""
    a = np.asarray(a, dtype=float)
    return a if np.isfinite(a).all() else np.nan_to_num(a)


def make_outcome_consistent(n_fragments: np.ndarray, fractions: np.ndarray, v_local: np.ndarray,
                            speed: np.ndarray, min_fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sampled DEM-like outcome (intact blocks keep their chips and velocities) → one that obeys the
    physics: integer count ≥ 1; listed fractions ≥ `min_fraction`, sorted largest first (velocities follow),
    zero beyond min(count, 10), summing to 1 when all fragments are listed and to at most 1 otherwise;
    the listed fragments' kinetic energy Σ m_i |v_i|² at most the impact's M V² (velocities scaled down
    together where a sample would exceed it)."""
    n = np.maximum(np.rint(np.nan_to_num(np.asarray(n_fragments, dtype=float), nan=1.0)), 1.0).astype(np.int64)
    listed = np.arange(N_LARGEST)[None, :] < np.minimum(n, N_LARGEST)[:, None]
    f = np.where(listed, np.clip(_finite(fractions), min_fraction, None), 0.0)
    v = np.where(listed[:, :, None], _finite(v_local), 0.0)
    unsorted = (np.diff(f, axis=1) > 0).any(axis=1)        # resampled outcomes mostly are sorted already
    if unsorted.any():
        order = np.argsort(-f[unsorted], axis=1, kind="stable")
        f[unsorted] = np.take_along_axis(f[unsorted], order, axis=1)
        v[unsorted] = np.take_along_axis(v[unsorted], order[:, :, None], axis=1)
    total = f.sum(axis=1)
    scale = np.where((n <= N_LARGEST) | (total > 1.0), 1.0 / total, 1.0)
    f = f * scale[:, None]
    energy = (f[:, :, None] * v ** 2).sum(axis=(1, 2)) / np.asarray(speed, dtype=float) ** 2
    v = v * np.sqrt(np.minimum(1.0, 1.0 / np.maximum(energy, 1e-300)))[:, None, None]
    return n, f, v


def restitution(v_local: np.ndarray, cor_n: np.ndarray, cor_s: np.ndarray) -> np.ndarray:
    """Eq. 5-6: V'_x = V_x COR_s, V'_y = V_y COR_s, V'_z = V_z COR_n, for v_local (n, k, 3)."""
    factors = np.stack([cor_s, cor_s, cor_n], axis=1)
    return v_local * factors[:, None, :]


def scale_to_block(fractions: np.ndarray, block_mass: np.ndarray,
                   block_radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mass fractions (n, 10) → masses (kg) and equivalent radii (m) of the caller's block (see module doc)."""
    mass = fractions * block_mass[:, None]
    radius = np.cbrt(fractions) * block_radius[:, None]
    return mass, radius


def intact_rebound(speed: np.ndarray, incidence_deg: np.ndarray, cor_n: np.ndarray,
                   cor_s: np.ndarray) -> np.ndarray:
    """Local rebound velocity (n, 3) of a block that does not break: the incoming (V cos θ, 0, −V sin θ)
    with its tangential part × COR_s and its normal part reversed × COR_n (what a tracer does without
    fragmentation); returned so an intact row carries the caller's own rebound."""
    t = np.radians(incidence_deg)
    return np.stack([cor_s * speed * np.cos(t), np.zeros_like(speed), cor_n * speed * np.sin(t)], axis=1)
