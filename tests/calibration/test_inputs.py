"""Calibration inputs: every refused input named with its range before anything runs, a cache that
cannot answer from another simulator or another bond law, --version, help with defaults, exit codes 0/1/2.
K_s/K_n held in a range, and the warm start from a previous material."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calibration.__main__ import main
from calibration.materials import load_material
from rockfrag.cli import run_main
from rockfrag.validation import InputError
from rockfrag.version import code_version

# names new with this change are imported inside the tests, so that on the old code each test fails on its
# own defect rather than all on an ImportError
PROG = "python -m calibration"
ROOT = Path(__file__).resolve().parents[2]
GRANITE = (ROOT / "calibration" / "materials" / "granite.toml").read_text()


def _material(tmp_path: Path, line: str, new: str) -> Path:
    """granite.toml with the first line matching the regular expression `line` replaced by `new`."""
    text, n = re.subn(line, new, GRANITE, count=1, flags=re.M)
    assert n == 1
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


def test_friction_bounds_above_90_refused(tmp_path):
    p = _material(tmp_path, r"^friction_deg = \[.*\]", "friction_deg = [10, 120]")
    with pytest.raises(InputError, match=r"\[strength\] friction_deg = 120: must be a number in \(0, 90\) deg"):
        load_material(p)
    p = _material(tmp_path, r"^friction_deg = \[.*\]", "friction_deg = [50.0, 40.0]")
    with pytest.raises(InputError, match="friction_deg.*lower bound above upper bound"):
        load_material(p)


def test_unknown_scene_key_refused(tmp_path):
    p = _material(tmp_path, r"^damping = .*", "dampin = 0.7")
    with pytest.raises(InputError, match=r"\[scene\]: unknown key 'dampin'; allowed: damping, strain_rate"):
        load_material(p)
    p = _material(tmp_path, r"^\[strength\]", "[strenght]\n[strength]")
    with pytest.raises(InputError, match="unknown key 'strenght'"):
        load_material(p)


def test_particles_string_names_the_field(tmp_path):
    p = _material(tmp_path, r"^particles = .*", 'particles = "many"')
    with pytest.raises(InputError, match=r"\[specimen\] particles = 'many': must be an integer in \[10, 100000\]"):
        load_material(p)


def test_target_values_name_the_field(tmp_path):
    p = _material(tmp_path, r"^sigma3 = .*", 'sigma3 = [0.0, "1 MPa", 2.0e6, 5.0e6]')
    with pytest.raises(InputError, match=r"\[targets\] sigma3 = '1 MPa'"):
        load_material(p)


@pytest.mark.parametrize("option, value", [("--max-evaluations", "0"), ("--workers", "0"), ("--workers", "-3"),
                                           ("--local-evaluations", "-1")])
def test_bad_run_options_exit_2_before_running(tmp_path, capsys, option, value):
    code = run_main(lambda: main(["run", "granite", "--out", str(tmp_path / "o"), "--simulator", "analytic",
                                  option, value]), PROG)
    assert code == 2
    name = option[2:].replace("-", "_")
    assert f"{name} = {value}: must be an integer in [" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()                    # refused before anything ran or was written


def test_sweep_size_rules_checked_before_any_simulation(tmp_path, monkeypatch):
    import calibration.simulator

    def never(*a, **k):
        raise AssertionError("a simulation ran before the input was checked")
    monkeypatch.setattr(calibration.simulator, "YadeScene", never)
    p = _material(tmp_path, r"^ks_kn = \[.*\]", "ks_kn = [0.1, 0.2, 0.1]")
    from calibration.run import run_material
    with pytest.raises(InputError, match=r"needs >= 3 distinct K_s/K_n values and >= 4 runs"):
        run_material(str(p), str(tmp_path / "o"), workers=1)
    p.write_text(re.sub(r"^ks_kn_range = .*\n", "", GRANITE, flags=re.M).replace(
        "[deformability]\n", "[deformability]\nks_kn_range = [0.01, 0.15]\n"))
    with pytest.raises(InputError, match="ks_kn_range.*inside the sweep's K_s/K_n span"):
        run_material(str(p), str(tmp_path / "o"), workers=1)


def test_cache_key_holds_the_simulator_and_its_sources(tmp_path):
    from calibration.cache import EvaluationCache
    spec = {"scene": "triaxial", "cohesion": 1e8, "confinement": 0.0}
    EvaluationCache(tmp_path, made_by={"simulator": "analytic", "source": "a"}).put(spec, {"peak_stress": 1.0})
    assert EvaluationCache(tmp_path, made_by={"simulator": "analytic", "source": "a"}).get(spec) == {"peak_stress": 1.0}
    assert EvaluationCache(tmp_path, made_by={"simulator": "yade", "source": "a"}).get(spec) is None
    assert EvaluationCache(tmp_path, made_by={"simulator": "analytic", "source": "b"}).get(spec) is None


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_scene_version_is_the_model_version_dirty_by_the_lab_sources(tmp_path):
    from calibration.simulator import LAB_SCENE_PATHS, scene_version
    from rockfrag.model_version import MODEL_VERSION
    repo = tmp_path / "repo"
    for rel in LAB_SCENE_PATHS + ("rockdem/impact.py", "rockdem/ground.py"):
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text(f"# {rel}\n")
    _git(repo, "init", "-q")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "0")
    v0 = scene_version("yade", repo)
    assert v0["simulator"] == "yade" and not v0["source"].endswith("dirty")
    (repo / "rockdem/impact.py").write_text("# a new impact scene\n")   # not a lab-scene source
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "impact")
    assert scene_version("yade", repo) == v0
    (repo / "rockdem/specimen.py").write_text("# another bond law\n")
    dirty = scene_version("yade", repo)["source"]
    assert "-dirty+" in dirty
    (repo / "rockdem/specimen.py").write_text("# yet another bond law\n")
    assert scene_version("yade", repo)["source"] not in (dirty, v0["source"])   # two edits never share
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "bond law")
    # committed: the declared model version again (a physics change bumps it by hand; the golden impacts
    # tell whether it did change)
    assert scene_version("yade", repo)["source"] == v0["source"] == MODEL_VERSION
    assert scene_version("analytic", repo)["simulator"] == "analytic"


def test_a_legacy_hash_warm_starts_only_its_model_version():
    """A result recorded with the lab sources' legacy hash is the maker it names (dem-2), not another version."""
    from rockfrag.model_version import MODEL_VERSION
    from calibration.simulator import same_maker
    made_by = {"simulator": "yade", "source": "dem-2", "yade": "2023.02a-1"}
    assert same_maker({**made_by, "source": "73f016007d1d"}, made_by)
    assert not same_maker({**made_by, "source": "73f016007d1d"}, {**made_by, "source": MODEL_VERSION})
    assert not same_maker({**made_by, "source": "0dc59e71c749"}, made_by)     # an older lab scene
    assert not same_maker(None, made_by)


def test_lab_scene_paths_cover_what_the_lab_imports():
    from calibration.simulator import LAB_SCENE_PATHS
    out = subprocess.run([sys.executable, "-c", "import sys, rockdem.lab; print('\\n'.join(m.__file__ for n, m in "
                          "sys.modules.items() if n.startswith('rockdem') and n != 'rockdem'))"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    used = {str(Path(f).resolve().relative_to(ROOT)) for f in out}
    assert used and used <= set(LAB_SCENE_PATHS), used - set(LAB_SCENE_PATHS)


def test_version_and_help_with_defaults():
    out = subprocess.run([sys.executable, "-m", "calibration", "--version"], cwd=ROOT, capture_output=True,
                         text=True)
    assert out.returncode == 0 and out.stdout.startswith(PROG) and f"code {code_version()}" in out.stdout
    from calibration.__main__ import parser
    run_help = parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "(default: yade)" in run_help and "(default: None)" in run_help


def test_exit_code_1_when_targets_missed_result_still_written(tmp_path, capsys):
    out = tmp_path / "o"
    code = run_main(lambda: main(["run", "granite", "--out", str(out), "--simulator", "analytic",
                                  "--max-evaluations", "1"]), PROG)
    assert code == 1 and "incomplete: granite" in capsys.readouterr().err
    res = json.loads((out / "result_optuna-tpe.json").read_text())
    assert res["converged"] is False and res["made_by"]["simulator"] == "analytic"
    code = run_main(lambda: main(["run", str(tmp_path / "missing.toml"), "--out", str(out)]), PROG)
    assert code == 2 and "missing.toml" in capsys.readouterr().err


def test_fixed_ks_kn_solves_e_only():
    from calibration.deformability import fit_deformability, refine_deformability
    r = np.array([0.05, 0.1, 0.2, 0.4, 0.8])
    e_ratio, nu = (0.25 + 2.4 * r) / (1 + 2.6 * r), (0.35 - 0.18 * r) / (1 + 2.8 * r)
    fit = fit_deformability(np.full(5, 10e9), r, 10e9 * e_ratio, nu)
    young_c, ks = fit.solve(24e9, 0.24, (0.15, 0.15))
    assert ks == 0.15 and float(fit.young(young_c, ks)) == pytest.approx(24e9, rel=1e-9)
    assert fit.solve(24e9, 0.24, (0.05, 0.4))[1] == pytest.approx(fit.solve(24e9, 0.24)[1], abs=1e-3)
    obs = [{"young_c": young_c, "ks_kn": 0.15, "young": 0.9 * 24e9, "poisson": 0.2}]
    young_c2, ks2 = refine_deformability(fit, obs, 24e9, 0.24, (0.15, 0.15))
    assert ks2 == 0.15 and young_c2 == pytest.approx(young_c / 0.9, rel=1e-6)


def test_warm_start_scales_previous_envelopes():
    from calibration.standin import standin_peak
    from calibration.strength import DEFAULT_BOUNDS
    from calibration.warm import strength_candidates
    s3_old, s3_new = [0.0, 1e6, 2e6, 5e6], [0.0, 5e6, 10e6]
    hist = [{"status": "ok", "cohesion": 120e6, "friction_deg": phi, "tensile": 30e6, "ks_kn": 0.15,
             "sigma1_sim": [standin_peak(120e6, phi, 30e6, s) for s in s3_old]} for phi in (30.0, 40.0)]
    prev = {"history": hist, "targets": {"sigma3": s3_old}, "micro_parameters": {"ks_kn": 0.15}}
    truth = (1.7 * 120e6, 40.0, 1.7 * 30e6)                   # the second envelope's strengths x 1.7
    target = [standin_peak(*truth, s) for s in s3_new]
    (x, f), (x2, f2) = strength_candidates([prev], s3_new, target, 0.15, DEFAULT_BOUNDS)
    assert f < 1e-9 and np.allclose(x, truth, rtol=1e-9) and f2 > 0.02
    # another K_s/K_n: those envelopes are used only when none matches
    assert len(strength_candidates([prev], s3_new, target, 0.3, DEFAULT_BOUNDS)) == 2


def test_reported_envelope_when_targets_are_missed():
    from calibration.run import choose_reported
    recs = [{"f": 0.03, "young": 30e9, "poisson": 0.24}, {"f": 0.06, "young": 24e9, "poisson": 0.30},
            {"f": 0.08, "young": 24e9, "poisson": 0.25}]
    assert choose_reported(recs, 24e9, 0.24, 0.05, 0.02)["f"] == 0.08          # E and nu met
    assert choose_reported(recs[:2], 24e9, 0.24, 0.05, 0.02)["f"] == 0.06      # E met, nu's gap reported
    assert choose_reported(recs[:1], 24e9, 0.24, 0.05, 0.02)["f"] == 0.03      # nothing met: lowest f


def test_failing_runs_of_another_code_version_set_the_first_ks_kn():
    """A result of another code version on the same scene gives no deformability fit, only its failing runs."""
    from calibration.deformability import fit_deformability, refine_deformability
    from calibration.warm import SCENE_KEYS, failing_runs, reusable_fit, same_scene
    scene = {k: 1 for k in SCENE_KEYS}
    prev = {"scene": dict(scene), "made_by": {"source": "old"},
            "deformability": {"fit": {"p": (1, 1, 1), "q": (1, 1, 1), "r_range": (0.05, 0.8), "e_rel_rms": 0,
                                      "nu_abs_rms": 0, "n_points": 5},
                              "rounds": [{"young_c": 40e9, "ks_kn": 0.15, "young": 24e9, "poisson": 0.29}]}}
    assert same_scene(prev, scene) and not same_scene(prev, dict(scene, particles=300))
    assert reusable_fit(prev, scene, {"source": "new"}) is None
    r = np.array([0.05, 0.1, 0.2, 0.4, 0.8])
    fit = fit_deformability(np.full(5, 10e9), r, 10e9 * (0.25 + 2.4 * r) / (1 + 2.6 * r),
                            (0.35 - 0.18 * r) / (1 + 2.8 * r))
    bare = fit.solve(24e9, 0.24, (0.1, 0.45))[1]
    # the failing run's nu lies above the sweep's: the earlier run's offset moves K_s/K_n up
    ks = refine_deformability(fit, failing_runs(prev), 24e9, 0.24, (0.1, 0.45))[1]
    assert ks > bare + 0.05


def test_summary_checks_a_material_against_the_database_box():
    from calibration.summary import database_box, outside_box
    box = database_box(Path(__file__).resolve().parents[2] / "database/specs/v2_train.toml")
    assert box["cohesion"] == (20e6, 500e6) and box["tensile"] == (4e6, 150e6) and box["ks_kn"] == (0.1, 0.45)
    mp = {"young_c": 89.7e9, "ks_kn": 0.45, "cohesion": 60.5e6, "friction_deg": 56.2, "tensile": 5.46e6}
    assert outside_box(mp, box) == []
    assert outside_box(dict(mp, tensile=3e6, ks_kn=0.5), box) == ["ks_kn", "tensile"]


def test_a_material_file_that_is_not_toml_is_refused_naming_it(tmp_path):
    from calibration.materials import load_material
    bad = tmp_path / "bad.toml"
    bad.write_text("[targets\nyoung = 1\n")
    with pytest.raises(InputError, match="material .*bad.toml.*not valid TOML"):
        load_material(bad)


def test_deformability_start_solves_the_fit_or_corrects_it_by_failing_runs():
    from types import SimpleNamespace
    from calibration.deformability import fit_deformability, refine_deformability
    from calibration.run import deformability_start
    r = np.array([0.05, 0.1, 0.2, 0.4, 0.8])
    fit = fit_deformability(np.full(5, 10e9), r, 10e9 * (0.25 + 2.4 * r) / (1 + 2.6 * r),
                            (0.35 - 0.18 * r) / (1 + 2.8 * r))
    mat = {"resolved_targets": SimpleNamespace(young=24e9, poisson=0.24),
           "deformability": {"ks_kn_range": [0.1, 0.45]}}
    bare = deformability_start(fit, [], mat)
    assert (bare["young_c"], bare["ks_kn"]) == fit.solve(24e9, 0.24, (0.1, 0.45))
    assert bare["predicted"]["young"] == pytest.approx(24e9, rel=1e-6)
    failing = [{"young_c": 40e9, "ks_kn": 0.15, "young": 24e9, "poisson": 0.29}]
    corrected = deformability_start(fit, failing, mat)
    assert (corrected["young_c"], corrected["ks_kn"]) == refine_deformability(fit, failing, 24e9, 0.24, (0.1, 0.45))
    assert corrected["ks_kn"] > bare["ks_kn"] + 0.05
    assert corrected["predicted"]["poisson"] == pytest.approx(float(fit.poisson(corrected["ks_kn"])))


def test_envelope_points_below_their_confinement_refused(tmp_path):
    p = _material(tmp_path, r"^sigma3 = .*", "sigma3 = [0.0, 1.0e6, 2.0e6, 500.0e6]")
    with pytest.raises(InputError, match=r"\[targets\] sigma1\[3\] = 2.087e\+08 Pa at sigma3\[3\] = 5e\+08 Pa: the "
                                         r"peak stress must exceed its confinement \(sigma1 > sigma3\)"):
        load_material(p)


@pytest.mark.parametrize("table, message", [
    ("mohr_coulomb = { ucs = 216e6, friction_deg = 95.0, sigma3 = [0.0, 5e6] }",
     r"\[targets\] mohr_coulomb friction_deg = 95.0: must be a number in \(0, 90\) deg"),
    ("mohr_coulomb = { friction_deg = 59.0, sigma3 = [0.0, 5e6] }",
     r"\[targets\] mohr_coulomb: missing required key 'ucs'"),
    ("hoek_brown = { sigma_ci = 210e6, m_i = 20.0, gsi = 150.0, e_i = 122e9, sigma3 = [0.0, 1e6] }",
     r"\[targets\] hoek_brown gsi = 150.0: must be a number in \[0, 100\]"),
    ("hoek_brown = { sigma_ci = 210e6, m_i = 20.0, gsi = 85.0, e_i = 122e9 }",
     r"\[targets\] hoek_brown: missing required key 'sigma3'"),
    ("hoek_brown_check = { sigma_ci = 97e6, m_i = 17.0, gsi = 85.0, e_i = 64.7e9, dd = 0 }",
     r"\[targets\] hoek_brown_check: unknown key 'dd'; allowed: sigma_ci, m_i, gsi, d, e_i"),
    ('tensile_strength = "strong"', r"\[targets\] tensile_strength = 'strong': must be a number in \(0, 1e\+10\) Pa"),
])
def test_envelope_tables_checked_naming_the_key(tmp_path, table, message):
    p = _material(tmp_path, r"^sigma1 = .*", "sigma1 = [162.4e6, 172.5e6, 186.7e6, 208.7e6]\n" + table)
    if table.startswith("tensile_strength"):                 # replaces granite's own
        p.write_text(re.sub(r"^tensile_strength = [0-9].*\n", "", p.read_text(), count=1, flags=re.M))
    if table.startswith(("mohr", "hoek_brown =")):          # the envelope replaces the points
        p.write_text(re.sub(r"^sigma[13] = .*\n", "", p.read_text(), flags=re.M))
    with pytest.raises(InputError, match=message):
        load_material(p)


def test_packing_porosity_and_radius_ratio_travel_from_the_material_to_the_scene(tmp_path):
    from calibration.run import base_spec
    from calibration.simulator import YadeScene
    plain = base_spec(load_material(_material(tmp_path, r"^porosity = .*\n", "")))
    assert "porosity" not in plain and "radius_ratio" not in plain          # cache keys of older results hold
    spec = base_spec(load_material(_material(tmp_path, r"^porosity = .*", "porosity = 0.35\nradius_ratio = 2.5")))
    assert spec["porosity"] == 0.35 and spec["radius_ratio"] == 2.5
    cmd = YadeScene().command(spec, "r.json")
    assert cmd[cmd.index("--porosity") + 1] == "0.35" and cmd[cmd.index("--radius-ratio") + 1] == "2.5"
    with pytest.raises(InputError, match=r"\[specimen\] radius_ratio = 0.5"):
        load_material(_material(tmp_path, r"^seed = .*", "seed = 0\nradius_ratio = 0.5"))
