"""The output stop rule on made-up samples: it stops only once the ground has let go and the stored outputs
have stayed within their tolerances over the window, and it says which criterion fired."""
import numpy as np

from rockdem.stopping import OutputRule, Sample

M, V = 6.0, 60.0


def sample(t, n, m1, v1z, force=0.0, peak=1e6, contacts=0):
    mass = np.zeros(10)
    mass[:3] = (m1, 0.3, 0.1)
    vel = np.zeros((10, 3))
    vel[0, 2] = v1z
    return Sample(t, cracks=n, kinetic=1.0, touched=True, first_contact=0.0, last_contact=t if contacts else 0.0,
                  n_contacts=contacts, total_force=force, peak_force=peak, n_fragments=n, mass=mass, velocity=vel)


def rule():
    return OutputRule(1e-4, 0.02, M, V, count_tol=0.02, mass_tol=0.01, velocity_tol=0.02, n_compared=3)


def test_stops_once_the_outputs_are_stable_over_the_window():
    r = rule()
    # ground pushing: no stop however stable the outputs
    for t in np.arange(0, 2e-4, 2.5e-5):
        assert r.update(sample(t, 100, 4.0, 10.0, force=5e5, contacts=20)) is None
    # released; outputs still moving by more than the tolerances
    t = 2e-4
    for k in range(8):
        assert r.update(sample(t, 100 + 5 * k, 4.0 - 0.1 * k, 10.0)) is None
        t += 2.5e-5
    # now only changes inside the tolerances: stops one window later
    stops = []
    for k in range(8):
        stops.append(r.update(sample(t, 135 + (k % 2), 3.3, 10.0 + 0.1 * (k % 2))))
        t += 2.5e-5
    first = next(i for i, s in enumerate(stops) if s)
    assert first == 3          # one window (1e-4 s, 4 looks) after the last sample that moved: 135, 3.3, 10
    assert stops[first].startswith("outputs_stable: ground released")
    assert "tolerance 0.02" in stops[first] and "3 largest masses" in stops[first]


def test_a_changing_velocity_of_a_compared_fragment_keeps_it_running():
    r = rule()
    t = 0.0
    for k in range(20):
        # the largest fragment's velocity drifts by 0.03 V per window: above the 0.02 V tolerance
        assert r.update(sample(t, 50, 4.0, 10.0 + 0.45 * k)) is None
        t += 2.5e-5


def test_small_push_from_debris_counts_as_released():
    r = rule()
    t, out = 0.0, None
    for _ in range(10):
        out = out or r.update(sample(t, 50, 4.0, 10.0, force=0.5e-3 * 1e6, contacts=2))
        t += 2.5e-5
    assert out and out.startswith("outputs_stable")


def test_time_cap_still_ends_a_run():
    r = OutputRule(1e-4, 1e-4, M, V)
    assert r.update(sample(2e-4, 10, 4.0, 1.0, force=1e6, contacts=5)).startswith("time_cap")
