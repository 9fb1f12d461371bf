"""Design code: space-filling designs over the input box, active-learning batches as one
database spec of explicit points each, with packing seeds apart from the training and held-out sets'."""
import json
import tomllib

import numpy as np
import pytest

from database.spec import load_spec, parse_spec
from fragmentation import train_model
from fragmentation.__main__ import main
from fragmentation.dataset import from_frame
from fragmentation.design import (BATCH_SEED_STRIDE, MAX_BATCH, batch_first_seed, propose_batch, space_filling,
                                   table_5_2_box, to_unit)
from fragmentation.model import load_model
from fragmentation.schema import INPUTS
from fragmentation.synthetic import space_filling_inputs, synthetic_frame
from fragmentation.train import read_datasets

TEMPLATE = "database/specs/offgrid_lhs40_250.toml"


def test_space_filling_covers_the_box_evenly():
    box = table_5_2_box()
    X = space_filling(box, 256, seed=2)
    U = to_unit(box, X)
    assert U.shape == (256, 7) and (U >= 0).all() and (U < 1).all()
    # Sobol balance: every axis has 16 points in each 1/16 (log scale for the moduli and strengths)
    for j in range(7):
        np.testing.assert_array_equal(np.bincount((U[:, j] * 16).astype(int), minlength=16), 16)
    assert np.median(X[:, 0]) == pytest.approx(np.sqrt(5e9 * 200e9), rel=0.1)     # log: geometric middle
    with pytest.raises(ValueError, match="power of 2"):
        space_filling(box, 100)


def test_active_learning_goes_where_the_model_is_uncertain_and_spreads():
    ds = from_frame(synthetic_frame(space_filling_inputs(256, seed=0), seed=0, scatter=1.0))
    model = train_model(ds, "resample")
    pts, scores = propose_batch(model, 64, ds.X, seed=3, n_candidates=4096)
    box = table_5_2_box()
    U = to_unit(box, pts)
    assert pts.shape == (64, 7) and (U >= 0).all() and (U <= 1).all()
    pool = space_filling(box, 4096, seed=3)
    # chosen points are more uncertain than the candidates on average (measured: about 1.5 ×)
    assert model.estimator.uncertainty(pts).mean() > 1.2 * model.estimator.uncertainty(pool).mean()
    # and spread: no two closer than a quarter of the typical Sobol spacing of 64 points in 7-D
    d = np.linalg.norm(U[:, None] - U[None], axis=2) + np.eye(64) * 9
    assert d.min() > 0.25 * 64 ** (-1 / 7)
    assert (np.diff(scores) <= 1e-12).all()                  # greedy: each pick scores no more than the last


@pytest.fixture(scope="module")
def design_model(tmp_path_factory):
    """A synthetic 256-impact store (CSV) and the resample model `train --no-evaluation` makes of it."""
    d = tmp_path_factory.mktemp("design")
    synthetic_frame(space_filling_inputs(256, seed=0), seed=0, scatter=1.0).to_csv(d / "train.csv", index=False)
    assert main(["train", "--database", str(d / "train.csv"), "--no-evaluation", "--methods", "resample",
                 "--out", str(d / "model")]) == 0
    assert sorted(p.name for p in (d / "model").iterdir()) == ["resample.joblib", "resample.json"]  # no report
    return d / "train.csv", d / "model" / "resample.joblib"


def _next_batch(model, store, out, *extra):
    return main(["design", "next-batch", "--template", TEMPLATE, "--model", str(model), "--database", str(store),
                 "--out", str(out), *extra])


def test_next_batch_is_one_points_spec_at_the_proposed_points(design_model, tmp_path):
    store, model = design_model
    out = tmp_path / "adaptive_2"
    assert _next_batch(model, store, out, "--batch", "2", "--n", "32", "--seed", "5") == 0
    assert sorted(p.name for p in out.iterdir()) == ["design.json", "points.csv", "spec.toml"]   # nothing else
    spec = load_spec(out / "spec.toml")
    pts = spec.points()
    assert spec.design == "points" and spec.n_points == 32
    assert [p.seed for p in pts] == list(range(220000, 220032))                   # 200000 + 10000·2 + i
    template = tomllib.loads(open(TEMPLATE).read())
    assert all(p.values[k] == v for p in pts for k, v in template["fixed"].items())
    assert {a.name: (a.low, a.high) for a in spec.axes} == {k: (v["low"], v["high"])
                                                           for k, v in template["varied"].items()}
    # exactly the points propose_batch chooses (written with 17 digits: they round-trip)
    ds = from_frame(synthetic_frame(space_filling_inputs(256, seed=0), seed=0, scatter=1.0))
    want, _ = propose_batch(load_model(model), 32, ds.X, seed=5)
    np.testing.assert_array_equal(spec.varied_matrix(), want)
    # the same command again writes the same spec (so its store resumes instead of starting anew)
    first = spec.hash
    assert _next_batch(model, store, out, "--batch", "2", "--n", "32", "--seed", "5") == 0
    assert load_spec(out / "spec.toml").hash == first


def test_next_batch_reuses_a_batch_designed_before_only_for_the_same_data(design_model, tmp_path, capsys):
    """A committed batch is taken as it is (its partial store then resumes on any machine); designed anew when
    its design.json names other training data or another pool seed."""
    store, model = design_model
    committed = tmp_path / "committed"
    assert _next_batch(model, store, committed, "--batch", "1", "--n", "16", "--seed", "4") == 0
    record = json.loads((committed / "design.json").read_text())
    assert record["training_content_sha256"] == read_datasets([store], "--database").content_sha256
    assert record["n"] == 16 and record["spec"] == tomllib.loads((committed / "spec.toml").read_text())
    lines = (committed / "points.csv").read_text().splitlines()
    lines[1] = lines[1].replace(lines[1].split(",")[-1], "45.0")          # mark the committed copy: not re-derived
    (committed / "points.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    out = tmp_path / "adaptive_1"
    assert _next_batch(model, store, out, "--batch", "1", "--n", "16", "--seed", "4", "--reuse", str(committed)) == 0
    assert "as designed before" in capsys.readouterr().out
    assert all((out / f).read_text() == (committed / f).read_text() for f in ("spec.toml", "points.csv", "design.json"))
    assert load_spec(out / "spec.toml").varied_matrix()[0, -1] == 45.0
    # another pool seed is another batch: designed anew, and said so
    assert _next_batch(model, store, out, "--batch", "1", "--n", "16", "--seed", "5", "--reuse", str(committed)) == 0
    assert "designed anew" in capsys.readouterr().out
    assert json.loads((out / "design.json").read_text())["seed"] == 5
    assert load_spec(out / "spec.toml").varied_matrix()[0, -1] != 45.0
    # without --model: the committed batch is placed (no model needed), another one is not designed (exit 1)
    bare = ["design", "next-batch", "--template", TEMPLATE, "--database", str(store), "--batch", "1", "--n", "16",
            "--reuse", str(committed)]
    capsys.readouterr()
    assert main([*bare, "--seed", "4", "--out", str(tmp_path / "bare")]) == 0
    assert (tmp_path / "bare/points.csv").read_text() == (committed / "points.csv").read_text()
    assert main([*bare, "--seed", "5", "--out", str(tmp_path / "none")]) == 1
    assert "holds no batch designed from these stores and this spec; give --model" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()


def test_next_batch_refusals_name_the_option(design_model, tmp_path, capsys):
    store, model = design_model
    out = tmp_path / "b"
    assert _next_batch(model, store, out, "--batch", str(MAX_BATCH + 1), "--n", "8") == 2
    assert f"--batch = {MAX_BATCH + 1}: must be an integer in [1, {MAX_BATCH}]" in capsys.readouterr().err
    assert _next_batch(model, store, out, "--batch", "1", "--n", str(BATCH_SEED_STRIDE + 1)) == 2
    assert f"--n = {BATCH_SEED_STRIDE + 1}: must be an integer in [1, {BATCH_SEED_STRIDE}]" in capsys.readouterr().err
    assert _next_batch(model, store, out, "--n", "8") == 2
    assert "--batch (the batch number" in capsys.readouterr().err
    assert main(["design", "next-batch", "--template", TEMPLATE, "--database", str(store), "--batch", "1",
                 "--out", str(out)]) == 2
    assert "--model (their resample model), --reuse (a batch designed before) or both" in capsys.readouterr().err
    other = tmp_path / "other.csv"
    synthetic_frame(space_filling_inputs(128, seed=1), seed=1, scatter=1.0).to_csv(other, index=False)
    assert _next_batch(model, other, out, "--batch", "1", "--n", "8") == 2
    assert "was trained on other data than --database" in capsys.readouterr().err
    taken = tmp_path / "taken.csv"             # same impacts, one of them run with a seed of batch 1
    df = synthetic_frame(space_filling_inputs(256, seed=0), seed=0, scatter=1.0)
    df.loc[0, "seed"] = 210003
    df.to_csv(taken, index=False)
    assert _next_batch(model, taken, out, "--batch", "1", "--n", "8") == 2
    assert "its packing seeds 210000 … 210007 include 210003, already in --database" in capsys.readouterr().err
    assert not out.exists()
    assert main(["train", "--database", str(store), "--methods", "resample", "--out", str(out)]) == 2
    assert "either --test-database" in capsys.readouterr().err


@pytest.mark.parametrize("db", ["v2", "v3"])
def test_batch_seeds_stay_apart_from_the_training_and_heldout_seeds(db):
    train = [p.seed for p in load_spec(f"database/specs/{db}_train.toml").points()]
    heldout = [p.seed for p in load_spec(f"database/specs/{db}_test.toml").points()]
    assert max(train) < batch_first_seed(1, 1) == 210000
    assert batch_first_seed(MAX_BATCH, BATCH_SEED_STRIDE) + BATCH_SEED_STRIDE <= min(heldout) == 900000
    # consecutive batches of the largest size do not overlap
    assert batch_first_seed(2, BATCH_SEED_STRIDE) - batch_first_seed(1, BATCH_SEED_STRIDE) == BATCH_SEED_STRIDE


def test_design_command_writes_a_space_filling_spec(tmp_path, capsys):
    out = tmp_path / "v2.toml"
    assert main(["design", "space-filling", "--template", TEMPLATE, "--out", str(out), "--n", "64"]) == 0
    spec = load_spec(out)
    pts = spec.points()
    assert spec.design == "sobol" and len(pts) == 64 and len({p.seed for p in pts}) == 64
    assert {a.name: a.scale for a in spec.axes}["young_c"] == "log"
    assert main(["design", "space-filling", "--template", TEMPLATE, "--out", str(out), "--n", "100"]) == 2
    assert "power of 2" in capsys.readouterr().err
    assert parse_spec(json.loads(json.dumps(tomllib.loads(out.read_text())))).n_points == 64


def test_a_points_file_must_be_a_csv_and_a_foreign_header_is_not_shown(tmp_path):
    from database.spec import SpecError
    from tests.database.test_spec import POINTS_SPEC
    secret = "root:$6$salt$hash:19000:0:99999:7:::"
    (tmp_path / "shadow").write_text(secret + "\n")
    (tmp_path / "x.csv").write_text(secret + ",velocity\n30,1e7\n")
    for points, message in (("shadow", r"^design.points = 'shadow': must be a .csv file$"),
                            ("x.csv", r"^design.points \(x.csv\): column 1 of the header is not a varied input "
                                      r"\(allowed: tensile, velocity, seed\)$")):
        (tmp_path / "spec.json").write_text(json.dumps(POINTS_SPEC | {"design": {"kind": "points",
                                                                                 "points": points}}))
        with pytest.raises(SpecError, match=message) as e:
            load_spec(tmp_path / "spec.json")
        assert "root" not in str(e.value) and "hash" not in str(e.value)


def test_design_output_checked_before_it_is_written(tmp_path, capsys):
    template = tmp_path / "template.toml"
    template.write_text(open(TEMPLATE).read())
    (tmp_path / "folder").mkdir()
    for out, message in ((template, f"--out = '{template}': is the input '{template}'"),
                         (tmp_path / "folder", "is a directory; must be a regular file")):
        assert main(["design", "space-filling", "--template", str(template), "--out", str(out), "--n", "64"]) == 2
        assert message in capsys.readouterr().err
    assert template.read_text() == open(TEMPLATE).read()
