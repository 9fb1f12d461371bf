"""The fragment population: every fragment above the cut-off followed, the rest lumped into representative bodies
that carry their mass and count, fragments breaking again up to the generation cap; no mass disappears, no energy
appears, a seed reproduces every fragment, and a cut-off above the largest fragment is the ten largest of before."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fragmentation import ImpactBatch, load_model
from rockfall.fragmentation_double import DoubleModel, ImpactBatch as DoubleBatch
from rockfall.tracer import E_IMPACT, E_START, R_FRAGMENTED, Tracer
from tests.rockfall.helpers import exact_config, plane_scene

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "fragmentation/models/v2/resample.joblib"
MATERIAL = {k: v for k, v in json.loads((ROOT / "calibration/results/dem-2/sandstone/result.json").read_text())
            ["micro_parameters"].items() if k in ("young_c", "cohesion", "friction_deg", "tensile", "ks_kn")}


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def _scene():
    """A 40 % slope of hard ground (a breaking surface) under blocks dropped from 25-45 m."""
    return plane_scene(nx=300, ny=60, a=150.0, bx=-0.4, cor_n=0.45, cor_t=0.75, mu=0.5)


def _config(follow_radius=0.05, lumps=3, cap=3, stochastic=False):
    cfg = exact_config()
    if stochastic:
        for k in ("restitution_sd", "friction_sd", "young_sd"):
            setattr(cfg.stochastic, k, 0.05)
    fc = cfg.fragmentation
    fc.enabled, fc.clamp, fc.max_generation, fc.follow_radius, fc.lumps = True, True, cap, follow_radius, lumps
    for k, v in MATERIAL.items():
        setattr(fc, k, v)
    return cfg


def _trace(model, cfg, n=30, seed=4, radius=None, batch_cls=ImpactBatch):
    rng = np.random.default_rng(seed)
    x = rng.uniform(20, 60, n)
    p = np.stack([x, rng.uniform(20, 40, n), 150.0 - 0.4 * x + rng.uniform(25, 45, n)], axis=1)
    r = rng.uniform(0.3, 0.5, n) if radius is None else np.full(n, radius)
    tracer = Tracer(_scene(), cfg, model, batch_cls)
    return tracer.trace_states(p, np.zeros((n, 3)), r, np.random.default_rng(seed + 1))


def _check_breakages(b):
    """Per breaking impact: the children carry the block's mass and count, together with what no body carries."""
    broken = np.flatnonzero(b["reason"] == R_FRAGMENTED)
    kid = b["parent"] >= 0
    carried = np.bincount(b["parent"][kid], weights=(b["mass"] * b["count"])[kid], minlength=len(b["mass"]))
    count = np.bincount(b["parent"][kid], weights=b["count"][kid], minlength=len(b["mass"]))
    np.testing.assert_allclose(carried[broken] + b["uncarried_mass"][broken], b["mass"][broken], rtol=1e-12)
    np.testing.assert_array_equal(count[broken] + b["uncarried_count"][broken], b["n_fragments"][broken])
    return broken


def test_mass_and_count_are_conserved_through_two_generations(model):
    res = _trace(model, _config())
    b = res.blocks
    broken = _check_breakages(b)
    assert (b["generation"][broken] >= 1).sum() >= 5          # fragments broke again
    assert b["generation"].max() >= 2
    assert (b["uncarried_mass"][broken] < 1e-9 * b["mass"][broken]).all()        # lumps carry the rest
    roots = b["parent"] < 0
    leaves = b["reason"] != R_FRAGMENTED
    # over the whole tree: the released blocks' mass is the mass of the bodies that ended, each with its count
    np.testing.assert_allclose((b["mass"] * b["count"])[leaves].sum(), b["mass"][roots].sum(), rtol=1e-12)


def test_the_double_breaks_fragments_again_up_to_the_cap_and_reports_the_count_it_stopped():
    res = _trace(DoubleModel(threshold_velocity=6.0), _config(cap=2), n=20, radius=0.4, batch_cls=DoubleBatch)
    b = res.blocks
    _check_breakages(b)
    assert b["generation"].max() == 2 and ((b["generation"] == 1) & (b["reason"] == R_FRAGMENTED)).sum() > 0
    assert ((b["generation"] == 2) & (b["reason"] == R_FRAGMENTED)).sum() == 0
    assert b["capped"].sum() > 0 and (b["capped"][b["generation"] < 2] == 0).all()


def test_energy_never_rises_across_a_breakage(model):
    res = _trace(model, _config(), n=25, seed=7)
    b, pts = res.blocks, res.points
    blk = pts["block"]
    speed2 = pts["vx"] ** 2 + pts["vy"] ** 2 + pts["vz"] ** 2
    last = np.r_[np.flatnonzero(blk[1:] != blk[:-1]), len(blk) - 1]           # points are grouped by block
    first = np.r_[0, last[:-1] + 1]
    broken = np.flatnonzero(b["reason"] == R_FRAGMENTED)
    assert (pts["event"][last[broken]] == E_IMPACT).all() and (pts["event"][first[b["parent"] >= 0]] == E_START).all()
    before = 0.5 * b["mass"][broken] * speed2[last[broken]]
    kid = np.flatnonzero(b["parent"] >= 0)
    after = np.bincount(b["parent"][kid], weights=0.5 * (b["mass"] * b["count"])[kid] * speed2[first[kid]],
                        minlength=len(b["mass"]))[broken]
    assert len(broken) > 25 and (after <= before * (1 + 1e-9)).all()
    assert (after > 0.05 * before).all()                    # the fragments leave with energy, not at rest


class _Recording:
    """The real model, recording what each breaking block's whole outcome holds below the cut-off (the same draw,
    listed one by one)."""

    def __init__(self, model):
        self.model, self.below = model, {}
        self.whole_outcomes, self.metadata, self.inputs = True, model.metadata, model.inputs

    def predict(self, batch, clamp=False, rng=None, whole=False, individual=0.0, lumps=3):
        state = rng.bit_generator.state
        every = self.model.predict(batch, clamp=clamp, rng=rng, whole=True)
        rng.bit_generator.state = state
        t = every.tail
        small = t.mass < (individual * batch.block_mass)[t.row]
        below = np.bincount(t.row[small], weights=t.mass[small], minlength=len(batch.block_mass))
        self.below.update({float(m): (float(s), int(c)) for m, s, c, f in
                           zip(batch.block_mass, below, np.bincount(t.row[small], minlength=len(below)),
                               every.fragmented) if f})
        return self.model.predict(batch, clamp=clamp, rng=rng, whole=whole, individual=individual, lumps=lumps)


def test_the_lumped_bodies_carry_exactly_the_mass_below_the_cut_off(model):
    rec = _Recording(model)
    res = _trace(rec, _config(cap=1), n=20, seed=2)       # first breakages: the leading ten are followed whatever
    b = res.blocks
    broken = np.flatnonzero(b["reason"] == R_FRAGMENTED)
    lumped = b["lumped"] == 1
    carried = np.bincount(b["parent"][lumped], weights=(b["mass"] * b["count"])[lumped], minlength=len(b["mass"]))
    count = np.bincount(b["parent"][lumped], weights=b["count"][lumped], minlength=len(b["mass"]))
    expected = np.array([rec.below[float(m)] for m in b["mass"][broken]])
    assert expected[:, 0].sum() > 0.2 * b["mass"][broken].sum()
    np.testing.assert_allclose(carried[broken], expected[:, 0], rtol=1e-12)
    np.testing.assert_array_equal(count[broken], expected[:, 1])
    assert (b["lumped"][b["parent"] < 0] == 0).all() and set(np.bincount(b["parent"][lumped])[broken]) <= {1, 2, 3}


def test_a_fixed_seed_reproduces_every_fragment(model):
    a, b = (_trace(model, _config(stochastic=True), n=15, seed=3) for _ in range(2))
    assert len(a.blocks["mass"]) > 100
    for k in a.blocks:
        np.testing.assert_array_equal(a.blocks[k], b.blocks[k], err_msg=k)
    for k in a.points:
        np.testing.assert_array_equal(a.points[k], b.points[k], err_msg=k)


class _LeadingOnly:
    """The model as before whole outcomes: its ten leading fragments only."""

    def __init__(self, model):
        self.model, self.metadata, self.inputs = model, model.metadata, model.inputs

    def predict(self, batch, clamp=False, rng=None):
        return self.model.predict(batch, clamp=clamp, rng=rng)


def test_a_cut_off_above_the_largest_fragment_is_the_ten_largest_of_before(model):
    """Followed: the ten leading fragments, bit for bit those of a model without whole outcomes (with every scatter
    on: no lumped body draws from the streams); the rest below the cut-off, carried by no body without lumps."""
    new = _trace(model, _config(follow_radius=10.0, lumps=0, stochastic=True), n=20, seed=5)
    old = _trace(_LeadingOnly(model), _config(follow_radius=10.0, lumps=0, stochastic=True), n=20, seed=5)
    for k in ("mass", "radius", "parent", "generation", "reason", "stop_pos", "t", "n_impacts"):
        np.testing.assert_array_equal(new.blocks[k], old.blocks[k], err_msg=k)
    for k in new.points:
        np.testing.assert_array_equal(new.points[k], old.points[k], err_msg=k)
    b = new.blocks
    broken = _check_breakages(b)
    assert b["generation"].max() == 1 and (np.bincount(b["parent"][b["parent"] >= 0]) <= 10).all()
    assert b["uncarried_mass"][broken].sum() > 0.5 * b["mass"][broken].sum()
    # with lumps the same ten are followed (no scatter: the lumped bodies change no other body's path)
    lumped = _trace(model, _config(follow_radius=10.0, lumps=3), n=20, seed=5).blocks
    plain = _trace(_LeadingOnly(model), _config(follow_radius=10.0, lumps=3), n=20, seed=5).blocks
    keep = lumped["lumped"] == 0
    for k in ("mass", "radius", "generation", "reason", "stop_pos"):
        np.testing.assert_array_equal(lumped[k][keep], plain[k], err_msg=k)
    assert _check_breakages(lumped).size and lumped["uncarried_mass"].sum() < 1e-9 * lumped["mass"].sum()


def test_a_run_reports_the_population_and_writes_the_flyrock_outputs(tmp_path):
    from rockfall.config import load_config
    from rockfall.flyrock import class_labels
    from rockfall.run import run
    from tests.rockfall.helpers import write_scene_files
    cfg = load_config(write_scene_files(tmp_path / "scene")["config"])
    fc = cfg.fragmentation
    fc.enabled, fc.backend, fc.model, fc.clamp, fc.follow_radius = True, "module", str(MODEL), True, 0.04
    for k, v in MATERIAL.items():
        setattr(fc, k, v)
    s = run(cfg, tmp_path / "on", progress=False)
    t = s["totals"]
    parts = t["followed_fragment_mass_kg"] + t["lumped_fragment_mass_kg"] + t["below_cutoff_mass_kg"]
    assert t["released_fragment_mass_kg"] > 0 and parts == pytest.approx(t["released_fragment_mass_kg"], rel=1e-9)
    assert t["followed_fragment_mass_kg"] + t["lumped_fragment_mass_kg"] >= 0.95 * t["released_fragment_mass_kg"]
    assert t["followed_fragment_count"] + t["lumped_fragment_count"] + t["below_cutoff_count"] == \
        t["released_fragment_count"]
    assert t["generation_cap"] == 3 and 1 <= t["max_generation_reached"] <= 3 and t["balance_error"] < 1e-12
    out = tmp_path / "on"
    for name in ("flyrock.csv", "barrier_design_by_size.csv", "flyrock.png", "size_exponent.png",
                 *(f"rasters/{r}.tif" for r in ("fragment_mass", "fragment_count", "mass_reach"))):
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "flyrock.csv")
    assert list(table["size_class"]) == [*class_labels(), "all fragments"]
    assert table["fragments"].iloc[-1] == table["fragments"].iloc[:-1].sum() > 0
    assert (table["from_breaking_impact_p50_m"].dropna() <= table["from_breaking_impact_p95_m"].dropna()).all()
    fit = s["flyrock"]["size_exponent"]
    assert fit["fitted"] > 0 and 0 < fit["b_p10"] <= fit["b_median"] <= fit["b_p90"]
    by_size = pd.read_csv(out / "barrier_design_by_size.csv")
    design = pd.read_csv(out / "barrier_design.csv")
    assert by_size["fragments_crossing"].sum() == design["crossings"].sum() > 0
