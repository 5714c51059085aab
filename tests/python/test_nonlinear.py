"""Nonlinear stable inversion (issue: beyond the paper): the exact bounded
solution of the full nonlinear zero dynamics, and what it changes."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import flexspace_rs as fs
from conftest import Y0, YF

TF = 12.24


@pytest.fixture(scope="module")
def cycloid():
    return fs.Trajectory.cycloidal(Y0, YF, TF, 3)


@pytest.fixture(scope="module")
def nonlinear(robot, cycloid):
    return fs.stable_inverse(robot, cycloid, method="nonlinear", nodes=2001)


def replay(robot, inv, cubic=True):
    """The nonlinear robot driven open loop by inv.u from the pre-actuation start."""
    kw = dict(interpolation="cubic", breaks=(0.0, inv.trajectory.tf)) if cubic else {}
    ff = fs.FeedforwardTorque(inv.t, inv.u, **kw)
    return robot.simulate(inv.t, inv.psi[0], inv.dpsi[0], controller=ff, rtol=1e-11, atol=1e-13)


def test_converges_and_satisfies_every_unactuated_row(nonlinear, robot):
    assert nonlinear.method == "nonlinear" and 1 <= nonlinear.iterations < 30
    # The v and q rows of (1) hold at every node; the output is exact.
    scale = np.abs(nonlinear.q @ robot.stiffness_matrix()[5:, 5:]).max()
    assert nonlinear.residual_q < 1e-10 * scale and nonlinear.residual_v < 1e-10 * scale
    for k in range(0, nonlinear.t.size, 97):
        f = robot.inverse_dynamics(nonlinear.psi[k], nonlinear.dpsi[k], nonlinear.ddpsi[k])
        assert np.abs(f[[0, 1, 2, 5, 6, 7, 8]]).max() < 1e-9 * scale
        np.testing.assert_allclose(f[3:5], nonlinear.u[k], atol=1e-12)
    np.testing.assert_allclose(nonlinear.psi @ robot.output_matrix().T, nonlinear.y_d, atol=1e-13)


def test_the_nonlinear_robot_follows_the_nonlinear_inverse_to_1e_6(robot, cycloid, nonlinear):
    sim = replay(robot, nonlinear)
    tip = np.abs(sim.y - nonlinear.y_d).max()
    assert tip < 1e-6, tip
    assert np.abs(sim.q - nonlinear.q).max() < 1e-6
    assert np.abs(sim.v - nonlinear.v).max() < 1e-6
    # The paper's (linear) inverse on the same robot misses by four orders more.
    lin = fs.stable_inverse(robot, cycloid, n_samples=2001)
    tip_lin = np.abs(replay(robot, lin).y - lin.y_d).max()
    assert tip_lin > 1e3 * tip and tip_lin > 1e-3, (tip_lin, tip)


def test_station_is_exact_momentum_and_centre_of_mass(robot, nonlinear):
    c0 = robot.center_of_mass(robot.rest_state(Y0))
    for k in range(0, nonlinear.t.size, 50):
        p, d = nonlinear.psi[k], nonlinear.dpsi[k]
        assert np.abs(robot.linear_momentum(p, d)).max() < 1e-9
        assert abs(robot.angular_momentum(p, d)) < 1e-9
        assert np.abs(robot.center_of_mass(p) - c0).max() < 1e-9
    # The station ends where MODEL.md Sec. 1 says momentum conservation puts it.
    x0, y0, th0 = nonlinear.v[-1]
    assert (round(x0, 4), round(y0, 4), round(th0, 4)) == (0.0331, 0.0111, -0.0435)


def test_result_does_not_depend_on_the_linearization_point(robot, cycloid, nonlinear):
    ref = CubicSpline(nonlinear.t, nonlinear.q)
    s = np.linspace(0.0, TF, 301)
    for at in ("start", "end"):
        other = fs.stable_inverse(robot, cycloid, method="nonlinear", nodes=2001, linearize_at=at)
        np.testing.assert_allclose(CubicSpline(other.t, other.q)(s), ref(s), atol=1e-7)
        np.testing.assert_allclose(other.u[-1], nonlinear.u[-1], atol=1e-6)


def test_nonlinear_correction_vanishes_like_the_square_of_the_amplitude(robot):
    mid = (Y0 + YF) / 2
    zd = robot.zero_dynamics(mid)
    amps, gaps, sizes = [0.4, 0.2, 0.1, 0.05], [], []
    for a in amps:
        tr = fs.Trajectory.cycloidal(mid - a * (YF - Y0) / 2, mid + a * (YF - Y0) / 2, TF, 3)
        nl = fs.stable_inverse(robot, tr, method="nonlinear", nodes=1201, zero_dynamics=zd)
        lin = fs.stable_inverse(robot, tr, t=nl.t, zero_dynamics=zd)
        gaps.append(np.abs(nl.q - lin.q).max())
        sizes.append(np.abs(lin.q).max())
    slope = np.polyfit(np.log(amps), np.log(gaps), 1)[0]
    assert 1.8 < slope < 2.2, slope
    assert np.polyfit(np.log(amps), np.log(sizes), 1)[0] == pytest.approx(1.0, abs=0.02)


def test_error_falls_like_nodes_to_the_minus_four(robot, cycloid):
    errs = []
    for n in (801, 1601):
        inv = fs.stable_inverse(robot, cycloid, method="nonlinear", nodes=n)
        errs.append(np.abs(replay(robot, inv).y - inv.y_d).max())
    assert errs[0] / errs[1] > 10, errs


def test_warm_start_and_plain_picard(robot, cycloid, nonlinear):
    near = cycloid.with_coeffs([[0.95, 0.95], [0.05, 0.05], [0.0, 0.0]])
    cold = fs.stable_inverse(robot, near, method="nonlinear", nodes=2001)
    warm = fs.stable_inverse(robot, near, method="nonlinear", nodes=2001, warm_start=nonlinear.warm_start())
    assert warm.iterations <= cold.iterations
    np.testing.assert_allclose(warm.q, cold.q, atol=1e-9)
    picard = fs.stable_inverse(robot, near, method="nonlinear", nodes=2001, anderson=0)
    assert picard.iterations >= warm.iterations
    np.testing.assert_allclose(picard.q, cold.q, atol=1e-9)


def test_non_convergence_is_a_clear_error(robot, cycloid):
    with pytest.raises(fs.ConvergenceError, match=r"relative residual .* after 1 iterations"):
        fs.stable_inverse(robot, cycloid, method="nonlinear", max_iter=1)
    with pytest.raises(fs.InvalidParameterError, match="nodes=N instead of t"):
        fs.stable_inverse(robot, cycloid, method="nonlinear", t=[0.0, 1.0])
    with pytest.raises(fs.InvalidParameterError, match="warm_start"):
        fs.stable_inverse(robot, cycloid, method="nonlinear", warm_start=(np.zeros((5, 4)), np.zeros(5)))


@pytest.mark.parametrize("tf", [0.5, 3.0])
def test_a_diverging_iteration_stops_with_a_clear_error_not_a_hang(robot, tf):
    # Far too fast for the nonlinear zero dynamics: the iteration diverges; it
    # must say so promptly (an SVD of an infinite history used to loop forever).
    tr = fs.Trajectory.cycloidal(Y0, YF, tf, 3)
    with pytest.raises(fs.ConvergenceError, match="diverged"):
        fs.stable_inverse(robot, tr, method="nonlinear", nodes=1201)


def test_derivatives_are_the_tangent_of_the_fixed_point(robot):
    """derivatives=True: every coefficient's exact tangent, against central
    differences of converged solves (their own noise ~1e-13 / h)."""
    traj = fs.Trajectory.spline(Y0, YF, 11.5, 8)
    inv = fs.stable_inverse(robot, traj, method="nonlinear", nodes=601, tol=1e-13, derivatives=True)
    assert inv.dq_dc.shape == (inv.t.size, inv.q.shape[1], traj.coeffs.size) and inv.tangent_iterations > 0
    h = 1e-5
    for j in (7, 8):  # free entries c[3, 1] and c[4, 0]
        d = np.zeros(traj.coeffs.size)
        d[j] = h
        up, down = (
            fs.stable_inverse(robot, traj.with_coeffs(traj.coeffs + s * d.reshape(-1, 2)), method="nonlinear", nodes=601, tol=1e-13)
            for s in (1.0, -1.0)
        )
        for name, dname in (("q", "dq_dc"), ("v", "dv_dc"), ("dv", "ddv_dc"), ("u", "du_dc")):
            fd = (getattr(up, name) - getattr(down, name)) / (2 * h)
            err = np.abs(getattr(inv, dname)[..., j] - fd).max() / np.abs(fd).max()
            assert err < 1e-6, (j, name, err)
    # Along given directions: the same tangent, projected.
    D = np.zeros((traj.coeffs.size, 2))
    D[7, 0], D[8, 1] = 1.0, 1.0
    along = fs.stable_inverse(robot, traj, method="nonlinear", nodes=601, tol=1e-13, directions=D, warm_start=inv.warm_start())
    np.testing.assert_allclose(along.du_dc, inv.du_dc[..., [7, 8]], rtol=0, atol=1e-7 * np.abs(inv.du_dc).max())


def test_directions_are_checked(robot, cycloid):
    with pytest.raises(fs.InvalidParameterError, match=r"directions must have shape \(6, n\)"):
        fs.stable_inverse(robot, cycloid, method="nonlinear", directions=np.zeros((5, 2)))
    with pytest.raises(fs.InvalidParameterError, match="directions must be finite"):
        fs.stable_inverse(robot, cycloid, method="nonlinear", directions=np.full((6, 1), np.nan))
    with pytest.raises(fs.InvalidParameterError, match="directions is for method='nonlinear'"):
        fs.stable_inverse(robot, cycloid, directions=np.eye(6))


def test_the_repeated_solver_iterates_as_far_down_as_stable_inverse(robot):
    """NonlinearSolver's node inputs (the family's columns applied to the step
    from the coefficients it was made with) are as consistent as
    stable_inverse's direct ones: both reach a relative residual of 1e-14 at
    those coefficients and 0.1 away (taken about zero coefficients, the
    columns' cancellation left a floor of ~1e-13)."""
    from flexspace_rs.inversion import NonlinearSolver

    traj = fs.Trajectory.spline(Y0, YF, 11.5, 8)
    kw = dict(nodes=601, tol=1e-14, max_iter=60)
    solver = NonlinearSolver(robot, traj, **kw)
    step = np.zeros_like(traj.coeffs)
    step[3:-3] = 0.1 * np.array([[1.0, -0.5]])
    for tr in (traj, traj.with_coeffs(traj.coeffs + step)):
        got = solver.solve(tr)
        ref = fs.stable_inverse(robot, tr, method="nonlinear", **kw)
        for name in ("q", "v", "u"):
            a, b = getattr(got, name), getattr(ref, name)
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), name


def test_the_repeated_solver_starts_from_its_tangents_prediction(robot):
    """After a solve with directions, a solve without a warm start begins at
    that solve's state moved along its state tangents: first order, so the
    starting residual falls ~4x when the step halves (it is the step's
    square), the chord takes fewer steps than from the base's state, and
    the solution is stable_inverse's."""
    from flexspace_rs.inversion import NonlinearSolver
    from flexspace_rs.planning.nonlinear_provider import constraint_free_directions

    traj = fs.Trajectory.spline(Y0, YF, 11.5, 8)
    kw = dict(nodes=601, tol=1e-13)
    solver = NonlinearSolver(robot, traj, **kw)
    base = solver.solve(traj)
    N = constraint_free_directions(8, "spline")
    solver.solve(traj, warm_start=base.warm_start(), directions=N)
    a = np.linspace(1.0, -1.0, N.shape[1])
    first = {}
    for h in (2e-3, 1e-3):
        near = traj.with_coeffs(traj.coeffs + h * (N @ a).reshape(traj.coeffs.shape))
        predicted = solver.solve(near)
        from_base = solver.solve(near, warm_start=base.warm_start())
        ref = fs.stable_inverse(robot, near, method="nonlinear", **kw)
        assert predicted.iterations < from_base.iterations
        for name in ("q", "v", "dv", "u", "theta"):
            x, y = getattr(predicted, name), getattr(ref, name)
            assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max(), name
        first[h] = predicted.history[0]
    assert 3.0 < first[2e-3] / first[1e-3] < 5.0, first


def test_the_repeated_solver_equals_stable_inverse_and_takes_chord_steps(robot):
    """NonlinearSolver (the planner's path: the grid built once, chord steps
    with the last tangents' factorization) gives stable_inverse's solution
    to 1e-10 of each signal's scale, and its tangents."""
    from flexspace_rs.inversion import NonlinearSolver

    traj = fs.Trajectory.spline(Y0, YF, 11.5, 8)
    kw = dict(nodes=601, tol=1e-13)
    solver = NonlinearSolver(robot, traj, **kw)
    base = solver.solve(traj)
    D = np.zeros((traj.coeffs.size, 2))
    D[7, 0], D[8, 1] = 1.0, 1.0
    with_tangents = solver.solve(traj, warm_start=base.warm_start(), directions=D)
    ref = fs.stable_inverse(robot, traj, method="nonlinear", directions=D, warm_start=base.warm_start(), **kw)
    for name in ("q", "v", "dv", "u", "psi", "dpsi", "ddpsi", "y_d", "dq_dc", "du_dc", "dv_dc", "ddv_dc"):
        a, b = getattr(with_tangents, name), getattr(ref, name)
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), name
    step = np.zeros_like(traj.coeffs)
    step[3:-3] = 1e-3 * np.array([[1.0, -0.5]])  # the free rows (the first and last three fix the rest ends)
    near = traj.with_coeffs(traj.coeffs + step)
    chord = solver.solve(near, warm_start=base.warm_start())
    plain = fs.stable_inverse(robot, near, method="nonlinear", warm_start=base.warm_start(), **kw)
    assert chord.iterations < plain.iterations
    for name in ("q", "v", "dv", "u", "theta"):
        a, b = getattr(chord, name), getattr(plain, name)
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), name
    with pytest.raises(fs.InvalidParameterError, match="this solver's family, size, ends and tf"):
        solver.solve(fs.Trajectory.spline(Y0, YF, 11.0, 8))
    with pytest.raises(fs.InvalidParameterError, match="directions must have shape"):
        solver.solve(traj, directions=np.zeros((3, 1)))
