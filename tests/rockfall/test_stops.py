"""Stops with their reason: below the stop velocity, in a pit, leaving the grid, run limits."""
import numpy as np

from rockfall.tracer import REASONS, R_LEFT, R_MAXIMPACTS, R_PIT, R_VELOCITY
from tests.rockfall.helpers import G, exact_config, plane_scene, trace


def test_stop_velocity_on_gentle_slope():
    sc = plane_scene(a=20.0, bx=-0.1, mu=0.5)
    res = trace(sc, exact_config(stop_velocity=0.25), [30.0, 40.0, 20.0 - 3.0], [2.0, 0.0, -0.2], rolling=True)
    assert REASONS[res.blocks["reason"][0]] == "velocity"
    speed = np.hypot(res.points["vx"], res.points["vy"])
    # the stop point repeats the last rolling point, the first one slower than the stop velocity
    assert speed[-1] == speed[-2] < 0.25 and (speed[:-2] >= 0.25).all()


def test_pit_in_steep_v_valley():
    """Flanks at 38.7 deg with mu = 0.3 cannot hold a block: it ends in the valley bottom as 'pit'."""
    nx = 100
    x = np.arange(nx, dtype=float)
    z = np.tile(0.8 * np.abs(x - 50.0), (40, 1))
    sc = plane_scene(nx=nx, ny=40, mu=0.3, cor_n=0.3, z=z)
    res = trace(sc, exact_config(), [40.0, 20.0, 8.0], [0.0, 0.0, 0.0], rolling=True)
    assert res.blocks["reason"][0] == R_PIT
    assert abs(res.blocks["stop_pos"][0, 0] - 50.0) < 1.0


def test_leaving_the_grid():
    sc = plane_scene(a=50.0, bx=-0.5, mu=0.2)
    res = trace(sc, exact_config(), [100.0, 40.0, 0.0], [5.0, 0.0, 0.0])
    assert res.blocks["reason"][0] == R_LEFT
    assert res.blocks["stop_pos"][0, 0] >= 118.0


def test_perfect_restitution_bounces_until_the_impact_limit():
    """COR_n = COR_t = 1 on flat ground: every bounce returns to the same height (energy conserved)
    and the run ends at motion.max_impacts with that reason."""
    sc = plane_scene(cor_n=1.0, cor_t=1.0)
    res = trace(sc, exact_config(max_impacts=20), [60.0, 40.0, 5.0], [0.0, 0.0, 0.0])
    assert res.blocks["reason"][0] == R_MAXIMPACTS and res.n_impacts == 20
    pts = res.points
    e = 0.5 * (pts["vx"] ** 2 + pts["vy"] ** 2 + pts["vz"] ** 2) + G * pts["z"]
    np.testing.assert_allclose(e, G * 5.0, rtol=1e-9)
    assert R_VELOCITY != R_MAXIMPACTS
