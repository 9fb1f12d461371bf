"""Two bonded spheres driven kinematically: sphere 0 fixed, sphere 1 moved at a prescribed velocity."""
from __future__ import annotations

import numpy as np

from rockdem.params import Micro
from rockdem.specimen import Specimen

R = 0.01


def build(gap: float = 0.0, micro: Micro | None = None) -> Specimen:
    """Two spheres of radius R along z with centre distance 2R + gap, bonded if within range."""
    from yade import O
    micro = micro or Micro(young_c=10e9, ks_kn=0.5, cohesion=10e6, friction_deg=30.0, tensile=5e6)
    spheres = np.array([[0, 0, 0, R], [0, 0, 2 * R + gap, R]], float)
    spec = Specimen.build(spheres, micro)
    for b in O.bodies:
        b.state.blockedDOFs = "xyzXYZ"          # velocities are prescribed, not integrated
    return spec


def drive(vel, steps: int, dt: float = 1e-7) -> None:
    from yade import O
    O.dt = dt
    O.bodies[1].state.vel = tuple(vel)
    for _ in range(steps):
        O.step()


def contact():
    from yade import O
    return O.interactions[0, 1] if O.interactions.has(0, 1) and O.interactions[0, 1].isReal else None
