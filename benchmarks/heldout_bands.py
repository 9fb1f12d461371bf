"""Where a model's median error on the held-out set sits (docs/benchmarks/fragmentation.md §5.18):

    .venv/bin/python benchmarks/heldout_bands.py --model MODEL.joblib --test-database TEST.h5 [--outputs ...]

Per output, the ratio of the target (the median's mean absolute error over the DEM's seed MAD) split by band of
the point's median count, each band's share of the excess Σ|median − y| − Σ|y − seed median| (what lies above
the floor of 1), and the points with the largest excess: their inputs, the model's median and the five seeds.
A diagnostic of a trained model: nothing is fitted or chosen on the held-out store here.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.heldout import OUTPUT_NAMES, _point_terms, group_points, outputs13, point_inputs  # noqa: E402
from fragmentation.model import load_model  # noqa: E402
from fragmentation.selection import COUNT_BANDS  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--test-database", type=Path, required=True)
    ap.add_argument("--outputs", nargs="+", default=["n_fragments", "m1", "v1x", "v1z"], choices=OUTPUT_NAMES)
    ap.add_argument("--worst", type=int, default=5, help="points listed per output")
    a = ap.parse_args()
    model = load_model(a.model)
    test = read_datasets([a.test_database], "--test-database")
    Xp, rows = group_points(test.X)
    Y = [outputs13(test.n_fragments[r], test.fractions[r], test.v_local[r]) for r in rows]
    med = model.predict_local(point_inputs(Xp, rows, test, model), clamp=True)
    P = outputs13(med.n_fragments, med.fractions, med.v_local)
    count = np.array([np.median(y[:, 0]) for y in Y])
    terms = _point_terms(P, None, Y)            # per point: Σ|median − y| and Σ|y − seed median| over its seeds
    for name in a.outputs:
        j = OUTPUT_NAMES.index(name)
        err, mad = terms["err"][:, j], terms["mad"][:, j]
        excess = err - mad
        print(f"{name}: median error / seed MAD {err.sum() / mad.sum():.3f} on {len(Y)} points")
        for lo, hi in COUNT_BANDS:
            s = (count > lo) & (count <= hi)
            if s.any():
                print(f"  median count in ({lo:g}, {hi:g}]: {s.sum():2d} points, ratio {err[s].sum() / mad[s].sum():.2f}, "
                      f"{excess[s].sum() / excess.sum() * 100:3.0f} % of the excess")
        for p in np.argsort(-excess)[:a.worst]:
            print(f"  point {p:2d}: V {Xp[p, 5]:.1f} m/s, incidence {Xp[p, 6]:.0f}°, median count {count[p]:.0f}; "
                  f"model {P[p, j]:.4g}, seeds {np.array2string(np.sort(Y[p][:, j]), precision=3)}; "
                  f"{excess[p] / excess.sum() * 100:.0f} % of the excess")


if __name__ == "__main__":
    main()
