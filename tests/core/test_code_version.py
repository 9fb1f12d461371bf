"""The recorded code version: a committed output (a calibration result, a store) that changes leaves the code
clean; a changed source makes it dirty."""
import subprocess
from pathlib import Path

from rockfrag.version import code_version


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                          check=True, capture_output=True, text=True).stdout.strip()


def test_outputs_leave_the_code_clean_and_sources_do_not(tmp_path):
    repo = tmp_path / "repo"
    for rel in ("calibration/results/granite/result.json", "calibration/run.py", "database/data/v.h5"):
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text("0\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "0")
    head = _git(repo, "rev-parse", "--short", "HEAD")
    assert code_version(repo) == head
    (repo / "calibration/results/granite/result.json").write_text("1\n")   # a pipeline's second result
    (repo / "database/data/v.h5").write_text("1\n")
    (repo / "notes.txt").write_text("untracked\n")
    assert code_version(repo) == head
    (repo / "calibration/run.py").write_text("1\n")
    assert code_version(repo) == head + "-dirty"
    assert code_version(tmp_path / "nowhere") == "unknown"
