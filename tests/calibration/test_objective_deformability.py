import numpy as np
import pytest

from calibration.deformability import REFERENCE_GRANITE, fit_deformability
from calibration.objective import envelope_misfit


def test_misfit_by_hand():
    # relative errors 0.1, -0.2, 0, 0 -> sqrt((0.01 + 0.04) / 4) = 0.111803
    assert envelope_misfit([100, 200, 50, 10], [90, 240, 50, 10]) == pytest.approx(0.1118034, rel=1e-6)
    assert envelope_misfit([162.4e6], [162.4e6]) == 0.0


def test_misfit_rejects_bad_input():
    with pytest.raises(ValueError, match="sigma1_sim"):
        envelope_misfit([1.0, 2.0], [1.0, np.nan])
    with pytest.raises(ValueError, match="sigma1_exp"):
        envelope_misfit([0.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError):
        envelope_misfit([1.0, 2.0], [1.0])


def _granite(ec, r):
    p, q = REFERENCE_GRANITE["p"], REFERENCE_GRANITE["q"]
    return ec * (p[0] + p[1] * r) / (1 + p[2] * r), (q[0] + q[1] * r) / (1 + q[2] * r)


def test_fit_recovers_reference_granite_and_solves_table_3_3():
    ec, r = np.meshgrid([10e9, 30e9, 60e9], [0.05, 0.1, 0.2, 0.4, 0.7, 1.0])
    e, nu = _granite(ec.ravel(), r.ravel())
    rng = np.random.default_rng(1)
    fit = fit_deformability(ec.ravel(), r.ravel(), e * (1 + 1e-4 * rng.standard_normal(e.size)), nu)
    assert fit.p == pytest.approx(REFERENCE_GRANITE["p"], rel=2e-2)
    assert fit.e_rel_rms < 1e-3 and fit.nu_abs_rms < 1e-6
    # Eqs. 3-7, 3-8 solved for E = 23.9 GPa, nu = 0.24.  By hand, Eq. 3-8: 0.344896 + 0.104448 r = 0.24 (1 + 3.732 r)
    # -> r = 0.104896 / 0.791232 = 0.13257; Eq. 3-7: E_c = 23.9 / (0.937 (0.794 + 2.589 r) / (1 + 1.380 r)) = 26.53 GPa.
    # The reference's Table 3-3 reads 0.098 and 27.2 GPa: by Eq. 3-8, K_s/K_n = 0.098 gives nu = 0.260, not 0.24
    # (Table 3-4 reports a simulated 0.25), i.e. its published pair does not solve its own equations.
    young_c, ks_kn = fit.solve(23.9e9, 0.24)
    assert ks_kn == pytest.approx(0.13257, abs=1e-3)
    assert young_c / 1e9 == pytest.approx(26.53, abs=0.05)
    e_chk, nu_chk = _granite(young_c, ks_kn)
    assert e_chk == pytest.approx(23.9e9, rel=1e-3) and nu_chk == pytest.approx(0.24, abs=1e-4)
    assert _granite(27.2e9, 0.098)[1] == pytest.approx(0.260, abs=1e-3)


def test_solve_outside_sweep_names_target():
    ec, r = np.meshgrid([10e9, 30e9], [0.1, 0.2, 0.4])
    e, nu = _granite(ec.ravel(), r.ravel())
    fit = fit_deformability(ec.ravel(), r.ravel(), e, nu)
    with pytest.raises(ValueError, match="Poisson"):
        fit.solve(20e9, 0.33)
