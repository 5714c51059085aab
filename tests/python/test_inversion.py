"""Zero dynamics and the closed-form stable inverse (MODEL.md Secs. 5-6)."""

import numpy as np
import pytest
from scipy.linalg import schur

import flexspace_rs as fs
from conftest import Y0, YF

TF_PAPER = 12.24
EPS_Q = 0.06


@pytest.fixture(scope="module")
def zd(robot):
    return robot.zero_dynamics((Y0 + YF) / 2)


def test_four_stable_four_unstable_also_undamped(robot):
    for zeta in (0.01, 0.0):
        r = fs.Robot(fs.RobotParams(zeta=zeta))
        for y in (Y0, (Y0 + YF) / 2, YF):
            z = r.zero_dynamics(y)
            assert (z.n_stable, z.n_unstable) == (4, 4)


def test_tangent_undamped_is_not_hyperbolic_and_says_which_eigenvalue():
    r = fs.Robot(fs.RobotParams(zeta=0.0, root_convention="tangent"))
    tr = fs.Trajectory.cycloidal(Y0, YF, 10.0)
    with pytest.raises(fs.NotHyperbolicError, match=r"eigenvalue .*i has \|Re\|"):
        fs.stable_inverse(r, tr)
    with pytest.raises(ArithmeticError):
        r.zero_dynamics(Y0)


def test_tangent_damped_is_minimum_phase():
    z = fs.Robot(fs.RobotParams(root_convention="tangent")).zero_dynamics(Y0)
    assert (z.n_stable, z.n_unstable) == (8, 0)


def test_invariant_subspaces_match_scipy_ordered_schur(zd):
    A = zd.A
    np.testing.assert_allclose(A @ zd.X_s, zd.X_s @ zd.J_s, atol=1e-10 * np.abs(A).max())
    np.testing.assert_allclose(A @ zd.X_u, zd.X_u @ zd.J_u, atol=1e-10 * np.abs(A).max())
    for sort, X in (("lhp", zd.X_s), ("rhp", zd.X_u)):
        T, Z, k = schur(A, output="real", sort=sort)
        Q = Z[:, :k]
        # Same subspace: equal orthogonal projectors.
        np.testing.assert_allclose(Q @ Q.T, X @ X.T, atol=1e-10)
    ev = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(np.sort_complex(zd.eigenvalues), ev, rtol=1e-10)


def test_zero_dynamics_matrices_follow_their_definitions(zd):
    Mv1inv = np.linalg.inv(zd.M_v1)
    np.testing.assert_allclose(zd.N, zd.M_q2 - zd.M_v2 @ Mv1inv @ zd.M_q1, atol=1e-12)
    np.testing.assert_allclose(zd.E, zd.M_y2 - zd.M_v2 @ Mv1inv @ zd.M_y1, atol=1e-12)
    nq = zd.N.shape[0]
    np.testing.assert_allclose(zd.A[nq:, :nq], -np.linalg.solve(zd.N, zd.M_q4), rtol=1e-12)
    np.testing.assert_allclose(zd.B_z[nq:], -np.linalg.solve(zd.N, zd.E), rtol=1e-12)
    X = np.hstack([zd.X_s, zd.X_u])
    np.testing.assert_allclose(np.vstack([zd.B_s, zd.B_u]), np.linalg.solve(X, zd.B_z), atol=1e-12)


def test_inverse_reproduces_the_output_and_the_linear_equations(robot, zd):
    tr = fs.Trajectory(Y0, YF, TF_PAPER, [[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
    inv = fs.stable_inverse(robot, tr, zero_dynamics=zd)
    D = robot.output_matrix()
    np.testing.assert_allclose(inv.psi @ D.T, inv.y_d, atol=1e-13)
    # All nine rows of M_ref psi'' + C psi' + K psi = B u, with the linear torque.
    lin = fs.stable_inverse(robot, tr, zero_dynamics=zd, torque="linear")
    res = lin.ddpsi @ zd.M_ref.T + lin.dpsi @ robot.damping_matrix().T + lin.psi @ robot.stiffness_matrix().T - lin.u @ robot.input_matrix().T
    assert np.abs(res).max() < 1e-11
    assert inv.horizon[0] < 0 and inv.horizon[1] > TF_PAPER
    assert inv.t[0] == pytest.approx(inv.horizon[0]) and inv.t[-1] == pytest.approx(inv.horizon[1])


def test_tails_decay_to_the_horizon_cut(robot, zd):
    tr = fs.Trajectory.cycloidal(Y0, YF, TF_PAPER, 3)
    inv = fs.stable_inverse(robot, tr, zero_dynamics=zd)
    peak = np.abs(inv.q).max()
    ends = fs.stable_inverse(robot, tr, t=[inv.horizon[0], inv.horizon[1]], zero_dynamics=zd)
    assert np.abs(ends.q).max() < 1e-6 * peak * 10
    assert np.abs(ends.dv[-1]).max() < 1e-6


def test_linear_model_driven_by_linear_torque_reproduces_the_plan(robot, zd):
    # Open loop from the pre-actuation start, on the linearized equations: the
    # only errors are the integrator's and the torque table's linear
    # interpolation (second order in the sample spacing).
    tr = fs.Trajectory.cycloidal(Y0, YF, TF_PAPER, 3)
    errs = []
    for n in (5001, 10001, 20001):
        inv = fs.stable_inverse(robot, tr, zero_dynamics=zd, torque="linear", n_samples=n)
        sim = robot.simulate(
            inv.t, inv.psi[0], inv.dpsi[0], controller=fs.FeedforwardTorque(inv.t, inv.u), linearize_at=zd.psi_ref, rtol=1e-11, atol=1e-13
        )
        errs.append((np.abs(sim.y - inv.y_d).max(), np.abs(sim.q - inv.q).max()))
    errs = np.array(errs)
    assert errs[-1, 0] < 1e-6 and errs[-1, 1] < 1e-6, errs
    assert np.all(errs[:-1] / errs[1:] > 3.0), errs  # ~4x per halving: interpolation, not a model gap


def test_nonlinear_robot_leaves_the_linear_plan_by_a_sizeable_part_of_the_bound(robot, zd):
    # MODEL.md Sec. 6: the centrifugal and Coriolis terms are of the order of the
    # elastic forces, so open loop the robot must leave q* by a sizeable fraction of
    # eps_q (more than 20%), while still following the tip within 2 degrees (the
    # torque is right to first order). Figures in the README.
    tr = fs.Trajectory.cycloidal(Y0, YF, TF_PAPER, 3)
    inv = fs.stable_inverse(robot, tr, zero_dynamics=zd, n_samples=20001)
    ff = fs.FeedforwardTorque(inv.t, inv.u)
    sim = robot.simulate(inv.t, inv.psi[0], inv.dpsi[0], controller=ff, rtol=1e-10, atol=1e-12)
    tip, dq = np.abs(sim.y - inv.y_d).max(), np.abs(sim.q - inv.q).max()
    assert 1e-3 < tip < np.radians(2.0), tip
    assert 0.2 * EPS_Q < dq < 1.5 * EPS_Q, dq
    # A light joint PD around theta* does not remove the gap: it is in q, not theta.
    pd = fs.JointPD(50.0, 100.0, inv.t, inv.theta, inv.dpsi[:, 3:5])
    sim = robot.simulate(inv.t, inv.psi[0], inv.dpsi[0], controller=ff + pd, rtol=1e-10, atol=1e-12)
    tip_pd, dq_pd = np.abs(sim.y - inv.y_d).max(), np.abs(sim.q - inv.q).max()
    assert tip_pd < np.radians(2.0) and 0.2 * EPS_Q < dq_pd < 1.5 * EPS_Q, (tip_pd, dq_pd)


def test_paper_case_numbers(robot, zd):
    # The cycloid at the paper's tf breaks the q bound (paper, Fig. 5), and its
    # L2 norms sit near Table 2's stable-inversion row (184.9e-3, 14.73).
    tr = fs.Trajectory.cycloidal(Y0, YF, TF_PAPER, 3)
    inv = fs.stable_inverse(robot, tr, zero_dynamics=zd, n_samples=40001)
    assert np.abs(inv.q[:, 0]).max() > EPS_Q
    dt = inv.t[1] - inv.t[0]
    l2 = lambda x: np.sqrt(np.trapezoid(np.sum(x**2, axis=1), dx=dt))  # noqa: E731
    assert l2(inv.q) == pytest.approx(184.9e-3, rel=0.02)
    assert l2(inv.u) == pytest.approx(14.73, rel=0.07)


def test_coefficient_derivatives_match_finite_differences(robot, zd):
    c0 = np.array([[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
    t = np.array([-1.0, 0.5, 4.0, 9.0, 12.0, 13.0])
    base = fs.stable_inverse(robot, fs.Trajectory(Y0, YF, 12.0, c0), t=t, zero_dynamics=zd, derivatives=True)
    h = 1e-6
    for i, k in [(0, 0), (1, 1), (2, 0)]:
        d = np.zeros_like(c0)
        d[i, k], d[(i + 1) % 3, k] = h, -h  # keep the column sum
        p = fs.stable_inverse(robot, fs.Trajectory(Y0, YF, 12.0, c0 + d), t=t, zero_dynamics=zd)
        m = fs.stable_inverse(robot, fs.Trajectory(Y0, YF, 12.0, c0 - d), t=t, zero_dynamics=zd)
        dflat = d.ravel() / h
        for name, grad in (("q", base.dq_dc), ("v", base.dv_dc), ("dv", base.ddv_dc), ("u", base.du_dc)):
            fd = (getattr(p, name) - getattr(m, name)) / (2 * h)
            np.testing.assert_allclose(grad @ dflat, fd, rtol=1e-6, atol=1e-8, err_msg=name)
    # q is exactly linear in c: the derivative columns rebuild it.
    np.testing.assert_allclose(base.dq_dc @ c0.ravel(), base.q, atol=1e-14)


def test_linearization_point_is_selectable(robot):
    tr = fs.Trajectory.cycloidal(Y0, YF, TF_PAPER)
    ends = {at: fs.stable_inverse(robot, tr, t=[30.0], linearize_at=at).v[0, 2] for at in ("start", "midpoint", "end")}
    # The final station angle -M_v1^-1 M_y1 dy depends on the reference, not on the trajectory.
    assert len({round(v, 6) for v in ends.values()}) == 3
    custom = fs.stable_inverse(robot, tr, t=[30.0], linearize_at=(Y0 + YF) / 2).v[0, 2]
    assert custom == pytest.approx(ends["midpoint"], abs=1e-15)
    assert abs(ends["midpoint"]) == pytest.approx(0.95 * 0.046, rel=0.01)


def test_trajectory_family(robot):
    tr = fs.Trajectory(Y0, YF, 10.0, [[0.7, 1.1], [0.3, -0.1]])
    y, dy, ddy = tr.sample([-1.0, 0.0, 10.0, 11.0])
    np.testing.assert_allclose(y[:2], [Y0, Y0], atol=1e-15)
    np.testing.assert_allclose(y[2:], [YF, YF], atol=1e-15)
    assert np.abs(dy).max() == 0 and np.abs(ddy).max() == 0
    with pytest.raises(fs.InvalidParameterError, match=r"coeffs\[:, 1\] must sum to 1"):
        fs.Trajectory(Y0, YF, 10.0, [[1.0, 0.5], [0.0, 0.4]])
    with pytest.raises(fs.InvalidParameterError, match="tf must be > 0"):
        fs.Trajectory(Y0, YF, 0.0, [[1.0, 1.0]])
    c = fs.Trajectory.cycloidal(Y0, YF, 3.0, 3).coeffs
    np.testing.assert_array_equal(c, [[1, 1], [0, 0], [0, 0]])
