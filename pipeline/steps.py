"""The pipeline's steps between the packages' own commands (each called by one Makefile rule)."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from rockfrag.cli import IncompleteError
from rockfrag.files import write_json_atomic, write_text_atomic
from rockfrag.tomlout import dumps
from rockfrag.validation import InputError, read_toml
from rockfrag.version import file_sha256, repo_relative

from .provenance import record, sidecar, write_if_changed


def database_resolution(spec_path: str | Path) -> int:
    """Spheres per block of a sweep spec (`[fixed] n_particles`): the resolution every material must share."""
    spec = read_toml(spec_path, "--spec")
    n = spec.get("fixed", {}).get("n_particles")
    if not isinstance(n, int) or n < 1:
        raise InputError(f"--spec {spec_path}: [fixed] n_particles must be one positive integer (the block "
                         f"resolution the calibrations are run at); found {n!r}")
    return n


def material_at_resolution(source: Path, spec: Path, out: Path) -> bool:
    """Copy of a material input file with `[specimen] particles` set to the database's resolution.

    Written only when its text changes, so that a sweep spec edit that keeps n_particles re-runs no calibration.
    """
    n = database_resolution(spec)
    text = source.read_text()
    m = re.search(r"(?ms)^\[specimen\][^\n]*\n(.*?)(?=^\[|\Z)", text)     # the table's body, to the next one
    if m is None or not re.search(r"(?m)^particles\s*=", m.group(1)):
        raise InputError(f"{source}: no [specimen] particles entry to set to the database's resolution ({n})")
    body = re.sub(r"(?m)^particles\s*=\s*\d+[^\n]*", f"particles = {n}              # the database's block "
                  f"resolution ({spec.as_posix()}; set by the pipeline)", m.group(1), count=1)
    derived = (f"# made by `python -m pipeline material` from {source.as_posix()}: do not edit\n"
               + text[:m.start(1)] + body + text[m.end(1):])
    changed = write_if_changed(out, derived)
    if changed:
        write_json_atomic(sidecar(out), record([source, spec], particles=n))
    return changed


def calibration_result(run_dir: Path, material: Path, source: Path, out: Path, design: Path | None = None) -> dict:
    """The finished calibration of run_dir as `result.json` (with its provenance: the inputs' hashes, the design's
    among them when it ran on one) and its plots beside it."""
    results = sorted(run_dir.glob("result_*.json"), key=lambda p: p.stat().st_mtime)
    if not results:
        raise IncompleteError(f"{run_dir}: no result_*.json (the calibration did not finish; run again to resume)")
    res = json.loads(results[-1].read_text())
    want = read_toml(material, "--material")["specimen"]["particles"]
    got = res.get("scene", {}).get("particles")
    if got != want:
        raise IncompleteError(f"{results[-1]}: calibrated at {got} particles, the database needs {want}")
    res["pipeline"] = record([source, material, *([design] if design else []), results[-1]], run_dir=run_dir.as_posix())
    out.parent.mkdir(parents=True, exist_ok=True)
    for png in run_dir.glob("*.png"):
        shutil.copy2(png, out.parent / png.name)
    write_json_atomic(out, res)
    if not res.get("converged", False):
        print(f"{out}: calibration did NOT converge (f = {res.get('f')}); recorded as is", file=sys.stderr)
    return res


def _call(cmd: list[str]) -> int:
    """Run one package command of the pipeline (its own process: the packages' exit-code contract)."""
    print("+ " + " ".join(cmd), file=sys.stderr, flush=True)
    return subprocess.call(cmd)


def _module(name: str, *args: object) -> list[str]:
    return [sys.executable, "-m", name, *map(str, args)]


def store(spec: Path, out: Path, jobs: int, extra: list[str], resume_from: Path | None = None) -> dict:
    """Run (or resume) a sweep; a store of another spec is moved aside, never deleted. With no store at `out`
    yet, a copy of the one of that name in `resume_from` (a committed partial store) is resumed. Writes the
    store's provenance (the spec's hash, and its points file's for a points design) only once it is complete,
    so that make runs the sweep again (resuming) until then."""
    from database import load_spec
    from database.store import StoreError, check_store
    sp = load_spec(spec)
    if resume_from is not None and not out.exists() and (resume_from / out.name).is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(resume_from / out.name, out)
        print(f"{out}: resuming the committed {resume_from / out.name}", file=sys.stderr)
    if out.exists():
        try:
            check_store(out, sp)
        except StoreError as exc:
            aside = out.with_name(f"{out.name}.other-{_stored_hash(out)}")
            print(f"{out}: {exc}\n  -> moved to {aside}; starting the sweep of {spec} anew", file=sys.stderr)
            out.rename(aside)
    cmd = _module("database", "run", spec, "--out", out, "-j", jobs, *extra)
    code = _call(cmd)
    if code != 0:
        raise IncompleteError(f"{' '.join(cmd)} exited with {code}")
    info = check_store(out, sp)
    if not info.complete:
        raise IncompleteError(f"{out}: {info.n_stored}/{info.n_points_total} points stored; run again to resume")
    inputs = [spec, *([sp.points_file] if sp.points_file else [])]
    prov = record(inputs, command=" ".join(cmd), spec_hash=sp.hash, n_points=info.n_points_total,
                  n_ok=info.n_ok, n_failed=info.n_failed)
    write_json_atomic(sidecar(out), prov)
    return prov


def _stored_hash(path: Path) -> str:
    from database.store import StoreError, check_store     # checks the bytes before HDF5 reads them
    try:
        return check_store(path).spec_hash[:12]
    except StoreError:
        return "unreadable"


def check_material(result: dict, model_meta: dict, spec: dict, name: str, ks_kn_rtol: float) -> dict:
    """Refuse a calibrated material the fragmentation module cannot be asked about: micro-parameters outside
    the model's training ranges (fragmentation.material), K_s/K_n unlike the model's (or, for a model that does
    not record it, the database's), a resolution other than the database's."""
    from fragmentation.material import BLOCK_MATERIAL, describes_ks_kn, material_problems   # heavy: only here
    mp = result["micro_parameters"]
    problems = material_problems(mp, model_meta, ks_kn_rtol)
    fixed, varied = spec.get("fixed", {}), spec.get("varied", {})
    if not describes_ks_kn(model_meta):
        if "ks_kn" in varied:
            lo, hi = varied["ks_kn"].get("low"), varied["ks_kn"].get("high")
            if lo is not None and not lo <= mp["ks_kn"] <= hi:
                problems.append(f"ks_kn = {mp['ks_kn']:g} outside the database's [{lo:g}, {hi:g}]")
        elif "ks_kn" in fixed and abs(mp["ks_kn"] / fixed["ks_kn"] - 1.0) > ks_kn_rtol:
            problems.append(f"ks_kn = {mp['ks_kn']:g} differs from the database's {fixed['ks_kn']:g} by more "
                            f"than {ks_kn_rtol:.0%}")
    if result.get("scene", {}).get("particles") != fixed.get("n_particles"):
        problems.append(f"calibrated at {result.get('scene', {}).get('particles')} particles, the database's "
                        f"block has {fixed.get('n_particles')}")
    if problems:
        raise InputError(f"material {name!r} cannot be given to this fragmentation model: " + "; ".join(problems))
    return {k: float(mp[k]) for k in BLOCK_MATERIAL}


def map_config(scene_config: Path, calibration: Path, model: Path, spec: Path, out: Path,
               fragmentation: bool, ks_kn_rtol: float = 0.05) -> Path:
    """A rockfall run configuration of a scene with the calibrated material and the trained model."""
    raw = read_toml(scene_config, "--scene-config")
    res = json.loads(calibration.read_text())
    meta_path = model.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    material = check_material(res, meta, read_toml(spec, "--spec"), res.get("material", calibration.parent.name),
                              ks_kn_rtol)
    base = scene_config.parent.resolve()
    for table, keys in (("terrain", ("dtm",)), ("sources", ("raster",)),
                        ("ground", ("cor_n", "cor_t", "rolling_friction", "young"))):
        for k in keys:
            v = raw[table][k]
            if isinstance(v, str):
                raw[table][k] = _relative(base / v, out.parent)
    raw["name"] = out.stem
    frag = raw.setdefault("fragmentation", {})
    frag.update(enabled=fragmentation, **material)
    if fragmentation:
        frag.update(backend="module", model=_relative(model.resolve(), out.parent), clamp=True)
    header = (f"made by `python -m pipeline map-config` from {scene_config.as_posix()}, {calibration.as_posix()}"
              f" and {model.as_posix()}: do not edit\nclamp = true clamps the impact conditions only (speed, "
              f"angle, ground); the material was checked inside the model's ranges")
    # always rewritten: the runs must follow a new model or calibration even when the config text is the same
    write_text_atomic(out, dumps(raw, header))
    write_json_atomic(sidecar(out), record([scene_config, calibration, model, meta_path, spec],
                                           material=res.get("material"), micro_parameters=material))
    return out


def _relative(path: Path, start: Path) -> str:
    return os.path.relpath(path.resolve(), start.resolve())


def stamp(target: Path, inputs: list[Path], command: str) -> dict:
    """Provenance of a target made by a package's own command (trained model, rockfall run)."""
    if not target.exists():
        raise IncompleteError(f"{target} was not made")
    prov = record(inputs, command=command)
    write_json_atomic(sidecar(target), prov)
    return prov


def is_current(target: Path, inputs: list[Path]) -> bool:
    """Whether target's recorded provenance (its sidecar, or a "pipeline" entry inside a result JSON) holds the
    inputs' present sha256: a committed result is then reused whatever the checkout's file times say."""
    side = sidecar(target)
    try:
        if side.is_file():
            recorded = json.loads(side.read_text())["inputs"]
        elif target.is_file():
            recorded = json.loads(target.read_text())["pipeline"]["inputs"]
        else:
            return False
    except (KeyError, ValueError, TypeError):
        return False
    return all(p.is_file() and recorded.get(repo_relative(p)) == file_sha256(p) for p in inputs)


def calibrate(material: Path, source: Path, runs: Path, out: Path, options: list[str],
              design: Path | None = None) -> dict | None:
    """result.json of a material: kept (touched) when its recorded input hashes are those of `source`,
    `material` and `design` now (a fresh clone's file times are arbitrary), else the calibration is run or resumed
    in `runs` (its cache; on `design` when given) and its result recorded. A calibration that misses a target
    (exit 1) is recorded as it is, its gap in result.json; a refused input (exit 2) stops."""
    if is_current(out, [source, material, *([design] if design else [])]):
        out.touch()
        print(f"{out}: current (its inputs' hashes are recorded in it)")
        return None
    code = _call(_module("calibration", "run", material, "--out", runs, *(["--design", design] if design else []),
                         *options))
    if code > 1:
        raise InputError(f"calibration of {material} refused its input (exit {code})")
    return calibration_result(runs, material, source, out, design)


def adaptive_batch(batch: int, template: Path, stores: list[Path], n: int, reuse: Path, out: Path) -> Path:
    """Batch `batch` of the adaptive stage as a points spec in `out` (spec.toml, points.csv, design.json).

    The batch designed before in `reuse` (committed) is taken when its design.json names the same training
    data; only otherwise is a design model trained on `stores` (without a held-out set: no design step reads
    one) and the batch designed from it."""
    design = _module("fragmentation", "design", "next-batch", "--template", template, "--database", *stores,
                     "--batch", batch, "--n", n, "--seed", batch, "--out", out)
    code = _call([*design, "--reuse", reuse])
    if code == 1:
        model = out / "model" / "resample.joblib"
        if _call(_module("fragmentation", "train", "--methods", "resample", "--no-evaluation", "--database",
                         *stores, "--out", model.parent)) != 0:
            raise IncompleteError(f"the design model of batch {batch} was not trained")
        stamp(model, stores, "fragmentation train --methods resample --no-evaluation")
        code = _call([*design, "--model", model])
    if code != 0:
        raise IncompleteError(f"batch {batch} was not designed (fragmentation design next-batch exit {code})")
    spec = out / "spec.toml"
    stamp(spec, [template, *stores, out / "points.csv"], f"fragmentation design next-batch --batch {batch} --n {n}")
    return spec


def snapshot(to: Path, stores: list[Path], batches: list[Path]) -> list[Path]:
    """Copies of the stores there are (partial ones included) in `to`, each verified there, and of the adaptive
    batches designed so far (spec.toml, points.csv, design.json), so that they can be committed and resumed
    elsewhere. A running sweep rewrites its store atomically, so a copy is always a whole store."""
    to.mkdir(parents=True, exist_ok=True)
    copied = []
    for s in (p for p in stores if p.is_file()):
        shutil.copy2(s, to / s.name)
        if _call(_module("database", "verify", to / s.name)) != 0:
            raise IncompleteError(f"{to / s.name}: the copy does not verify")
        copied.append(to / s.name)
    for b in (d for d in batches if (d / "spec.toml").is_file()):
        (to / b.name).mkdir(exist_ok=True)
        for name in ("points.csv", "design.json", "spec.toml"):
            shutil.copy2(b / name, to / b.name / name)
        copied.append(to / b.name)
    return copied


#: what the demo's committed model folder holds of the pipeline's models folder
PUBLISHED = ("resample.joblib", "resample.json", "evaluation.md", "evaluation.json", "distribution.png",
             "parity.png", "select/options.json", "select/selection.md")


def publish_model(models: Path, to: Path, learning_curve: Path | None = None) -> list[Path]:
    """The pipeline's resample model, its held-out report and the cross-validated choice of its options copied
    to `to` (the committed model the demo uses), with the learning curve when it is complete (its provenance
    sidecar exists)."""
    files = [(models / name, to / name) for name in PUBLISHED]
    if learning_curve is not None and sidecar(learning_curve).is_file():
        files += [(p, to / "learning_curve" / p.name)
                  for p in (learning_curve, learning_curve.with_suffix(".png"))]
    missing = [str(src) for src, _ in files if not src.is_file()]
    if missing:
        raise IncompleteError(f"not made yet: {', '.join(missing)} (run make models)")
    for src, dst in files:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    return [dst for _, dst in files]
