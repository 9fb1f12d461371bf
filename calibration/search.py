"""Global optimisers for the expensive strength black box (§3.4.3), over x = (c Pa, phi deg, T Pa).

Both are *stateless*: `ask(X, F)` proposes the next batch from the whole evaluation history, with a random
state derived from (seed, len(history)).  A resumed calibration therefore replays exactly the same
candidates, and the on-disk evaluation cache answers the finished ones without simulating them again.
"""
from __future__ import annotations

import contextlib
import threading
import warnings

import numpy as np

_PATCH_LOCK = threading.Lock()


class _NumpyRowFix:
    """Stands in for `numpy` inside SQSnobFit._snobfit during a call.

    SQSnobFit 0.4.5 builds request rows with ``numpy.array((f1, k), ndmin=2)`` where f1 is sometimes a
    one-element array (the local quadratic-model value of points of type 2 and 3, _snobfit.py lines 482
    and 522); NumPy >= 1.24 refuses such ragged input with "setting an array element with a sequence".
    Here one-element arrays inside a tuple are turned into scalars first; everything else is numpy's own.
    """

    def __getattr__(self, name: str):
        return getattr(np, name)

    @staticmethod
    def array(obj, *args, **kwargs):
        if isinstance(obj, tuple):
            obj = tuple(np.asarray(o).item() if np.ndim(o) > 0 and np.size(o) == 1 else o for o in obj)
        return np.array(obj, *args, **kwargs)


@contextlib.contextmanager
def _patched_snobfit(seed: int):
    from SQSnobFit import _gen_utils, _snobfit
    with _PATCH_LOCK:
        saved_np, saved_rs = _snobfit.numpy, _gen_utils._randstate
        _snobfit.numpy = _NumpyRowFix()
        _gen_utils._randstate = np.random.RandomState(seed)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # snobwarn() when fewer points than requested
                yield _snobfit
        finally:
            _snobfit.numpy, _gen_utils._randstate = saved_np, saved_rs


def _check_bounds(bounds: np.ndarray) -> np.ndarray:
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError(f"bounds must be an (n, 2) array with lower < upper, got {b.tolist()}")
    return b


class SnobfitSearch:
    """SNOBFIT (Huyer and Neumaier 2008; package SQSnobFit) called as a fresh job on the full history
    each time, which its interface allows (the 'dx given' branch) and which keeps it stateless."""
    name = "snobfit"

    def __init__(self, bounds: np.ndarray, seed: int = 0, batch: int = 5, resolution: float = 1e-3,
                 noise: float = 0.005, p_global: float = 0.5):
        self.bounds = _check_bounds(bounds)
        if batch < 1:
            raise ValueError(f"batch = {batch} must be >= 1")
        if not 0 < resolution < 0.1:
            raise ValueError(f"resolution = {resolution} must be in (0, 0.1) (fraction of each range)")
        self.seed, self.batch, self.noise, self.p = int(seed), int(batch), float(noise), float(p_global)
        # SNOBFIT works on the unit cube: its local quadratic fits are badly conditioned on raw (Pa, deg)
        self.lo, self.span = self.bounds[:, 0], self.bounds[:, 1] - self.bounds[:, 0]
        self.dx = np.full(len(self.bounds), resolution)   # points closer than dx are the same point

    def ask(self, X: np.ndarray, F: np.ndarray) -> np.ndarray:
        n = len(self.bounds)
        U = (np.asarray(X, float).reshape(-1, n) - self.lo) / self.span
        F = np.asarray(F, float).ravel()
        f2 = np.column_stack([F, np.full(len(F), self.noise)])   # (value, uncertainty) per point
        unit = np.column_stack([np.zeros(n), np.ones(n)])
        config = {"bounds": unit, "nreq": self.batch, "p": self.p}
        with _patched_snobfit(self.seed * 100003 + len(X)) as sf:
            try:
                request, _, _ = sf.snobfit(U.copy(), f2, config, self.dx.copy())
                pts = request[:, :n]
            except np.linalg.LinAlgError:
                # degenerate local quadratic fit (snobqfit): fall back to SNOBFIT's own space filling
                from SQSnobFit._snob5 import snob5
                pts = snob5(U, unit[:, 0], unit[:, 1], self.dx, self.batch)
        pts = np.clip(np.asarray(pts, float).reshape(-1, n), 0.0, 1.0)
        return (self.lo + pts * self.span)[np.all(np.isfinite(pts), axis=1)]


class OptunaSearch:
    """Optuna 3.1's TPE sampler (multivariate), rebuilt from the history at each ask. (Optuna's CMA-ES keeps
    its state in trial attributes that a rebuilt study lacks, so it is not offered.)"""
    name = "optuna-tpe"

    def __init__(self, bounds: np.ndarray, seed: int = 0, n_startup: int = 8, batch: int = 1,
                 names: tuple[str, ...] = ("cohesion", "friction_deg", "tensile")):
        self.bounds = _check_bounds(bounds)
        self.seed, self.n_startup, self.batch = int(seed), int(n_startup), int(batch)
        self.names = names[: len(self.bounds)]

    def _make_sampler(self, seed: int):
        import optuna
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=self.n_startup, multivariate=True,
                                          constant_liar=True)

    def ask(self, X: np.ndarray, F: np.ndarray) -> np.ndarray:
        import optuna
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        n = len(self.bounds)
        X = np.asarray(X, float).reshape(-1, n)
        F = np.asarray(F, float).ravel()
        dists = {k: optuna.distributions.FloatDistribution(float(lo), float(hi))
                 for k, (lo, hi) in zip(self.names, self.bounds)}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # ExperimentalWarning of multivariate / constant_liar
            study = optuna.create_study(sampler=self._make_sampler(self.seed * 100003 + len(X)))
            study.add_trials([optuna.trial.create_trial(params=dict(zip(self.names, map(float, x))),
                                                        distributions=dists, value=float(f))
                              for x, f in zip(X, F)])
            trials = [study.ask(dists) for _ in range(self.batch)]
        return np.array([[t.params[k] for k in self.names] for t in trials])


def make_search(name: str, bounds: np.ndarray, seed: int = 0, **kwargs):
    """'snobfit' or 'optuna-tpe'."""
    if name == "snobfit":
        return SnobfitSearch(bounds, seed=seed, **kwargs)
    if name == "optuna-tpe":
        return OptunaSearch(bounds, seed=seed, **kwargs)
    raise ValueError(f"optimiser = {name!r}, allowed: 'snobfit', 'optuna-tpe'")
