"""python -m calibration run MATERIAL.toml --out DIR [--optimiser snobfit|optuna-tpe] [--warm-start RESULT.json]
python -m calibration run MATERIAL.toml --design D/design.json --out DIR      (calibration.surrogate)
python -m calibration design [--interaction-range R --porosity P --radius-ratio Q --softening] --out D
python -m calibration material --lab TESTS.csv --properties PROPERTIES.csv --rock NAME --out M.toml
python -m calibration dynamics DIR/result.json --lab TESTS.csv --sieve SIEVE.csv --rock NAME --seeds K --out OUT

Exit codes (rockfrag.cli): 0 done (run: the targets were met); 1 run: the calibration ended with a target missed
(its result and plots are written all the same), dynamics: a simulation failed; 2 input refused.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from rockfrag.cli import IncompleteError, run_main
from rockfrag.version import version_text

from . import rock_dynamics as rd
from .surrogate import PACKING_DEFAULTS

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
    r.add_argument("--design", default=None, metavar="DESIGN.json",
                   help="calibrate on this structure's design (`python -m calibration design`): at most three "
                        "verified envelopes instead of the search; the options of the search are then unused")
    g = sub.add_parser("design", formatter_class=fmt,
                       help="a structure's dimensionless design, shared by every material calibrated on it")
    g.add_argument("--specimen", default="granite",
                   help="material file whose [specimen] and [scene] the design runs (its targets are unused)")
    g.add_argument("--interaction-range", type=float, default=1.2, help="in [1, 1.5]")
    g.add_argument("--porosity", type=float, default=PACKING_DEFAULTS["porosity"],
                   help="the packing's target porosity, in [0.25, 0.5]")
    g.add_argument("--radius-ratio", type=float, default=PACKING_DEFAULTS["radius_ratio"],
                   help="the packing's upper / lower radius, in [1, 3]")
    g.add_argument("--softening", action="store_true",
                   help="a tension-softening branch, its ratio a fourth design factor in [0.5, 5]")
    g.add_argument("--workers", type=int, default=1, help="parallel design points, in [1, 64]")
    g.add_argument("--out", required=True, help="folder: design.json and the runs' cache (cache/)")
    m = sub.add_parser("material", formatter_class=fmt,
                       help="a material file from laboratory tables laid out as calibration/data/rock_dynamics")
    m.add_argument("--lab", default=str(rd.TESTS), help="tests table (UCS rows -> E, nu, UCS; SHPB rows -> [dynamics])")
    m.add_argument("--properties", default=str(rd.PROPERTIES), help="properties table (density, K_Ic)")
    m.add_argument("--sieve", default=None, help="sieve table: the SHPB tests' sieve classes into [dynamics]")
    m.add_argument("--rock", required=True, help="the rock's lithology as in the tables, e.g. 'Carrara marble'")
    m.add_argument("--n-particles", type=int, default=1200,
                   help=f"particles of the UCS specimen, in [{rd.MIN_PARTICLES}, {rd.MAX_PARTICLES}]")
    m.add_argument("--dynamic-targets", action="store_true",
                   help="the SHPB strengths per strain-rate band become targets (default: validation only)")
    m.add_argument("--design", default=None, metavar="DESIGN.json",
                   help="a structure's design (`calibration design`): the specimen and scene are its own (its "
                        "particles, not --n-particles), scaled to the UCS rows' diameter, so that `calibration run "
                        "--design` takes the material")
    m.add_argument("--out", required=True, help="material file to write (TOML)")
    d = sub.add_parser("dynamics", formatter_class=fmt,
                       help="simulate a rock's SHPB tests with a calibrated material and compare them")
    d.add_argument("result", help="result JSON of `python -m calibration run`")
    d.add_argument("--lab", default=str(rd.TESTS), help="tests table (its SHPB rows are simulated)")
    d.add_argument("--sieve", default=str(rd.SIEVE), help="sieve table")
    d.add_argument("--rock", required=True, help="the rock's lithology as in the tables")
    d.add_argument("--seeds", type=int, default=3, help="packing seeds per test, in [1, 100]")
    d.add_argument("--tests", default=None, help="comma-separated test names (default: all its SHPB tests)")
    d.add_argument("--max-particles", type=int, default=None,
                   help="cap on a specimen's particles (the particle size then grows; default: the calibration's)")
    d.add_argument("--workers", type=int, default=1, help="parallel simulations, in [1, 64]")
    d.add_argument("--pulse-duration", type=float, default=None,
                   help="s, in (0, 1]: the loading ends after this time (default: it goes on past the peak)")
    d.add_argument("--density-basis", default="bulk", choices=("bulk", "particle"),
                   help="bulk: the specimen's bulk density is the calibrated density; particle: the particles' is")
    d.add_argument("--simulator", default="yade", choices=("yade", "in-process"),
                   help="'in-process': YADE in this process (one simulation at a time)")
    d.add_argument("--out", required=True, help="output directory: dynamics.csv, dynamics.png, runs/")
    return ap


def material_main(a: argparse.Namespace) -> int:
    from rockfrag.files import check_output, write_text_atomic
    from rockfrag.tomlout import dumps
    from rockfrag.validation import check_integer
    check_integer("--n-particles", a.n_particles, rd.MIN_PARTICLES, rd.MAX_PARTICLES, unit="particles")
    out = check_output(a.out, "--out", inputs=[a.lab, a.properties] + ([a.sieve] if a.sieve else []))
    tests, props = rd.read_tests(a.lab), rd.read_properties(a.properties)
    sieve = rd.read_sieve(a.sieve) if a.sieve else None
    design = None
    if a.design is not None:
        from .surrogate import read_design_file
        design = read_design_file(a.design)[1]
    mat = rd.material(tests, props, a.rock, a.n_particles, a.dynamic_targets, sieve,
                      sources=(Path(a.lab).name, Path(a.properties).name), design=design)
    like = f" --design {Path(a.design).as_posix()}" if a.design else ""
    text = dumps(mat, header=f"Made by `{PROG} material --rock {a.rock!r}{like}` from {Path(a.lab).name} and "
                             f"{Path(a.properties).name}.\nSHPB tests under [dynamics]: "
                             f"{'targets' if a.dynamic_targets else 'validation only (not targets)'}.")
    from .materials import load_material
    write_text_atomic(out, text)
    load_material(out)                         # what was written reads back as a valid material file
    print(json.dumps({"material": mat["name"], "out": str(out), "targets": mat["targets"],
                      "dynamic_tests": len(mat["dynamics"]["tests"])}, indent=1))
    return 0


def design_main(a: argparse.Namespace) -> int:
    from rockfrag.files import write_json_atomic
    from rockfrag.validation import check_integer, check_number
    from .materials import load_material
    from .run import base_spec
    from .surrogate import CachedScene, Structure, make_design
    structure = Structure(check_number("--interaction-range", a.interaction_range, 1.0, 1.5),
                          a.softening, check_number("--porosity", a.porosity, 0.25, 0.5),
                          check_number("--radius-ratio", a.radius_ratio, 1.0, 3.0))
    check_integer("--workers", a.workers, 1, 64)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    specimen = {k: v for k, v in base_spec(load_material(a.specimen)).items() if k != "softening"}
    d = make_design(CachedScene(out / "cache"), structure, specimen, a.workers,
                    report=lambda s: print(s, file=sys.stderr, flush=True))
    write_json_atomic(out / "design.json", d)
    print(json.dumps({"design": str(out / "design.json"), "points": len(d["records"]),
                      "structure": d["structure"]}, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    if a.cmd == "material":
        return material_main(a)
    if a.cmd == "dynamics":
        from .dynamics import dynamics_main
        return dynamics_main(a)
    if a.cmd == "design":
        return design_main(a)
    if a.design is not None:
        from .on_design import run_on_design
        res = run_on_design(a.material, a.design, a.out)
    else:
        from .run import run_material
        res = run_material(a.material, a.out, optimiser=a.optimiser, workers=a.workers, simulator=a.simulator,
                           max_evaluations=a.max_evaluations, seed=a.seed, local_evaluations=a.local_evaluations,
                           warm_start=a.warm_start)
    print(json.dumps({k: res[k] for k in ("material", "optimiser", "f", "converged", "n_evaluations",
                                         "micro_parameters")}, indent=1))
    if not res["converged"]:
        raise IncompleteError(f"{res['material']}: E, nu, f < {res['tol']} and the targets beside them not met "
                              f"together (f = "
                              f"{res['f']:.4f}, E error {res['simulated']['young_error_rel']}, nu error "
                              f"{res['simulated']['poisson_error']}); result written to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(lambda: main(), PROG))
