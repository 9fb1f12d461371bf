"""Sweep specs: the shipped designs, seeded sampling, and validation errors that name the field."""
import json
from pathlib import Path

import numpy as np
import pytest

from database.spec import SpecError, load_spec, parse_spec
from tests.database.conftest import SMALL

SPECS = Path(__file__).resolve().parents[2] / "database" / "specs"
# Table 5-2 bounds (SI): E_c, c, phi, T, E_grd, V, theta
TABLE_5_2 = {"young_c": (5e9, 200e9), "cohesion": (50e6, 500e6), "friction_deg": (30, 80),
             "tensile": (10e6, 150e6), "ground_young": (0.1e9, 50e9), "velocity": (1, 60), "incidence_deg": (5, 90)}


def test_reference_grid_is_table_5_2():
    s = load_spec(SPECS / "table_5_2_full.toml")
    assert s.n_points == 3 ** 4 * 5 ** 3 == 10125
    x = s.varied_matrix()
    assert x.shape == (10125, 7)
    for j, ax in enumerate(s.axes):
        lo, hi = TABLE_5_2[ax.name]
        assert np.unique(x[:, j]).size == (3 if j < 4 else 5)
        assert x[:, j].min() == pytest.approx(lo) and x[:, j].max() == pytest.approx(hi)
    assert s.fixed == {"ks_kn": 0.15, "ground_poisson": 0.3, "block_radius": 0.1, "n_particles": 2500,
                       "density": 2600.0}
    assert len({tuple(r) for r in x}) == 10125     # every combination once


@pytest.mark.parametrize("reduced,offgrid", [("reduced_grid.toml", "offgrid_lhs40.toml"),
                                             ("reduced_grid_250.toml", "offgrid_lhs40_250.toml")])
def test_reduced_and_offgrid_cover_table_5_2_and_stay_apart(reduced, offgrid):
    red, off = load_spec(SPECS / reduced), load_spec(SPECS / offgrid)
    assert {a.name for a in red.axes} == {a.name for a in off.axes} == set(TABLE_5_2)
    assert off.n_points >= 40
    xr, xo = red.varied_matrix(), off.varied_matrix()
    for j, ax in enumerate(off.axes):
        lo, hi = TABLE_5_2[ax.name]
        assert lo <= xo[:, j].min() and xo[:, j].max() <= hi
        # space filling: each of 40 equal strata holds one sample (Latin hypercube)
        strata = np.floor((xo[:, j] - lo) / (hi - lo) * off.n_points).astype(int)
        assert sorted(strata) == list(range(off.n_points))
        # off-grid: no test value coincides with a training level
        assert not np.isin(xo[:, j], xr[:, j]).any()
    assert red.fixed == off.fixed and red.seed == off.seed


def test_space_filling_designs_are_seeded():
    d = json.loads(json.dumps(SMALL))
    d["design"] = {"kind": "sobol", "n_samples": 16, "seed": 7}
    d["varied"] = {k: {"low": v["levels"][0], "high": v["levels"][-1]} if "levels" in v else
                   {"low": v["low"], "high": v["high"]} for k, v in d["varied"].items()}
    d["varied"]["ground_young"]["scale"] = "log"
    a, b = parse_spec(d).varied_matrix(), parse_spec(d).varied_matrix()
    assert np.array_equal(a, b)
    d["design"]["seed"] = 8
    assert not np.array_equal(a, parse_spec(d).varied_matrix())
    eg = a[:, 1]
    assert eg.min() >= 1e9 and eg.max() <= 20e9


def test_seed_policy():
    d = json.loads(json.dumps(SMALL))
    assert {p.seed for p in parse_spec(d).points()} == {3}
    d["seed"] = {"policy": "per_point", "value": 100}
    assert [p.seed for p in parse_spec(d).points()] == list(range(100, 116))


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    if value is KeyError:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value


@pytest.mark.parametrize("path,value,field", [
    ("varied.velocity.high", -5.0, "varied.velocity.high"),
    ("varied.velocity.high", 20.0, "varied.velocity.high"),          # below low = 30
    ("varied.incidence_deg.levels", [30.0, 95.0], "varied.incidence_deg.levels[1]"),
    ("varied.tensile.levels", [1e6], "varied.tensile.levels"),
    ("varied.tensile.levels", [2e6, 1e6], "varied.tensile.levels"),
    ("varied.incidence_deg.levels", [0.0, 90.0], "varied.incidence_deg.levels[0]"),
    ("varied.velocity.n", 1, "varied.velocity.n"),
    ("varied.velocity.n", KeyError, "varied.velocity.n"),
    ("varied.velocty", {"levels": [1.0, 2.0]}, "varied.velocty"),
    ("fixed.ground_poisson", 0.5, "fixed.ground_poisson"),
    ("fixed.n_particles", 100.5, "fixed.n_particles"),
    ("fixed.density", KeyError, "fixed.density"),
    ("fixed.tensile", 1e6, "fixed.tensile"),                        # also varied
    ("design.kind", "random", "design.kind"),
    ("design.n_samples", 40, "design.n_samples"),                    # not used by a grid
    ("seed.policy", "random", "seed.policy"),
    ("seed.value", -1, "seed.value"),
    ("colour", "red", "colour"),
])
def test_validation_names_the_field(path, value, field):
    d = json.loads(json.dumps(SMALL))
    _set(d, path, value)
    with pytest.raises(SpecError) as e:
        parse_spec(d)
    assert str(e.value).startswith(field + ":") or str(e.value).startswith(field + " "), str(e.value)


def test_validation_of_sampled_designs():
    d = json.loads(json.dumps(SMALL)) | {"design": {"kind": "sobol", "n_samples": 40, "seed": 1}}
    with pytest.raises(SpecError, match=r"^design.n_samples: Sobol needs a power of 2"):
        parse_spec(d)
    d["design"] = {"kind": "lhs", "n_samples": 40, "seed": 1}
    with pytest.raises(SpecError, match=r"^varied.tensile.levels: explicit levels need design.kind = 'grid'"):
        parse_spec(d)


def test_range_message_gives_allowed_range(small_spec):
    d = json.loads(json.dumps(SMALL))
    d["fixed"]["friction_deg"] = 90.0
    with pytest.raises(SpecError, match=r"fixed.friction_deg = 90.0: must be a number in \[0, 90\) deg"):
        parse_spec(d)
    bad = small_spec("bad.toml")
    bad.write_text("name = 'x'\n[design\n")
    with pytest.raises(SpecError, match="bad.toml: not valid TOML"):
        load_spec(bad)


def parse_spec_text(text, _tmp):
    import tomllib
    return parse_spec(tomllib.loads(text), text)


def test_repeats_run_each_design_point_with_its_own_packing_seeds(tmp_path):
    """seed.repeats = 5: every Latin-hypercube point five times with distinct packing seeds (held-out sets)."""
    spec = load_spec(Path(__file__).resolve().parents[2] / "database/specs/v2_test.toml")
    pts = spec.points()
    assert spec.n_points == len(pts) == 200
    seeds = [p.seed for p in pts]
    assert len(set(seeds)) == 200 and min(seeds) >= 900000
    for i in range(0, 200, 5):
        group = pts[i:i + 5]
        assert all(p.values == group[0].values for p in group)
    assert pts[0].values != pts[5].values
    # a spec without repeats keeps its hash (stores made before repeats existed still resume)
    assert "repeats" not in parse_spec_text(
        'name = "t"\n[design]\nkind = "lhs"\nn_samples = 3\nseed = 1\n[seed]\npolicy = "per_point"\nvalue = 1\n'
        '[fixed]\nks_kn = 0.15\nground_poisson = 0.3\nblock_radius = 0.1\nn_particles = 10\ndensity = 2600.0\n'
        '[varied.young_c]\nlow = 5e9\nhigh = 2e11\n[varied.cohesion]\nlow = 5e7\nhigh = 5e8\n'
        '[varied.friction_deg]\nlow = 30\nhigh = 80\n[varied.tensile]\nlow = 1e7\nhigh = 1.5e8\n'
        '[varied.ground_young]\nlow = 1e8\nhigh = 5e10\n[varied.velocity]\nlow = 1\nhigh = 60\n'
        '[varied.incidence_deg]\nlow = 5\nhigh = 90\n', tmp_path).canonical()["seed"]
    with pytest.raises(SpecError, match="seed.repeats: needs seed.policy"):
        parse_spec_text('name = "t"\n[design]\nkind = "lhs"\nn_samples = 3\nseed = 1\n[seed]\npolicy = "fixed"\nvalue = 1\n'
                       'repeats = 2\n[varied.velocity]\nlow = 1\nhigh = 60\n', tmp_path)
