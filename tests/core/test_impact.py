"""The DEM core's impact scene: energy balance, fragments, reproducibility, bad input."""
import json
import math
import os
import stat
import subprocess

import numpy as np
import pytest

from rockdem import ROOT
from rockdem.impact import ImpactParams, run_impact
from rockdem.packing import pack_sphere
from rockdem.results import ImpactResult
from rockdem.params import Micro
from rockdem.specimen import FractureDisc, Specimen
from rockfrag.yade import scene_command


def test_600_sphere_block_at_60_m_s_balances_energy():
    r = run_impact(ImpactParams(velocity=60, incidence_deg=90, ground_young=20e9, n_particles=600))
    assert r.balance_error <= 0.02
    assert r.n_fragments > 10                          # it breaks (Table 4-1)
    assert r.stop_reason.startswith("outputs_stable")
    assert r.stop_rule == "outputs" and r.seed == 0
    assert r.dt_safety == 0.25 and r.warnings == []
    fin = r.energy.final
    assert all(getattr(fin, k) >= 0 for k in ("kinetic", "strain", "friction", "damping", "cracking"))
    assert sum(f.mass for f in r.fragments) == pytest.approx(r.block_mass, rel=1e-12)


def test_intact_block_is_one_fragment_with_the_block_mass():
    spheres = pack_sphere(0.05, 100, seed=3)
    spec = Specimen.build(spheres, Micro())
    fr = spec.fragments()
    _, _, mass, _ = spec.particle_arrays()
    assert len(fr) == 1 and fr[0].n_particles == 100
    assert fr[0].mass == pytest.approx(mass.sum(), rel=1e-12)


def test_block_cut_by_a_full_fracture_separates_into_two():
    from yade import O
    spheres = pack_sphere(0.05, 100, seed=3)
    cut = FractureDisc(centre=(0, 0, 0), normal=(1, 0, 0), radius=0.06)   # 100 % persistent
    spec = Specimen.build(spheres, Micro(), fractures=[cut])
    for i in spec.ids:                                   # pull the halves apart
        b = O.bodies[int(i)]
        b.state.vel = (math.copysign(0.5, b.state.pos[0]), 0, 0)
    O.dt = 0.3 * spec.critical_time_step()
    O.run(300, True)
    fr = spec.fragments()
    assert len(fr) == 2
    assert sum(f.n_particles for f in fr) == 100
    assert spec.cracks() == {"tensile": 0, "shear": 0}   # nothing intact was broken


def test_same_seed_same_fragment_list():
    p = ImpactParams(velocity=60, n_particles=100, seed=7)
    a, b = run_impact(p), run_impact(p)
    assert a.n_fragments > 1
    assert json.dumps(a.to_json()["fragments"]) == json.dumps(b.to_json()["fragments"])
    assert a.energy.total == b.energy.total
    js = json.loads(json.dumps(a.to_json()))
    assert ImpactResult.from_json(js).to_json() == js                  # the scene's JSON is its typed result


@pytest.mark.parametrize("kw, name", [
    (dict(young_c=-1e9), "young_c"), (dict(incidence_deg=120), "incidence_deg"), (dict(porosity=1.2), "porosity"),
    (dict(interaction_range=2), "interaction_range"), (dict(ground_poisson=0.6), "ground_poisson"),
    (dict(friction_deg=95), "friction_deg"), (dict(velocity=0), "velocity"), (dict(dt_safety=1.5), "dt_safety"),
])
def test_bad_input_names_the_parameter_and_range(kw, name):
    with pytest.raises(ValueError, match=rf"^{name} = .*: must be a number in"):
        ImpactParams(**kw).validate()


def test_cli_refuses_bad_input_before_running(tmp_path):
    cmd = scene_command("impact", ["--young-c=-1e9", "--out", str(tmp_path / "r.json")])
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "impact.py: error: young_c = -1000000000.0: must be a number in (0, 1e+13] Pa" in p.stderr
    assert not (tmp_path / "r.json").exists()
    p = subprocess.run(cmd[:-3] + ["--particles", "2.5"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "n_particles = 2.5 must be a whole number" in p.stderr
    assert "--particles is deprecated; use --n-particles" in p.stderr          # the old spelling, for one release


def test_cli_checks_its_output_before_running_and_writes_through_a_symlink(tmp_path):
    cmd = scene_command("impact", ["--velocity", "20", "--n-particles", "30", "--seed", "3"])
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    (tmp_path / "folder").mkdir()
    for out, kind in ((tmp_path / "folder", "a directory"), (fifo, "a FIFO"), ("/dev/null", "a character device")):
        p = subprocess.run(cmd + ["--out", str(out)], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr             # was a traceback after the whole simulation
        assert f"impact.py: error: --out = '{out}': is {kind}; must be a regular file" in p.stderr
        assert "n_fragments" not in p.stdout                        # refused before the run
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    target = tmp_path / "target.json"
    target.write_text("old")
    (tmp_path / "link.json").symlink_to(target)
    p = subprocess.run(cmd + ["--out", str(tmp_path / "link.json")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "link.json").is_symlink() and json.loads(target.read_text())["n_particles"] == 30


@pytest.mark.parametrize("kw", [dict(ground_young=50e9), dict(ground_young=0.1e9),
                                dict(block_radius=0.005, velocity=30)],
                         ids=["60 m/s on 50 GPa", "soft ground", "tiny particles"])
def test_hard_cases_stay_stable_and_balanced(kw):
    r = run_impact(ImpactParams(**{"velocity": 60, "n_particles": 100, **kw}))
    assert r.dt < r.dt_critical
    assert r.balance_error < 0.03
    assert np.isfinite(r.energy.final.total)
    assert not r.stop_reason.startswith("time_cap")


def test_time_step_default_follows_the_resolution_and_a_poor_balance_is_reported():
    from rockdem.impact import default_dt_safety
    assert default_dt_safety(600) == 0.25 and default_dt_safety(1000) == 0.25 and default_dt_safety(2500) == 0.2
    # the looser packing of porosity 0.4: balance error 3.2 % here (the default packing keeps 1.4 %)
    r = run_impact(ImpactParams(velocity=60, n_particles=100, dt_safety=0.95, porosity=0.4))
    assert r.dt_safety == 0.95 and r.balance_error > 0.02
    assert len(r.warnings) == 1 and "energy balance error" in r.warnings[0] and "dt_safety 0.95" in r.warnings[0]


def test_the_unclosed_balance_of_an_open_fracture_names_its_cause(tmp_path):
    """An aperture keeps broken bonds as JCFpm contacts whose sliding friction YADE does not report (VALIDATION.md)."""
    from rockdem.fractures import pattern
    path = tmp_path / "x80_ap.json"
    path.write_text(json.dumps(pattern("X", 0.8, 0.1, 0.01)))
    r = run_impact(ImpactParams(velocity=30, n_particles=100, fractures=str(path), seed=1))    # 21 % here
    assert r.balance_error > 0.05
    assert len(r.warnings) == 1 and "neverErase" in r.warnings[0] and "dt_safety" not in r.warnings[0]


def test_energy_growth_stops_the_run_with_a_clear_message():
    from rockdem.impact import BlowUp
    with pytest.raises(BlowUp, match="total energy grew .* reduce dt_safety"):
        run_impact(ImpactParams(velocity=30, n_particles=50, blowup_tolerance=-0.5))


def test_a_ground_too_soft_to_stop_the_block_ends_the_run_naming_the_cause():
    from rockdem.impact import BlowUp
    with pytest.raises(BlowUp, match=r"ground is too soft .* deep .* more than the block's diameter"):
        run_impact(ImpactParams(velocity=30, n_particles=50, ground_young=1e3))


def hertz_penetration(mass: float, speed: float, radius: float, young: float, poisson: float) -> float:
    """Maximum penetration of a rigid sphere into an elastic half-space (Hertz): (15 m v² / (16 E* √R))^(2/5)."""
    e_star = young / (1.0 - poisson ** 2)
    return (15.0 * mass * speed ** 2 / (16.0 * e_star * math.sqrt(radius))) ** 0.4


def test_60_m_s_block_on_the_softest_ground_of_table_5_2_penetrates_as_a_half_space_would():
    """E_grd = 0.1 GPa: the block sinks several particle radii, wholly below z = 0 for its lowest particles."""
    r = run_impact(ImpactParams(velocity=60, n_particles=250, ground_young=0.1e9, seed=1))
    assert r.balance_error <= 0.02
    mean_r = r.packing["mean_radius"]
    assert r.max_penetration > 2 * mean_r
    hertz = hertz_penetration(r.block_mass, 60.0, 0.1, 0.1e9, 0.3)
    # independent Richart springs under the particles are a Winkler bed, stiffer than the continuum
    # half-space (measured 0.024 m at 600 spheres beside Hertz's 0.051 m): same order, not deeper
    assert 0.3 * hertz < r.max_penetration < 1.0 * hertz


def test_an_unbonded_particle_sets_no_time_step_limit():
    """A packing can leave a particle without bonds: it must not give a zero critical time step."""
    pair = np.array([[0, 0, 0, 0.01], [0.0195, 0, 0, 0.01], [1.0, 1.0, 1.0, 0.01]])
    dt_three = Specimen.build(pair, Micro()).critical_time_step()
    dt_two = Specimen.build(pair[:2], Micro()).critical_time_step()
    assert 0 < dt_three == dt_two


@pytest.mark.parametrize("kw, text", [
    (dict(seed=-1), r"^seed = -1: must be an integer in \[0, "),
    (dict(n_particles=1), r"^n_particles = 1: must be an integer in \[2, 200000\] particles"),
    (dict(n_particles=1e9), r"^n_particles = 1000000000.0: must be an integer in \[2, 200000\] particles"),
    (dict(stop_rule="fast"), r"^stop_rule = 'fast' is not one of outputs, strict"),
    (dict(free_flight="jump"), r"^free_flight = 'jump' is not one of auto, integrated, rigid"),
    (dict(free_flight="rigid", fractures="f.json"), r"^free_flight = 'rigid' needs a block at rest inside"),
])
def test_messages_name_the_option_and_one_range(kw, text):
    with pytest.raises(ValueError, match=text):
        ImpactParams(**kw).validate()


def test_weibull_disorder_is_seeded_with_the_given_mean():
    from rockdem.specimen import weibull_factors
    a = weibull_factors(np.random.default_rng(1), 3.0, 200000)
    b = weibull_factors(np.random.default_rng(1), 3.0, 200000)
    assert np.array_equal(a, b)
    assert a.mean() == pytest.approx(1.0, abs=0.01)
    # larger k = less disorder (Eq. 6-8)
    assert weibull_factors(np.random.default_rng(1), 10.0, 200000).std() < a.std()
    assert np.all(weibull_factors(np.random.default_rng(1), None, 5) == 1.0)


def test_fracture_pattern_cuts_the_bonds_across_its_planes(tmp_path):
    from rockdem.fractures import pattern
    discs = [FractureDisc(**d) for d in pattern("+", 1.0, 0.05)]
    spec = Specimen.build(pack_sphere(0.05, 100, seed=3), Micro(), fractures=discs)
    assert len(spec.fragments()) == 4                      # two full planes: four quarters
    from yade import O
    O.dt = 1e-9
    O.step()                                               # touching pairs come back as fracture contacts
    tans = {round(I.phys.tangensOfFrictionAngle, 12) for I in O.interactions
            if I.isReal and type(I.phys).__name__ == "FrictPhys"}
    assert tans == {round(math.tan(math.radians(20.0)), 12)}
    half = [FractureDisc(**d) for d in pattern("+", 0.5, 0.05)]
    spec = Specimen.build(pack_sphere(0.05, 100, seed=3), Micro(), fractures=half)
    assert len(spec.fragments()) == 1                      # 50 % persistence leaves the rim bonded


def test_yade_batch_table_drives_the_scene(tmp_path):
    out = tmp_path / "r.json"
    table = tmp_path / "t.table"
    table.write_text(f"description velocity particles seed out\nv20 20 30 3 '{out}'\n")   # an old column name
    subprocess.run(["yade-batch", "--job-threads=1", "-j", "1", "--log", str(tmp_path / "job.log"), str(table),
                    str(ROOT / "yade_scripts/impact.py")], cwd=tmp_path, capture_output=True, timeout=300)
    r = json.loads(out.read_text())
    assert (r["parameters"]["velocity"], r["n_particles"], r["seed"]) == (20, 30, 3)


def test_impact_with_tension_softening_balances_energy():
    r = run_impact(ImpactParams(velocity=60, n_particles=100, softening=1.0))
    assert r.softening["broken"] > 0
    assert r.cracks["tensile"] >= r.softening["broken"]
    assert r.balance_error <= 0.02


def test_run_steps_is_bit_identical_to_yade_run():
    """run_steps (O.step in this thread) against YADE's O.run(n, True): the same trajectory to the last bit."""
    from yade import O
    from rockdem.specimen import run_steps

    def final(stepper):
        spec = Specimen.build(pack_sphere(0.05, 100, seed=3), Micro(), velocity=(0, 0, -5))
        O.dt = 0.3 * spec.critical_time_step()
        stepper(200)
        return spec.particle_arrays()[:2]

    a = final(run_steps)
    b = final(lambda n: O.run(n, True))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_rigid_free_flight_gives_the_integrated_outputs():
    """The flight before any particle can reach the ground, run without the contact laws: the same steps and,
    for a block that does not break, the same outputs to rounding (the integrated flight's bonds carry rounding
    forces that move a slow velocity component by an ulp)."""
    p = dict(velocity=1.0, incidence_deg=5.0, n_particles=60, block_radius=0.04, seed=3)
    a = run_impact(ImpactParams(**p, free_flight="integrated"))
    b = run_impact(ImpactParams(**p))   # auto: rigid
    assert a.rigid_flight_steps == 0 and b.rigid_flight_steps > 0.3 * b.steps
    first = b.ground_contact["first"] / b.dt                 # the rigid steps end just before the first contact
    assert first - 3 < b.rigid_flight_steps < first
    assert (b.steps, b.n_fragments, b.cracks, b.ground_contact) == (a.steps, a.n_fragments, a.cracks, a.ground_contact)
    for fa, fb in zip(a.fragments, b.fragments):
        assert (fa.n_particles, fa.mass, fa.radius) == (fb.n_particles, fb.mass, fb.radius)
        assert fb.velocity == pytest.approx(fa.velocity, rel=0, abs=1e-9 * p["velocity"])
    for k in ("kinetic", "strain", "friction", "damping", "cracking", "total"):
        assert getattr(b.energy.final, k) == pytest.approx(getattr(a.energy.final, k), rel=0,
                                                           abs=1e-9 * a.energy.initial), k
