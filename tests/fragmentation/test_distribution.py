"""The distributional model on the synthetic database with known seed scatter."""
import numpy as np
import pytest

from benchmarks.fragmentation_bench import random_batch
from fragmentation import ImpactBatch, train_model
from fragmentation.dataset import from_frame
from fragmentation.distribution import covered, crps_ensemble, randomised_coverage
from fragmentation.heldout import (bootstrap, consistency_violations, evaluate_heldout, group_points,
                                   point_inputs, seed_floor, targets)
from fragmentation.schema import N_LARGEST
from fragmentation.synthetic import heldout_frame, space_filling_inputs, synthetic_frame, truth_sampler
from fragmentation.train import write_reports
from rockfrag.validation import InputError


@pytest.fixture(scope="module")
def scatter_train():
    return from_frame(synthetic_frame(space_filling_inputs(1024, seed=0), seed=0, scatter=1.0))


@pytest.fixture(scope="module")
def heldout():
    return from_frame(heldout_frame(40, 5, seed=7))


@pytest.fixture(scope="module")
def resample(scatter_train):
    return train_model(scatter_train, "resample")


@pytest.fixture(scope="module")
def report(resample, scatter_train, heldout):
    return evaluate_heldout({"resample": resample}, scatter_train, heldout, n_samples=200, seed=1,
                            truth=truth_sampler)


def test_crps_of_a_normal_ensemble_matches_the_closed_form():
    # CRPS(N(0, 1), y) = y (2Φ(y) − 1) + 2 φ(y) − 1/√π; at y = 0: (√2 − 1)/√π = 0.23370
    ens = np.random.default_rng(0).standard_normal(20000)
    assert crps_ensemble(ens, np.array(0.0)) == pytest.approx((np.sqrt(2) - 1) / np.sqrt(np.pi), abs=4e-3)
    assert crps_ensemble(np.full(7, 2.0), np.array(0.5)) == pytest.approx(1.5, abs=1e-12)   # point: |x − y|


def test_synthetic_seed_scatter_is_a_known_distribution():
    X = np.repeat(space_filling_inputs(4, seed=3), 400, axis=0)
    a, b = (from_frame(synthetic_frame(X, seed=s, scatter=1.0)) for s in (1, 2))
    assert not np.array_equal(a.n_fragments, b.n_fragments)           # other seeds, other outcomes
    for d in (a, b):                                                      # the DEM never gains energy
        assert consistency_violations(d.n_fragments, d.fractions, d.v_local, d.X[:, 5])["energy_above_impact"] == 0
    # same distribution: medians of the log count agree within the sampling error of 400 draws
    for p in range(4):
        rows = slice(400 * p, 400 * (p + 1))
        ma, mb = np.median(np.log(a.n_fragments[rows])), np.median(np.log(b.n_fragments[rows]))
        assert abs(ma - mb) < 0.15 * max(1.0, abs(ma))
    scatter0 = from_frame(synthetic_frame(X[:10], seed=1, scatter=0.0))
    again = from_frame(synthetic_frame(X[:10], seed=2, scatter=0.0))
    np.testing.assert_array_equal(scatter0.fractions, again.fractions)   # no scatter: a function of inputs


def test_samples_obey_the_physics_rules(resample):
    batch = random_batch(resample, 20000, seed=4)
    rng = np.random.default_rng(5)
    local = resample.predict_local(resample.batch_inputs(batch)[2], rng=rng)
    v = consistency_violations(local.n_fragments, local.fractions, local.v_local, np.linalg.norm(batch.velocity, axis=1))
    assert v["n_samples"] == 20000 and sum(x for k, x in v.items() if k != "n_samples") == 0, v
    assert 0.1 < local.fragmented.mean() < 0.9
    pred = resample.predict(batch, rng=np.random.default_rng(5))
    m = pred.mass / batch.block_mass[:, None]
    assert (np.diff(m, axis=1) <= 1e-15).all() and (m.sum(axis=1) <= 1 + 1e-12).all()
    energy = (pred.mass[:, :, None] * pred.velocity ** 2).sum(axis=(1, 2))
    assert (energy <= batch.block_mass * np.linalg.norm(batch.velocity, axis=1) ** 2 * (1 + 1e-9)).all()
    listed = np.arange(N_LARGEST)[None, :] < np.minimum(pred.n_fragments, N_LARGEST)[:, None]
    assert (pred.mass[~listed] == 0).all() and (pred.velocity[~listed] == 0).all()


def test_rng_contract(resample):
    batch = random_batch(resample, 500, seed=6)
    a, b = resample.predict(batch), resample.predict(batch)
    np.testing.assert_array_equal(a.mass, b.mass)                      # rng=None: deterministic median
    s1, s2 = (resample.predict(batch, rng=np.random.default_rng(9)) for _ in range(2))
    np.testing.assert_array_equal(s1.velocity, s2.velocity)            # seeded: reproducible
    s3 = resample.predict(batch, rng=np.random.default_rng(10))
    assert (s3.n_fragments != s1.n_fragments).mean() > 0.3             # independent draws differ
    with pytest.raises(InputError, match="rng must be None or a numpy.random.Generator"):
        resample.predict(batch, rng=3)


def test_heldout_targets_on_the_synthetic_database(report):
    """Measured (1,024 Sobol training impacts, 40 points × 5 seeds): CRPS below the 1-NN's and the mean's
    for every output, coverage 0.63-0.85, stage 1 0.925, median error up to ~4.2 × the seed MAD (count)."""
    m, floor = report["methods"]["resample"], report["floor"]
    crps = np.array(m["crps"])
    for base in ("1-nearest-neighbour", "training mean"):
        assert (crps < np.array(report["methods"][base]["crps"])).all(), base
    assert (crps >= 0.95 * np.array(floor["crps"])).all()               # nothing beats the truth
    cover = np.array(m["coverage_10_90"])
    assert 0.70 <= cover.mean() <= 0.85 and cover.min() >= 0.55
    assert 0.74 <= np.mean(floor["coverage_10_90"]) <= 0.86             # the truth's own intervals: 0.8
    assert m["stage1_accuracy"] >= 0.85
    assert np.median(m["median_mae_over_seed_mad"]) < 2.0
    # the true median's error is the floor of the median error: above the seed MAD (taken about the seeds'
    # own median), below the model's (nothing beats the truth)
    ratio_floor = np.array(floor["median_mae_over_seed_mad"])
    assert (ratio_floor > 1.0).all() and (ratio_floor < 1.6).all(), ratio_floor
    assert (np.array(m["median_mae"]) >= 0.95 * np.array(floor["median_mae"])).all()
    t = targets(report)
    assert t["no_consistency_violation"] and t["crps_better_than_1nn_and_mean"]
    pit = np.asarray(m["coverage_10_90_randomised"])
    assert t["randomised_coverage_75_85"] == bool(((pit >= 0.75) & (pit <= 0.85)).all())
    assert 0.74 <= np.mean(floor["coverage_10_90_randomised"]) <= 0.86  # the truth's own: 0.8
    assert pit.min() >= 0.55


def test_bootstrap_of_the_heldout_points(report):
    """Points alike: every draw is the whole set, so the interval collapses onto the value; on the synthetic
    report the value lies inside its interval, and a calibrated forecast on 200 outcomes meets the coverage band
    on all 13 outputs only about half the time (each within ±0.05 of 0.8 with probability ~0.94)."""
    y = np.repeat(np.array([1.0, 2.0, 3.0, 4.0, 10.0])[:, None], 13, axis=1)
    samples = np.repeat(np.linspace(0.0, 11.0, 100)[:, None, None], 2, axis=1) * np.ones(13)
    b = bootstrap(np.full((2, 13), 3.0), samples, [y, y], draws=200)
    np.testing.assert_allclose(b["median_mae_over_seed_mad"]["low"], 1.0)       # the median is the seeds' own
    np.testing.assert_allclose(b["median_mae_over_seed_mad"]["high"], 1.0)
    assert b["median_mae_over_seed_mad"]["share_meeting_target_on_all"] == 1.0
    m, rb = report["methods"]["resample"], report["methods"]["resample"]["bootstrap"]
    for key in ("median_mae_over_seed_mad", "coverage_10_90", "coverage_10_90_randomised"):
        lo, hi, v = (np.asarray(a) for a in (rb[key]["low"], rb[key]["high"], m[key]))
        assert (lo <= v + 1e-12).all() and (v <= hi + 1e-12).all() and (hi - lo > 0).any(), key
    assert 0.3 <= rb["calibrated_share_coverage_on_all"] <= 0.6


def test_median_error_floor_is_the_median_of_the_other_seeds():
    """Leave-one-seed-out: seeds 1, 2, 3, 4, 10 against the median of the other four err 2.5, 1.5, 0, 1.5, 7.5
    (mean 2.6); about their own median 3 they deviate 2, 1, 0, 1, 7 (seed MAD 2.2)."""
    y = np.repeat(np.array([1.0, 2.0, 3.0, 4.0, 10.0])[:, None], 13, axis=1)
    floor = seed_floor([y, y + 5.0], None)
    np.testing.assert_allclose(floor["median_mae"], 2.6)
    np.testing.assert_allclose(floor["seed_mad"], 2.2)


def test_ks_kn_becomes_an_input_when_the_store_varies_it(tmp_path):
    df = synthetic_frame(space_filling_inputs(128, seed=1), seed=1)
    df["ks_kn"] = np.linspace(0.1, 0.4, len(df))
    model = train_model(from_frame(df), "resample", k=5)
    assert model.inputs[-1] == "ks_kn" and model.metadata["input_ranges"]["ks_kn"] == [0.1, 0.4]
    batch = random_batch(model, 3, seed=1)
    assert ((0.1 <= batch.ks_kn) & (batch.ks_kn <= 0.4)).all()     # the benchmarks' batches give it
    batch.ks_kn = None
    with pytest.raises(InputError, match=r"ks_kn is required by this model .*\[0.1, 0.4\]"):
        model.predict(batch)
    batch.ks_kn = np.array([0.2, 0.3, 0.5])
    with pytest.raises(InputError, match=r"ks_kn = 0.5 \(impact 2.*outside the model's training range \[0.1, 0.4\]"):
        model.predict(batch)
    batch.ks_kn[2] = 0.25
    assert model.predict(batch).mass.shape == (3, N_LARGEST)
    fixed = train_model(from_frame(synthetic_frame(space_filling_inputs(64, seed=1), seed=1)), "resample", k=5)
    assert "ks_kn" not in fixed.inputs and fixed.metadata["fixed_inputs"] == {"ks_kn": 0.15}


def test_heldout_report_gives_each_point_its_own_ks_kn(tmp_path):
    # the held-out points vary K_s/K_n too (database v2): the report and its plot ask the model at each point's
    # own value (a regression: the plot once passed one median for all points and crashed)
    df = synthetic_frame(space_filling_inputs(128, seed=1), seed=1)
    df["ks_kn"] = np.linspace(0.1, 0.4, len(df))
    train = from_frame(df)
    test_df = heldout_frame(40, 2, seed=7)
    test_df["ks_kn"] = np.repeat(np.linspace(0.12, 0.38, 40), 2)
    test = from_frame(test_df)
    model = train_model(train, "resample", k=5)
    res = write_reports({"resample": model}, train, test, tmp_path, notes=[], n_samples=50)
    assert res["n_points"] == 40 and (tmp_path / "distribution.png").stat().st_size > 10_000
    Xp, rows = group_points(test.X)
    assert point_inputs(Xp, rows, test, model)[:, -1] == pytest.approx(np.linspace(0.12, 0.38, 40))


def test_impact_batch_refuses_strings_and_downward_normals():
    good = dict(young_c=27e9, cohesion=385e6, friction_deg=60.0, tensile=110e6, ground_young=20e9,
                velocity=[[0.0, 0.0, -40.0]], normal=[[0.0, 0.0, 1.0]], cor_n=0.5, cor_s=0.8,
                block_radius=0.3, block_mass=290.0)
    ImpactBatch(**good)
    with pytest.raises(InputError, match=r"ImpactBatch.young_c = '27e9': must be a number"):
        ImpactBatch(**{**good, "young_c": "27e9"})
    with pytest.raises(InputError, match=r"ImpactBatch.normal must point up.*rows \[0\]"):
        ImpactBatch(**{**good, "normal": [[0.0, 0.0, -1.0]], "velocity": [[0.0, 0.0, 40.0]]})
    with pytest.raises(InputError, match="ImpactBatch.cor_n = True"):
        ImpactBatch(**{**good, "cor_n": True})


def test_trend_and_neighbourhood_metric_are_chosen_by_leave_one_out_crps(resample):
    from fragmentation.distribution import ALPHA_CANDIDATES, METRICS, ResamplingEstimator
    from fragmentation.model import load_model
    sel = resample.estimator.selection_
    table = sel["loo_crps_by_trend_and_metric"]
    assert len(table) == len(ALPHA_CANDIDATES) * len(METRICS)
    best = min(table, key=lambda r: r["loo_crps"])
    assert (sel["metric"], sel["alpha"]) == (best["metric"], best["alpha"])
    assert resample.estimator.trend_.alpha == sel["alpha"]
    assert resample.estimator.metric_ in resample.metadata["description"]
    with pytest.raises(ValueError, match="metric = 'cosine': must be one of 'features', 'weighted', 'trend'"):
        ResamplingEstimator(metric="cosine").fit(from_frame(synthetic_frame(space_filling_inputs(16, seed=2), seed=2)))
    # a model file written before the metric was chosen searches the standardised features, as it did
    from pathlib import Path
    old = load_model(Path(__file__).resolve().parents[2] / "fragmentation/models/v1/resample.joblib")
    assert old.estimator.metric_ == "features"
    assert old.predict_local(np.array([[27e9, 385e6, 60.0, 110e6, 20e9, 40.0, 70.0]])).n_fragments.shape == (1,)


def test_trend_ensemble_is_chosen_again_on_its_own_cross_fitted_trend_and_distilled_for_prediction(monkeypatch):
    from fragmentation import distribution
    from fragmentation.distribution import ResamplingEstimator, TrendEnsemble
    monkeypatch.setattr(distribution, "DISTILL_POINTS", 300)              # a small student set: a fast test
    ds = from_frame(synthetic_frame(space_filling_inputs(128, seed=4), seed=4, scatter=1.0))
    one = train_model(ds, "resample", k=5, alpha=0.1, metric="trend")
    ens = train_model(ds, "resample", k=5, alpha=0.1, metric="trend", trend_members=3)
    sel = ens.estimator.selection_
    assert sel["trend_members"] == 3 and one.estimator.selection_["trend_members"] == 1
    single = one.estimator.selection_["loo_crps_by_trend_and_metric"][0]["loo_crps"]
    assert sel["loo_crps_one_network"] == pytest.approx(single)
    assert sel["loo_crps_ensemble"] != sel["loo_crps_one_network"]      # k and the shifts chosen again on it
    trend = ens.estimator.trend_
    assert isinstance(trend, TrendEnsemble) and len(trend.nets_) == 3 and trend.student_ is not None
    U = ens.estimator.U_
    assert np.abs(trend.predict(U) - trend.members_mean(U)).mean() < 0.1    # the student follows the mean
    np.testing.assert_allclose(trend.predict(U), trend.student_.predict(U), atol=1e-4)   # its float32 pass
    single = TrendEnsemble(hidden=8, alpha=0.1, max_iter=200).fit(U, trend.predict(U))
    np.testing.assert_allclose(single.predict(U), single.nets_[0].predict(U), atol=1e-4)      # one network: float32 too
    batch = random_batch(ens, 50, seed=3)
    s = ens.predict(batch, rng=np.random.default_rng(1))
    v = consistency_violations(s.n_fragments, s.mass / batch.block_mass[:, None], s.velocity, np.ones(50))
    assert s.mass.shape == (50, N_LARGEST) and s.n_fragments.min() >= 1
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=r"trend_members = .*: must be an integer in \[1, inf\]"):
            ResamplingEstimator(trend_members=bad).fit(ds)
    import doctest
    assert doctest.testmod(distribution).failed == 0                     # TrendEnsemble's example


def test_coverage_counts_an_outcome_equal_to_the_interval_to_the_last_bits_as_covered():
    # the DEM stores an intact block's m1 as 1 ± 2e-15, the model says exactly 1: a tie, not a miss (m1's
    # held-out coverage was 0.685 with the exact comparison on 749 v2 impacts)
    one = np.ones(3)
    assert covered(np.array([1 - 2e-15, 1 + 2e-15, 1 - 1e-6]), one, one).tolist() == [True, True, False]
    assert covered(np.array([600.0, 599.0]), np.array([600.0, 600.0]), np.array([600.0, 600.0])).tolist() == [True, False]


def test_spread_is_scaled_per_output_to_the_leave_one_out_coverage_keeping_median_and_ranks():
    from fragmentation.distribution import SPREAD_GRID, ResamplingEstimator
    ds = from_frame(synthetic_frame(space_filling_inputs(128, seed=5), seed=5, scatter=1.0))
    opts = dict(k=10, alpha=0.1, metric="features", use_ks_kn=False)
    scaled = ResamplingEstimator(**opts).fit(ds)
    as_found = ResamplingEstimator(spread_coverage=None, **opts).fit(ds)
    sel = scaled.selection_
    assert scaled.spread_.shape == (41,) and SPREAD_GRID[0] <= scaled.spread_.min() <= scaled.spread_.max() <= SPREAD_GRID[-1]
    assert not np.allclose(scaled.spread_, 1.0) and np.all(as_found.spread_ == 1.0) and "spread" not in as_found.selection_
    assert sel["spread_coverage"] == 0.8 and len(sel["loo_coverage_unscaled"]) == 41
    assert "coverage of 0.80" in scaled.description and "coverage" not in as_found.description
    X = ds.X[:20]
    np.testing.assert_allclose(scaled.median_z(X), as_found.median_z(X), atol=1e-12)      # the median stays
    E, F = scaled.ensemble(X), as_found.ensemble(X)                                      # ... and the ranks
    inside = (E > scaled.z_range_[0] + 1e-12) & (E < scaled.z_range_[1] - 1e-12)
    same_order = np.argsort(E, axis=1, kind="stable") == np.argsort(F, axis=1, kind="stable")
    assert same_order[inside.all(axis=1)[:, None, :].repeat(E.shape[1], 1)].mean() > 0.99
    for bad in (0.0, 1.0, 80):
        with pytest.raises(ValueError, match=r"spread_coverage = .*: must be a number in \(0, 1\)"):
            ResamplingEstimator(spread_coverage=bad, **opts).fit(ds)


def test_randomised_coverage_is_the_nominal_one_for_a_calibrated_forecast_with_an_atom():
    rng = np.random.default_rng(0)

    def draw(shape):            # 40 % intact (count 1), the rest spread: the forecast is the truth's law
        return np.where(rng.random(shape) < 0.4, 1.0, np.exp(rng.normal(3.0, 1.0, shape)))
    ens, y = draw((20000, 200)), draw(20000)
    plain = covered(y, *np.quantile(ens, [0.1, 0.9], axis=1)).mean()
    assert plain == pytest.approx(0.90, abs=0.01)                 # every intact outcome counts as covered
    assert randomised_coverage(ens, y).mean() == pytest.approx(0.80, abs=0.01)
    assert randomised_coverage(ens, 10 * ens.max(axis=1)).max() == 0.0     # beyond every member: a miss


def test_the_energy_feature_set_is_an_option_recorded_in_the_model():
    from fragmentation.distribution import ResamplingEstimator
    ds = from_frame(synthetic_frame(space_filling_inputs(128, seed=2), seed=2))
    model = train_model(ds, "resample", k=5, alpha=0.1, metric="features", feature_set="energy")
    est = model.estimator
    assert est.feature_set == "energy" and est.selection_["feature_set"] == "energy" and est.U_.shape[1] == 11
    assert "energy features" in model.metadata["description"]
    assert model.predict(random_batch(model, 20, seed=1), rng=np.random.default_rng(0)).mass.shape == (20, N_LARGEST)
    assert train_model(ds, "resample", k=5, alpha=0.1, metric="features").estimator.U_.shape[1] == 8   # default
    with pytest.raises(ValueError, match=r"feature_set = 'logs': must be one of 'inputs', 'energy'"):
        ResamplingEstimator(feature_set="logs").fit(ds)


def test_the_trend_may_have_several_hidden_layers_answered_in_float32():
    from fragmentation.distribution import ResamplingEstimator, TrendEnsemble
    rng = np.random.default_rng(0)
    U = rng.uniform(-1, 1, (150, 3))
    Y = np.column_stack([np.sin(2 * U[:, 0]) * U[:, 1], U[:, 2] ** 2])
    deep = TrendEnsemble(hidden=(8, 6), alpha=0.1, max_iter=300).fit(U, Y)
    assert deep.nets_[0].hidden_layer_sizes == (8, 6) and len(deep.forward_f32_) == 3
    np.testing.assert_allclose(deep.predict(U), deep.nets_[0].predict(U), atol=1e-4)
    assert TrendEnsemble(hidden=[8], alpha=0.1).hidden == (8,)              # a JSON list of options
    ds = from_frame(synthetic_frame(space_filling_inputs(64, seed=5), seed=5))
    model = train_model(ds, "resample", k=5, alpha=0.1, metric="features", hidden=[6, 6])
    assert model.estimator.trend_.nets_[0].hidden_layer_sizes == (6, 6)
    for bad in (0, (8, 0), (), "32", True):
        with pytest.raises(ValueError, match=r"hidden must be a positive integer or a sequence of them"):
            ResamplingEstimator(hidden=bad).fit(ds)


def test_the_count_is_modelled_as_its_logit_over_the_blocks_particles():
    from fragmentation.distribution import ResamplingEstimator, from_z, to_z
    from fragmentation.synthetic import N_PARTICLES
    frame = synthetic_frame(space_filling_inputs(128, seed=6), seed=6, scatter=1.0)
    ds = from_frame(frame)
    logit = train_model(ds, "resample", k=5, alpha=0.1, metric="features")
    est = logit.estimator
    assert est.n_max_ == N_PARTICLES and est.selection_["count_transform"] == "logit"
    assert f"logit in 1…{N_PARTICLES}" in logit.metadata["description"]
    s = logit.predict_local(np.tile(ds.X[:20], (15, 1)), rng=np.random.default_rng(0))
    assert 1 <= s.n_fragments.min() and s.n_fragments.max() <= N_PARTICLES
    # the stored counts round-trip through z, and the log is kept where the particle count is unknown
    z = to_z(ds.n_fragments, ds.fractions, ds.v_local, ds.X[:, 5], est.n_max_)
    np.testing.assert_allclose(from_z(z, ds.X[:, 5], est.n_max_)[0], ds.n_fragments, rtol=1e-9)
    no_n = from_frame(frame.drop(columns="n_particles"))
    assert no_n.block_particles is None
    assert ResamplingEstimator(k=5, alpha=0.1, metric="features").fit(no_n).n_max_ is None
    with pytest.raises(ValueError, match="count_transform 'logit' needs one particle count"):
        ResamplingEstimator(count_transform="logit").fit(no_n)
    with pytest.raises(ValueError, match=r"count_transform = 'sqrt': must be one of 'log', 'logit'"):
        ResamplingEstimator(count_transform="sqrt").fit(ds)
    assert train_model(ds, "resample", k=5, alpha=0.1, metric="features", count_transform="log").estimator.n_max_ is None


def test_intact_members_rebound_is_moved_by_the_trend_of_intact_impacts():
    """intact_trend: an intact member's v1x, v1z go to the query by m_I(x) + (z_j − m_I₋(x_j)), the others by the
    common trend; the median of those columns is the median of the moved members; nothing else changes."""
    from fragmentation.distribution import REBOUND_COLUMNS, ResamplingEstimator, model_features
    ds = from_frame(synthetic_frame(space_filling_inputs(256, seed=8), seed=8, scatter=1.0))
    options = dict(k=10, alpha=0.1, metric="features", shift=True, use_ks_kn=False)
    plain, est = ResamplingEstimator(**options).fit(ds), ResamplingEstimator(intact_trend=True, **options).fit(ds)
    assert (ds.n_fragments == 1).sum() >= 10
    assert est.rebound_.tolist() == list(REBOUND_COLUMNS) and np.all(est.spread_[est.rebound_] == 1.0)
    assert np.all(np.array(est.selection_["spread"])[est.rebound_] == 1.0)       # the record says what is used
    assert est.selection_["intact_trend"] and "intact members' rebound" in est.description
    X = ds.X[:40] * 1.001
    i, trend = est._locate(X)
    nb = est.neighbours_[i]
    U = (model_features(X) - est.f_mean_) / est.f_std_
    E = est.ensemble(X)
    lo, hi = est.z_range_
    expect = np.clip(est.trend_intact_.predict(U)[:, None, :] + (est.Z_[:, est.rebound_] - est.M_intact_)[nb],
                     lo[est.rebound_], hi[est.rebound_])
    intact = est.intact_[nb]
    np.testing.assert_allclose(E[..., est.rebound_][intact], expect[intact], atol=1e-9)
    others = np.setdiff1d(np.arange(41), est.rebound_)
    np.testing.assert_allclose(E[..., others], plain.ensemble(X)[..., others], atol=1e-9)
    common = np.clip(trend[:, None, est.rebound_] + (est.Z_ - est.M_)[nb][..., est.rebound_], lo[est.rebound_],
                     hi[est.rebound_])                       # unscaled spread: each member as it is, moved
    np.testing.assert_allclose(E[..., est.rebound_][~intact], common[~intact], atol=1e-9)
    median = (est.median_z(X) - est.z_mean_) / est.z_std_
    np.testing.assert_allclose(median[:, est.rebound_], np.median(E[..., est.rebound_], axis=1), atol=1e-9)
    s = est.sample_z(np.repeat(X, 20, axis=0), np.random.default_rng(0))
    assert np.isfinite(s).all()
    with pytest.raises(ValueError, match="intact_trend = 'yes': must be true or false"):
        ResamplingEstimator(intact_trend="yes", **options).fit(ds)


def test_count_trend_moves_the_count_members_as_one_to_the_count_median_model(monkeypatch):
    """count_trend: the count z of every member whose block broke moves by c(x) − the neighbourhood median, an
    intact one's stays; the median is c(x); the other 40 outputs are those without the option."""
    from fragmentation import distribution
    from fragmentation.distribution import ResamplingEstimator
    monkeypatch.setattr(distribution, "DISTILL_POINTS", 300)      # a small student: the test is about the moves
    ds = from_frame(synthetic_frame(space_filling_inputs(256, seed=3), seed=3, scatter=1.0))
    options = dict(k=10, alpha=0.1, metric="features", use_ks_kn=False, max_iter=300)
    plain, est = ResamplingEstimator(**options).fit(ds), ResamplingEstimator(count_trend=True, **options).fit(ds)
    assert est.selection_["count_trend"] and "boosted median of the count" in est.description
    X = ds.X[:30] * 1.001
    i, _, U, m = est._query(X)
    c = est.count_trend_.predict(est._count_features(X))[:, 0]
    lo, hi = est.z_range_
    E, P = est.ensemble(X), plain.ensemble(X)
    np.testing.assert_allclose(E[..., 1:], P[..., 1:], atol=1e-12)
    nb = est.neighbours_[i]
    intact = ds.n_fragments[nb] == 1
    assert intact.any() and not intact.all()
    moved = np.clip(est._base[i][:, None, 0] + est._member[nb, 0]
                    + ~intact * (c - est.R_quantiles_[1][i, 0])[:, None], lo[0], hi[0])
    np.testing.assert_allclose(E[..., 0], moved, atol=1e-12)
    median = (est.median_z(X)[:, 0] - est.z_mean_[0]) / est.z_std_[0]
    np.testing.assert_allclose(median, np.clip(c, lo[0], hi[0]), atol=1e-9)
    assert np.isfinite(est.sample_z(np.repeat(X, 5, axis=0), np.random.default_rng(0))).all()
    with pytest.raises(ValueError, match="count_trend = 'yes': must be true or false"):
        ResamplingEstimator(count_trend="yes", **options).fit(ds)
