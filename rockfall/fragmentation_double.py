"""Stand-in for the fragmentation module (docs/INTERFACES.md §3), same call and field names.

Used by the tests and by the demo when no trained model file is available. It is not a physical model:
a block breaks when the normal impact velocity exceeds a threshold, into fixed mass fractions that add up
exactly to the block mass, each leaving with the restitution rebound plus a sideways spread. Like the
distributional fragmentation model, `predict(..., rng=generator)` returns one independent sample per impact
(threshold and spread directions scattered); rng=None gives the deterministic median prediction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_FRAGMENTS = 10


@dataclass
class ImpactBatch:
    young_c: np.ndarray
    cohesion: np.ndarray
    friction_deg: np.ndarray
    tensile: np.ndarray
    ground_young: np.ndarray
    velocity: np.ndarray        # (n, 3) global impact velocity
    normal: np.ndarray          # (n, 3) unit terrain normal, up
    cor_n: np.ndarray
    cor_s: np.ndarray
    block_radius: np.ndarray
    block_mass: np.ndarray
    ks_kn: np.ndarray | None = None   # accepted like the real module's; the stand-in ignores it


@dataclass
class FragmentPrediction:
    fragmented: np.ndarray      # bool (n,)
    n_fragments: np.ndarray     # int (n,)
    mass: np.ndarray            # (n, 10) kg
    radius: np.ndarray          # (n, 10) m
    velocity: np.ndarray        # (n, 10, 3) global m/s
    clamped: np.ndarray         # bool (n,)


class DoubleModel:
    """Breaks above `threshold_velocity` (normal component) into `fractions` of the block mass."""

    SPEED_RANGE = (0.0, 100.0)   # m/s, inputs outside raise ValueError unless clamp=True

    def __init__(self, threshold_velocity: float = 12.0, fractions: tuple[float, ...] = (0.4, 0.3, 0.2, 0.1),
                 spread: float = 0.3, threshold_scatter: float = 0.2):
        self.threshold_velocity = threshold_velocity
        self.threshold_scatter = threshold_scatter   # log-normal sigma of the threshold per sampled impact
        self.fractions = np.asarray(fractions, dtype=float)
        self.spread = spread
        self.calls = 0
        self.rows = 0

    def predict(self, batch: ImpactBatch, clamp: bool = False,
                rng: np.random.Generator | None = None) -> FragmentPrediction:
        self.calls += 1
        v = np.asarray(batch.velocity, dtype=float)
        nrm = np.asarray(batch.normal, dtype=float)
        n = len(v)
        self.rows += n
        speed = np.linalg.norm(v, axis=1)
        lo, hi = self.SPEED_RANGE
        clamped = (speed < lo) | (speed > hi)
        if clamped.any() and not clamp:
            raise ValueError(f"velocity: impact speed {speed[clamped][0]:.3g} m/s outside the range [{lo}, {hi}]")
        vn = np.einsum("ij,ij->i", v, nrm)
        vt = v - vn[:, None] * nrm
        rebound = batch.cor_s[:, None] * vt - (batch.cor_n * np.minimum(vn, 0.0))[:, None] * nrm
        threshold = np.full(n, self.threshold_velocity)
        turn = np.zeros(n)
        if rng is not None:
            threshold *= np.exp(self.threshold_scatter * rng.standard_normal(n))
            turn = rng.uniform(0.0, 2 * np.pi, n)
        broken = -vn > threshold
        k = len(self.fractions)
        mass = np.zeros((n, MAX_FRAGMENTS))
        radius = np.zeros((n, MAX_FRAGMENTS))
        vel = np.zeros((n, MAX_FRAGMENTS, 3))
        mass[:, 0], radius[:, 0], vel[:, 0] = batch.block_mass, batch.block_radius, rebound
        if broken.any():
            bm, br = batch.block_mass[broken], batch.block_radius[broken]
            mass[broken, :k] = bm[:, None] * self.fractions
            mass[broken, k - 1] = bm - mass[broken, : k - 1].sum(axis=1)   # exact sum to the block mass
            radius[broken, :k] = br[:, None] * np.cbrt(self.fractions)
            # sideways spread in the tangent plane, fragment i turned by 2*pi*i/k
            e1 = vt[broken] / np.maximum(np.linalg.norm(vt[broken], axis=1), 1e-12)[:, None]
            e2 = np.cross(nrm[broken], e1)
            ang = 2 * np.pi * np.arange(k)[None, :] / k + turn[broken][:, None]
            side = np.cos(ang)[:, :, None] * e1[:, None] + np.sin(ang)[:, :, None] * e2[:, None]
            mag = self.spread * np.linalg.norm(rebound[broken], axis=1)
            vel[broken, :k] = rebound[broken][:, None] + mag[:, None, None] * side
        n_frag = np.where(broken, k, 1)
        return FragmentPrediction(fragmented=broken, n_fragments=n_frag, mass=mass, radius=radius,
                                  velocity=vel, clamped=clamped)


def load_model(path: object = None) -> DoubleModel:
    """Same entry point as `fragmentation.load_model`; the path is ignored."""
    return DoubleModel()
