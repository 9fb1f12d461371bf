"""Staleness of the Makefile pipeline, by dry runs (`make -n`) in a sandbox holding the Makefile and stand-in
inputs: every target is first brought up to date with `make -t` (touch, no recipe runs), then one input is
made newer and the dry run must list exactly its dependants."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.makefile_vars import adapt_batches

ROOT = Path(__file__).resolve().parents[2]
SPEC = """name = "v2-train-standin"
[fixed]
ks_kn = 0.15
n_particles = {n}
"""


def _make(box: Path, *args: str) -> list[str]:
    out = subprocess.run(["make", "--no-print-directory", "-C", str(box), *args], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return [line for line in out.stdout.splitlines() if line.strip()]


def _newer(path: Path) -> None:
    """Make a file newer than everything `make -t` touched."""
    t = time.time() + 10.0
    os.utime(path, (t, t))


def _runs(lines: list[str]) -> list[str]:
    """The commands of a dry run, without the pipeline's provenance stamps (`cmd && pipeline stamp ...`)."""
    cmds = [c for line in lines for c in line.split(" && ")]
    return [c for c in cmds if "python" in c and " stamp " not in c]


@pytest.fixture()
def box(tmp_path: Path) -> Path:
    if shutil.which("make") is None:
        pytest.skip("GNU make not installed")
    for name in ("Makefile", "requirements.txt", "constraints.txt", "pyproject.toml"):
        shutil.copy2(ROOT / name, tmp_path / name)
    for name in ("granite", "sandstone"):
        (tmp_path / "calibration/materials").mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f"calibration/materials/{name}.toml", tmp_path / f"calibration/materials/{name}.toml")
    (tmp_path / "calibration/designs/d12").mkdir(parents=True)
    shutil.copy2(ROOT / "calibration/designs/d12/design.json", tmp_path / "calibration/designs/d12/design.json")
    (tmp_path / "rockfall/scenes").mkdir(parents=True)
    shutil.copy2(ROOT / "rockfall/scenes/quarry.toml", tmp_path / "rockfall/scenes/quarry.toml")
    (tmp_path / "database/specs").mkdir(parents=True)
    for name in ("v2_train", "v2_test", "v2_test_b"):
        (tmp_path / f"database/specs/{name}.toml").write_text(SPEC.format(n=250))
    (tmp_path / ".venv").mkdir()
    (tmp_path / ".venv/.setup-done").touch()
    for d in ("out/pipeline/materials/250", *(f"{DB}/adaptive_{k}" for k in range(1, N_BATCHES + 1)),
              "out/pipeline/models/select", "out/pipeline/scene/quarry",
              "out/pipeline/maps/quarry_with", "out/pipeline/maps/quarry_without", "out/pipeline/maps/comparison",
              "calibration/results/granite", "calibration/results/sandstone"):
        (tmp_path / d).mkdir(parents=True, exist_ok=True)
    _make(tmp_path, "-t", "maps", "calibrations")
    return tmp_path


DB = "out/pipeline/db"
N_BATCHES = len(adapt_batches())


def _stores(k: int) -> str:
    """The stores batch k learns from: the Sobol store and the batches before it."""
    return " ".join([f"{DB}/v2_train.h5"] + [f"{DB}/v2_adaptive_{b}.h5" for b in range(1, k)])


ADAPTIVE = [step for k in range(1, N_BATCHES + 1) for step in (  # the adaptive stage, in the order it must run
    f"pipeline adaptive-batch {k} --template database/specs/v2_train.toml --database {_stores(k)} --n 512 "
    f"--reuse database/data/v2/adaptive_{k} --out {DB}/adaptive_{k}",
    f"pipeline store {DB}/adaptive_{k}/spec.toml --out {DB}/v2_adaptive_{k}.h5 --resume-from database/data/v2")]
BATCH = ["pipeline adaptive-batch", "pipeline store"]  # a batch's steps (the design model: pipeline/steps.py)
SELECT = f"fragmentation select --database {_stores(N_BATCHES + 1)} --out out/pipeline/models/select --jobs 2"
FINAL_TRAIN = (f"fragmentation train --database {_stores(N_BATCHES + 1)} --test-database {DB}/v2_test.h5 "
               f"{DB}/v2_test_b.h5")


def _steps(lines: list[str]) -> list[str]:
    return [" ".join(r.split(" -m ")[1].split()[0:2]) for r in _runs(lines)]


def test_fresh_clone_dry_run_shows_the_whole_chain() -> None:
    lines = _make(ROOT, "-n", "-W", "calibration/materials/sandstone.toml", "maps")
    text = " ".join(line.strip().rstrip("\\").strip() for line in lines)     # continued recipe lines joined
    order = ["pipeline material calibration/materials/sandstone.toml", "pipeline calibrate",
             "pipeline store database/specs/v2_train.toml", *ADAPTIVE, SELECT, FINAL_TRAIN,
             "pipeline map-config", "rockfall run out/pipeline/maps/quarry_with.toml", "rockfall compare"]
    positions = [text.find(step) for step in order]
    assert -1 not in positions, [s for s, p in zip(order, positions) if p < 0]
    assert positions == sorted(positions)
    # the held-out stores are read by the final training only (and by the learning curve's report):
    # no design step sees them
    for name in ("v2_test", "v2_test_b"):
        assert [line for line in lines if f"{name}.h5" in line and "--test-database" not in line
                and f"pipeline store database/specs/{name}.toml" not in line] == []
    assert text.count("v2_test_b.h5 --out out/pipeline/models") == 1
    assert "--resample-options out/pipeline/models/select/options.json" in text.split(FINAL_TRAIN)[1]


def test_up_to_date_pipeline_runs_nothing(box: Path) -> None:
    assert _runs(_make(box, "-n", "maps", "calibrations")) == []


def test_touched_material_reruns_only_its_dependants(box: Path) -> None:
    _newer(box / "calibration/materials/granite.toml")
    runs = _runs(_make(box, "-n", "maps", "calibrations"))
    assert len(runs) == 2, runs    # derived input, calibration (kept when current): not on the map
    assert all("granite" in r.split("--warm-start")[0] for r in runs)
    assert not any("sandstone" in r.split("--warm-start")[0] for r in runs)

    _newer(box / "calibration/materials/sandstone.toml")
    runs = _runs(_make(box, "-n", "maps"))
    steps = [r.split(" -m ")[1].split()[0:2] for r in runs]
    assert steps == [["pipeline", "material"], ["pipeline", "calibrate"], ["pipeline", "map-config"],
                     ["rockfall", "run"], ["rockfall", "compare"]], runs
    assert "quarry_with" in runs[3] and not any("quarry_without" in r.split("compare")[0] for r in runs[:4])


def test_changed_sweep_spec_resumes_it_and_retrains_without_recalibrating(box: Path) -> None:
    _newer(box / "database/specs/v2_train.toml")
    runs = _runs(_make(box, "-n", "maps", "calibrations"))
    assert _steps(runs) == ["pipeline store", *BATCH * N_BATCHES, "fragmentation select", "fragmentation train",
                            "pipeline map-config", "rockfall run", "rockfall compare"], runs
    last = len(BATCH) * N_BATCHES
    assert "v2_train.toml" in runs[0] and f"adaptive_{N_BATCHES}/spec.toml" in runs[last] \
        and "--test-database" in runs[last + 2]


def test_new_resolution_recalibrates_every_material(box: Path) -> None:
    (box / "database/specs/v2_train.toml").write_text(SPEC.format(n=600))
    _newer(box / "database/specs/v2_train.toml")
    runs = _runs(_make(box, "-n", "calibrations"))
    assert sorted(r.split()[4] for r in runs if r.split()[2:4] == ["pipeline", "calibrate"]) == [
        "out/pipeline/materials/600/granite.toml", "out/pipeline/materials/600/sandstone.toml"]
    assert all("--runs out/calibration/600/" in r for r in runs if "pipeline calibrate" in r)


@pytest.mark.parametrize("store", ["v2_test", "v2_test_b"])
def test_changed_store_retrains(box: Path, store: str) -> None:
    _newer(box / f"out/pipeline/db/{store}.h5.provenance.json")      # a held-out store: no new choice of options
    steps = [" ".join(r.split(" -m ")[1].split()[0:2]) for r in _runs(_make(box, "-n", "maps"))]
    assert steps == ["fragmentation train", "pipeline map-config", "rockfall run", "rockfall compare"]


def test_partial_learning_curve_is_resumed_not_taken_as_made(box: Path) -> None:
    curve = box / "out/pipeline/models/learning_curve/learning_curve_real.json"
    curve.parent.mkdir(parents=True)
    curve.write_text("{}")                            # what a killed run leaves: newer than the stores, no sidecar
    _newer(curve)
    assert _steps(_make(box, "-n", "learning-curve")) == ["fragmentation learning-curve"]
    _make(box, "-t", "learning-curve")                # the complete curve's sidecar
    assert _runs(_make(box, "-n", "learning-curve")) == []


def test_changed_adaptive_store_redesigns_only_the_later_batches(box: Path) -> None:
    _newer(box / f"{DB}/v2_adaptive_1.h5.provenance.json")
    runs = _runs(_make(box, "-n", "maps"))
    assert _steps(runs) == [*BATCH * (N_BATCHES - 1), "fragmentation select", "fragmentation train",
                            "pipeline map-config", "rockfall run", "rockfall compare"], runs
    assert f"adaptive-batch 2 --template database/specs/v2_train.toml --database {_stores(2)} --n 512" in runs[0]


def test_more_batches_learn_from_every_store_before_them(box: Path) -> None:
    more = N_BATCHES + 1
    lines = _make(box, "-n", "maps", "ADAPT_BATCHES=" + " ".join(str(k) for k in range(1, more + 1)), "N_ADAPT=64")
    runs = _runs(lines)
    assert _steps(runs)[:len(BATCH)] == BATCH, runs
    assert f"adaptive-batch {more} --template database/specs/v2_train.toml --database {_stores(more)} --n 64" \
        in runs[0]
    assert SELECT.replace(_stores(N_BATCHES + 1), _stores(more + 1)) in runs[len(BATCH)]
    assert FINAL_TRAIN.replace(_stores(N_BATCHES + 1), _stores(more + 1)) in runs[len(BATCH) + 1]
    out = subprocess.run(["make", "-C", str(box), "-n", "maps", "ADAPT_BATCHES=1 3"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and 'ADAPT_BATCHES = "1 3": must count 1, 2, ...' in out.stderr


def test_changed_scene_reruns_both_maps_only(box: Path) -> None:
    _newer(box / "rockfall/scenes/quarry.toml")
    steps = [" ".join(r.split(" -m ")[1].split()[0:2]) for r in _runs(_make(box, "-n", "maps", "calibrations"))]
    assert steps == ["rockfall scene", "rockfall run", "pipeline map-config", "rockfall run", "rockfall compare"]


def test_committed_result_of_the_present_inputs_is_kept_on_a_fresh_checkout(tmp_path: Path) -> None:
    """A real run of the calibration rule: the result's recorded hashes match its inputs, so make only touches
    it, whatever the file times; once the material is edited the check says it is not current."""
    from pipeline.steps import material_at_resolution
    from pipeline.provenance import record
    from rockfrag.files import write_json_atomic
    box = tmp_path
    for name in ("Makefile", "requirements.txt", "constraints.txt", "pyproject.toml"):
        shutil.copy2(ROOT / name, box / name)
    (box / "calibration/materials").mkdir(parents=True)
    src = box / "calibration/materials/granite.toml"
    shutil.copy2(ROOT / "calibration/materials/granite.toml", src)
    (box / "database/specs").mkdir(parents=True)
    (box / "database/specs/v2_train.toml").write_text(SPEC.format(n=250))
    (box / "calibration/designs/d12").mkdir(parents=True)
    shutil.copy2(ROOT / "calibration/designs/d12/design.json", box / "calibration/designs/d12/design.json")
    (box / ".venv").mkdir()
    (box / ".venv/.setup-done").touch()
    derived = box / "out/pipeline/materials/250/granite.toml"
    material_at_resolution(src, box / "database/specs/v2_train.toml", derived)
    result = box / "calibration/results/granite/result.json"
    old = os.getcwd()
    os.chdir(box)
    try:   # provenance keys are the paths make passes, relative to the repository
        write_json_atomic(result, {"pipeline": record([Path("calibration/materials/granite.toml"),
                                                       Path("out/pipeline/materials/250/granite.toml"),
                                                       Path("calibration/designs/d12/design.json")])})
    finally:
        os.chdir(old)
    t = time.time()
    os.utime(result, (t - 100, t - 100))          # older than its inputs, as a fresh clone may leave it
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = ["make", "--no-print-directory", "-C", str(box), f"PY={sys.executable}", "calibrations"]
    out = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "deformability" not in out.stderr and "pipeline" in json.loads(result.read_text())   # not recomputed
    assert result.stat().st_mtime > t - 50                                                      # touched
    assert subprocess.run(args[:-1] + ["-q", "calibrations"], env=env).returncode == 0         # now up to date
    src.write_text(src.read_text().replace("poisson = 0.24", "poisson = 0.25"))
    check = [sys.executable, "-m", "pipeline", "is-current", "calibration/results/granite/result.json",
             "--inputs", "calibration/materials/granite.toml", "out/pipeline/materials/250/granite.toml"]
    assert subprocess.run(check, cwd=box, env=env).returncode == 1             # so make would calibrate it again


def test_snapshot_is_one_step_over_every_store_and_batch(box: Path) -> None:
    lines = _runs(_make(box, "-n", "db-snapshot", "DB_SNAPSHOT_TO=snap"))
    assert len(lines) == 1 and "pipeline snapshot --to snap --stores" in lines[0], lines
    named = lines[0].split("--stores")[1]
    for name in ("v2_train.h5", "v2_test.h5", "v2_test_b.h5", *(f"v2_adaptive_{k}.h5" for k in range(1, 6))):
        assert f"{DB}/{name}" in named.split("--batches")[0]
    assert named.split("--batches")[1].split() == [f"{DB}/adaptive_{k}" for k in range(1, N_BATCHES + 1)]


def test_every_recipe_is_one_line() -> None:
    """Orchestration lives in pipeline/; a rule's recipe is one command (and its provenance stamp)."""
    text = (ROOT / "Makefile").read_text()
    pipeline = text[text.index("# Pipeline with file targets"):text.index("# The reference's case studies")]
    recipes = [ln for ln in pipeline.splitlines() if ln.startswith("\t")]
    assert recipes and not [ln for ln in recipes if ln.rstrip().endswith("\\") or "$$" in ln or "; " in ln]
