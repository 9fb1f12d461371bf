"""Membrane boundary (§3.3.1) on unbonded spheres: Eq. 3-4 force sum and the outermost-per-cell rule."""
import math

import numpy as np
import pytest

from rockdem.membrane import Membrane, RigidSleeve, outermost_per_cell

R, H = 0.025, 0.1


def _random_cylinder(n, seed):
    rng = np.random.default_rng(seed)
    rho = R * np.sqrt(rng.random(n)) * 1.05            # a few bulge beyond R
    th = rng.uniform(-math.pi, math.pi, n)
    z = rng.uniform(-H / 2, H / 2, n)
    r = rng.uniform(1.2e-3, 2.0e-3, n)
    return np.column_stack([rho * np.cos(th), rho * np.sin(th), z]), r


def test_outermost_per_cell_brute_force():
    pos, r = _random_cylinder(3000, 0)
    d_min, d_max = 2 * r.min(), 2 * r.max()
    b = outermost_per_cell(pos, R, d_min, d_max)
    # independent per-particle cell computation
    n_theta = int(2 * math.pi * R // d_min)
    cells = {}
    for i, (x, y, z) in enumerate(pos):
        rho = math.hypot(x, y)
        if rho < R - 2 * d_max:
            continue
        key = (math.floor(z / d_min), min(int((math.atan2(y, x) + math.pi) / (2 * math.pi) * n_theta), n_theta - 1))
        cells.setdefault(key, []).append((rho, i))
    expected = sorted(max(v)[1] for v in cells.values())
    assert list(b) == expected
    assert len(b) == len(cells) > 100
    rho = np.hypot(pos[:, 0], pos[:, 1])
    assert rho[b].min() >= R - 2 * d_max


@pytest.fixture
def yade_spheres():
    yade = pytest.importorskip("yade")
    from yade import O, utils
    O.reset()
    pos, r = _random_cylinder(1500, 1)
    ids = O.bodies.append([utils.sphere(tuple(p), float(ri)) for p, ri in zip(pos, r)])
    yield O, np.array(ids), pos, r
    O.reset()


def test_membrane_force_sum_is_p_times_area(yade_spheres):
    O, ids, pos, r = yade_spheres
    import yade
    from rockdem.membrane import install
    p = 10e6
    m = Membrane(ids, r, R, H, p, interval=100)
    O.engines = [yade.ForceResetter()]
    install(m, lambda e: setattr(O, "engines", list(O.engines) + [e]))
    O.dt = 1e-6
    O.step()
    bid, f = m.forces()
    assert len(bid) == len(m.boundary) > 100
    # Σ|F_i| = p·A_b exactly (Eq. 3-4), A_b = 2πRH
    assert np.linalg.norm(f, axis=1).sum() == pytest.approx(p * 2 * math.pi * R * H, rel=1e-12)
    applied = np.array([tuple(O.forces.f(int(i))) for i in ids])
    mag = np.linalg.norm(applied, axis=1)
    assert mag[m.boundary].sum() == pytest.approx(p * 2 * math.pi * R * H, rel=1e-9)
    others = np.setdiff1d(np.arange(len(ids)), m.boundary)
    assert np.all(mag[others] == 0.0)
    # radial, inward, no axial part
    assert np.allclose(applied[m.boundary, 2], 0.0)
    radial = -(applied[m.boundary, :2] * pos[m.boundary, :2]).sum(1) / np.hypot(*pos[m.boundary, :2].T)
    assert np.allclose(radial, mag[m.boundary], rtol=1e-9)
    # every boundary particle gets the same pressure F_i/(πR_i²) = p A_b / Σ πR_j² (Fig. 3-7 a)
    pp = m.particle_pressure()
    assert np.allclose(pp, p * m.area / (math.pi * (r[m.boundary] ** 2).sum()))


def test_reidentification_interval(yade_spheres):
    O, ids, pos, r = yade_spheres
    import yade
    from rockdem.membrane import install
    m = Membrane(ids, r, R, H, 1e6, interval=10)
    O.engines = [yade.ForceResetter()]
    install(m, lambda e: setattr(O, "engines", list(O.engines) + [e]))
    O.dt = 1e-6
    O.run(25, True)
    assert m.identifications == 3                      # steps 0, 10, 20


def test_rigid_sleeve_pushes_only_particles_across_the_wall(yade_spheres):
    O, ids, pos, r = yade_spheres
    import yade
    from rockdem.membrane import install
    s = RigidSleeve(ids, r, 27e9, R, lambda: H, 10e6, gain=0.0)
    O.engines = [yade.ForceResetter()]
    install(s, lambda e: setattr(O, "engines", list(O.engines) + [e]))
    O.dt = 1e-6
    O.step()
    over = np.hypot(pos[:, 0], pos[:, 1]) + r - R
    mag = np.linalg.norm([tuple(O.forces.f(int(i))) for i in ids], axis=1)
    assert np.allclose(mag, np.where(over > 0, math.pi * 27e9 * 2 * r / 4 * over, 0.0), rtol=1e-9)


def test_bad_membrane_input():
    with pytest.raises(ValueError, match="pressure"):
        Membrane([0], np.array([1e-3]), R, H, -1.0)
    with pytest.raises(ValueError, match="interval"):
        Membrane([0], np.array([1e-3]), R, H, 1.0, interval=0)
