"""Optimiser benchmark on the analytic stand-in (cheap, many seeds): envelope evaluations and wall time
to reach f < tol, median over seeds. The DEM granite numbers come from `python -m calibration run`.

python -m calibration.bench --seeds 10
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from .search import make_search
from .standin import standin_peak, standin_simulator
from .strength import DEFAULT_BOUNDS, EnvelopeEvaluator, calibrate_strength

SIGMA3 = [0.0, 1e6, 2e6, 5e6]
TRUTHS = {"tension-governed": (385e6, 60.0, 50e6), "mixed": (150e6, 45.0, 60e6)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m calibration.bench")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--tol", type=float, default=0.05)
    ap.add_argument("--max-evaluations", type=int, default=200)
    a = ap.parse_args(argv)
    rows = []
    for case, truth in TRUTHS.items():
        target = [standin_peak(*truth, s) for s in SIGMA3]
        for name in ("snobfit", "optuna-tpe"):
            n, t, ok = [], [], 0
            for seed in range(a.seeds):
                ev = EnvelopeEvaluator(standin_simulator, {}, SIGMA3, cache=None, workers=1)
                t0 = time.time()
                r = calibrate_strength(ev, target, make_search(name, DEFAULT_BOUNDS, seed=seed), tol=a.tol,
                                       max_evaluations=a.max_evaluations)
                t.append(time.time() - t0)
                n.append(r.n_evaluations)
                ok += r.converged
            rows.append({"case": case, "optimiser": name, "median_evaluations": float(np.median(n)),
                         "max_evaluations": int(np.max(n)), "converged": f"{ok}/{a.seeds}",
                         "median_overhead_s": float(np.median(t))})
            print(json.dumps(rows[-1]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
