"""python -m calibration run MATERIAL.toml --out DIR [--optimiser snobfit|optuna-tpe]"""
from __future__ import annotations

import argparse
import json
import logging
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m calibration")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="calibrate one material from its input file")
    r.add_argument("material", help="TOML input file, or the name of a bundled one (e.g. granite)")
    r.add_argument("--out", required=True, help="output directory (result JSON, plots, cache)")
    r.add_argument("--optimiser", choices=("snobfit", "optuna-tpe"))
    r.add_argument("--workers", type=int, help="parallel simulations per envelope (default: points, <= cores)")
    r.add_argument("--simulator", choices=("yade", "analytic"), default="yade",
                   help="'analytic': dry run on the stand-in envelope (no DEM)")
    r.add_argument("--max-evaluations", type=int)
    r.add_argument("--seed", type=int, help="optimiser seed (default: the packing seed)")
    r.add_argument("--local-evaluations", type=int,
                   help="if the global search ends above tol: SNOBFIT evaluations in a box around its best")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    from .run import run_material
    try:
        res = run_material(a.material, a.out, optimiser=a.optimiser, workers=a.workers, simulator=a.simulator,
                           max_evaluations=a.max_evaluations, seed=a.seed, local_evaluations=a.local_evaluations)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: res[k] for k in ("material", "optimiser", "f", "converged", "n_evaluations",
                                         "micro_parameters")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
