"""The notched three-point-bend beam (K_Ic) and the Brazilian disc (rockdem/tensile.py): the LEFM formulas against
their published values, the elastic beam against beam theory and the notch's compliance against LEFM (test size:
400 particles, W about 6 particle diameters), and the scenes' command line."""
import json
import math

import pytest

from rockdem.params import Micro
from rockdem.tensile import beam_compliance, notch_compliance, senb_factor, senb_toughness

STRONG = Micro(young_c=30e9, ks_kn=0.2, cohesion=1e11, friction_deg=35.0, tensile=1e11, interaction_range=1.2)
DEPTH, THICKNESS = 0.02, 0.01


def test_senb_factor_and_toughness_formula():
    # ASTM E399 Table A3.1 (S/W = 4): f(a/W) = 2.29, 2.66, 3.14 at 0.45, 0.50, 0.55
    assert [round(senb_factor(a), 2) for a in (0.45, 0.5, 0.55)] == [2.29, 2.66, 3.14]
    # K = P S f / (B W^1.5): 1 kN on a 40 x 20 mm beam, a/W = 0.5
    assert senb_toughness(1e3, 0.04, 0.02, 0.5) == pytest.approx(1e3 * 0.16 / (0.02 * 0.04 ** 1.5) * 2.663, rel=1e-3)
    with pytest.raises(ValueError, match="notch_ratio"):
        senb_factor(1.0)


def test_notch_compliance_is_the_energy_release_rate_integrated():
    """dC/da = 2 B K²/(E P²): the derivative of ΔC(a) against K from the SE(B) formula."""
    young, a, h = 20e9, 0.5, 1e-4
    dc = (notch_compliance(young, DEPTH, THICKNESS, a + h) - notch_compliance(young, DEPTH, THICKNESS, a - h)) / (
        2 * h * DEPTH)
    k_per_load = senb_toughness(1.0, DEPTH, THICKNESS, a)
    assert dc == pytest.approx(2 * THICKNESS * k_per_load ** 2 / young, rel=1e-6)
    assert notch_compliance(young, DEPTH, THICKNESS, 0.0) == 0.0
    # a span-4W beam at ν = 0: bending S³/(48EI) plus Timoshenko shear S/(4κGA), G = E/2
    span, inertia = 4 * DEPTH, THICKNESS * DEPTH ** 3 / 12
    shear = span / (4 * (5 / 6) * (young / 2) * THICKNESS * DEPTH)
    assert beam_compliance(young, 0.0, DEPTH, THICKNESS) == pytest.approx(span ** 3 / (48 * young * inertia) + shear)


def test_elastic_beam_against_beam_theory_and_lefm():
    """Un-notched: the quasi-static stiffness against bending + Timoshenko shear with the E, ν of a UCS run at the
    same particle size (measured 0.96 of the closed form); a/W = 0.5: the compliance the notch adds against
    LEFM's (measured 0.72 here, 0.77-1.15 at 1,000 particles: the crack tip is a particle wide). Both packings
    aim at porosity 0.4, which this thin beam and the cylinder reach alike (0.46, 0.45); at the default target
    0.3 the beam stays at 0.48 while the cylinder reaches 0.43, and the stiffness ratio drops to 0.57."""
    LIKE = 0.4
    pytest.importorskip("yade")
    from rockdem.lab import Lab
    from rockdem.tensile import NotchedBeam
    k = {}
    for a in (0.0, 0.5):
        beam = NotchedBeam(STRONG, DEPTH, THICKNESS, 400, notch_ratio=a, porosity=LIKE)
        r = beam.bend(10.0, mode="incremental", increment=5e-5, max_deflection=1.5e-4, post_peak_drop=0.99)
        assert r.cracks == {"tensile": 0, "shear": 0} and r.stop_reason == "max_deflection"
        k[a] = r.stiffness
    # the UCS specimen at the beam's particle size: same particles per volume
    n = int(round(400 * math.pi * 0.01 ** 2 * 0.02 / (4.5 * DEPTH * DEPTH * THICKNESS)))
    u = Lab(STRONG, 0.01, 0.02, n, porosity=LIKE).compress(3.0, max_strain=2e-3, post_peak_drop=0.999, post_peak_strain=1.0)
    c0 = beam_compliance(u.young, u.poisson, DEPTH, THICKNESS)
    assert 1 / k[0.0] == pytest.approx(c0, rel=0.25)
    added = 1 / k[0.5] - 1 / k[0.0]
    assert 0.5 < added / notch_compliance(u.young, DEPTH, THICKNESS, 0.5) < 1.5


@pytest.mark.parametrize("kind, shape", [("senb", ["--depth", "0.02", "--thickness", "0.01", "--notch-ratio", "0.5"]),
                                         ("brazilian", ["--radius", "0.01", "--thickness", "0.01"])])
def test_fracture_scenes_break_from_the_tensile_side(tmp_path, kind, shape):
    pytest.importorskip("yade")
    from rockdem.lab import main
    from rockdem.results import lab_result_from_json
    out = tmp_path / f"{kind}.json"
    argv = ["--n-particles", "120" if kind == "brazilian" else "200", "--young-c", "30e9", "--ks-kn", "0.2",
            "--cohesion", "60e6", "--friction-deg", "40", "--tensile", "8e6", "--interaction-range", "1.2",
            "--strain-rate", "2" if kind == "senb" else "5", "--out", str(out), *shape]
    assert main(kind, argv) == 0
    r = json.loads(out.read_text())
    assert lab_result_from_json(r, kind).to_json() == r                  # the scene's JSON is its typed result
    assert r["stop_reason"] == "post_peak_drop" and r["cracks"]["tensile"] > r["cracks"]["shear"]
    if kind == "senb":
        assert r["k_ic"] == pytest.approx(senb_toughness(r["peak_load"], 0.02, 0.01, 0.5), rel=1e-12)
        assert r["k_ic"] > 0
    else:
        assert r["tensile_strength"] == pytest.approx(2 * r["peak_load"] / (math.pi * 0.02 * 0.01), rel=1e-12)
    assert main(kind, argv + ["--post-peak-drop", "1.5"]) == 2


def test_a_coarse_discs_load_swing_is_not_its_failure():
    """150 particles in a 139 mm disc at 0.2 /s (the D1.2 granite of the database resolution): the platen's
    first waves swing the load by more than 30 % before any bond breaks (it stopped there at 50 kPa, 0 cracks)."""
    pytest.importorskip("yade")
    from rockdem.params import Micro
    from rockdem.tensile import BrazilianDisc
    granite = Micro(young_c=27.79e9, ks_kn=0.6, cohesion=149.9e6, friction_deg=10.0, tensile=13.28e6,
                    density=2600.0, interaction_range=1.2)
    r = BrazilianDisc(granite, 0.0697, 0.0697, 150).compress(0.2)
    assert r.stop_reason == "post_peak_drop" and r.cracks["tensile"] > 0
    assert r.tensile_strength > 2e6
