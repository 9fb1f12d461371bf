"""Design code (issue 13 item 1): space-filling designs over the input box, active-learning batches, and
specs the database accepts as they are."""
import json
import tomllib

import numpy as np
import pytest

from database.spec import load_spec, parse_spec
from fragmentation import train_model
from fragmentation.__main__ import main
from fragmentation.dataset import from_frame
from fragmentation.design import propose_batch, space_filling, table_5_2_box, to_unit, write_batch_specs
from fragmentation.schema import INPUTS
from fragmentation.synthetic import space_filling_inputs, synthetic_frame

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


def test_batch_specs_run_in_the_database_as_it_is(tmp_path):
    box = table_5_2_box()
    X = space_filling(box, 4, seed=5)
    fixed = tomllib.loads(open(TEMPLATE).read())["fixed"]
    paths = write_batch_specs(tmp_path, X, box, fixed, "al1", first_seed=500)
    assert len(paths) == 4 and (tmp_path / "points.csv").is_file() and (tmp_path / "run_batch.sh").is_file()
    for i, p in enumerate(paths):
        spec = load_spec(p)
        (pt,) = spec.points()
        assert pt.seed == 500 + i and pt.values["n_particles"] == fixed["n_particles"]
        for j, k in enumerate(INPUTS):       # the impact runs at the proposed point within 1e-9 of the span
            assert abs(pt.values[k] - X[i, j]) <= 1.01e-9 * (box[k][1] - box[k][0])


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
