"""Twin experiment (acceptance 1): an envelope simulated with known (c, phi, T) on a small packing is
calibrated back by the DEM-in-the-loop search. Runs ~100-particle triaxial tests in this process."""
import numpy as np
import pytest

MPA = 1e6
TRUTH = np.array([40 * MPA, 35.0, 30 * MPA])
# 0 MPa is governed by T, 20 and 40 MPa more and more by c and phi (a 15 % change of each moves the
# three peaks by about +5/-1/-2 % (T), +2/+2/+14 % (c) and +2/+8/+12 % (phi)): all three are identifiable.
SIGMA3 = [0.0, 20 * MPA, 40 * MPA]
BASE = dict(scene="triaxial", radius=0.01, height=0.02, particles=100, seed=0, density=2600.0,
            interaction_range=1.2, damping=0.7, strain_rate=20.0, dt_safety=0.6, young_c=30e9, ks_kn=0.2,
            boundary="membrane", interval=100)


def test_twin_calibration_recovers_parameters(tmp_path):
    pytest.importorskip("yade")
    from calibration.cache import EvaluationCache
    from calibration.search import make_search
    from calibration.simulator import InProcessScene
    from calibration.strength import EnvelopeEvaluator, calibrate_strength

    cache = EvaluationCache(tmp_path / "cache")
    ev = EnvelopeEvaluator(InProcessScene(), BASE, SIGMA3, cache, workers=1)
    target = [r["peak_stress"] for r in ev(TRUTH)]
    bounds = np.column_stack([0.7 * TRUTH, 1.3 * TRUTH])
    res = calibrate_strength(ev, target, make_search("snobfit", bounds, seed=0, batch=4), tol=0.01,
                             max_evaluations=24)
    err = np.abs(res.x / TRUTH - 1)
    print("twin: found", res.x, "f", res.f, "evaluations", res.n_evaluations, "rel. errors", err)
    assert res.f < 0.02
    assert np.all(err < 0.10), f"relative parameter errors {err} (c, phi, T)"
