"""With the test double, fragments carry the parent's mass, start at the impact point,
the parent stops there; impacts go to the model batched; the real module is imported only when on."""
import sys

import numpy as np
import pytest

from rockfall.barrier import crossing_summary, crossings
from rockfall.fragmentation_double import DoubleModel
from rockfall.tracer import E_IMPACT, E_START, R_FRAGMENTED
from tests.makefile_vars import adapt_batches, makefile_var
from tests.rockfall.helpers import exact_config, plane_scene, trace


@pytest.fixture(scope="module")
def frag_result():
    """Blocks dropped from 30 m onto a slope: normal impacts of ~ 22 m/s break them (threshold 12 m/s)."""
    sc = plane_scene(nx=150, ny=60, a=60.0, bx=-0.4, cor_n=0.4, cor_t=0.7, mu=0.6)
    cfg = exact_config()
    cfg.fragmentation.enabled = True
    cfg.fragmentation.max_generation = 1
    n = 40
    rng = np.random.default_rng(3)
    x = rng.uniform(20, 40, n)
    y = rng.uniform(20, 40, n)
    p = np.stack([x, y, 60.0 - 0.4 * x + 25.0], axis=1)
    v = np.stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), np.zeros(n)], axis=1)
    model = DoubleModel()
    res = trace(sc, cfg, p, v, model=model, radius=0.3)
    return res, model, n, sc


def test_fragment_masses_add_up(frag_result):
    res, _, n, _ = frag_result
    b = res.blocks
    broken = np.flatnonzero(b["reason"] == R_FRAGMENTED)
    assert len(broken) == n                        # every block breaks at its first impact
    for k in broken:
        kids = np.flatnonzero(b["parent"] == k)
        assert len(kids) == 4
        np.testing.assert_allclose(b["mass"][kids].sum(), b["mass"][k], rtol=1e-12)
        assert (b["generation"][kids] == b["generation"][k] + 1).all()
        assert (b["root"][kids] == b["root"][k]).all()


def test_fragments_start_at_impact_and_parent_stops_there(frag_result):
    res, _, _, _ = frag_result
    pts, b = res.points, res.blocks
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], axis=1)
    for k in np.flatnonzero(b["reason"] == R_FRAGMENTED):
        mine = np.flatnonzero(pts["block"] == k)
        last = mine[-1]
        assert pts["event"][last] == E_IMPACT
        np.testing.assert_array_equal(b["stop_pos"][k], xyz[last])
        for kid in np.flatnonzero(b["parent"] == k):
            first = np.flatnonzero(pts["block"] == kid)[0]
            assert pts["event"][first] == E_START
            np.testing.assert_array_equal(xyz[first], xyz[last])
            assert pts["t"][first] == pts["t"][last]


def test_impacts_are_batched(frag_result):
    res, model, n, _ = frag_result
    assert model.rows >= n                          # every first impact was offered
    assert model.calls < model.rows / 4             # several impacts per call, not one call per block
    assert model.calls <= res.iterations


def test_fragments_do_not_break_beyond_max_generation(frag_result):
    res, _, _, _ = frag_result
    assert res.blocks["generation"].max() == 1
    assert res.n_fragmenting == 40


def test_barrier_separates_fragments(frag_result):
    res, _, _, sc = frag_result
    df = crossings(res.points, res.blocks, [[60.0, 0.0], [60.0, 59.0]], sc.terrain)
    s = crossing_summary(df)
    assert s["intact"]["crossings"] == 0                      # parents stopped where they broke
    assert s["fragments"]["crossings"] == s["all"]["crossings"] > 0
    assert (df["x"].sub(60.0).abs() < 1e-9).all()
    row = df.iloc[0]
    assert row["energy"] == pytest.approx(0.5 * row["mass"] * row["speed"] ** 2)


def test_real_module_not_imported_when_off(tmp_path, monkeypatch):
    from rockfall.config import load_config
    from rockfall.fragmentation_link import load_fragmentation
    from tests.rockfall.helpers import write_scene_files
    cfg = load_config(write_scene_files(tmp_path)["config"])
    monkeypatch.delitem(sys.modules, "fragmentation", raising=False)     # restored after the test
    assert load_fragmentation(cfg.fragmentation) == (None, None)
    cfg.fragmentation.enabled, cfg.fragmentation.backend = True, "test-double"
    model, batch_cls = load_fragmentation(cfg.fragmentation)
    assert isinstance(model, DoubleModel) and batch_cls.__module__ == "rockfall.fragmentation_double"
    assert "fragmentation" not in sys.modules


def test_comparison_with_and_without_fragmentation(tmp_path):
    """Full runs of one scene without and with the test double; the difference raster and areas agree."""
    import json

    from rockfall.compare import compare_runs
    from rockfall.config import load_config
    from rockfall.run import run
    from rockfall.terrain import read_raster
    from tests.rockfall.helpers import write_scene_files
    paths = write_scene_files(tmp_path / "scene")
    cfg = load_config(paths["config"])
    cfg.output.plots = False
    run(cfg, tmp_path / "off", progress=False)
    cfg.fragmentation.enabled, cfg.fragmentation.backend = True, "test-double"
    cfg.output.plots = True
    s_on = run(cfg, tmp_path / "on", progress=False)
    assert s_on["totals"]["fragments"] > 0 and "TEST DOUBLE" in s_on["fragmentation"]["note"]
    assert {"map.png", "profile.png", "barrier_hist.png"} <= {p.name for p in (tmp_path / "on").iterdir()}
    res = compare_runs(tmp_path / "off", tmp_path / "on", tmp_path / "cmp", dtm=paths["dtm"])
    a, g = read_raster(tmp_path / "off" / "rasters" / "invasion.asc", "a")
    b, _ = read_raster(tmp_path / "on" / "rasters" / "invasion.asc", "b")
    d, _ = read_raster(tmp_path / "cmp" / "invasion_difference.tif", "d")
    np.testing.assert_array_equal(d, b - a)
    cell = g.h ** 2
    assert res["invasion_area_without_m2"] == a.sum() * cell
    assert res["invasion_area_with_m2"] == b.sum() * cell
    assert res["only_with_fragmentation_m2"] - res["only_without_fragmentation_m2"] == \
        pytest.approx(res["invasion_area_with_m2"] - res["invasion_area_without_m2"])
    assert json.loads((tmp_path / "cmp" / "comparison.json").read_text())["invasion_area_with_m2"] == b.sum() * cell
    assert (tmp_path / "cmp" / "comparison.png").is_file()


def test_a_run_names_its_model_file_by_its_sha256(tmp_path):
    """summary.json: the model's path is this machine's; its sha256 identifies the file anywhere."""
    from pathlib import Path
    from rockfall.config import load_config
    from rockfall.run import run
    from rockfrag.version import file_sha256
    from tests.rockfall.helpers import write_scene_files
    nn = Path(__file__).resolve().parents[2] / "fragmentation/models/v1/nn.joblib"
    cfg = load_config(write_scene_files(tmp_path / "scene")["config"])
    cfg.output.plots = False
    cfg.fragmentation.enabled, cfg.fragmentation.backend = True, "module"
    cfg.fragmentation.model, cfg.fragmentation.clamp = str(nn), True
    s = run(cfg, tmp_path / "on", progress=False)["fragmentation"]
    assert s["model"] == str(nn) and s["model_sha256"] == file_sha256(nn) and len(s["model_sha256"]) == 64
    cfg.fragmentation.enabled = False
    assert run(cfg, tmp_path / "off", progress=False)["fragmentation"]["model_sha256"] is None


def test_model_refusing_an_impact_gives_a_clear_error():
    from rockfall.errors import RockfallInputError
    sc = plane_scene(a=10.0)
    cfg = exact_config()
    cfg.fragmentation.enabled = True
    model = DoubleModel()
    model.SPEED_RANGE = (0.0, 5.0)                 # a 20 m drop lands at ~ 20 m/s
    with pytest.raises(RockfallInputError, match=r"model refused an impact: velocity: .* clamp = true"):
        trace(sc, cfg, [30.0, 30.0, 30.0], [0.0, 0.0, 0.0], model=model)
    cfg.fragmentation.min_velocity = 50.0         # slower impacts are not offered: no error
    res = trace(sc, cfg, [30.0, 30.0, 30.0], [0.0, 0.0, 0.0], model=model)
    assert res.n_fragmenting == 0


def test_ks_kn_reaches_a_model_that_takes_it_and_is_refused_by_one_trained_without_it():
    from rockfall.errors import RockfallInputError
    from rockfall.fragmentation_link import _check_material

    class KsModel(DoubleModel):                   # a model of a store that varies K_s/K_n (database v2)
        inputs = ("young_c", "cohesion", "friction_deg", "tensile", "ground_young", "velocity", "incidence_deg",
                  "ks_kn")
        metadata = {"inputs": list(inputs), "input_ranges": {"ks_kn": [0.1, 0.45]}}
        seen: list = []

        def predict(self, batch, clamp=False):
            self.seen.append(batch.ks_kn)
            return super().predict(batch, clamp=clamp)

    cfg = exact_config()
    cfg.fragmentation.enabled = True
    with pytest.raises(RockfallInputError, match=r"\[fragmentation\] block material: .*ks_kn is an input of this model \(range \[0.1, 0.45\]\); it is "
                                                 r"not given"):
        _check_material(cfg.fragmentation, KsModel())
    cfg.fragmentation.ks_kn = 0.3
    _check_material(cfg.fragmentation, KsModel())
    model = KsModel()
    trace(plane_scene(a=10.0), cfg, [30.0, 30.0, 30.0], [0.0, 0.0, 0.0], model=model)
    assert model.seen and all(np.all(k == 0.3) for k in model.seen)

    class FixedModel(DoubleModel):                # trained at one K_s/K_n (Table 5-2: 0.15)
        metadata = {"fixed_inputs": {"ks_kn": 0.15}}
    with pytest.raises(RockfallInputError, match=r"ks_kn = 0.3: this model was trained at K_s/K_n = 0.15 only"):
        _check_material(cfg.fragmentation, FixedModel())
    cfg.fragmentation.ks_kn = 0.152
    _check_material(cfg.fragmentation, FixedModel())


def test_a_run_refuses_a_block_material_outside_the_model_before_tracing(tmp_path):
    import json
    from pathlib import Path
    from rockfall.config import FragmentationConfig
    from rockfall.demo import demo
    from rockfall.fragmentation_link import calibrated_material
    from rockfall.errors import RockfallInputError
    from rockfall.fragmentation_link import load_fragmentation
    root = Path(__file__).resolve().parents[2]
    sandstone = root / "calibration/results/dem-2/sandstone/result.json"
    nn = root / "fragmentation/models/v1/nn.joblib"
    mat = calibrated_material(sandstone)
    assert mat == {k: json.loads(sandstone.read_text())["micro_parameters"][k] for k in mat} and len(mat) == 5
    # the shipped 250-sphere model's box starts at T = 10 MPa: the calibrated sandstone (5.5 MPa) is refused, even
    # with clamp = true (impact conditions may be clamped, a material never)
    fc = FragmentationConfig(enabled=True, backend="module", model=str(nn), clamp=True, **mat)
    with pytest.raises(RockfallInputError, match=r"\[fragmentation\] block material: .*tensile = 5.46\d+e\+06 Pa "
                                                 r"outside the model's range \[1e\+07 Pa, "):
        load_fragmentation(fc)
    with pytest.raises(RockfallInputError, match=r"tensile = 5.46\d+e\+06 Pa outside"):     # the demo: before any run
        demo(tmp_path / "demo", model=nn, material=sandstone)
    assert not (tmp_path / "demo" / "without_fragmentation").exists()
    model, _ = load_fragmentation(FragmentationConfig(enabled=True, backend="module", model=str(nn), clamp=True))
    assert model is not None                                          # the scene's Table 6-1 material is inside
    with pytest.raises(RockfallInputError, match="--material: calibration result .* not found"):
        calibrated_material(tmp_path / "none.json")


def test_the_demo_asks_its_distributional_v2_model_about_the_calibrated_sandstone():
    """`make demo`'s model (Makefile MODEL) is database v2's distributional model, trained on 600-sphere blocks
    (the calibration's resolution), and takes the calibrated sandstone (DEMO_MATERIAL) as it is."""
    from pathlib import Path
    from rockfall.config import FragmentationConfig
    from rockfall.fragmentation_link import calibrated_material
    from rockfall.fragmentation_link import load_fragmentation
    root = Path(__file__).resolve().parents[2]
    model_path = root / makefile_var("MODEL")
    material = root / makefile_var("DEMO_MATERIAL")
    assert model_path == root / "fragmentation/models/v2/resample.joblib"
    fc = FragmentationConfig(enabled=True, backend="module", model=str(model_path), clamp=True,
                             **calibrated_material(material))
    model, _ = load_fragmentation(fc)                      # refuses a material outside the model's box
    assert model.distributional and "ks_kn" in model.inputs
    db = model.metadata["database"]        # the Sobol store and the Makefile's default adaptive batches
    batches = adapt_batches()
    assert db["files"] == ["v2_train.h5", *(f"v2_adaptive_{k}.h5" for k in batches)] and db["n_impacts"] >= 3000
    assert model.estimator.n_max_ == 600                    # the count's ceiling: the 600-sphere block


def test_the_bench_asks_the_model_about_the_material_it_is_given(tmp_path):
    """`rockfall bench --material`: the calibrated sandstone reaches the v2 model (without it the scene's
    material, which has no K_s/K_n, is refused by name); a row with every block broken says so."""
    from pathlib import Path
    from rockfall.bench import _scene, row, time_trace
    from rockfall.errors import RockfallInputError
    from rockfall.fragmentation_link import calibrated_material
    root = Path(__file__).resolve().parents[2]
    model = root / "fragmentation/models/v2/resample.joblib"
    paths = _scene(tmp_path)
    with pytest.raises(RockfallInputError, match="ks_kn is an input of this model"):
        time_trace(paths, 30, True, 1, False, model=model)
    r = time_trace(paths, 30, True, 1, False, model=model,
                   material=calibrated_material(root / "calibration/results/dem-2/sandstone/result.json"))
    assert r["trajectories"] > 30 and r["model_share"] > 0
    line = row("cmd", "case", r | {"runout_p50": np.nan, "runout_p95": np.nan})
    assert "– (all break)" in line and "nan" not in line
