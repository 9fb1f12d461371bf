"""Command line: `python -m rockfall run CONFIG.toml`, `scene OUTDIR`, `demo OUTDIR`, `compare A B OUTDIR`, `bench`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import RockfallInputError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rockfall", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the analysis of a TOML configuration")
    r.add_argument("config", type=Path)
    r.add_argument("--out", type=Path, help="output directory (default out/rockfall/<name>)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    s = sub.add_parser("scene", help="write the synthetic quarry scene (rasters and run configs)")
    s.add_argument("outdir", type=Path)
    d = sub.add_parser("demo", help="quarry scene, run without and with fragmentation, comparison")
    d.add_argument("outdir", type=Path)
    d.add_argument("--model", type=Path, help="fragmentation model file (default: the rockfall test double)")
    d.add_argument("--blocks-per-cell", type=int, help="override the scene's number of blocks per source cell")
    c = sub.add_parser("compare", help="invasion areas of two runs and their difference")
    c.add_argument("without", type=Path)
    c.add_argument("with_frag", type=Path)
    c.add_argument("outdir", type=Path)
    c.add_argument("--dtm", type=Path)
    b = sub.add_parser("bench", help="speed benchmarks (Markdown rows for docs/benchmarks/rockfall.md)")
    b.add_argument("--case", choices=("accuracy", "default", "blocks", "grid"), required=True)
    b.add_argument("--repeats", type=int, default=3)
    b.add_argument("--work", type=Path, default=Path("out/rockfall_bench"))
    b.add_argument("--model", type=Path, help="fragmentation model file for --case default (else the test double)")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "run":
            from .config import load_config
            from .run import run
            cfg = load_config(a.config)
            out = a.out or Path("out") / "rockfall" / cfg.name
            summary = run(cfg, out, progress=not a.quiet)
            print(json.dumps({k: summary[k] for k in ("name", "totals", "run_time_s")}, indent=1))
            print(f"outputs in {out}")
        elif a.cmd == "scene":
            from .scenes.quarry import make_scene
            for k, p in make_scene(a.outdir).items():
                print(f"{k}: {p}")
        elif a.cmd == "demo":
            from .demo import demo
            demo(a.outdir, a.model, a.blocks_per_cell)
        elif a.cmd == "bench":
            from .bench import ACCURACY_HEADER, HEADER, run_case
            print(ACCURACY_HEADER if a.case == "accuracy" else HEADER)
            for line in run_case(a.case, a.work, a.repeats, a.model):
                print(line, flush=True)
        else:
            from .compare import compare_runs
            print(json.dumps(compare_runs(a.without, a.with_frag, a.outdir, a.dtm), indent=1))
    except RockfallInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
