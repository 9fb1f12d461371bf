"""Radius-expansion packing (§2.2): seeded, cached, inside its boundary, overlap-free."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

import rockdem.packing as pk


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ROCKDEM_CACHE", str(tmp_path))
    return tmp_path


def test_same_seed_same_packing_and_cache_is_reused(cache, monkeypatch):
    spec = pk.PackingSpec("sphere", 0.05, 0.0, 150, seed=4)
    a = pk.make_packing(spec)
    assert len(list((cache / "packings").glob("*.npz"))) == 1
    monkeypatch.setattr(pk, "_generate", lambda s: (_ for _ in ()).throw(AssertionError("regenerated")))
    b = pk.make_packing(spec)
    assert np.array_equal(a.spheres, b.spheres)
    monkeypatch.undo()
    monkeypatch.setenv("ROCKDEM_CACHE", str(cache))
    c = pk.make_packing(pk.PackingSpec("sphere", 0.05, 0.0, 150, seed=4), use_cache=False)
    assert np.array_equal(a.spheres, c.spheres)
    d = pk.make_packing(pk.PackingSpec("sphere", 0.05, 0.0, 150, seed=5), use_cache=False)
    assert not np.array_equal(a.spheres, d.spheres)


@pytest.mark.parametrize("shape, radius, height", [("sphere", 0.1, 0.0), ("cylinder", 0.025, 0.1)])
def test_packing_is_inside_and_overlap_free(shape, radius, height, cache):
    spec = pk.PackingSpec(shape, radius, height, 400, porosity=0.42, seed=1)
    p = pk.make_packing(spec)
    x, r = p.spheres[:, :3], p.spheres[:, 3]
    tol = spec.overlap_tol * r.mean()
    if shape == "sphere":
        assert np.all(np.linalg.norm(x, axis=1) + r <= radius + tol)
    else:
        assert np.all(np.linalg.norm(x[:, :2], axis=1) + r <= radius + tol)
        assert np.all(np.abs(x[:, 2]) + r <= height / 2 + tol)
    i, j = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray").T
    assert np.max(r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)) <= tol
    # reported porosity is the achieved one, never below the target
    assert p.porosity == pytest.approx(1 - np.sum(4 / 3 * np.pi * r ** 3) / spec.volume, rel=1e-12)
    assert p.porosity >= spec.porosity - 1e-12
    # Gaussian radii: lower/upper radius (mean ∓ 1σ) in the ratio radius_ratio
    s = (spec.radius_ratio - 1) / (spec.radius_ratio + 1)
    assert np.std(r) / np.mean(r) == pytest.approx(s, rel=0.15)


def test_bad_packing_input_names_the_parameter():
    with pytest.raises(ValueError, match="porosity"):
        pk.PackingSpec("sphere", 0.1, 0.0, 100, porosity=1.0)
    with pytest.raises(ValueError, match="shape"):
        pk.PackingSpec("cube", 0.1, 0.0, 100)


def test_box_packing_is_inside_and_keeps_the_cache_keys_of_the_other_shapes(cache, monkeypatch):
    spec = pk.PackingSpec("box", 0.0, 0.0, 200, porosity=0.42, seed=1, size=(0.06, 0.02, 0.03))
    p = pk.make_packing(spec)
    x, r = p.spheres[:, :3], p.spheres[:, 3]
    tol = spec.overlap_tol * r.mean()
    assert np.all(np.abs(x) + r[:, None] <= 0.5 * np.array(spec.size) + tol)
    assert spec.volume == pytest.approx(0.06 * 0.02 * 0.03)
    assert p.porosity >= spec.porosity - 1e-12
    # the extents are filled: particles reach within a mean diameter of every face
    assert np.all(np.abs(x).max(axis=0) + r.max() >= 0.5 * np.array(spec.size) - 2 * r.mean())
    monkeypatch.setattr(pk, "_generate", lambda s: pk.Packing(np.zeros((1, 4)), 0.4, 0.0, 0))
    pk.make_packing(pk.PackingSpec("sphere", 0.05, 0.0, 150, porosity=0.4, seed=4))
    # the key of a sphere packing is what it was before boxes existed
    assert (cache / "packings" / "sphere-150-20b498b4ec22f3951968.npz").exists()
    with pytest.raises(ValueError, match="size"):
        pk.PackingSpec("box", 0.0, 0.0, 100, size=(0.1, 0.1))
    with pytest.raises(ValueError, match="size"):
        pk.PackingSpec("sphere", 0.1, 0.0, 100, size=(0.1, 0.1, 0.1))
