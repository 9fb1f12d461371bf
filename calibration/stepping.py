"""Synchronous stepping for the lab scenes: `O.run(n, True)` as n calls of `O.step()`.

YADE's `O.run(n, wait=True)` starts the simulation thread and then polls for its end: measured here it
costs ~40 ms per call whatever n is, and the lab scenes (rockdem/lab.py) call it every 10-20 steps, so a
100-sphere triaxial test took 21.2 s, against 1.6 s stepped synchronously. `O.step()` runs the same
`moveToNextTimeStep` in the calling thread, so the results are bit-for-bit the same
(tests/calibration/test_twin.py checks it). Used by the in-process scene and, as the launcher
`yade -x calibration/stepping.py KIND ARGS`, by YadeScene.
"""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Iterator


class _SynchronousOmega:
    """Forwards everything to YADE's Omega except run(n, True), which steps n times in this thread."""

    def __init__(self, omega) -> None:
        object.__setattr__(self, "_omega", omega)

    def __getattr__(self, name: str):
        return getattr(self._omega, name)

    def __setattr__(self, name: str, value) -> None:
        setattr(self._omega, name, value)

    def run(self, n: int = -1, wait: bool = False) -> None:
        if not (wait and n > 0):
            return self._omega.run(n, wait)
        step = self._omega.step
        for _ in range(int(n)):
            step()


@contextlib.contextmanager
def synchronous_runs() -> Iterator[None]:
    """Within the block, `from yade import O` gives the synchronous proxy."""
    import yade
    saved = yade.O
    yade.O = _SynchronousOmega(saved)
    try:
        yield
    finally:
        yade.O = saved


def main(argv: list[str]) -> int:
    """yade -x calibration/stepping.py KIND ARGS...: yade_scripts/KIND.py's scene, stepped synchronously."""
    sys.path.insert(0, str(Path(sys.argv[0]).resolve().parents[1]))   # under yade -x, argv[0] is this file
    from rockdem.lab import main as scene
    with synchronous_runs():
        return scene(argv[0], argv[1:])


if __name__ == "__main__":
    rc = main(sys.argv[1:])
    if rc:
        sys.exit(rc)
