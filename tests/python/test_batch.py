"""Batch entry points (Robot.simulate_many, flexspace_rs.stable_inverse_many)
equal the loop of single calls, and say what is wrong with bad batches."""

from __future__ import annotations

import numpy as np
import pytest

import flexspace_rs as fs

from conftest import Y0, YF


def _states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    psi = np.tile(robot.rest_state(Y0), (n, 1))
    psi[:, 5:] += rng.uniform(-0.03, 0.03, (n, robot.n_dof - 5))
    dpsi = np.zeros((n, robot.n_dof))
    dpsi[:, 3:5] = rng.uniform(-0.2, 0.2, (n, 2))
    return psi, dpsi


def test_simulate_many_equals_the_loop(robot):
    psi0, dpsi0 = _states(robot, 5)
    t = np.linspace(0.0, 1.5, 31)
    batch = robot.simulate_many(t, psi0, dpsi0)
    assert batch.psi.shape == (5, 31, robot.n_dof) and batch.u.shape == (5, 31, 2)
    assert batch.q.shape == (5, 31, 2 * robot.params.n_modes)
    for i in range(5):
        one = robot.simulate(t, psi0[i], dpsi0[i])
        for name in ("psi", "dpsi", "u", "y"):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(one, name))
        assert (batch.steps[i], batch.rejected[i], batch.evaluations[i]) == (one.steps, one.rejected, one.evaluations)


def test_simulate_many_with_one_controller_per_state_and_rk4(robot):
    psi0, dpsi0 = _states(robot, 3, seed=1)
    t = np.linspace(0.0, 1.0, 21)
    laws = [fs.FeedforwardTorque(t, np.column_stack([np.sin(k * t), np.cos(t)])) for k in (1.0, 2.0, 3.0)]
    pd = fs.JointPD(50.0, 10.0, t, np.tile(psi0[0, 3:5], (t.size, 1)), np.zeros((t.size, 2)))
    for controller in (laws, pd):
        batch = robot.simulate_many(t, psi0, dpsi0, controller=controller, method="rk4", step=0.01)
        for i in range(3):
            law = controller[i] if isinstance(controller, list) else controller
            one = robot.simulate(t, psi0[i], dpsi0[i], controller=law, method="rk4", step=0.01)
            np.testing.assert_array_equal(batch.psi[i], one.psi)
            np.testing.assert_array_equal(batch.u[i], one.u)


def test_simulate_many_refuses_bad_batches(robot):
    psi0, dpsi0 = _states(robot, 2)
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(fs.InvalidParameterError, match=r"psi0 must have shape \(n, 9\)"):
        robot.simulate_many(t, psi0[0], dpsi0)
    with pytest.raises(fs.InvalidParameterError, match=r"dpsi0 must have shape \(2, 9\)"):
        robot.simulate_many(t, psi0, dpsi0[:1])
    with pytest.raises(fs.InvalidParameterError, match="one per initial state"):
        robot.simulate_many(t, psi0, dpsi0, controller=[None, None, None])
    with pytest.raises(fs.InvalidParameterError, match="controller must be"):
        robot.simulate_many(t, psi0, dpsi0, controller=[None, "pd"])
    bad = psi0.copy()
    bad[1, 3] = np.nan
    with pytest.raises(fs.InvalidParameterError, match="finite"):
        robot.simulate_many(t, bad, dpsi0)


@pytest.mark.parametrize("derivatives", [False, True])
def test_stable_inverse_many_equals_the_loop(robot, derivatives):
    zd = fs.ZeroDynamics(robot, (Y0 + YF) / 2)
    c = np.array([[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
    trajs = [fs.Trajectory(tuple(Y0), tuple(YF), tf, c) for tf in (10.0, 12.24, 14.0)]
    trajs.append(fs.Trajectory.cycloidal(tuple(Y0), tuple(YF), 12.0, 3))
    t = np.linspace(-2.0, 16.0, 301)
    batch = fs.stable_inverse_many(robot, trajs, t, derivatives=derivatives, zero_dynamics=zd)
    assert len(batch) == 4 and batch.q.shape == (4, 301, 4) and batch.horizon.shape == (4, 2)
    for i, tr in enumerate(trajs):
        one = fs.stable_inverse(robot, tr, t=t, derivatives=derivatives, zero_dynamics=zd)
        got = batch[i]
        for name in ("y_d", "q", "dq", "ddq", "v", "dv", "theta", "psi", "u"):
            np.testing.assert_array_equal(getattr(got, name), getattr(one, name))
        assert got.horizon == one.horizon
        if derivatives:
            for name in ("dq_dc", "dv_dc", "ddv_dc", "du_dc"):
                np.testing.assert_array_equal(getattr(got, name), getattr(one, name))
        else:
            assert batch.du_dc is None


def test_stable_inverse_many_builds_each_zero_dynamics_and_a_common_grid(robot):
    trajs = [fs.Trajectory.cycloidal(tuple(Y0), tuple(YF), 12.0, 2),
             fs.Trajectory.cycloidal(tuple(Y0), tuple(Y0 + 0.5), 8.0, 2)]
    batch = fs.stable_inverse_many(robot, trajs, n_samples=401)
    assert batch.t.size == 401 and batch.zero_dynamics[0] is not batch.zero_dynamics[1]
    for i, tr in enumerate(trajs):
        one = fs.stable_inverse(robot, tr, t=batch.t)
        np.testing.assert_array_equal(batch.u[i], one.u)


def test_stable_inverse_many_refuses_bad_batches(robot):
    c3 = fs.Trajectory.cycloidal(tuple(Y0), tuple(YF), 12.0, 3)
    c2 = fs.Trajectory.cycloidal(tuple(Y0), tuple(YF), 12.0, 2)
    with pytest.raises(fs.InvalidParameterError, match="one family and coefficient shape"):
        fs.stable_inverse_many(robot, [c3, c2], [0.0])
    with pytest.raises(fs.InvalidParameterError, match="non-empty sequence"):
        fs.stable_inverse_many(robot, [], [0.0])
    with pytest.raises(fs.InvalidParameterError, match="another robot"):
        fs.stable_inverse_many(robot, [c3], [0.0], zero_dynamics=fs.Robot().zero_dynamics((0.0, 1.0)))


def test_the_batches_share_the_single_calls_options_and_defaults(robot):
    """simulate_many and stable_inverse_many take the options of simulate and
    stable_inverse's closed form by keyword, with the same defaults (the loop
    tests above leave them out), and no others."""
    psi0, dpsi0 = _states(robot, 2)
    t = np.linspace(0.0, 0.5, 11)
    c3 = fs.Trajectory.cycloidal(tuple(Y0), tuple(YF), 12.0, 3)
    for name in ("rtoll", "t0"):
        with pytest.raises(TypeError, match=rf"simulate_many\(\) got an unexpected keyword argument '{name}'"):
            robot.simulate_many(t, psi0, dpsi0, **{name: 1e-8})
    for name in ("method", "nodes", "torq"):
        with pytest.raises(TypeError, match=rf"stable_inverse_many\(\) got an unexpected keyword argument '{name}'"):
            fs.stable_inverse_many(robot, [c3], [0.0], **{name: "linear"})
    with pytest.raises(fs.InvalidParameterError, match="torque must be one of"):
        fs.stable_inverse_many(robot, [c3], [0.0], torque="cubic")
    batch = fs.stable_inverse_many(robot, [c3])
    one = fs.stable_inverse(robot, c3, t=batch.t)
    assert batch.t.size == 2001 and batch.du_dc is None and batch.torque == one.torque == "nonlinear"
    assert batch.zero_dynamics[0].y_ref == one.zero_dynamics.y_ref
    np.testing.assert_array_equal(batch.u[0], one.u)
    linear = fs.stable_inverse_many(robot, [c3], batch.t, torque="linear", linearize_at="start", derivatives=True)
    one = fs.stable_inverse(robot, c3, t=batch.t, torque="linear", linearize_at="start", derivatives=True)
    np.testing.assert_array_equal(linear.u[0], one.u)
    np.testing.assert_array_equal(linear.du_dc[0], one.du_dc)
