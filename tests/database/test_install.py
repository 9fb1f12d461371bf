"""The distribution: pyproject.toml installs the six packages (editable, into the Makefile's venv) so that they
import from any directory, with one version everywhere."""
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("rockdem", "database", "fragmentation", "rockfall", "calibration", "rockfrag")


def test_pyproject_declares_the_packages_and_the_fallback_version():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    from rockfrag import version
    assert meta["project"]["name"] == version.DIST_NAME == "rockfrag"
    assert meta["project"]["version"] == version._FALLBACK_VERSION == "0.3.0"
    include = meta["tool"]["setuptools"]["packages"]["find"]["include"]
    assert {p.rstrip("*") for p in include} == set(PACKAGES)
    assert "scenes/*.toml" in meta["tool"]["setuptools"]["package-data"]["rockfall"]


@pytest.mark.skipif(not (REPO / ".venv" / "bin" / "python").exists(), reason="needs `make setup`")
def test_packages_import_from_another_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = ("import importlib.metadata as m, " + ", ".join(PACKAGES) +
            "; print(m.version('rockfrag'), database.__file__)")
    out = subprocess.run([str(REPO / ".venv" / "bin" / "python"), "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    version, path = out.stdout.split()
    assert version == "0.3.0"
    assert Path(path).resolve() == (REPO / "database" / "__init__.py").resolve()   # editable: this checkout


def test_one_code_version_implementation():
    import rockdem
    import rockfrag
    from database import runner
    assert rockdem.code_version is rockfrag.code_version
    assert getattr(runner, "code_version", rockfrag.code_version) is rockfrag.code_version
