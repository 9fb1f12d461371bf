import threading
import time

import numpy as np
import pytest

from calibration.cache import EvaluationCache
from calibration.search import SnobfitSearch, _NumpyRowFix, make_search
from calibration.standin import standin_peak, standin_simulator
from calibration.strength import DEFAULT_BOUNDS, EnvelopeEvaluator, calibrate_strength

MPA = 1e6
S3 = [0.0, 1 * MPA, 2 * MPA, 5 * MPA]
GRANITE = [162.4 * MPA, 172.5 * MPA, 186.7 * MPA, 208.7 * MPA]   # Table 3-2


def test_row_fix_accepts_one_element_arrays():
    # the failing statement of SQSnobFit 0.4.5 (_snobfit.py l. 482, 522) under NumPy >= 1.24
    f1 = np.array([0.37])
    if tuple(map(int, np.__version__.split(".")[:2])) >= (1, 24):
        with pytest.raises(ValueError):
            np.array((f1, 2), ndmin=2)
    np.testing.assert_array_equal(_NumpyRowFix.array((f1, 2), ndmin=2), [[0.37, 2.0]])


def test_snobfit_survives_the_problem_that_crashed_it():
    # unpatched, 28 of 30 such runs raised the ValueError above within 80 evaluations
    target = np.array([385e6, 60.0, 110e6])
    for seed in range(4):
        rng = np.random.default_rng(seed)
        search = SnobfitSearch(DEFAULT_BOUNDS, seed=seed, batch=4)
        X = np.empty((0, 3)); F = np.empty(0)
        while len(X) < 60:
            batch = search.ask(X, F)
            assert len(batch) > 0 and np.all(batch >= DEFAULT_BOUNDS[:, 0]) and np.all(batch <= DEFAULT_BOUNDS[:, 1])
            f = np.sqrt(np.mean(((batch - target) / target) ** 2, axis=1)) + 0.02 * rng.standard_normal(len(batch))
            X, F = np.vstack([X, batch]), np.concatenate([F, f])


@pytest.mark.parametrize("name", ["snobfit", "optuna-tpe"])
def test_reaches_tolerance_on_standin(tmp_path, name):
    truth = (300 * MPA, 50.0, 60 * MPA)
    target = [standin_peak(*truth, s3) for s3 in S3]
    ev = EnvelopeEvaluator(standin_simulator, {"packing": "test"}, S3, EvaluationCache(tmp_path))
    res = calibrate_strength(ev, target, make_search(name, DEFAULT_BOUNDS, seed=1), tol=0.05,
                             max_evaluations=150)
    assert res.converged and res.f < 0.05
    assert res.n_evaluations == len(res.history) <= 150
    sim = [standin_peak(*res.x, s3) for s3 in S3]
    assert np.sqrt(np.mean(((np.array(target) - sim) / target) ** 2)) == pytest.approx(res.f)


def test_envelope_points_run_in_parallel():
    active, peak = [0], [0]
    lock = threading.Lock()

    def slow(spec):
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.2)
        with lock:
            active[0] -= 1
        return standin_simulator(spec)

    ev = EnvelopeEvaluator(slow, {}, S3, cache=None)
    t0 = time.time()
    out = ev(np.array([100 * MPA, 40.0, 50 * MPA]))
    assert peak[0] == 4 and time.time() - t0 < 0.6
    assert [r["peak_stress"] for r in out] == [standin_peak(100 * MPA, 40.0, 50 * MPA, s) for s in S3]


class _Killed(BaseException):
    pass


@pytest.mark.parametrize("name", ["snobfit", "optuna-tpe"])
def test_killed_calibration_resumes_without_repeating(tmp_path, name):
    calls = []

    def counting(spec, kill_after=None):
        if kill_after is not None and len(calls) >= kill_after:
            raise _Killed()                      # like SIGKILL: not caught by the calibration loop
        calls.append(spec)
        return standin_simulator(spec)

    def run(kill_after=None, cache_dir=tmp_path / "cache"):
        ev = EnvelopeEvaluator(lambda s: counting(s, kill_after), {"packing": "p", "seed": 3}, S3,
                               EvaluationCache(cache_dir), workers=1)
        return calibrate_strength(ev, GRANITE, make_search(name, DEFAULT_BOUNDS, seed=7),
                                  tol=1e-9, max_evaluations=12), ev

    with pytest.raises(_Killed):
        run(kill_after=27)                       # killed inside the 7th envelope
    assert len(calls) == 27
    calls.clear()
    resumed, ev = run()
    assert len(calls) == 12 * 4 - 27             # every finished point (also of the 7th envelope) is reused
    assert ev.cache.hits == 27 and ev.n_simulations == len(calls)
    fresh, _ = run(cache_dir=tmp_path / "fresh")  # same seed, no cache: the very same history
    assert [h["f"] for h in resumed.history] == [h["f"] for h in fresh.history]


def test_failed_simulation_is_recorded_not_fatal(tmp_path):
    def flaky(spec):
        if spec["friction_deg"] > 60:
            raise RuntimeError("yade exited with 1")
        return standin_simulator(spec)
    ev = EnvelopeEvaluator(flaky, {}, S3, EvaluationCache(tmp_path))
    res = calibrate_strength(ev, GRANITE, make_search("snobfit", DEFAULT_BOUNDS, seed=0), max_evaluations=20)
    failed = [h for h in res.history if h["status"] == "failed"]
    assert failed and all("yade exited" in h["error"] for h in failed)
    assert res.x[1] <= 60


def test_bad_optimiser_and_bounds_are_named():
    with pytest.raises(ValueError, match="optimiser"):
        make_search("nelder", DEFAULT_BOUNDS)
    with pytest.raises(ValueError, match="bounds"):
        make_search("snobfit", np.array([[1.0, 0.0]]))
