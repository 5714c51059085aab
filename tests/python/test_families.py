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


# ----------------------------------------------------------- graded knots


def test_graded_knots_are_the_cores_and_stay_nested():
    """The Python knot vector (spline_knots) is the one the core evaluates: the
    core's samples equal scipy's B-spline on it; the grading map is increasing
    and symmetric, and the knots of S spans are among those of 3 S (knot
    insertion reproduces the trajectory exactly)."""
    from scipy.interpolate import BSpline

    from flexspace_rs.planning.splines import embed, smooth_start
    from flexspace_rs.trajectory import spline_knots

    rng = np.random.default_rng(5)
    s = np.linspace(0.0, 1.0, 401)
    for a in (0.3, 1.0):
        k = spline_knots(13, a)
        assert np.all(np.diff(k) >= 0) and np.all(np.diff(k[5:-5]) > 0)
        np.testing.assert_allclose(k[::-1], 1.0 - k, atol=1e-15)
        assert k[6] < 1 / 8  # denser at the ends than uniform (1/8)
        assert set(np.round(k, 12)) <= set(np.round(spline_knots(3 * 8 + 5, a), 12))
        c = smooth_start(13, a)
        c[3:-3] += 0.05 * rng.standard_normal((7, 2))
        tr = fs.Trajectory(Y0, YF, 9.0, c, family="spline", knot_grading=a)
        ref = BSpline(k, c, 5)
        y, _, ddy = tr.sample(9.0 * s)
        np.testing.assert_allclose(y, Y0 + (YF - Y0) * ref(s), atol=1e-13)
        np.testing.assert_allclose(ddy[1:-1], (YF - Y0) * ref.derivative(2)(s[1:-1]) / 81.0, rtol=1e-10, atol=1e-10)
        big = fs.Trajectory(Y0, YF, 9.0, embed(c, 29, a), family="spline", knot_grading=a)
        np.testing.assert_allclose(big.y_d(9.0 * s), y, atol=1e-13)
        # rest to rest at both ends, whatever the grading
        y, dy, ddy = tr.sample([0.0, 9.0])
        np.testing.assert_allclose(y, [Y0, YF], atol=1e-13)
        assert np.abs(dy).max() < 1e-12 and np.abs(ddy).max() < 1e-12


@pytest.mark.parametrize("grading", [0.0, 1.0])
def test_graded_spline_inverse_solves_the_zero_dynamics(robot, grading):
    """The span-by-span exact inverse on unequal spans: (q, q') satisfies (8),
    qbar' = A qbar + B_z y_d'', by central differences at times inside short
    end spans, long middle ones, and in both tails; its derivative columns
    rebuild q (it is linear in c)."""
    from flexspace_rs.planning.splines import smooth_start

    zd = robot.zero_dynamics((Y0 + YF) / 2)
    c = smooth_start(12, grading)
    c[3:-3] += 0.05 * np.random.default_rng(1).standard_normal((6, 2))
    tr = fs.Trajectory(Y0, YF, 10.0, c, family="spline", knot_grading=grading)
    t0, h = np.array([-1.0, 0.03, 0.3, 1.7, 5.0, 9.9, 9.99, 11.0]), 1e-5
    inv = fs.stable_inverse(robot, tr, t=np.concatenate([t0 - h, t0, t0 + h]), torque="linear", zero_dynamics=zd,
                            derivatives=True)
    x = np.hstack([inv.q, inv.dq]).reshape(3, t0.size, -1)
    rhs = x[1] @ zd.A.T + tr.ddy_d(t0) @ zd.B_z.T
    # truncation h^2 |qbar'''| ~ 1e-8 of the scale (measured: <= 4e-8)
    assert np.abs((x[2] - x[0]) / (2 * h) - rhs).max() < 2e-7 * np.abs(rhs).max()
    np.testing.assert_allclose(inv.dq_dc @ tr.coeffs.ravel(), inv.q, atol=1e-13)


def test_knot_grading_is_checked():
    for bad in (-0.1, 1.5, float("nan"), "graded", None):
        with pytest.raises(fs.InvalidParameterError, match="knot_grading"):
            fs.Trajectory(Y0, YF, 10.0, fs.Trajectory.spline(Y0, YF, 10.0, 9).coeffs, family="spline", knot_grading=bad)
    for bad in (-0.1, 1.5, float("inf"), "graded", True):
        with pytest.raises(fs.InvalidParameterError, match="knot_grading"):
            fs.Scenario.paper(family="spline", family_size=12, knot_grading=bad)
    with pytest.raises(fs.InvalidParameterError, match="knot_grading is for the spline family"):
        fs.Scenario.paper(knot_grading=0.5)  # harmonics have no knots
    sc = fs.Scenario.paper(family="spline", family_size=12)
    assert sc.knot_grading is None and sc.grading == 0.0  # non-causal default: uniform (MODEL.md)
    assert sc.replace(causal=True).grading == fs.scenario.CAUSAL_KNOT_GRADING
    assert sc.replace(causal=True, knot_grading=0.0).grading == 0.0
    text = sc.replace(knot_grading=0.25).to_toml()
    assert fs.Scenario.from_toml(text).knot_grading == 0.25
    assert "knot_grading" not in sc.to_toml()  # the default: no key
    with pytest.raises(fs.InvalidParameterError, match="planner.knot_grading"):
        fs.Scenario.from_toml(text.replace("knot_grading = 0.25", "knot_grading = 2.0"))
    with pytest.raises(fs.InvalidParameterError, match="planner.knot_grading"):
        fs.Scenario.from_toml(text.replace("knot_grading = 0.25", 'knot_grading = "graded"'))
    # The core refuses a bad grading itself, naming it.
    c = fs.Trajectory.spline(Y0, YF, 10.0, 9).coeffs
    for fam in ("spline:graded=1.5", "spline:graded=x"):
        with pytest.raises(fs.InvalidParameterError, match="knot_grading"):
            fs._core.trajectory_samples(Y0, YF, 10.0, c, np.array([1.0]), fam)


def test_knot_grading_in_plan_files_and_the_trajectory_of_a_plan():
    """A plan file keeps the scenario's knot grading (None stays None: the
    default), and the trajectory a plan file rebuilds uses those knots."""
    import json

    from flexspace_rs.compare import scenario_dict
    from flexspace_rs.io import _Fields, _scenario
    from flexspace_rs.planning.provider import family_trajectory

    for sc in (fs.Scenario.paper(family="spline", family_size=12, knot_grading=0.5),
               fs.Scenario.paper(family="spline", family_size=12, causal=True)):
        doc = json.loads(json.dumps({"scenario": scenario_dict(sc)}))
        back = _scenario(_Fields(doc, "plan.json"))
        assert back == sc and back.knot_grading == sc.knot_grading
        tr = family_trajectory(back, 10.0, fs.Trajectory.spline(Y0, YF, 10.0, 12).coeffs)
        assert tr.knot_grading == sc.grading > 0
    del doc["scenario"]["knot_grading"]  # older files: the default
    assert _scenario(_Fields(doc, "old")).knot_grading is None
