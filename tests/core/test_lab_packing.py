"""The packing's porosity and radius spread as options of the laboratory scenes (a structure choice, D-075)."""
import json

import pytest

from rockdem.lab import main
from rockdem.packing import POROSITY, RADIUS_RATIO, PackingSpec, make_packing

ARGV = ["--n-particles", "100", "--radius", "0.01", "--height", "0.02", "--young-c", "30e9", "--ks-kn", "0.2",
        "--cohesion", "40e6", "--friction-deg", "35", "--tensile", "10e6", "--interaction-range", "1.2",
        "--strain-rate", "100", "--dt-safety", "0.8"]


def test_ucs_scene_packs_with_the_given_porosity_and_radius_ratio(tmp_path):
    pytest.importorskip("yade")
    runs = {}
    for name, extra in (("default", []), ("loose wide", ["--porosity", "0.4", "--radius-ratio", "2.5"])):
        out = tmp_path / f"{name}.json"
        assert main("ucs", ARGV + extra + ["--out", str(out)]) == 0
        runs[name] = json.loads(out.read_text())
    for name, (por, ratio) in (("default", (POROSITY, RADIUS_RATIO)), ("loose wide", (0.4, 2.5))):
        pk = make_packing(PackingSpec("cylinder", 0.01, 0.02, 100, porosity=por, radius_ratio=ratio, seed=0))
        assert runs[name]["porosity"] == pytest.approx(pk.porosity, rel=1e-12)
        assert runs[name]["mean_radius"] == pytest.approx(pk.mean_radius, rel=1e-12)
    assert runs["loose wide"]["mean_radius"] < 0.97 * runs["default"]["mean_radius"]


@pytest.mark.parametrize("option, value", [("--radius-ratio", "0.5"), ("--porosity", "0.1")])
def test_packing_options_out_of_range_exit_2(tmp_path, capsys, option, value):
    pytest.importorskip("yade")
    assert main("ucs", ARGV + [option, value, "--out", str(tmp_path / "r.json")]) == 2
    assert option.lstrip("-").replace("-", "_") in capsys.readouterr().err
