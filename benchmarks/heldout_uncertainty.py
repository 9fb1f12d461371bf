"""How sure the held-out figures are: the evaluation's target metrics with bootstrap intervals over the held-out
points (docs/benchmarks/fragmentation.md §5.15):

    .venv/bin/python benchmarks/heldout_uncertainty.py --model MODEL.joblib --test-database TEST.h5

The 40 points × 5 seeds of the held-out store are 40 independent draws of the input box, not 200: the seeds of a
point share its inputs. Points are resampled with replacement (`--draws` times) and each metric of the
evaluation (fragmentation.heldout) recomputed: the median error over the seed MAD (both means over the drawn
points), the plain and the randomised coverage of the 10-90 % interval. Printed: the value, its 5-95 %
bootstrap interval and the share of draws in which the issue's target holds for that output.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.heldout import (OUTPUT_NAMES, _against, forecast_model, group_points,  # noqa: E402
                                   outputs13, point_inputs)
from fragmentation.model import load_model  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402


def per_point(model, test, n_samples: int, seed: int) -> dict[str, np.ndarray]:
    """(points, 13) per-point means of each metric's terms: median error, seed MAD, coverage, randomised."""
    Xp, rows = group_points(test.X)
    Yall = outputs13(test.n_fragments, test.fractions, test.v_local)
    Y = [Yall[r] for r in rows]
    median, samples, _ = forecast_model(model, point_inputs(Xp, rows, test, model), n_samples, seed)
    terms = {"err": [], "mad": [], "cover": [], "pit": []}
    for p, y in enumerate(Y):
        _, cover, pit = _against(samples[:, p, :].T, y)
        terms["err"].append(np.abs(median[p] - y).mean(axis=0))
        terms["mad"].append(np.abs(y - np.median(y, axis=0)).mean(axis=0))
        terms["cover"].append(cover.mean(axis=0))
        terms["pit"].append(pit.mean(axis=0))
    return {k: np.array(v) for k, v in terms.items()}


def metrics(t: dict[str, np.ndarray], idx: np.ndarray) -> dict[str, np.ndarray]:
    """The evaluation's metrics over the points idx (..., points): equal seeds per point, so point means."""
    mad = t["mad"][idx].mean(axis=-2)
    return {"ratio": t["err"][idx].mean(axis=-2) / np.where(mad > 0, mad, np.nan),
            "coverage": t["cover"][idx].mean(axis=-2), "randomised": t["pit"][idx].mean(axis=-2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--test-database", type=Path, required=True)
    ap.add_argument("--samples", type=int, default=200, help="model samples per point (as the evaluation)")
    ap.add_argument("--draws", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    test = read_datasets([a.test_database], "--test-database")
    t = per_point(load_model(a.model), test, a.samples, a.seed)
    n = len(t["err"])
    value = metrics(t, np.arange(n))
    boot = metrics(t, np.random.default_rng(a.seed).integers(n, size=(a.draws, n)))
    holds = {"ratio": boot["ratio"] <= 1.5,
             "coverage": (boot["coverage"] >= 0.75) & (boot["coverage"] <= 0.85),
             "randomised": (boot["randomised"] >= 0.75) & (boot["randomised"] <= 0.85)}
    print(f"{a.model.name} on {n} held-out points; {a.draws} bootstrap draws of the points "
          "(value [5-95 %] share of draws meeting the target)")
    print("| output | median error / seed MAD (≤ 1.5) | coverage 10-90 % (0.75-0.85) | randomised (0.75-0.85) |")
    print("|---|---|---|---|")
    for j, name in enumerate(OUTPUT_NAMES):
        cells = []
        for key, digits in (("ratio", 2), ("coverage", 3), ("randomised", 3)):
            lo, hi = np.nanquantile(boot[key][:, j], [0.05, 0.95])
            cells.append(f"{value[key][j]:.{digits}f} [{lo:.{digits}f}–{hi:.{digits}f}] {holds[key][:, j].mean():.0%}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    every = {k: v.all(axis=1).mean() for k, v in holds.items()}
    print("share of draws meeting the target on all 13 outputs: "
          + ", ".join(f"{k} {v:.0%}" for k, v in every.items()))
    # a calibrated forecast of the true distribution: each outcome inside its 10-90 % interval with probability
    # 0.8, independently (the seeds are independent draws at their point); the outputs taken as independent
    outcomes = int(sum(len(r) for r in group_points(test.X)[1]))
    share = np.random.default_rng(a.seed).binomial(outcomes, 0.8, size=(a.draws, 13)) / outcomes
    print(f"a calibrated model on {outcomes} outcomes: coverage inside 0.75-0.85 for one output in "
          f"{((share >= 0.75) & (share <= 0.85)).mean():.0%} of draws, for all 13 (independent) in "
          f"{((share >= 0.75) & (share <= 0.85)).all(axis=1).mean():.0%}")


if __name__ == "__main__":
    main()
