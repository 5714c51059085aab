"""Output families beyond the paper's harmonics: clamped quintic B-splines."""

import numpy as np
import pytest

import flexspace_rs as fs
from conftest import Y0, YF
from flexspace_rs.trajectory import rest_to_rest_constraints


def test_spline_trajectory_is_rest_to_rest_and_smooth():
    tr = fs.Trajectory.spline(Y0, YF, 10.0, 12)
    y, dy, ddy = tr.sample([0.0, 10.0])
    np.testing.assert_allclose(y, [Y0, YF], atol=1e-13)
    assert np.abs(dy).max() < 1e-12 and np.abs(ddy).max() < 1e-12
    t = np.linspace(0.5, 9.5, 7)
    h = 1e-5
    (yp, dyp, _), (ym, dym, _), (_, dy0, ddy0) = tr.sample(t + h), tr.sample(t - h), tr.sample(t)
    np.testing.assert_allclose((yp - ym) / (2 * h), dy0, atol=1e-8)
    np.testing.assert_allclose((dyp - dym) / (2 * h), ddy0, atol=1e-7)
    A, b = tr.constraints()
    np.testing.assert_allclose(A @ tr.coeffs.ravel(), b, atol=1e-15)


def test_spline_coefficients_are_checked():
    c = fs.Trajectory.spline(Y0, YF, 10.0, 9).coeffs.copy()
    c[1, 0] = 0.1
    with pytest.raises(fs.InvalidParameterError, match=r"coeffs\[1, 0\] must be 0"):
        fs.Trajectory(Y0, YF, 10.0, c, family="spline")
    with pytest.raises(fs.InvalidParameterError, match="n >= 7"):
        fs.Trajectory(Y0, YF, 10.0, np.zeros((6, 2)), family="spline")
    with pytest.raises(fs.InvalidParameterError, match="family"):
        fs.Trajectory(Y0, YF, 10.0, [[1.0, 1.0]], family="bezier")


def test_harmonic_constraints_are_the_column_sums():
    A, b = rest_to_rest_constraints("harmonic", 3)
    c = np.array([[0.2, 0.9], [0.5, 0.3], [0.3, -0.2]])
    np.testing.assert_allclose(A @ c.ravel(), b)


def test_spline_inverse_derivatives_and_output(robot):
    tr = fs.Trajectory.spline(Y0, YF, 11.0, 10)
    t = np.array([-0.8, 0.3, 4.0, 7.7, 10.9, 12.0])
    zd = robot.zero_dynamics((Y0 + YF) / 2)
    base = fs.stable_inverse(robot, tr, t=t, zero_dynamics=zd, derivatives=True)
    np.testing.assert_allclose(base.psi @ robot.output_matrix().T, base.y_d, atol=1e-13)
    # q is linear in c: the derivative columns rebuild it.
    np.testing.assert_allclose(base.dq_dc @ tr.coeffs.ravel(), base.q, atol=1e-13)
    # Central differences with h = 1e-4: truncation ~h^2 ~ 1e-8 relative, while
    # h = 1e-6 would be dominated by the span integrals' rounding (~1e-13 / h).
    h = 1e-4
    d = np.zeros_like(tr.coeffs)
    d[4, 0], d[5, 1] = h, -h
    p = fs.stable_inverse(robot, tr.with_coeffs(tr.coeffs + d), t=t, zero_dynamics=zd)
    m = fs.stable_inverse(robot, tr.with_coeffs(tr.coeffs - d), t=t, zero_dynamics=zd)
    for name, grad in (("q", base.dq_dc), ("v", base.dv_dc), ("u", base.du_dc)):
        np.testing.assert_allclose(grad @ (d.ravel() / h), (getattr(p, name) - getattr(m, name)) / (2 * h), rtol=1e-6, atol=1e-8)


def test_nonlinear_inverse_works_for_splines(robot):
    tr = fs.Trajectory.spline(Y0, YF, 14.0, 9)
    inv = fs.stable_inverse(robot, tr, method="nonlinear", nodes=2001)
    ff = fs.FeedforwardTorque(inv.t, inv.u, interpolation="cubic", breaks=(0.0, 14.0))
    sim = robot.simulate(inv.t, inv.psi[0], inv.dpsi[0], controller=ff, rtol=1e-11, atol=1e-13)
    assert np.abs(sim.y - inv.y_d).max() < 1e-5
    scale = np.abs(inv.q @ robot.stiffness_matrix()[5:, 5:]).max()
    assert inv.residual_q < 1e-10 * scale


def test_motion_time_limit_of_the_paper_case(robot):
    from flexspace_rs.limits import motion_time_limit

    zd = robot.zero_dynamics((Y0 + YF) / 2)
    lim = motion_time_limit(zd, Y0, YF, [0.06] * 4)
    assert lim.mode == 0 and 10.5 < lim.limit < 10.8  # q11 binds, about 10.6-10.7 s
    # Another route: the steady state of (8), qbar' = A qbar + B_z a, for a constant a = dy.
    g = -np.linalg.solve(zd.A, zd.B_z @ (YF - Y0))[:4]
    np.testing.assert_allclose(lim.static_gain, g, rtol=1e-10)
    # The paper's plan (about 12 s) respects it; the cycloid at the limit breaks q.
    tr = fs.Trajectory.cycloidal(Y0, YF, lim.limit, 1)
    assert np.abs(fs.stable_inverse(robot, tr, zero_dynamics=zd).q[:, 0]).max() > 0.06
