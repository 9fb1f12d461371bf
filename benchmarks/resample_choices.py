"""The resample model's choices (neighbourhood metric, trend weight decay) against the former fixed ones, on
the same training and held-out stores (docs/benchmarks/fragmentation.md §5.7).

    .venv/bin/python benchmarks/resample_choices.py --database TRAIN.h5 --test-database TEST.h5 [--first N]
--first N: only the training impacts of point index < N (the first N of a Sobol store, whatever it holds now).
The choices are made by the model's own leave-one-out CRPS on the training impacts; the held-out set only
scores them. Prints one table row per configuration.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.heldout import evaluate_heldout  # noqa: E402
from fragmentation.model import train_model  # noqa: E402
from fragmentation.dataset import from_frame  # noqa: E402
from fragmentation.train import read_datasets, read_store  # noqa: E402

CONFIGS = {"before (features, decay 1e-3)": {"metric": "features", "alpha": 1e-3}, "now (chosen)": {}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, required=True)
    ap.add_argument("--test-database", type=Path, required=True)
    ap.add_argument("--first", type=int, help="only the training impacts of point index < FIRST")
    a = ap.parse_args()
    frame = read_store(a.database, "--database")
    train = from_frame(frame if a.first is None else frame[frame.index < a.first])
    test = read_datasets([a.test_database], "--test-database")
    models = {name: train_model(train, "resample", **opts) for name, opts in CONFIGS.items()}
    res = evaluate_heldout(models, train, test, n_samples=200, seed=0)
    print(f"{len(train.X)} training impacts, {res['n_points']} held-out points × {res['seeds_per_point']} seeds")
    for name, model in models.items():
        r, sel = res["methods"][name], model.estimator.selection
        err, cov = np.array(r["median_mae_over_seed_mad"]), np.array(r["coverage_10_90"])
        print(f"| {name} | {sel['metric']}, {sel['alpha']:g}, k {sel['k']} | {r['stage1_accuracy']:.3f} | "
              f"{err[0]:.2f} | {err[1]:.2f} | {err.max():.2f} | {err.mean():.2f} | "
              f"{int(((cov >= 0.75) & (cov <= 0.85)).sum())} of {len(cov)} |")


if __name__ == "__main__":
    main()
