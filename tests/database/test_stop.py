"""A signal stops a sweep at a safe point; an impact being started while the sweep stops is killed too."""
import doctest
import os
import signal
import sys
import time

import pytest

from database import runner, stop


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_in_a_sweep_only_requests_the_stop_and_a_second_one_raises(signum):
    before = signal.getsignal(signum)
    with stop.deferred_interrupts():
        os.kill(os.getpid(), signum)
        time.sleep(0.01)                      # the handler runs in the main thread at the next bytecode
        assert stop.requested()
        with pytest.raises(KeyboardInterrupt):
            stop.check()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signum)      # the user insists: at once
            time.sleep(1)
    assert signal.getsignal(signum) is before and not stop.requested()
    stop.check()                              # outside a sweep no request is left over


def test_an_impact_started_while_the_sweep_stops_is_killed_at_once():
    sleeper = [sys.executable, "-c", "import time; time.sleep(30)"]
    runner.terminate_all()
    try:
        t0 = time.monotonic()
        rc, _, _, _ = runner._run(sleeper, ".", None)
        assert rc == -signal.SIGKILL and time.monotonic() - t0 < 10
    finally:
        runner.accept_impacts()
    rc, _, _, _ = runner._run([sys.executable, "-c", "pass"], ".", None)
    assert rc == 0


def test_impacts_get_the_parent_death_signal(tmp_path):
    """The impact dies with the runner thread (SIGKILL of the sweep included), set without a preexec_fn."""
    probe = ("import ctypes, sys; s = ctypes.c_int(); ctypes.CDLL(None).prctl(2, ctypes.byref(s)); "  # PR_GET_PDEATHSIG
             f"open({str(tmp_path / 'sig')!r}, 'w').write(str(s.value))")
    assert runner._run([sys.executable, "-c", probe], ".", None)[0] == 0
    assert int((tmp_path / "sig").read_text()) == signal.SIGKILL


def test_doctests():
    r = doctest.testmod(stop)
    assert r.attempted > 0 and r.failed == 0
