"""Calibration on a structure's design (calibration.surrogate, calibration.on_design) without DEM: an analytic
stand-in scene whose dimensionless responses are exact quadratics of the design's coordinates."""
import json

import numpy as np
import pytest

from calibration import surrogate as sg
from calibration.__main__ import main
from calibration.on_design import run_on_design
from calibration.run import base_spec
from calibration.materials import load_material
from rockfrag.validation import InputError
from rockdem.packing import POROSITY

STRUCTURE = sg.Structure(1.2)


def _responses(micro: dict) -> dict:
    x = 2.0 * sg.unit_of(micro, STRUCTURE) - 1.0
    return {"u": np.exp(1.6 + 0.3 * x[0] + 0.1 * x[1]), "t": np.exp(-0.6 + 0.05 * x[0]), "a": 5.0 + 2.0 * x[1],
            "b": -3.0 + 0.5 * x[0], "nu": 0.25 - 0.1 * x[2], "e": np.exp(-0.4 + 0.3 * x[2])}


def stand_in(spec: dict) -> dict:
    """A bonded packing's homogeneous response: strengths × T, stiffness × E_c, shape from the micro-ratios."""
    r = _responses(spec)
    ucs = r["u"] * spec["tensile"]
    common = {"n_bonds": 2349, "n_particles": 600, "porosity": 0.441, "young": r["e"] * spec["young_c"],
              "poisson": r["nu"], "failure_strain": 0.003}
    if spec["scene"] in ("tension", "brazilian"):
        return {**common, "tensile_strength": r["t"] * spec["tensile"] * (1.3 if spec["scene"] == "brazilian" else 1)}
    if spec["scene"] == "senb":
        return {**common, "k_ic": 0.02 * spec["tensile"]}
    s = spec["confinement"] / ucs
    return {**common, "peak_stress": ucs * (1.0 + r["a"] * s + r["b"] * s * s), "confinement": spec["confinement"]}


@pytest.fixture(scope="module")
def design():
    return sg.make_design(stand_in, STRUCTURE, base_spec(load_material("granite")), report=lambda s: None)


def _reachable() -> sg.Target:
    """A material the stand-in reaches: its own response at a known point, E 40 GPa, UCS 150 MPa."""
    r = _responses(sg.micro_of(np.array([0.6, 0.5, 0.3]), STRUCTURE, young_c=1.0, tensile=1.0))
    ucs, s3 = 150e6, np.array([0.0, 5e6, 20e6])
    return sg.Target("stand-in", 40e9, r["nu"], s3, ucs * (1 + r["a"] * s3 / ucs + r["b"] * (s3 / ucs) ** 2),
                     ucs * r["t"] / r["u"], "test")


def test_design_fit_proposal_and_verification_on_an_exact_stand_in(design):
    structure, base, records = sg.read_design(design)
    assert structure == STRUCTURE and base["interaction_range"] == 1.2 and base["porosity"] == POROSITY
    assert len(records) == 16 and base["radius"] == pytest.approx(0.0697) and base["particles"] == 600
    assert max(sg.Surrogate(records, structure).rms.values()) < 1e-9        # the stand-in is exactly quadratic
    chain = sg.verify(stand_in, structure, base, records, _reachable())
    assert len(chain) == 1 and chain[0]["met"] and chain[0]["m"] < 0.05
    assert chain[0]["young"] == pytest.approx(40e9, rel=1e-3)


def test_an_unreachable_tensile_strength_is_reported_as_its_gap(design):
    structure, base, records = sg.read_design(design)
    tg = _reachable()
    tg.tensile /= 3.0                                    # UCS/σt three times the stand-in's
    chain = sg.verify(stand_in, structure, base, records, tg)
    assert len(chain) == sg.VERIFICATIONS and not any(c["met"] for c in chain)
    assert min(c["gaps"]["tensile"] for c in chain) > 0.15


def test_a_design_of_another_format_or_specimen_is_refused(design):
    with pytest.raises(InputError, match="not a calibration design"):
        sg.read_design(design["records"])
    base = dict(design["specimen"], interaction_range=1.5)
    with pytest.raises(InputError, match=r"interaction_range \(1.5 here, 1.2 in the design\)"):
        sg.check_specimen(design["specimen"], base)
    sg.check_specimen(design["specimen"], {k: v for k, v in design["specimen"].items()
                                           if k not in ("porosity", "radius_ratio")})   # the defaults


def test_run_on_design_writes_a_result_every_reader_takes(design, tmp_path):
    t = _reachable()
    mat = tmp_path / "standin.toml"
    src = (load_material("granite")["path"])
    text = open(src).read().split("[targets]")[1].split("[reference]")[1]
    mat.write_text(f'name = "standin"\n[targets]\nyoung = {t.young!r}\npoisson = {t.poisson!r}\n'
                   f'sigma3 = {t.sigma3.tolist()}\nsigma1 = {t.sigma1.tolist()}\ntensile_strength = {t.tensile!r}\n'
                   f'k_ic = 1.0e6\n[reference]' + text)
    (tmp_path / "d").mkdir()
    dfile = tmp_path / "d" / "design.json"
    dfile.write_text(json.dumps(design))
    res = run_on_design(str(mat), str(dfile), str(tmp_path / "out"), scene=stand_in)
    assert res["converged"] and res["optimiser"] == "design" and res["n_evaluations"] == 1
    saved = json.loads((tmp_path / "out" / "result_design.json").read_text())
    assert saved["micro_parameters"]["interaction_range"] == 1.2 and saved["scene"]["particles"] == 600
    cmp = saved["comparison"]
    assert cmp["tensile_strength"]["role"] == "target" and cmp["tensile_strength"]["met"]
    assert cmp["k_ic"]["role"] == "checked" and cmp["k_ic"]["simulated"] == pytest.approx(
        0.02 * saved["micro_parameters"]["tensile"])
    assert cmp["brazilian_strength"]["role"] == "reported" and cmp["brazilian_strength"]["target"] is None
    assert all(v is not None for v in saved["simulated"].values())
    assert (tmp_path / "out" / "calibration_design.png").is_file()


def test_design_options_are_range_checked(tmp_path, capsys):
    from rockfrag.cli import run_main
    assert run_main(lambda: main(["design", "--porosity", "0.6", "--out", str(tmp_path)]), "x") == 2
    assert "--porosity = 0.6: must be a number in [0.25, 0.5]" in capsys.readouterr().err


def test_unreadable_json_inputs_name_their_option(tmp_path):
    from calibration.dynamics import load_result
    from calibration.warm import load_previous
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"^--design = .*bad.json': not a readable design JSON \("):
        sg.read_design_file(bad)
    with pytest.raises(InputError, match=r"^warm_start = .*bad.json': not a readable result JSON \("):
        load_previous(bad)
    with pytest.raises(InputError, match=r"^result = .*bad.json': not a readable result JSON \("):
        load_result(bad)
    with pytest.raises(InputError, match="no such file"):
        sg.read_design_file(tmp_path / "missing.json")


def test_a_geometrically_similar_specimen_takes_the_design_and_is_the_one_verified(design):
    """Half the size at the same slenderness, particles and platen speed (and another density): accepted, and
    returned as the specimen to run; a different slenderness or platen speed is refused by name."""
    sp = design["specimen"]
    like = sg.similar_specimen(sp, 0.5 * sp["radius"], 2700.0)
    assert like["height"] == pytest.approx(0.5 * sp["height"]) and like["strain_rate"] == pytest.approx(
        2 * sp["strain_rate"]) and like["particles"] == sp["particles"]
    assert sg.check_specimen(sp, like) == like
    with pytest.raises(InputError, match=r"^the material's \[specimen\] or \[scene\] differs from the design's in .*height"):
        sg.check_specimen(sp, {**like, "height": 1.1 * like["height"]})
    with pytest.raises(InputError, match=r"strain_rate"):
        sg.check_specimen(sp, {**like, "strain_rate": sp["strain_rate"]})


def test_a_design_of_another_model_version_is_refused_by_name(design):
    made_by = {"simulator": "yade", "source": "dem-3", "yade": "2023.02a-1"}
    assert sg.read_design({**design, "made_by": made_by}, made_by=made_by)[0] == STRUCTURE
    assert sg.read_design(design, made_by=made_by)[0] == STRUCTURE        # made before designs recorded it
    with pytest.raises(InputError, match=r"^d: made by model version 'dem-2', this checkout's scenes are 'dem-3'"):
        sg.read_design({**design, "made_by": {**made_by, "source": "dem-2"}}, "d", made_by)
    class Cached:                                                          # a cached scene's maker is recorded
        cache = type("C", (), {"made_by": made_by})()
        def __call__(self, spec):
            return stand_in(spec)
    d = sg.make_design(Cached(), STRUCTURE, {k: v for k, v in design["specimen"].items()
                                             if k not in STRUCTURE.scene()}, report=lambda s: None)
    assert d["made_by"] == made_by
