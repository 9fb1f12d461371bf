import numpy as np
import pytest

from calibration.fragment_fits import LAWS, cumulative_mass, fit_laws
from rockdem.lab import macro_properties, synthetic_pulse


def test_macro_properties_closed_form():
    # sigma = E eps (1 - eps / (2 eps_p)): peak E eps_p / 2 at eps_p; at half the peak
    # eps = eps_p (1 - 1/sqrt 2) and the tangent is E / sqrt 2.  Lateral strain 0.2 eps -> nu = 0.2.
    E, ep, s3 = 30e9, 0.008, 5e6
    eps = np.linspace(0, 1.3 * ep, 4001)
    q = E * eps * (1 - eps / (2 * ep))
    m = macro_properties(eps, 0.2 * eps, q + s3, sigma3=s3)
    assert m["young"] == pytest.approx(E / np.sqrt(2), rel=0.01)
    assert m["poisson"] == pytest.approx(0.2, abs=1e-9)
    assert m["peak_stress"] == pytest.approx(E * ep / 2 + s3, rel=1e-6)
    assert m["failure_strain"] == pytest.approx(ep, rel=1e-3)


def test_macro_properties_sparse_curve_uses_bracketing_points():
    m = macro_properties([0, 1e-3, 2e-3, 3e-3], [0, 2e-4, 4e-4, 6e-4], [0, 20e6, 40e6, 60e6])
    assert m["young"] == pytest.approx(20e9) and m["poisson"] == pytest.approx(0.2)


@pytest.mark.parametrize("law,params", [("exponential", (0.3,)), ("voronoi", (0.2,)), ("weibull", (0.4, 1.7))])
def test_fragment_law_fit_recovers_parameters(law, params):
    # fragments whose cumulative mass follows the law exactly: Q(s_i) at sizes s_i
    s = np.linspace(0.01, 1.0, 200)
    Q = LAWS[law](s, *params)
    Q = Q / Q[-1]                       # Q(1) = 1: all the mass is in fragments up to the largest
    mass = np.diff(np.r_[0.0, Q])
    fit = fit_laws(s, mass)[law]
    assert fit["s_c"] == pytest.approx(params[0], rel=0.1)
    if law == "weibull":
        assert fit["k"] == pytest.approx(params[1], rel=0.1)
    assert fit["rms"] < 0.02


def test_cumulative_mass_rejects_bad_input():
    with pytest.raises(ValueError):
        cumulative_mass([1.0], [1.0])
    s, q = cumulative_mass([2.0, 1.0, 4.0], [1.0, 1.0, 2.0])
    assert list(s) == [0.25, 0.5, 1.0] and list(q) == [0.25, 0.5, 1.0]


def test_synthetic_pulse_strain_rate():
    h = synthetic_pulse(strain_rate=53.4, length=13.1e-3)
    plateau = h[:, 0] > 60e-6
    rate = (h[plateau, 1] - h[plateau, 2]) / 13.1e-3
    assert rate == pytest.approx(np.full(rate.size, 53.4), rel=1e-6)


def test_yade_batch_table_columns_become_options(tmp_path, monkeypatch):
    pytest.importorskip("yade")
    from rockdem.lab import _parser, batch_argv
    table = tmp_path / "runs.table"
    table.write_text("confinement young_c fragments out\n5e6 30e9 1 a.json\n10e6 40e9 0 b.json\n")
    monkeypatch.setenv("YADE_BATCH", f"{table}:3")
    p = _parser("triaxial")
    a = p.parse_args(batch_argv(p, ["--seed", "3"]))
    assert (a.confinement, a.young_c, a.fragments, a.out, a.seed) == (10e6, 40e9, False, "b.json", 3)
    monkeypatch.delenv("YADE_BATCH")
    assert batch_argv(p, ["--out", "x"]) == ["--out", "x"]
