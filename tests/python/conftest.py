import os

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
