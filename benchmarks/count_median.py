"""Where the resample model's median error of the leading outputs comes from (docs/benchmarks/fragmentation.md
§5.12), on a training store alone (the held-out store stays unseen):

    .venv/bin/python benchmarks/count_median.py --database TRAIN.h5 [--folds 5]

1. K-fold CV of four medians of the count, m1, m2 and the largest fragment's velocity: the model's (the chosen
   neighbourhood's median), its trend MLP's own prediction (the mean of z, transformed back), a
   gradient-boosted median of each z (HistGradientBoostingRegressor, quantile loss) and a Gaussian process's mean
   of each z (Matern 5/2 with a length per feature, plus white noise; `--gp` only: ~3 CPU min per output and fold).
2. On one model of the whole store: the leave-one-out median error and CRPS of the count, m1 and v1z for every
   metric, k and shift on/off (ResamplingEstimator's own candidates), with the model's neighbourhood (that of
   the nearest other impact, a table made at training) or one centred on the impact itself (a k-nearest query
   per prediction), to see which of them limits the median; and, in the chosen metric, the median after a local
   linear correction (a ridge fit of all 41 z on the features inside each neighbourhood, the median of its
   residuals added to its value at the impact), to see whether the bias left inside a neighbourhood limits it.
3. K-fold CV RMSE of the leading z (the count's logit, the three largest masses' cube roots, standardised) by the
   trend network fitted to all 41 outputs (as in the model) and by one fitted to those 4 alone.
One network per trend (the default options), one BLAS thread advised (OPENBLAS_NUM_THREADS=1).
"""
import argparse
import sys
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from sklearn.model_selection import KFold

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.distribution import (K_CANDIDATES, METRICS, N_LEAD, ResamplingEstimator,  # noqa: E402
                                        TrendEnsemble, _std, crps_ensemble, from_z, model_features, to_z)
from fragmentation.heldout import OUTPUT_NAMES, outputs13  # noqa: E402
from fragmentation.selection import ensemble_outputs  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402

JUDGED = {"n_fragments": 0, "m1": 1, "m2": 2, "v1x": 11, "v1y": 12, "v1z": 13}   # output name: its column of z


def _inputs(ds) -> np.ndarray:
    """The model's inputs: the 7, plus K_s/K_n where the store varies it (as `train` and `select` give them)."""
    return ds.inputs(ds.varies_ks_kn)


def _outputs(z: np.ndarray, speed: np.ndarray, n_max: float | None) -> np.ndarray:
    return outputs13(*from_z(z, speed, n_max))


def _gp(n_features: int) -> GaussianProcessRegressor:
    kernel = (ConstantKernel(1.0) * Matern(np.ones(n_features), length_scale_bounds=(1e-2, 1e3), nu=2.5)
              + WhiteKernel(0.1, (1e-4, 10.0)))
    return GaussianProcessRegressor(kernel, normalize_y=True, random_state=0)


def cv_medians(ds, folds: int, gp: bool = False) -> dict[str, dict[str, float]]:
    n = len(ds.X)
    y = outputs13(ds.n_fragments, ds.fractions, ds.v_local)
    Z = to_z(ds.n_fragments, ds.fractions, ds.v_local, ds.X[:, 5], ds.block_particles)
    X = _inputs(ds)
    F = model_features(X)
    model, trend, boosted, kriged = (np.empty((n, 13)) for _ in range(4))
    for train, held in KFold(folds, shuffle=True, random_state=1).split(ds.X):
        est = ResamplingEstimator(ds.subset(train), use_ks_kn=ds.varies_ks_kn)
        Xq, speed = X[held], ds.X[held, 5]
        model[held] = np.median(ensemble_outputs(est, Xq), axis=-1)
        U = (model_features(Xq) - est.f_mean) / est.f_std
        trend[held] = _outputs(est._trend(U) * est.z_std + est.z_mean, speed, est.n_max)
        zq = np.tile(est.z_mean, (len(held), 1))       # the others at their mean: each output judged alone
        for col in JUDGED.values():
            zq[:, col] = HistGradientBoostingRegressor(loss="quantile", quantile=0.5, max_iter=400, learning_rate=0.05,
                                                       random_state=0).fit(F[train], Z[train, col]).predict(F[held])
        boosted[held] = _outputs(zq, speed, est.n_max)
        if gp:
            zq = np.tile(est.z_mean, (len(held), 1))
            for col in JUDGED.values():
                zq[:, col] = _gp(U.shape[1]).fit(est.U, Z[train, col]).predict(U)
            kriged[held] = _outputs(zq, speed, est.n_max)
    rows = (("model", model), ("trend", trend), ("boosted median", boosted)) + ((("GP mean", kriged),) if gp else ())
    return {name: {label: float(np.abs(pred[:, OUTPUT_NAMES.index(name)] - y[:, OUTPUT_NAMES.index(name)]).mean())
                   for label, pred in rows}
            for name in JUDGED}


def loo_table(ds) -> list[str]:
    y = outputs13(ds.n_fragments, ds.fractions, ds.v_local)
    est = ResamplingEstimator(ds, use_ks_kn=ds.varies_ks_kn)
    rows = [f"model chosen: {est.metric} metric, k = {est.k}, count shifted: {bool(est.shift[0])}"]
    chosen = est.metric
    own = np.arange(len(ds.X))
    for est.metric in METRICS:
        est._set_space()
        _, nearest = est._tree.query(est.S, k=max(K_CANDIDATES) + 1)
        for k in K_CANDIDATES:
            # the model's table (the neighbourhood of the nearest other impact) or the k nearest to the impact itself
            for where, nb in (("table", est._loo_neighbourhoods(k)),
                              ("query", np.array([r[r != i][:k] for i, r in zip(own, nearest)]))):
                for s in (0.0, 1.0):
                    z = (est.Z[nb] + s * (est.M[:, None, :] - est.M[nb])) * est.z_std + est.z_mean
                    ens = np.moveaxis(_outputs(z, ds.X[:, 5], est.n_max), 1, 2)
                    err, crps = np.abs(np.median(ens, axis=-1) - y).mean(axis=0), crps_ensemble(ens, y).mean(axis=0)
                    rows.append(f"{est.metric:8s} k={k:<3d} {where} shift={int(s)}  median error count {err[0]:.1f} "
                                f"m1 {err[1]:.4f} v1z {err[6]:.3f} | CRPS count {crps[0]:.1f} m1 {crps[1]:.4f} "
                                f"v1z {crps[6]:.3f}")
    est.metric = chosen
    est._set_space()
    for ridge in LOCAL_RIDGE:
        err = np.abs(_local_linear_median(est, est._loo_neighbourhoods(est.k), ridge, ds.X[:, 5]) - y).mean(axis=0)
        rows.append(f"{chosen:8s} k={est.k:<3d} local linear (ridge {ridge:g})  median error count {err[0]:.1f} "
                    f"m1 {err[1]:.4f} v1z {err[6]:.3f}")
    return rows


LOCAL_RIDGE = (1.0, 10.0, 100.0)      # the local fit's L2 penalty on its slopes (standardised features)


def _local_linear_median(est: ResamplingEstimator, nb: np.ndarray, ridge: float, speed: np.ndarray) -> np.ndarray:
    """(n, 13) each impact's median from its neighbours nb (n, k) after a local linear fit of z on U about it."""
    k, d = nb.shape[1], est.U.shape[1]
    penalty = np.diag([0.0] + [ridge] * d)
    z = np.empty_like(est.Z)
    for i, rows in enumerate(nb):
        A = np.column_stack([np.ones(k), est.U[rows] - est.U[i]])
        coef = np.linalg.solve(A.T @ A + penalty, A.T @ est.Z[rows])
        z[i] = coef[0] + np.median(est.Z[rows] - A @ coef, axis=0)
    return _outputs(z * est.z_std + est.z_mean, speed, est.n_max)


def lead_rmse(ds, folds: int) -> dict[str, np.ndarray]:
    F = model_features(_inputs(ds))
    U = (F - F.mean(axis=0)) / _std(F)
    Z = to_z(ds.n_fragments, ds.fractions, ds.v_local, ds.X[:, 5], ds.block_particles)
    Z = (Z - Z.mean(axis=0)) / _std(Z)
    out = {}
    for label, cols in (("all 41 outputs", slice(None)), (f"the {N_LEAD} leading alone", slice(0, N_LEAD))):
        P = np.empty((len(U), N_LEAD))
        for train, held in KFold(folds, shuffle=True, random_state=1).split(U):
            P[held] = TrendEnsemble(32, 0.1).fit(U[train], Z[train][:, cols]).predict(U[held])[:, :N_LEAD]
        out[label] = np.sqrt(((P - Z[:, :N_LEAD]) ** 2).mean(axis=0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, nargs="+", required=True)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--gp", action="store_true", help="also a Gaussian process's mean (slow)")
    a = ap.parse_args()
    ds = read_datasets(a.database, "--database")
    print(f"{len(ds.X)} training impacts; {a.folds}-fold CV, mean absolute error of the median:")
    for name, r in cv_medians(ds, a.folds, a.gp).items():
        print(f"  {name:12s} " + "  ".join(f"{label} {v:.4g}" for label, v in r.items()))
    print("leave-one-out on one model of the whole store:")
    print("\n".join("  " + r for r in loo_table(ds)))
    print(f"{a.folds}-fold CV RMSE of the leading z (count's logit, m1, m2, m3), a trend network (32 tanh, decay 0.1) of:")
    for label, rmse in lead_rmse(ds, a.folds).items():
        print(f"  {label:22s} " + " ".join(f"{v:.3f}" for v in rmse))


if __name__ == "__main__":
    main()
