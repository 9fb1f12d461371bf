"""Stopping a running sweep on SIGINT / SIGTERM at a point where stopping is safe.

An exception raised from a signal handler lands wherever the main thread happens to be: between acquiring and
releasing a future's lock inside concurrent.futures.wait, say, which then stays held, so the worker that
finishes that future blocks on it and the pool's shutdown waits for ever (the likely cause of a CI run whose
sweep did not stop within 20 s of SIGTERM; not reproduced here in 104 tries of the old code).
While a sweep waits for impacts, a signal therefore only records the request; the executor's wait loop looks
every POLL_S and raises KeyboardInterrupt there. A second signal raises at once (the user insists).

>>> with deferred_interrupts():
...     requested()
False
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

POLL_S = 0.2          # the longest a requested stop waits for the executor to look
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_requested = threading.Event()


def _handler(signum, frame):
    if _requested.is_set():
        raise KeyboardInterrupt
    _requested.set()


def requested() -> bool:
    """True once a stop has been asked for in the current sweep."""
    return _requested.is_set()


def check() -> None:
    """Raise KeyboardInterrupt if a stop was asked for: executors call it while they wait."""
    if _requested.is_set():
        raise KeyboardInterrupt


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """SIGINT / SIGTERM only request a stop inside the block (main thread; elsewhere the block changes nothing),
    the handlers that were installed before are restored after it."""
    _requested.clear()
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _requested.clear()
