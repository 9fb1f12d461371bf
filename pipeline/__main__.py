"""python -m pipeline STEP ...: the steps of the Makefile pipeline that the packages' commands do not do."""
from __future__ import annotations

import argparse
from pathlib import Path

from rockfrag.cli import run_main

from . import steps


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m pipeline")
    sub = ap.add_subparsers(dest="step", required=True)
    m = sub.add_parser("material", help="material input at the database's block resolution")
    m.add_argument("source", type=Path)
    m.add_argument("--spec", type=Path, required=True, help="training sweep spec ([fixed] n_particles)")
    m.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("calibration-result", help="result.json (with provenance) of a finished calibration")
    c.add_argument("run_dir", type=Path)
    c.add_argument("--material", type=Path, required=True, help="the material file the calibration ran on")
    c.add_argument("--source", type=Path, required=True, help="the lab-data input it was made from")
    c.add_argument("--out", type=Path, required=True)
    s = sub.add_parser("store", help="run or resume a sweep; provenance once complete")
    s.add_argument("spec", type=Path)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("-j", "--jobs", type=int, default=2)
    s.add_argument("extra", nargs="*", help="further options of `python -m database run` (after --)")
    g = sub.add_parser("map-config", help="rockfall run config with the calibrated material and the model")
    g.add_argument("--scene-config", type=Path, required=True)
    g.add_argument("--calibration", type=Path, required=True, help="calibration result.json")
    g.add_argument("--model", type=Path, required=True, help="fragmentation model (.joblib, with its .json)")
    g.add_argument("--spec", type=Path, required=True, help="the training sweep spec of that model")
    g.add_argument("--fragmentation", choices=("on", "off"), default="on")
    g.add_argument("--ks-kn-rtol", type=float, default=0.05,
                   help="allowed relative difference of the material's K_s/K_n from a database's fixed value")
    g.add_argument("--out", type=Path, required=True)
    q = sub.add_parser("is-current", help="exit 0 if a target's provenance holds its inputs' present hashes")
    q.add_argument("target", type=Path)
    q.add_argument("--inputs", type=Path, nargs="+", required=True)
    t = sub.add_parser("stamp", help="provenance sidecar of a target made by a package's command")
    t.add_argument("target", type=Path)
    t.add_argument("--inputs", type=Path, nargs="+", required=True)
    t.add_argument("--command", default="")
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    if a.step == "material":
        changed = steps.material_at_resolution(a.source, a.spec, a.out)
        print(f"{a.out}: {'written' if changed else 'unchanged'}")
    elif a.step == "calibration-result":
        steps.calibration_result(a.run_dir, a.material, a.source, a.out)
        print(f"{a.out}: written")
    elif a.step == "store":
        p = steps.store(a.spec, a.out, a.jobs, a.extra)
        print(f"{a.out}: complete ({p['n_ok']} ok, {p['n_failed']} failed)")
    elif a.step == "map-config":
        steps.map_config(a.scene_config, a.calibration, a.model, a.spec, a.out, a.fragmentation == "on",
                         a.ks_kn_rtol)
        print(f"{a.out}: written")
    elif a.step == "is-current":
        return 0 if steps.is_current(a.target, a.inputs) else 1
    elif a.step == "stamp":
        steps.stamp(a.target, a.inputs, a.command)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main, "python -m pipeline"))
