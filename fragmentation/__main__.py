"""Command line: `python -m fragmentation train|bench|synth ...` (see --help of each)."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .nn import HIDDEN_SIZES
from .schema import FRAGMENTED_THRESHOLD, INPUTS


def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fragmentation", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train nn and interp models and write the evaluation report")
    t.add_argument("--database", type=Path, required=True, help="training database (.h5 via database.store, or .csv)")
    t.add_argument("--test-database", type=Path, required=True, help="off-grid test database (>= 40 impacts)")
    t.add_argument("--out", type=Path, required=True, help="output directory for model files and report")
    t.add_argument("--methods", default="nn,interp", help="comma-separated subset of nn,interp")
    t.add_argument("--threshold", type=float, default=FRAGMENTED_THRESHOLD,
                   help="heavily fragmented: largest fragment below this fraction of the block mass")
    t.add_argument("--hidden", type=_ints, default=list(HIDDEN_SIZES), help="hidden-size candidates for CV")
    t.add_argument("--folds", type=int, default=5, help="cross-validation folds")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--max-iter", type=int, default=2000, help="L-BFGS iterations per network")
    t.add_argument("--interp-scattered", action="store_true",
                   help="data not on a full grid: use the LinearNDInterpolator fallback instead of refusing")
    t.add_argument("--force", action="store_true", help="re-train even if matching model files exist")

    b = sub.add_parser("bench", help="prediction-time and learning-curve benchmarks")
    b.add_argument("--database", type=Path, help="training database (default: synthetic Table 5-2 grid)")
    b.add_argument("--test-database", type=Path, help="off-grid test database (required with --database)")
    b.add_argument("--models", type=Path, help="directory with nn.joblib/interp.joblib to time (else trained)")
    b.add_argument("--out", type=Path, default=Path("out/fragmentation_bench"))
    b.add_argument("--nn-sizes", type=_ints, default=[125, 250, 500, 1000, 2000, 4000, 10125],
                   help="training-set sizes of the random-subset learning curve")
    b.add_argument("--repeats", type=int, default=7, help="timed calls per batch (median)")
    b.add_argument("--curve-seeds", type=int, default=3, help="seeds per learning-curve point (median)")
    b.add_argument("--seed", type=int, default=0)

    s = sub.add_parser("synth", help="write a synthetic grid database and off-grid test set (CSV)")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--levels", type=_ints, default=[3, 3, 3, 3, 5, 5, 5],
                   help=f"levels of {', '.join(INPUTS)} over Table 5-2's ranges")
    s.add_argument("--n-test", type=int, default=60)
    s.add_argument("--noise", type=float, default=0.01, help="velocity scatter as a fraction of V")
    s.add_argument("--seed", type=int, default=0)

    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[fragmentation] %(message)s", stream=sys.stderr)
    if args.command == "train":
        from .train import run_train
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        bad = sorted(set(methods) - {"nn", "interp"})
        if bad or not methods:
            ap.error(f"--methods: unknown {bad}; choose from nn, interp")
        nn = {"sizes": tuple(args.hidden), "folds": args.folds, "seed": args.seed, "max_iter": args.max_iter}
        run_train(args.database, args.test_database, args.out, methods, args.threshold, nn,
                  args.interp_scattered, args.force)
    elif args.command == "bench":
        from .bench import markdown, run_bench
        state = run_bench(args.out, args.database, args.test_database, args.models, args.nn_sizes,
                          args.repeats, args.seed, args.curve_seeds)
        print(markdown(state))
    else:
        from .synthetic import grid_inputs, offgrid_inputs, synthetic_frame
        if len(args.levels) != len(INPUTS):
            ap.error(f"--levels needs {len(INPUTS)} integers ({', '.join(INPUTS)})")
        args.out.mkdir(parents=True, exist_ok=True)
        grid = grid_inputs(dict(zip(INPUTS, args.levels)))
        synthetic_frame(grid, seed=args.seed, noise=args.noise).to_csv(args.out / "train.csv", index=False)
        test = offgrid_inputs(args.n_test, seed=args.seed + 1)
        synthetic_frame(test, seed=args.seed + 1, noise=args.noise).to_csv(args.out / "test.csv", index=False)
        print(f"wrote {args.out / 'train.csv'} ({len(grid)} impacts) and {args.out / 'test.csv'} ({args.n_test})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
