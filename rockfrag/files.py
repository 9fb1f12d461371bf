"""Result files that a killed run never leaves half-written: written to a temporary file beside the target (a
unique name, so concurrent writers do not collide) and renamed over it."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def write_text_atomic(path: str | Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | Path, data, indent: int | None = 1) -> None:
    """`data` as JSON (`indent` as json.dumps; None: compact), newline-terminated.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_json_atomic(d / "a/b.json", {"n": 1}); (d / "a/b.json").read_text(), sorted(os.listdir(d / "a"))
    ('{\\n "n": 1\\n}\\n', ['b.json'])
    """
    write_text_atomic(path, json.dumps(data, indent=indent) + "\n")
