"""Why the resampling model's median count is off where it is (docs/benchmarks/fragmentation.md §5.19):

    .venv/bin/python benchmarks/count_neighbourhoods.py --model MODEL.joblib --test-database TEST.h5 [--worst N]

1. The held-out points of largest count error: the five seeds, the model's median, the trend's count at the
   point, the trend of the nearest training impact (whose neighbourhood the point gets), the neighbourhood's
   stored counts (10 %, median, 90 %) and what its median would be with the count shifted by the trend.
2. On the model's own training impacts, leave-one-out as select scores them (each impact against the
   neighbourhood of its nearest other impact, cross-fitted trend): the count's CRPS, median error and bias by
   band of the true count, resampled as stored and shifted by the trend — the choice select made per output —,
   and as stored by neighbourhood size k (select's candidates), beside the cross-fitted trend's count alone.
A diagnostic of a trained resample model: nothing is fitted or chosen here.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.distribution import K_CANDIDATES, count_from_z, crps_ensemble, model_features  # noqa: E402
from fragmentation.heldout import group_points, point_inputs  # noqa: E402
from fragmentation.model import load_model  # noqa: E402
from fragmentation.selection import COUNT_BANDS  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402


def count_of(e, z: np.ndarray) -> np.ndarray:
    """Fragment count of the estimator's standardised z of the count column."""
    return count_from_z(z * e.z_std[0] + e.z_mean[0], e.n_max)


def worst_points(e, model, test, n: int) -> None:
    Xp, rows = group_points(test.X)
    Xq = point_inputs(Xp, rows, test, model)
    median = model.predict_local(Xq, clamp=True).n_fragments
    seeds = [test.n_fragments[r] for r in rows]
    error = np.abs(median - np.array([np.median(s) for s in seeds]))
    U = (model_features(Xq, e.feature_set) - e.f_mean) / e.f_std
    trend = e._trend(U)[:, 0]
    nearest, _ = e._locate(Xq)
    print(f"held-out points of largest count error (k = {e.k}, count shifted: {bool(e.shift[0])}):")
    for p in np.argsort(-error)[:n]:
        i, nb = nearest[p], e.neighbours[nearest[p]]
        stored = count_of(e, e.Z[nb, 0])
        shifted = count_of(e, np.clip(e.Z[nb, 0] - e.M[nb, 0] + trend[p], *(r[0] for r in e.z_range)))
        print(f"  point {p:2d}: seeds {np.sort(seeds[p]).astype(int).tolist()}, model {median[p]:.0f}; trend "
              f"{count_of(e, trend[p]):.0f}, nearest impact's {count_of(e, e.M[i, 0]):.0f}; neighbourhood "
              f"{np.quantile(stored, 0.1):.0f} / {np.median(stored):.0f} / {np.quantile(stored, 0.9):.0f}, "
              f"shifted median {np.median(shifted):.0f}")


def loo_shift(e) -> None:
    wide = e._loo_neighbourhoods(max(e.k, *K_CANDIDATES))      # one query; each k takes its first k (as _select)
    rows = wide[:, :e.k]
    y = count_of(e, e.Z[:, 0])
    print(f"leave-one-out on the {len(y)} training impacts, the count:")
    for s in (0.0, 1.0):
        ens = count_of(e, np.clip(e.Z[rows, 0] + s * (e.M[:, None, 0] - e.M[rows, 0]), *(r[0] for r in e.z_range)))
        med = np.median(ens, axis=1)
        bands = []
        for lo, hi in COUNT_BANDS:
            b = (y > lo) & (y <= hi)
            bands.append(f"({lo:g}, {hi:g}] {b.sum()}: error {np.abs(med - y)[b].mean():.1f}, "
                         f"bias {(med - y)[b].mean():+.1f}")
        print(f"  {'shifted' if s else 'as stored'}: CRPS {crps_ensemble(ens, y).mean():.2f}, median error "
              f"{np.abs(med - y).mean():.2f}; " + "; ".join(bands))
    print(f"  the cross-fitted trend's own count: error {np.abs(count_of(e, e.M[:, 0]) - y).mean():.2f}")
    for k in K_CANDIDATES:
        ens = count_of(e, e.Z[wide[:, :k], 0])
        print(f"  as stored, k = {k:2d}: CRPS {crps_ensemble(ens, y).mean():.2f}, median error "
              f"{np.abs(np.median(ens, axis=1) - y).mean():.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--test-database", type=Path, required=True)
    ap.add_argument("--worst", type=int, default=5, help="held-out points listed")
    a = ap.parse_args()
    model = load_model(a.model)
    e = model.estimator
    if not hasattr(e, "neighbours"):
        raise SystemExit(f"--model {a.model}: not a resample model")
    worst_points(e, model, read_datasets([a.test_database], "--test-database"), a.worst)
    loo_shift(e)


if __name__ == "__main__":
    main()
