"""Whole outcomes: a draw gives every fragment of the stored outcome it resamples (the ten leading ones moved by
the trend as without them; the others the store's, carried consistently), and the small ones can be summarised."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from database.store import read_fragments
from fragmentation import ImpactBatch, load_model, train_model
from fragmentation.__main__ import main
from fragmentation.dataset import from_frame, read_database, read_lists
from fragmentation.predict import LONG_COLUMNS, OUTPUT_COLUMNS
from fragmentation.synthetic import grid_inputs, synthetic_frame
from fragmentation.schema import INPUTS
from tests.fragmentation.conftest import SMALL_LEVELS
from tests.fragmentation.stores import write_frame_store

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "fragmentation/models/v2/resample.joblib"
SANDSTONE = {k: v for k, v in json.loads((ROOT / "calibration/results/dem-2/sandstone/result.json").read_text())
             ["micro_parameters"].items() if k in ("young_c", "cohesion", "friction_deg", "tensile", "ks_kn")}


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def _batch(n: int, seed: int = 0) -> ImpactBatch:
    rng = np.random.default_rng(seed)
    speed, theta = rng.uniform(5, 40, n), np.radians(rng.uniform(10, 90, n))
    v = np.stack([speed * np.cos(theta), np.zeros(n), -speed * np.sin(theta)], axis=1)
    tilt = 0.8 * theta * rng.random(n)                    # a slope below the incidence: v points into the ground
    normal = np.stack([np.sin(tilt), np.zeros(n), np.cos(tilt)], axis=1)
    r = rng.uniform(0.1, 0.5, n)
    return ImpactBatch(**SANDSTONE, ground_young=rng.uniform(0.2e9, 5e9, n), velocity=v, normal=normal,
                       cor_n=0.5, cor_s=0.7, block_radius=r, block_mass=2590 * 4 / 3 * np.pi * r ** 3)


def _totals(p, n):
    """Per impact: mass, fragment count and Σ m |v|² of the leading ones + the listed others + the lumps."""
    t, lumps = p.tail, p.lumps
    mass = p.mass.sum(axis=1) + np.bincount(t.row, weights=t.mass, minlength=n) + lumps.mass.sum(axis=1)
    count = np.minimum(p.n_fragments, 10) + np.bincount(t.row, minlength=n) + lumps.count.sum(axis=1)
    energy = (p.mass * (p.velocity ** 2).sum(axis=2)).sum(axis=1) + \
        np.bincount(t.row, weights=t.mass * (t.velocity ** 2).sum(axis=1), minlength=n) + 2 * lumps.energy.sum(axis=1)
    return mass, count, energy


def test_the_shipped_model_gives_whole_outcomes_its_leading_fragments_unchanged(model):
    batch = _batch(400)
    assert model.whole_outcomes
    plain = model.predict(batch, clamp=True, rng=np.random.default_rng(5))
    whole = model.predict(batch, clamp=True, rng=np.random.default_rng(5), whole=True)
    for name in ("fragmented", "mass", "radius", "velocity"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(plain, name))
    broken = whole.fragmented
    assert broken.sum() > 100
    mass, count, energy = _totals(whole, len(broken))
    np.testing.assert_allclose(mass[broken], batch.block_mass[broken], rtol=1e-12)
    np.testing.assert_array_equal(count[broken], whole.n_fragments[broken])
    speed = np.linalg.norm(batch.velocity, axis=1)
    assert (energy[broken] <= batch.block_mass[broken] * speed[broken] ** 2 * (1 + 1e-12)).all()
    assert (whole.n_fragments[broken] > 10).mean() > 0.5 and len(whole.tail.row) > 50 * broken.sum()
    again = model.predict(batch, clamp=True, rng=np.random.default_rng(5), whole=True)
    for a, b in ((whole.tail, again.tail), (whole.lumps, again.lumps)):
        for name in vars(a):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_lumps_summarise_exactly_the_fragments_below_the_cut(model):
    batch = _batch(300, seed=1)
    every = model.predict(batch, clamp=True, rng=np.random.default_rng(2), whole=True)
    cut = (0.05 / batch.block_radius) ** 3                       # fragments of 5 cm radius and more one by one
    part = model.predict(batch, clamp=True, rng=np.random.default_rng(2), whole=True, individual=cut, lumps=3)
    n, t = len(cut), every.tail
    small = t.mass < cut[t.row] * batch.block_mass[t.row]
    np.testing.assert_array_equal(part.tail.mass, t.mass[~small])
    np.testing.assert_allclose(part.lumps.mass.sum(axis=1), np.bincount(t.row[small], weights=t.mass[small],
                                                                        minlength=n), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(part.lumps.count.sum(axis=1), np.bincount(t.row[small], minlength=n))
    for c in range(3):
        np.testing.assert_allclose(part.lumps.momentum[..., c].sum(axis=1),
                                   np.bincount(t.row[small], weights=(t.mass * t.velocity[:, c])[small], minlength=n),
                                   rtol=1e-9, atol=1e-9)
    kinetic = np.bincount(t.row[small], weights=0.5 * (t.mass * (t.velocity ** 2).sum(axis=1))[small], minlength=n)
    np.testing.assert_allclose(part.lumps.energy.sum(axis=1), kinetic, rtol=1e-9, atol=1e-9)
    # the power law of each whole outcome: the Hill estimate over its fragments of at least two spheres' mass
    for q in np.flatnonzero(every.fragmented)[:5]:
        m = np.r_[every.mass[q][every.mass[q] > 0], t.mass[t.row == q]] / batch.block_mass[q]
        big = m[m >= model.size_min]
        assert every.size_count[q] == len(big)
        assert every.size_exponent[q] == pytest.approx(len(big) / np.log(big / model.size_min).sum(), rel=1e-9)


def test_the_lists_read_from_a_store_are_its_fragments_beyond_the_leading_ones():
    store = ROOT / "database/data/v2/v2_test.h5"
    frame = read_database(store)
    ds = from_frame(frame, read_lists(store))
    assert ds.content_sha256 == from_frame(frame).content_sha256          # the lists do not change the identity
    k = int(np.flatnonzero(ds.n_fragments > 20)[0])
    stored = read_fragments(store, int(frame.index[k]))
    rows = slice(ds.fragments.offset[k], ds.fragments.offset[k + 1])
    np.testing.assert_allclose(ds.fragments.fraction[rows], stored["mass"][10:] / frame["block_mass"].iloc[k],
                               rtol=1e-3)
    np.testing.assert_allclose(ds.fragments.ratio[rows], stored[["vx", "vy", "vz"]].to_numpy()[10:]
                               / frame["velocity"].iloc[k], rtol=1e-3, atol=1e-4)
    parts = [ds.subset(np.arange(0, 30)), ds.subset(np.arange(30, len(ds.X)))]
    joined = parts[0].concat(parts[1]).fragments
    for name in ("offset", "fraction", "ratio"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(ds.fragments, name))


def test_predict_all_fragments_writes_the_long_table(model, tmp_path):
    inp = tmp_path / "in.csv"
    sandstone = [SANDSTONE[k] for k in ("young_c", "cohesion", "friction_deg", "tensile")]
    pd.DataFrame([[*sandstone, 2e9, 25.0, 60.0, 0.45], [60e9, 200e6, 50.0, 60e6, 5e9, 8.0, 40.0, 0.3]],
                 columns=[*INPUTS, "ks_kn"]).to_csv(inp, index=False)
    wide, long = tmp_path / "wide.csv", tmp_path / "long.csv"
    assert main(["predict", str(MODEL), str(inp), str(wide), "--samples", "4", "--seed", "9"]) == 0
    assert main(["predict", str(MODEL), str(inp), str(long), "--samples", "4", "--seed", "9", "--all-fragments"]) == 0
    w, d = pd.read_csv(wide), pd.read_csv(long)
    assert list(d.columns) == LONG_COLUMNS
    sums = d.groupby(["row", "sample"])["mass_fraction"].sum()
    np.testing.assert_allclose(sums.to_numpy(), 1.0, atol=1e-8)
    sizes = d.groupby(["row", "sample"])["fragment"].agg(["min", "max", "count"])
    assert (sizes["min"] == 1).all() and (sizes["max"] == sizes["count"]).all()
    lead = d[d["fragment"] <= 10].pivot_table(index=["row", "sample"], columns="fragment", values="mass_fraction",
                                              fill_value=0.0)
    np.testing.assert_allclose(lead.to_numpy(), w[[f"m{i}" for i in range(1, lead.shape[1] + 1)]].to_numpy(),
                               rtol=1e-8)
    assert "fragment" not in OUTPUT_COLUMNS and len(d) > 100


def test_add_lists_gives_a_model_its_stores_lists_and_refuses_other_stores(tmp_path):
    frame = synthetic_frame(grid_inputs(SMALL_LEVELS), seed=0)
    store = write_frame_store(tmp_path / "train.h5", frame)
    other = write_frame_store(tmp_path / "other.h5", synthetic_frame(grid_inputs(SMALL_LEVELS), seed=1))
    path = train_model(from_frame(read_database(store)), "resample", k=5).save(tmp_path / "resample.joblib")
    assert not load_model(path).whole_outcomes
    inp = tmp_path / "in.csv"
    pd.DataFrame([[27e9, 385e6, 60.0, 110e6, 20e9, 40.0, 70.0]], columns=list(INPUTS)).to_csv(inp, index=False)
    assert main(["predict", str(path), str(inp), str(tmp_path / "o.csv"), "--all-fragments"]) == 2
    assert main(["add-lists", str(path), "--database", str(other)]) == 2
    assert main(["add-lists", str(path), "--database", str(store)]) == 0
    assert load_model(path).whole_outcomes
    assert main(["predict", str(path), str(inp), str(tmp_path / "o.csv"), "--all-fragments"]) == 0
