"""Two changes to the resampling model's neighbourhoods, measured by K-fold CV before either is built in
(docs/benchmarks/fragmentation.md §5.18).

    .venv/bin/python benchmarks/neighbourhood_variants.py --database TRAIN.h5 [...] --variant V --out V.json
    .venv/bin/python benchmarks/neighbourhood_variants.py --compare BASE.json V.json [...]

Variants (all with the trend metric and the weight decay the v2 model chose, one network, k chosen as usual):
- `base`: the model as it is (neighbours alike in the trend of the count and the three largest masses);
- `velocity:W[:P]`: the trend metric also holds the trend of the largest fragment's v_x and v_z, at weight W
  (the four leading outputs at 1), times the trend's m1^(P/3) when P is given (the velocities then count for
  intact blocks and fade for pulverised ones);
- `intact`: the model's option intact_trend — members that stayed whole (count 1) are moved to the query by a
  trend of intact impacts alone in their v1x, v1z (the block's rebound, a smooth function of the inputs that the
  41-output trend fits poorly), each member by its own regime's trend (fragmentation/distribution.py).
Each writes the out-of-fold median error, CRPS and 10-90 % coverage of the 13 judged outputs, overall and by
band of the true count; --compare prints them against the first file. --intact-regressors asks how well the
intact blocks' rebound can be predicted at all: 5-fold CV on the intact impacts alone of a 10-nearest-neighbour
regression and of one 32-unit MLP (the trend's kind) on the standardised features, v1x and v1z over V.
"""
import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.model_selection import KFold

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import fragmentation.distribution as distribution  # noqa: E402
from fragmentation.heldout import OUTPUT_NAMES, outputs13  # noqa: E402
from fragmentation.selection import COUNT_BANDS, fold_forecast  # noqa: E402
import fragmentation.selection as selection  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402

LEAD = np.arange(distribution.N_LEAD)
V1_XZ = np.array(distribution.REBOUND_COLUMNS)       # z columns of the largest fragment's v_x and v_z
OPTIONS = {"metric": "trend", "alpha": 0.01}     # the v2 model's choices (fragmentation/models/v2)


def velocity_metric(weight: float, power: float | None) -> type:
    columns = np.concatenate([LEAD, V1_XZ])
    scale = np.where(np.arange(len(columns)) < len(LEAD), 1.0, weight)

    class VelocityMetric(distribution.ResamplingEstimator):
        def _weights(self, M: np.ndarray) -> np.ndarray:
            if power is None:
                return scale
            m1_root = np.clip(M[:, 1] * self.z_std[1] + self.z_mean[1], 0.0, 1.0)
            return np.where(np.arange(len(columns)) < len(LEAD), 1.0, scale * m1_root[:, None] ** power)

        def _set_space(self) -> None:
            self.S = self.M[:, columns] * self._weights(self.M) if self.metric == "trend" else self._space(self.U)
            self._build()

        def _space(self, U: np.ndarray, trend: np.ndarray | None = None) -> np.ndarray:
            if self.metric != "trend":
                return super()._space(U, trend)
            m = self._trend(U) if trend is None else trend
            return m[:, columns] * self._weights(m)
    return VelocityMetric


def estimator(variant: str) -> tuple[type, dict]:
    """The estimator class of a variant and the options it adds to OPTIONS."""
    if variant in ("base", "intact"):
        return distribution.ResamplingEstimator, {"intact_trend": True} if variant == "intact" else {}
    name, *args = variant.split(":")
    if name == "velocity" and 1 <= len(args) <= 2:
        return velocity_metric(float(args[0]), float(args[1]) if len(args) == 2 else None), {}
    raise SystemExit(f"--variant must be base, intact or velocity:W[:P], got {variant!r}")


def run(database: list[Path], variant: str, folds: int) -> dict:
    selection.ResamplingEstimator, added = estimator(variant)      # fold_forecast builds the model it is given
    options = OPTIONS | added
    ds = read_datasets(database, "--database")
    n = len(ds.X)
    median, crps, cover = np.empty((n, 13)), np.empty((n, 13)), np.empty((n, 13), bool)
    t0 = time.process_time()
    for j, (train, held) in enumerate(KFold(folds, shuffle=True, random_state=1).split(ds.X)):
        r = fold_forecast(ds, train, held, options)
        median[held], crps[held], cover[held] = r["median"], r["crps"], r["covered"]
        print(f"{variant}: fold {j + 1}/{folds}, {time.process_time() - t0:.0f} CPU s", file=sys.stderr)
    err = np.abs(median - outputs13(ds.n_fragments, ds.fractions, ds.v_local))
    bands = []
    for lo, hi in COUNT_BANDS:
        s = (ds.n_fragments > lo) & (ds.n_fragments <= hi)
        bands.append({"count_band": [lo, hi if np.isfinite(hi) else None], "impacts": int(s.sum()),
                      "median_mae": err[s].mean(axis=0).tolist(), "crps": crps[s].mean(axis=0).tolist()})
    return {"variant": variant, "options": options, "n_impacts": n, "folds": folds, "split_seed": 1,
            "database": [p.name for p in database], "cpu_s": time.process_time() - t0, "outputs": list(OUTPUT_NAMES),
            "median_mae": err.mean(axis=0).tolist(), "crps": crps.mean(axis=0).tolist(),
            "coverage_10_90": cover.mean(axis=0).tolist(), "by_count": bands}


def intact_regressors(database: list[Path]) -> None:
    from sklearn.model_selection import cross_val_predict
    from sklearn.neighbors import KNeighborsRegressor
    from sklearn.neural_network import MLPRegressor
    ds = read_datasets(database, "--database")
    s = ds.n_fragments == 1
    X = ds.inputs(ds.varies_ks_kn)[s]
    F = distribution.model_features(X)
    F = (F - F.mean(axis=0)) / F.std(axis=0)
    folds = KFold(5, shuffle=True, random_state=1)
    print(f"{s.sum()} intact impacts of {len(s)}: mean absolute error of v (m/s), 5-fold CV")
    for axis, name in ((0, "v1x"), (2, "v1z")):
        v = ds.v_local[s, 0, axis]
        print(f"  {name}: mean absolute deviation about the median {np.abs(v - np.median(v)).mean():.3f}")
        for label, reg in (("10-NN", KNeighborsRegressor(10, weights="distance")),
                           ("MLP (32)", MLPRegressor((32,), activation="tanh", solver="lbfgs", alpha=0.01,
                                                     max_iter=3000, random_state=0))):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pred = cross_val_predict(reg, F, v / X[:, 5], cv=folds) * X[:, 5]
            print(f"    {label}: {np.abs(pred - v).mean():.3f}")


def compare(paths: list[Path]) -> None:
    base, *others = [json.loads(p.read_text()) for p in paths]
    for o in others:
        ratio = np.array(o["crps"]) / np.array(base["crps"])
        print(f"{o['variant']} against {base['variant']} ({o['n_impacts']} impacts, {o['folds']} folds): "
              f"mean CRPS ratio over the 13 outputs {ratio.mean():.4f}")
        print("  output   median error (change)   CRPS (change)   coverage")
        for j, name in enumerate(o["outputs"]):
            e0, e1 = base["median_mae"][j], o["median_mae"][j]
            print(f"  {name:6s} {e0:9.4g} → {e1:9.4g} ({(e1 / e0 - 1) * 100:+5.1f} %)  {base['crps'][j]:9.4g} → "
                  f"{o['crps'][j]:9.4g} ({(ratio[j] - 1) * 100:+5.1f} %)  {base['coverage_10_90'][j]:.3f} → "
                  f"{o['coverage_10_90'][j]:.3f}")
        for b0, b1 in zip(base["by_count"], o["by_count"]):
            print(f"  count in {b0['count_band']} ({b0['impacts']} impacts): median error " + ", ".join(
                f"{o['outputs'][j]} {b0['median_mae'][j]:.3g} → {b1['median_mae'][j]:.3g}" for j in (0, 1, 4, 6)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, nargs="+")
    ap.add_argument("--variant", default="base")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--compare", type=Path, nargs="+", help="result files: the first is the reference")
    ap.add_argument("--intact-regressors", action="store_true")
    a = ap.parse_args()
    if a.compare:
        return compare(a.compare)
    if a.intact_regressors and a.database:
        return intact_regressors(a.database)
    if not a.database or a.out is None:
        ap.error("--database and --out are needed to run a variant (or --compare FILES)")
    a.out.write_text(json.dumps(run(a.database, a.variant, a.folds), indent=1) + "\n")


if __name__ == "__main__":
    main()
