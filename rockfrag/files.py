"""Result files that a killed run never leaves half-written: written to a temporary file beside the target (a
unique name, so concurrent writers do not collide) and renamed over it."""
from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_UMASK = os.umask(0o022)        # read once (os.umask can only read by setting), restored at once
os.umask(_UMASK)


@contextmanager
def replaced_atomically(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside `path` to write to (its name ends with `suffix`: np.savez wants ".npz"),
    renamed over `path` when the block ends without an exception, removed when it raises. The file gets the
    permissions open() would give it (mkstemp's are owner-only: results others on the machine could not read)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.fchmod(fd, 0o666 & ~_UMASK)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _fsync(path: str | Path) -> None:
    """Flush a file's data, or a directory's entries (a rename in it), to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_durably(tmp: str | Path, path: str | Path) -> None:
    """Rename a fully written `tmp` over `path` so that a power cut leaves the old file or the new one, whole:
    the data are flushed before the rename, the directory after it."""
    _fsync(tmp)
    os.replace(tmp, path)
    _fsync(Path(path).parent)


def write_text_atomic(path: str | Path, text: str) -> None:
    with replaced_atomically(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | Path, data, indent: int | None = 1) -> None:
    """`data` as JSON (`indent` as json.dumps; None: compact), newline-terminated.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_json_atomic(d / "a/b.json", {"n": 1}); (d / "a/b.json").read_text(), sorted(os.listdir(d / "a"))
    ('{\\n "n": 1\\n}\\n', ['b.json'])
    """
    write_text_atomic(path, json.dumps(data, indent=indent) + "\n")
