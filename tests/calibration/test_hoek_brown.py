import numpy as np
import pytest

from calibration.hoek_brown import envelope_points, fit_gsi, rock_mass, rock_mass_modulus

MPA = 1e6


def test_quartzite_rock_mass_by_hand():
    # §6.4.3: sigma_ci = 210 MPa, m_i = 20, GSI = 85.  By hand: s = exp(-15/9) = 0.188876,
    # sqrt(s) = 0.434598, m_b = 20 exp(-15/28) = 11.70502
    hb = rock_mass(210 * MPA, 20, 85)
    assert hb.s == pytest.approx(0.188876, rel=1e-5)
    assert hb.a == 0.5
    assert hb.m_b == pytest.approx(11.70502, rel=1e-5)
    # sigma_1(0) = 210 * 0.434598 = 91.266; sigma_1(1) = 1 + 210 sqrt(11.70412/210 + 0.188876) = 104.86;
    # sigma_1(5) = 5 + 210 sqrt(5*11.70412/210 + 0.188876) = 148.60 (the reference picked 91.2, 104, 148)
    pts = envelope_points(210 * MPA, 20, 85, [0.0, 1 * MPA, 5 * MPA])
    got = [p[1] / MPA for p in pts]
    assert got == pytest.approx([91.266, 104.86, 148.60], abs=0.01)


def test_modulus_eq_6_1_by_hand():
    # E_rm = 122 (0.02 + 1/(1 + exp((60 - 85)/11))) = 122 * 0.926593 = 113.044 GPa (reference: 113.0)
    assert rock_mass_modulus(122e9, 85, 0.0) / 1e9 == pytest.approx(113.044, abs=1e-3)
    # D = 1: 0.02 + 0.5/(1 + exp((75 - 85)/11)) = 0.02 + 0.5 * 0.712814 = 0.376407
    assert rock_mass_modulus(100e9, 85, 1.0) / 1e9 == pytest.approx(37.641, abs=1e-3)


def test_low_gsi_branch_eq_6_5():
    hb = rock_mass(100 * MPA, 10, 20)
    assert hb.s == 0.0 and hb.a == pytest.approx(0.65 - 0.1)
    # sigma_1(2 MPa) = 2 + 100 (m_b * 0.02)^0.55, m_b = 10 exp(-80/28) = 0.574326
    assert hb.sigma1(2 * MPA) / MPA == pytest.approx(2 + 100 * (0.574326 * 0.02) ** 0.55, rel=1e-5)


def test_bad_input_names_parameter():
    with pytest.raises(ValueError, match="GSI"):
        rock_mass(100 * MPA, 10, 120)
    with pytest.raises(ValueError, match="D"):
        rock_mass_modulus(50e9, 60, 1.5)


def test_sandstone_points_fit_gsi_92_not_85():
    # §6.2.2: sigma_ci = 97 MPa, m_i = 17, stated GSI = 85, points (0, 61.1) (1, 71.5) (2, 81.0) (5, 104.5)
    # (10, 136.5) MPa.  GSI = 85 gives a UCS of only 97 * 0.4346 = 42.2 MPa; the points fit GSI ~ 92.
    s3 = np.array([0, 1, 2, 5, 10]) * MPA
    s1 = np.array([61.1, 71.5, 81.0, 104.5, 136.5]) * MPA
    assert rock_mass(97 * MPA, 17, 85).ucs / MPA == pytest.approx(42.16, abs=0.01)
    g = fit_gsi(s3, s1, 97 * MPA, 17)
    assert 91.0 < g < 93.0
    hb = rock_mass(97 * MPA, 17, g)
    assert hb.s == pytest.approx(0.40, abs=0.03) and hb.m_b == pytest.approx(12.7, abs=0.2)
    # and the quartzite points (§6.4.3) are consistent with their stated GSI = 85
    gq = fit_gsi(np.array([0, 1, 2, 5]) * MPA, np.array([91.2, 104, 117, 148]) * MPA, 210 * MPA, 20)
    assert gq == pytest.approx(85, abs=0.5)
