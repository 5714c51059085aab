import os
import signal

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

import flexspace_rs as fs

DEG = np.pi / 180.0
Y0 = np.array([-45.0, 45.0]) * DEG
YF = np.array([40.0, 140.0]) * DEG


@pytest.fixture(scope="session")
def robot():
    return fs.Robot()


@pytest.fixture(scope="session")
def paper_y():
    return Y0.copy(), YF.copy()


@pytest.fixture
def no_hang():
    """A test that never ends (a batch of forked processes waiting forever)
    fails after 120 s instead of hanging the suite; a forked child does not
    inherit the alarm."""
    if not hasattr(signal, "SIGALRM"):  # Windows: no alarm
        yield
        return

    def expired(signum, frame):
        raise TimeoutError("the test did not end within 120 s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(120)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)
