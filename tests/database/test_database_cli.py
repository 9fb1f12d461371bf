"""`python -m database`: exit codes that tell the truth, refused options naming their range, --version and
defaults in the help, one simulator version per store, progress that moves, yade-batch logs out of the tree."""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from database import read_frame as package_read_frame
from database.batch_table import table_text
from database.cli import main
from database.executors import CollectExecutor, LocalExecutor
from database.runner import ImpactCommand, impact_options
from database.spec import load_spec
from database.store import check_store, read_frame
from database.sweep import run_sweep
from database.versions import collected_version_problem
from rockfrag.model_version import MODEL_VERSION
from rockfrag.validation import InputError
from tests.database.conftest import FAKE_CMD, SMALL, TEST_SIMULATOR

REPO = Path(__file__).resolve().parents[2]
CMD = ImpactCommand.from_text(FAKE_CMD)
LEGACY_STORE = REPO / "database" / "data" / "reduced_grid_250.h5"


def _one_line_spec(small_spec, velocities=(40.0, 50.0), name="spec.json"):
    fixed = SMALL["fixed"] | {"tensile": 10e6, "ground_young": 20e9, "incidence_deg": 90.0}
    return small_spec(name, fixed=fixed, varied={"velocity": {"levels": list(velocities)}})


def test_timeout_with_impacts_not_done_exits_1_and_says_how_many(small_spec, tmp_path, monkeypatch, capsys):
    spec = _one_line_spec(small_spec, (20.0, 30.0, 40.0, 50.0, 60.0, 70.0))
    monkeypatch.setenv("FAKE_IMPACT_SLEEP", "3")
    rc = main(["run", str(spec), "--out", str(tmp_path / "t.h5"), "-j", "2", "--timeout", "0.5", "--quiet",
               "--impact-cmd", FAKE_CMD])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "0 of 6 impacts done, 6 failed, 0 missing" in err and "complete" not in out.replace("incomplete", "")
    monkeypatch.setenv("FAKE_IMPACT_SLEEP", "0")
    assert main(["run", str(spec), "--out", str(tmp_path / "t.h5"), "--retry-failed", "--quiet",
                 "--impact-cmd", FAKE_CMD]) == 0             # all done now: 0
    assert "6/6 points stored (6 ok, 0 failed, 0 missing; 6 run now) -- complete" in capsys.readouterr().out


def test_a_sweep_with_failed_points_exits_1(small_spec, tmp_path, capsys):
    spec = _one_line_spec(small_spec, (40.0, 150.0))            # the stand-in refuses 150 m/s
    assert main(["run", str(spec), "--out", str(tmp_path / "f.h5"), "--quiet", "--impact-cmd", FAKE_CMD]) == 1
    assert "1 of 2 impacts done, 1 failed, 0 missing" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["-j", "0"], "-j/--jobs = 0: must be an integer in [1, inf]"),
    (["--timeout", "0"], "--timeout = 0.0: must be a number in (0, inf] s"),
    (["--timeout", "nan"], "--timeout = nan: must be a number in (0, inf] s"),
    (["--checkpoint", "-1"], "--checkpoint = -1.0: must be a number in [0, inf) s"),
    (["--checkpoint", "nan"], "--checkpoint = nan: must be a number in [0, inf) s"),
    (["--impact-cmd", "no-such-impact-program -x"],
     "--impact-cmd: 'no-such-impact-program' is not a program on PATH or an executable file"),
])
def test_refused_options_exit_2_naming_the_range(small_spec, tmp_path, capsys, argv, message):
    spec = _one_line_spec(small_spec)
    rc = main(["run", str(spec), "--out", str(tmp_path / "x.h5"), "--quiet", "--impact-cmd", FAKE_CMD, *argv])
    assert rc == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_refused_specs_and_stores_exit_2(small_spec, tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    bad = small_spec("bad.json", seed={"policy": "fixed", "value": "1"})
    assert main(["run", str(bad), "--out", str(tmp_path / "x.h5"), "--quiet"]) == 2
    assert "seed.value = '1': must be an integer in [0, 2.14748e+09]" in capsys.readouterr().err
    assert main(["collect", str(_one_line_spec(small_spec)), "--results", str(tmp_path / "nowhere"),
                 "--out", str(tmp_path / "c.h5")]) == 2
    assert "--results = " in capsys.readouterr().err


def test_version_and_defaults_in_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert re.match(r"python -m database \(rockfrag 0\.3\.0\) code \S+ model \S+", text), text
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "(default: 60.0)" in help_text and "(default: 1)" in help_text and "(default: local)" in help_text


def test_one_simulator_version_per_store(small_spec, tmp_path):
    spec = load_spec(_one_line_spec(small_spec, (40.0, 50.0, 60.0)))
    db = tmp_path / "v.h5"
    run_sweep(spec, db, LocalExecutor(1), CMD, progress=False, simulator="aaaa1111")
    info = check_store(db)
    assert info.provenance.version == "aaaa1111" and info.provenance.versions == ("aaaa1111",)
    with pytest.raises(InputError, match="store holds results of model version aaaa1111; this checkout's "
                                         "is 'bbbb2222'.*--allow-mixed"):
        run_sweep(spec, db, LocalExecutor(1), CMD, progress=False, retry_failed=True, simulator="bbbb2222")
    with pytest.raises(InputError, match="uncommitted changes.*--allow-dirty"):
        run_sweep(load_spec(_one_line_spec(small_spec, name="s2.json")), tmp_path / "d.h5", LocalExecutor(1),
                  CMD, progress=False, simulator="cccc3333-dirty")
    assert not (tmp_path / "d.h5").exists()
    run_sweep(load_spec(_one_line_spec(small_spec, name="s2.json")), tmp_path / "d.h5", LocalExecutor(1), CMD,
              progress=False, simulator="cccc3333-dirty", allow_dirty=True)
    pv = check_store(tmp_path / "d.h5").provenance
    assert pv.version == "cccc3333-dirty" and pv.allow_dirty and not pv.allow_mixed     # recorded


def test_a_resumed_store_refuses_a_second_simulator_unless_told(small_spec, tmp_path):
    spec = load_spec(_one_line_spec(small_spec, (40.0, 50.0, 60.0)))
    db = tmp_path / "m.h5"
    run_sweep(spec, db, CollectExecutor(tmp_path), CMD, progress=False, simulator="aaaa1111")  # nothing yet
    results = tmp_path / "batch"
    results.mkdir()
    p = spec.points()[0]
    subprocess.run([*CMD.argv, *impact_options(p), "--out", str(results / "p0000000.json")], check=True)
    s = run_sweep(spec, db, CollectExecutor(results, allow_dirty=True), CMD, progress=False,
                  simulator="bbbb2222", allow_mixed=True)
    pv = check_store(db).provenance
    assert s.n_ok == 1 and pv.versions == ("aaaa1111", "bbbb2222") and pv.version == "mixed" and pv.allow_mixed


def test_collected_results_must_come_from_this_model_version(small_spec, tmp_path):
    spec = load_spec(_one_line_spec(small_spec, (40.0, 50.0, 60.0)))
    results = tmp_path / "batch"
    results.mkdir()
    for p, version in zip(spec.points(), (MODEL_VERSION, f"{MODEL_VERSION}-dirty", "dem-0")):
        f = results / f"p{p.index:07d}.json"
        subprocess.run([*CMD.argv, *impact_options(p), "--out", str(f)], check=True)
        f.write_text(json.dumps(json.loads(f.read_text()) | {"model_version": version}))
    s = run_sweep(spec, tmp_path / "c.h5", CollectExecutor(results), CMD, progress=False, simulator=MODEL_VERSION)
    assert s.n_ok == 1 and read_frame(tmp_path / "c.h5").index.tolist() == [0]
    assert any("uncommitted sources" in r for r in s.rejected)
    assert any("model version 'dem-0'" in r for r in s.rejected)


def test_collected_results_without_a_model_version_are_judged_by_their_sources():
    """Results of checkouts older than the declared version: their commit's simulator sources, hashed, must
    be a legacy hash of this model version (268b749: database v2's sources, dem-2; the first sources: none)."""
    def commit(rev: str) -> str | None:
        out = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                             capture_output=True, text=True)
        return out.stdout.strip()[:9] if out.returncode == 0 else None
    v2 = commit("268b749")
    if v2 is None:
        pytest.skip("needs this repository's history")
    assert f"are not model version '{MODEL_VERSION}'" in collected_version_problem(v2, False, False)
    first = subprocess.run(["git", "-C", str(REPO), "log", "--reverse", "--format=%h", "--", "rockdem"],
                           capture_output=True, text=True).stdout.split()[0]
    assert "whose simulator sources are not model version" in collected_version_problem(first, False, False)
    assert collected_version_problem(first, False, True) == ""
    assert "uncommitted or unknown" in collected_version_problem(f"{v2}-dirty", False, False)


def test_legacy_committed_store_is_read_and_said_to_be_old(tmp_path, capsys):
    if not LEGACY_STORE.exists():
        pytest.skip("no committed store")
    df = package_read_frame(LEGACY_STORE)                       # one documented call: database.read_frame
    assert len(df) == 192 and (df.status == "ok").all()
    assert main(["info", str(LEGACY_STORE)]) == 0
    out = capsys.readouterr().out
    assert "made by old code versions" in out and "per-row code versions:" in out
    assert main(["verify", str(LEGACY_STORE)]) == 0            # its bytes are the committed ones
    assert "every byte matches the sha256 recorded for this committed store" in capsys.readouterr().out
    other = tmp_path / "other.h5"                               # a store of that age made elsewhere
    other.write_bytes(LEGACY_STORE.read_bytes() + b"\0")
    assert main(["verify", str(other)]) == 1                    # no checksums, no manifest: cannot be verified
    out = capsys.readouterr().out
    assert "datasets have no checksum (format 1 store)" in out and "no integrity manifest" in out
    copy = tmp_path / "old.h5"
    shutil.copy(LEGACY_STORE, copy)
    spec = tmp_path / "spec.toml"
    import h5py
    with h5py.File(LEGACY_STORE) as f:
        spec.write_text(f.attrs["spec_text"])
    assert main(["run", str(spec), "--out", str(copy), "--quiet"]) == 2
    assert "old code versions" in capsys.readouterr().err and copy.read_bytes() == LEGACY_STORE.read_bytes()


def test_progress_moves_while_an_impact_runs(small_spec, tmp_path):
    # on a terminal (a pseudo-terminal here) the bar redraws every second; in a log file every minute
    # (test_sweep.py::test_progress_bar_redraws_every_second_on_a_terminal_and_every_minute_in_a_log)
    import pty
    spec = _one_line_spec(small_spec, (40.0, 50.0))
    env = os.environ | {"FAKE_IMPACT_SLEEP": "4"}
    t0 = time.monotonic()
    master, terminal = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "database", "run", str(spec), "--out", str(tmp_path / "p.h5"),
                             "-j", "2", "--impact-cmd", FAKE_CMD, "--allow-dirty"], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=terminal)
    os.close(terminal)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:                 # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    err = b"".join(chunks).decode(errors="replace")
    assert proc.wait(timeout=120) == 0, err
    assert time.monotonic() - t0 >= 4
    frames = [f for f in re.split(r"[\r\n]", err) if "0/2" in f]     # redraws before the impacts finished
    assert len(frames) >= 3, err


def test_yade_batch_logs_go_outside_the_source_tree(small_spec, tmp_path, capsys):
    spec_path = _one_line_spec(small_spec)
    spec = load_spec(spec_path)
    text = table_text(spec, tmp_path / "results")
    assert f"--log {shlex.quote(str(tmp_path / 'results' / 'logs' / '@.log'))}" in text
    assert main(["table", str(spec_path), "-o", str(tmp_path / "t.table"), "--results", str(tmp_path / "r"),
                 "--logs", str(tmp_path / "joblogs")]) == 0
    assert f"--log {shlex.quote(str(tmp_path / 'joblogs' / '@.log'))}" in capsys.readouterr().err
    assert (tmp_path / "joblogs").is_dir()
