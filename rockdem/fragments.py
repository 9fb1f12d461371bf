"""Fragments (§3.5.4.2): clusters of particles still linked by intact bonds."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


@dataclass
class Fragment:
    ids: np.ndarray              # body ids of its particles
    mass: float                  # kg
    velocity: np.ndarray         # centre-of-mass velocity, m/s
    radius: float                # radius of the sphere of the particles' solid volume, m

    @property
    def n_particles(self) -> int:
        return int(len(self.ids))

    def as_dict(self) -> dict:
        return {"n_particles": self.n_particles, "mass": self.mass,
                "velocity": [float(v) for v in self.velocity], "radius": self.radius}


def find_fragments(ids: np.ndarray, mass: np.ndarray, vel: np.ndarray, radius: np.ndarray,
                   bonds: np.ndarray) -> list[Fragment]:
    """Fragments, largest (by mass) first.

    ids, mass, vel (N, 3), radius: the particles; bonds: (M, 2) body ids of the intact bonds.
    """
    n = len(ids)
    index = np.full(int(ids.max()) + 1, -1)
    index[ids] = np.arange(n)
    b = index[bonds.reshape(-1, 2)] if len(bonds) else np.zeros((0, 2), int)
    graph = coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    m_sum = np.bincount(label, weights=mass, minlength=n_comp)
    p_sum = np.stack([np.bincount(label, weights=mass * vel[:, k], minlength=n_comp) for k in range(3)], 1)
    v_sum = np.bincount(label, weights=radius ** 3, minlength=n_comp)
    order = np.lexsort((np.arange(n_comp), -m_sum))        # mass descending, ties by first particle
    return [Fragment(ids[label == c], float(m_sum[c]), p_sum[c] / m_sum[c], float(v_sum[c] ** (1 / 3)))
            for c in order]
