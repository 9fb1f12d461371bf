"""python -m pipeline STEP ...: the steps of the Makefile pipeline that the packages' commands do not do."""
from __future__ import annotations

import argparse
import sys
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
    s.add_argument("--resume-from", type=Path, help="folder of committed partial stores: with no store at --out "
                   "yet, the one of the same name there is copied and resumed")
    s.add_argument("extra", nargs="*", help="further options of `python -m database run` (after --)")
    k = sub.add_parser("calibrate", help="result.json of a material: kept when current, else calibrated")
    k.add_argument("material", type=Path, help="the material file at the database's resolution")
    k.add_argument("--source", type=Path, required=True, help="the lab-data input it was made from")
    k.add_argument("--runs", type=Path, required=True, help="the calibration's run folder (resumable cache)")
    k.add_argument("--out", type=Path, required=True)
    k.add_argument("--design", type=Path, default=None,
                   help="the structure's design to calibrate on (`calibration run --design`; an input of the result)")
    k.add_argument("options", nargs="*", help="further options of `python -m calibration run` (after --)")
    b = sub.add_parser("adaptive-batch", help="design batch K of the adaptive stage (reusing a committed one)")
    b.add_argument("batch", type=int)
    b.add_argument("--template", type=Path, required=True, help="the space-filling stage's sweep spec")
    b.add_argument("--database", type=Path, nargs="+", required=True, help="the stores the batch learns from")
    b.add_argument("--n", type=int, required=True, help="impacts per batch")
    b.add_argument("--reuse", type=Path, required=True, help="folder of the batch designed before (committed)")
    b.add_argument("--out", type=Path, required=True)
    n = sub.add_parser("snapshot", help="copy and verify the stores and batches so far, to be committed")
    n.add_argument("--to", type=Path, required=True)
    n.add_argument("--stores", type=Path, nargs="*", default=[])
    n.add_argument("--batches", type=Path, nargs="*", default=[], help="adaptive batch folders")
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
    u = sub.add_parser("publish-model", help="copy the pipeline's model and its reports to the committed folder")
    u.add_argument("models", type=Path, help="the pipeline's models folder")
    u.add_argument("--to", type=Path, required=True)
    u.add_argument("--learning-curve", type=Path, help="copied too when complete (its provenance exists)")
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    passed = argv[argv.index("--") + 1:] if "--" in argv else []    # options of the package command a step runs
    a = parser().parse_args(argv[:len(argv) - len(passed) - (1 if "--" in argv else 0)])
    if a.step in ("store", "calibrate"):
        a.extra = a.options = [*getattr(a, "extra", getattr(a, "options", [])), *passed]
    elif passed:
        parser().error(f"{a.step} takes no options after --")
    if a.step == "material":
        changed = steps.material_at_resolution(a.source, a.spec, a.out)
        print(f"{a.out}: {'written' if changed else 'unchanged'}")
    elif a.step == "calibration-result":
        steps.calibration_result(a.run_dir, a.material, a.source, a.out)
        print(f"{a.out}: written")
    elif a.step == "store":
        p = steps.store(a.spec, a.out, a.jobs, a.extra, a.resume_from)
        print(f"{a.out}: complete ({p['n_ok']} ok, {p['n_failed']} failed)")
    elif a.step == "calibrate":
        if steps.calibrate(a.material, a.source, a.runs, a.out, a.options, a.design) is not None:
            print(f"{a.out}: written")
    elif a.step == "adaptive-batch":
        print(f"{steps.adaptive_batch(a.batch, a.template, a.database, a.n, a.reuse, a.out)}: written")
    elif a.step == "snapshot":
        for p in steps.snapshot(a.to, a.stores, a.batches):
            print(f"{p}: copied")
    elif a.step == "map-config":
        steps.map_config(a.scene_config, a.calibration, a.model, a.spec, a.out, a.fragmentation == "on",
                         a.ks_kn_rtol)
        print(f"{a.out}: written")
    elif a.step == "publish-model":
        for p in steps.publish_model(a.models, a.to, a.learning_curve):
            print(f"{p}: copied")
    elif a.step == "is-current":
        return 0 if steps.is_current(a.target, a.inputs) else 1
    elif a.step == "stamp":
        steps.stamp(a.target, a.inputs, a.command)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main, "python -m pipeline"))
