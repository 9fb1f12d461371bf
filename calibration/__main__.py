"""python -m calibration run MATERIAL.toml --out DIR [--optimiser snobfit|optuna-tpe] [--warm-start RESULT.json]

Exit codes (rockfrag.cli): 0 the targets were met; 1 the calibration ran but ended with a target missed
(its result and plots are written all the same); 2 input refused.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys

from rockfrag.cli import IncompleteError, run_main
from rockfrag.version import version_text

PROG = "python -m calibration"


def parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    ap = argparse.ArgumentParser(prog=PROG, formatter_class=fmt)
    ap.add_argument("--version", action="version", version=version_text(PROG))
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="calibrate one material from its input file", formatter_class=fmt)
    r.add_argument("material", help="TOML input file, or the name of a bundled one (e.g. granite)")
    r.add_argument("--out", required=True, help="output directory (result JSON, plots, cache)")
    r.add_argument("--optimiser", choices=("snobfit", "optuna-tpe"), default=None,
                   help="global search; None: the material file's [strength] optimiser (default snobfit)")
    r.add_argument("--workers", type=int, default=None,
                   help="parallel simulations per envelope, >= 1; None: the envelope's points, at most the cores")
    r.add_argument("--simulator", choices=("yade", "in-process", "analytic"), default="yade",
                   help="'analytic': dry run on the stand-in envelope (no DEM); 'in-process': YADE in this "
                        "process (workers 1)")
    r.add_argument("--max-evaluations", type=int, default=None,
                   help="envelopes of the global search, >= 1; None: the material file's (default 100)")
    r.add_argument("--seed", type=int, default=None, help="optimiser seed, >= 0; None: the packing seed")
    r.add_argument("--local-evaluations", type=int, default=None,
                   help="if the global search ends above tol: SNOBFIT evaluations in a box around its best, "
                        ">= 0; None: the material file's (default 0)")
    r.add_argument("--warm-start", default=None, nargs="+", metavar="RESULT.json",
                   help="previous calibrations' results: the first one's deformability fit (same packing and scene) "
                        "replaces the sweep and their envelopes, scaled to these targets, start a local "
                        "search instead of the global one")
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    from .run import run_material
    res = run_material(a.material, a.out, optimiser=a.optimiser, workers=a.workers, simulator=a.simulator,
                       max_evaluations=a.max_evaluations, seed=a.seed, local_evaluations=a.local_evaluations,
                       warm_start=a.warm_start)
    print(json.dumps({k: res[k] for k in ("material", "optimiser", "f", "converged", "n_evaluations",
                                         "micro_parameters")}, indent=1))
    if not res["converged"]:
        raise IncompleteError(f"{res['material']}: E, nu and f < {res['tol']} not met together (f = "
                              f"{res['f']:.4f}, E error {res['simulated']['young_error_rel']}, nu error "
                              f"{res['simulated']['poisson_error']}); result written to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(lambda: main(), PROG))
