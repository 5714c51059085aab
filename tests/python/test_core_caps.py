"""Memory caps of the Rust core (issue 19, item 2): every entry point whose
output grows with its input estimates the size first and refuses past
``_core.MAX_OUTPUT_VALUES`` with an InvalidParameterError naming the argument,
the estimate and the cap, within a second and before allocating the output.
The shared constants come from ``_core`` (never copied by hand)."""

import time

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import _core
from conftest import Y0, YF

E = fs.InvalidParameterError
CAP = r"must be small enough for at most 268435456 output values \(2 GiB\)"


@pytest.fixture(scope="module")
def zd(robot):
    return robot.zero_dynamics((Y0 + YF) / 2)


def refused_quickly(call, match):
    start = time.perf_counter()
    with pytest.raises(E, match=match):
        call()
    assert time.perf_counter() - start < 1.0


def test_constants_come_from_the_core():
    assert _core.MAX_OUTPUT_VALUES == 2**28
    assert fs.inversion.MAX_NODES == _core.MAX_NODES == 1_000_000
    assert _core.MAX_RK4_STEPS == 2e6
    with pytest.raises(E, match=r"n_modes must be an integer in 1..6, got 7"):
        fs.RobotParams(n_modes=_core.MAX_MODES + 1)


def test_iteration_caps_are_the_same_in_the_wrapper_and_the_core(robot, zd):
    """The nonlinear inverse's and the simulation's caps are read from _core:
    one past each is refused, naming the argument and the cap, both by the
    public API and by the binding itself."""
    traj = fs.Trajectory.cycloidal(Y0, YF, 12.24)
    core_args = (zd._core, list(Y0), list(YF), 12.24, traj.coeffs, 64, 1e-8, 30, 4)
    # (name, its position in the binding's arguments, the accepted range)
    for name, i, lo, hi in [("nodes", 5, _core.MIN_NODES, _core.MAX_NODES),
                            ("max_iter", 7, 1, _core.MAX_ITERATIONS),
                            ("anderson", 8, 0, _core.MAX_ANDERSON)]:
        for bad in (lo - 1, hi + 1):
            match = rf"{name} must be an integer in {lo}\.\.=?{hi}, got {bad}"
            with pytest.raises(E, match=match):
                fs.stable_inverse(robot, traj, method="nonlinear", **{name: bad})
            args = list(core_args)
            args[i] = bad
            with pytest.raises(E, match=match):
                robot._core.nonlinear_stable_inverse(*args)
    rest = np.zeros(robot.n_dof)
    match = rf"max_steps must be an integer in 1\.\.=?{_core.MAX_STEPS}, got {_core.MAX_STEPS + 1}"
    with pytest.raises(E, match=match):
        robot.simulate([0.0, 1.0], rest, max_steps=_core.MAX_STEPS + 1)
    with pytest.raises(E, match=match):
        robot._core.simulate(np.array([0.0, 1.0]), rest, rest, [], "rk45", 1e-8, 1e-10, np.inf, None, _core.MAX_STEPS + 1)


def test_stable_inverse_at_too_many_times(robot, zd):
    traj = fs.Trajectory.cycloidal(Y0, YF, 12.24)
    t = np.linspace(-5.0, 20.0, 5_000_000)
    refused_quickly(
        lambda: fs.stable_inverse(robot, traj, t=t, zero_dynamics=zd),
        rf"t {CAP}, got 5000000 times of \d+ values each: [\d.]+e8 values \([\d.]+e0 GB\)",
    )


def test_stable_inverse_many_of_many_trajectories(robot, zd):
    trajs = [fs.Trajectory.cycloidal(Y0, YF, 12.0 + 0.001 * i) for i in range(1000)]
    t = np.linspace(-5.0, 20.0, 1_000_000)
    refused_quickly(
        lambda: fs.stable_inverse_many(robot, trajs, t=t, zero_dynamics=zd),
        rf"t {CAP}, got 1000 trajectories x 1000000 times",
    )


def test_simulate_many_of_many_states(robot):
    psi0 = np.zeros((1000, robot.n_dof))
    t = np.linspace(0.0, 10.0, 1_000_000)
    refused_quickly(lambda: robot.simulate_many(t, psi0), rf"t {CAP}, got 1000 states x 1000000 times")


def test_simulate_of_a_six_mode_robot_at_too_many_times():
    """7e6 times: the Python-side checks of the 56 MB input alone take about
    a second on a loaded machine, so the clock is on the core's refusal."""
    robot = fs.Robot(fs.RobotParams(n_modes=6))
    t = np.linspace(0.0, 10.0, 7_000_000)
    rest = np.zeros(robot.n_dof)
    match = rf"t {CAP}, got 7000000 times of 39 values each"
    with pytest.raises(E, match=match):
        robot.simulate(t, rest)
    refused_quickly(lambda: robot._core.simulate(t, rest, rest, [], "rk45", 1e-8, 1e-10, np.inf), match)


def test_nonlinear_inverse_with_zero_directions_keeps_the_time_axis(robot):
    """Issue 19 item 6: derivatives along no direction are (m, rows, 0), not (0, rows, 0)."""
    traj = fs.Trajectory.cycloidal(Y0, YF, 12.24)
    nc = traj.coeffs.size
    inv = fs.stable_inverse(robot, traj, method="nonlinear", nodes=400, directions=np.zeros((nc, 0)))
    m, nq = inv.q.shape
    assert m == inv.t.size > 0
    assert inv.dq_dc.shape == (m, nq, 0)
    assert inv.dv_dc.shape == inv.ddv_dc.shape == (m, 3, 0)
    assert inv.du_dc.shape == (m, 2, 0)
