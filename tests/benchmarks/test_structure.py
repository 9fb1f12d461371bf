"""The structure study (benchmarks/structure.py, D-075) without DEM: its σt targets and the choice rule (the
design's fit, proposal and verification: tests/calibration/test_surrogate.py)."""
import pytest

from benchmarks import structure as st


def test_materials_without_a_tensile_target_get_the_rule_s_values():
    tg = st.target("lac_du_bonnet")                     # UCS/σt 23
    assert tg.tensile == 9.3e6 and tg.tensile_source.startswith("Table 3-5")
    assert st.target("granite").tensile == pytest.approx(162.4e6 / 12)
    assert st.target("quartzite_mass").tensile == 3.39e6
    assert st.VARIANTS["R1.5"].scene()["interaction_range"] == 1.5 and st.VARIANTS["S1.2"].dims == 4


def test_the_choice_rule_gates_by_cost_then_counts_then_breaks_ties():
    rows = {"A": {"met": ["granite"], "targets_met": 20, "cost": 10.0},
            "B": {"met": ["granite", "sandstone", "marble_high"], "targets_met": 25, "cost": 16.0},   # over 1.5×
            "C": {"met": ["granite", "sandstone"], "targets_met": 22, "cost": 14.0},
            "D": {"met": ["granite", "lac_du_bonnet"], "targets_met": 21, "cost": 14.5},
            "E": {"met": ["granite", "lac_du_bonnet"], "targets_met": 21, "cost": 12.0}}
    assert st.choose(rows, baseline_cost=10.0) == "E"       # LdB beats more targets; then the cheaper
    assert st.choose({k: rows[k] for k in "ABC"}, baseline_cost=10.0) == "C"
    assert st.choose(rows, baseline_cost=10.0, gate=1.7) == "B"
    assert st.choose({"B": rows["B"]}, baseline_cost=10.0) is None
