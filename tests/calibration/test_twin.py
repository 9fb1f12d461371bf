"""Twin experiment (acceptance 1): an envelope simulated with known (c, phi, T) on a small packing is
calibrated back by the DEM-in-the-loop search, in this process (~100-particle triaxial tests).

It needs 80-120 simulations: about 5 minutes on an idle core, 25-40 minutes on the shared 2-core machine it
was written on, so it runs only with ROCKDEM_TWIN=1 (see docs/benchmarks/calibration.md for its results).
"""
import os

import numpy as np
import pytest

MPA = 1e6
TRUTH = np.array([40 * MPA, 35.0, 30 * MPA])
# 0 MPa is governed by T, higher confinements more and more by c and phi (at 0/20/40 MPa a 15 % change of
# each moved the three peaks by about +5/-1/-2 % (T), +2/+2/+14 % (c) and +2/+8/+12 % (phi)).
SIGMA3 = [0.0, 10 * MPA, 25 * MPA, 50 * MPA]
BASE = dict(scene="triaxial", radius=0.01, height=0.02, particles=100, seed=0, density=2600.0,
            interaction_range=1.2, damping=0.7, strain_rate=20.0, dt_safety=0.6, young_c=30e9, ks_kn=0.2,
            boundary="membrane", interval=100)


@pytest.mark.skipif(os.environ.get("ROCKDEM_TWIN") != "1", reason="long DEM-in-the-loop test: ROCKDEM_TWIN=1")
def test_twin_calibration_recovers_parameters(tmp_path):
    pytest.importorskip("yade")
    from calibration.cache import EvaluationCache
    from calibration.search import make_search
    from calibration.simulator import InProcessScene
    from calibration.strength import EnvelopeEvaluator, calibrate_strength

    ev = EnvelopeEvaluator(InProcessScene(), BASE, SIGMA3, EvaluationCache(tmp_path / "cache"), workers=1)
    target = [r["peak_stress"] for r in ev(TRUTH)]
    bounds = np.column_stack([0.7 * TRUTH, 1.3 * TRUTH])
    res = calibrate_strength(ev, target, make_search("optuna-tpe", bounds, seed=0), tol=0.01, max_evaluations=30)
    err = np.abs(res.x / TRUTH - 1)
    print("twin: found", res.x, "f", res.f, "evaluations", res.n_evaluations, "rel. errors", err)
    assert res.f < 0.02
    assert np.all(err < 0.10), f"relative parameter errors {err} (c, phi, T)"
