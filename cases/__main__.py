"""python -m cases {rossing,argyle,california} CASE.toml [--out DIR]"""
from __future__ import annotations

import argparse
from pathlib import Path

from rockfrag.cli import run_main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cases")
    ap.add_argument("case", choices=("rossing", "argyle", "california"))
    ap.add_argument("config", type=Path, help="the case's parameter file (cases/<case>.toml)")
    ap.add_argument("--out", type=Path, help="output directory (default out/cases/<case>)")
    a = ap.parse_args(argv)
    out = a.out or Path("out/cases") / a.case
    out.mkdir(parents=True, exist_ok=True)
    if a.case == "rossing":
        from .rossing import run
    elif a.case == "argyle":
        from .argyle import run
    else:
        from .california import run
    run(a.config, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main, "python -m cases"))
