"""Package and code versions recorded with every result (one implementation for all packages).

`code_version()` describes the whole checkout; `source_version(paths)` identifies only the sources that can
change a result (the DEM core for impacts), so a store can hold results of one simulator across commits that
touched other parts, and still refuse a second simulator or an uncommitted one.
"""
from __future__ import annotations

import hashlib
import subprocess
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DIST_NAME = "rockfrag"
_FALLBACK_VERSION = "0.3.0"     # keep equal to pyproject.toml's version
SIMULATOR_PATHS = ("rockdem", "yade_scripts")   # every source a DEM impact result depends on
#: committed outputs (calibration results, stores, models, figures): their changes leave the code clean, so that
#: the second result a pipeline writes is not recorded as made by uncommitted code
OUTPUT_PATHS = ("calibration/results", "database/data", "fragmentation/models", "docs/images")


def _package_version() -> str:
    try:
        return metadata.version(DIST_NAME)
    except metadata.PackageNotFoundError:
        return _FALLBACK_VERSION


__version__ = _package_version()


def _git(*args: str, root: Path = ROOT) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def code_version(root: Path = ROOT) -> str:
    """`git describe --always` of the checkout, '-dirty' appended when a tracked file outside OUTPUT_PATHS has
    uncommitted changes; 'unknown' outside a checkout."""
    rev = _git("describe", "--always", root=root)
    if rev is None:
        return "unknown"
    changed = _git("status", "--porcelain", "--untracked-files=no", "--", ".",
                   *(f":(exclude){p}" for p in OUTPUT_PATHS), root=root)
    return rev + ("-dirty" if changed else "")


def source_version(paths: tuple[str, ...] = SIMULATOR_PATHS, root: Path = ROOT) -> str:
    """Short hash of the committed trees of `paths` at HEAD, '-dirty' appended when any of them has
    uncommitted or untracked changes; 'unknown' outside a checkout.

    The hash changes only when a commit changes one of those files, whatever else changes.
    """
    listing = _git("ls-tree", "HEAD", "--", *paths, root=root)
    if listing is None or not listing:
        return "unknown"
    digest = hashlib.sha1(listing.encode()).hexdigest()[:12]
    status = _git("status", "--porcelain", "--untracked-files=normal", "--", *paths, root=root)
    return digest + ("-dirty" if status else "")


def repo_relative(path: str | Path) -> str:
    """How a result names a file it was made from: relative to the repository root when inside it (no machine's
    absolute paths in committed results), else absolute: one key for a file from any working directory."""
    p = Path(path).resolve()
    return p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else str(p)


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes, read in 1 MiB chunks: what a result records of the files it was made from."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_dirty(version: str) -> bool:
    """Whether a recorded version was made from uncommitted sources (or cannot be told)."""
    return version == "unknown" or version.endswith("-dirty")


def version_text(prog: str) -> str:
    """What every entry point's --version prints."""
    from .model_version import model_version
    return f"{prog} (rockfrag {__version__}) code {code_version()} model {model_version()}"
