"""rockfrag.files: a result file is either the old one or the whole new one, never a torn write."""
from __future__ import annotations

import doctest
import json
import os
from pathlib import Path

import pytest

import rockfrag.files
from rockfrag.files import write_json_atomic


def test_docstring_example() -> None:
    assert doctest.testmod(rockfrag.files).failed == 0


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "result.json"
    write_json_atomic(target, {"n": 1})
    with pytest.raises(TypeError):
        write_json_atomic(target, {"n": object()})        # fails while serialising
    with monkeypatch.context() as m:
        m.setattr(rockfrag.files.os, "replace", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
        with pytest.raises(KeyboardInterrupt):               # interrupted after the temporary file is written
            write_json_atomic(target, {"n": 3})
    assert json.loads(target.read_text()) == {"n": 1} and os.listdir(tmp_path) == ["result.json"]
    write_json_atomic(target, {"n": 2}, indent=None)
    assert target.read_text() == '{"n": 2}\n'


def test_result_file_has_the_permissions_open_gives(tmp_path: Path) -> None:
    # mkstemp's temporary file is owner-only (0600): renamed over the target, results others could not read
    mask = os.umask(0o022)
    os.umask(mask)
    write_json_atomic(tmp_path / "result.json", {"n": 1})
    with open(tmp_path / "by_open.json", "w") as fh:
        fh.write("{}")
    mode = (tmp_path / "result.json").stat().st_mode & 0o777
    assert mode == (tmp_path / "by_open.json").stat().st_mode & 0o777 == 0o666 & ~mask
