"""Plans that hold on the nonlinear robot: the planner on the nonlinear stable
inverse, against the paper's (linear) plan flown on the same robot."""

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import compare
from flexspace_rs.planning import PlannerOptions, plan


@pytest.fixture(scope="module")
def plans():
    sc = fs.Scenario.paper()
    linear = plan(sc)
    nonlinear = plan(sc, inverse="nonlinear", options=PlannerOptions(tf_guess=linear.tf), initial_coeffs=linear.coeffs)
    return linear, nonlinear


def test_the_nonlinear_plan_holds_every_bound_on_the_nonlinear_robot(plans):
    _, nl = plans
    assert nl.status == "optimal" and nl.verification.passed
    assert nl.inverse.method == "nonlinear"
    assert nl.active.ratio == pytest.approx(1.0, abs=1e-3)
    check = compare.nonlinear_check(nl)
    # Flown open loop, the robot does what the plan promises: the replay error is
    # ~1e-6 of eps_q, so every simulated peak equals the planned one to 1e-4.
    assert check.q_deviation < 1e-4
    assert np.abs(check.tip_error).max() < 1e-5
    for g in ("q", "u", "v", "dv"):
        np.testing.assert_allclose(check.simulated[g], check.planned[g], atol=1e-4)
        assert check.simulated[g].max() <= 1.0 + 1e-4, g


def test_the_paper_plan_breaks_its_bounds_on_the_nonlinear_robot(plans):
    lin, nl = plans
    check = compare.nonlinear_check(lin)
    # Not marginal: the q11 peak flown is more than 1.5 times its bound.
    assert check.simulated["q"][0] > 1.5
    assert check.q_deviation > 1.0
    # On the nonlinear inverse, the linear plan's coefficients break q11 too.
    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse

    prov = NonlinearInverse(lin.scenario, lin.tf)
    t = np.linspace(*prov.horizon, 3001)
    q = prov.signals(lin.coeffs, t, groups=("q",)).values["q"]
    assert np.abs(q[:, 0]).max() / 0.06 > 1.5
    # What the linearization hides: the true minimum time of the family is longer.
    assert nl.tf > lin.tf + 0.3


def test_cli_offers_the_inverse_switch(capsys):
    from flexspace_rs.cli import main

    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    assert "--inverse {linear,nonlinear,both}" in capsys.readouterr().out


def test_the_providers_hermite_sampling_is_scipys_cubic_hermite_interpolant():
    """The provider samples q, v, v' from a solve's nodes by the cubic Hermite
    interpolant of each step, evaluated directly: the same numbers as
    scipy's CubicHermiteSpline of each piece (pre-actuation, [0, tf],
    post-actuation), at the nodes, between them and at 0 and tf."""
    from scipy.interpolate import CubicHermiteSpline

    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse

    sc = fs.Scenario.paper(family="spline", n_harmonics=8)
    tf = 12.0
    prov = NonlinearInverse(sc, tf)
    pieces = prov._solve(fs.Trajectory.spline(sc.y0, sc.yf, tf, 8).coeffs)
    nodes = pieces.t
    t = np.concatenate([np.linspace(nodes[0], nodes[-1], 2001), [0.0, tf], nodes[::5]])
    for name, (x, dx) in (("q", ("q", "dq")), ("v", ("v", "dv")), ("dv", ("dv", "ddv"))):
        got = pieces(name, t)
        want = np.empty_like(got)
        for a, b in pieces.cuts:
            fit = CubicHermiteSpline(nodes[a:b + 1], getattr(pieces.inv, x)[a:b + 1], getattr(pieces.inv, dx)[a:b + 1], axis=0)
            inside = (t >= nodes[a]) & (t <= nodes[b])
            want[inside] = fit(t[inside])
        assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max(), name


def test_the_providers_spline_sampling_is_scipys_cubic_spline():
    """u and the tangents, which have no derivative to interpolate with, are
    sampled by each piece's not-a-knot cubic spline through the slopes of
    spline_slopes: the same numbers as scipy's CubicSpline of each piece
    (the piece holding t: t < 0, 0 <= t <= tf, t > tf) to rounding, at the
    nodes, between them, at 0 and tf and just beyond the grid's ends; and the
    slopes are CubicSpline's on a non-uniform grid too."""
    from scipy.interpolate import CubicSpline

    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse, spline_slopes

    sc = fs.Scenario.paper(family="spline", n_harmonics=8)
    tf = 12.0
    prov = NonlinearInverse(sc, tf)
    c = fs.Trajectory.spline(sc.y0, sc.yf, tf, 8).coeffs
    base = prov._solve(c)
    tan = prov._tangent(c, base)
    nodes = base.t
    h = nodes[1] - nodes[0]
    inside = np.concatenate([np.linspace(nodes[0], nodes[-1], 2001), [0.0, tf], nodes[::5]])
    # Half a step beyond either end (the extrapolated end cubics, where the
    # two forms' rounding grows with the distance).
    for t, tol in ((inside, 1e-14), (np.array([nodes[0] - 0.5 * h, nodes[-1] + 0.5 * h]), 1e-12)):
        piece = np.where(t < 0.0, 0, np.where(t <= tf, 1, 2))
        for pieces, name in ((base, "u"), (tan, "du_dc"), (tan, "dq_dc"), (tan, "dv_dc"), (tan, "ddv_dc")):
            got = pieces(name, t)
            want = np.empty_like(got)
            values = getattr(pieces.inv, name)
            for p, (a, b) in enumerate(pieces.cuts):
                m = piece == p
                want[m] = CubicSpline(nodes[a:b + 1], values[a:b + 1], axis=0)(t[m])
            assert np.abs(got - want).max() <= tol * np.abs(values).max(), name
    x = np.sort(np.random.default_rng(3).uniform(0.0, 2.0, 40))
    y = np.stack([np.sin(3 * x), np.exp(x)], axis=1)
    np.testing.assert_allclose(spline_slopes(x, y), CubicSpline(x, y, axis=0)(x, 1), rtol=1e-12, atol=1e-12)


def test_the_providers_jacobians_of_all_groups_at_once_are_each_groups_own():
    """One call for q, u, v, v' with derivatives (the groups' tangents mapped
    to the coefficients in one product) gives each group exactly the
    Jacobian a call for that group alone gives: the same numbers, in the
    right columns, on the dense grid and at a few samples."""
    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse

    sc = fs.Scenario.paper(family="spline", n_harmonics=8)
    tf = 12.0
    prov = NonlinearInverse(sc, tf)
    c = fs.Trajectory.spline(sc.y0, sc.yf, tf, 8).coeffs
    for t in (np.linspace(*prov.horizon, 1501), np.array([0.3, 4.0, 11.9])):
        both = prov.signals(c, t, derivatives=True)
        assert tuple(both.jacobians) == ("q", "u", "v", "dv")
        for g in ("q", "u", "v", "dv"):
            alone = prov.signals(c, t, derivatives=True, groups=(g,))
            assert both.jacobians[g].shape == (t.size, both.values[g].shape[1], c.size)
            assert np.array_equal(both.jacobians[g], alone.jacobians[g]), g
            assert np.array_equal(both.values[g], alone.values[g]), g


def test_the_cores_hermite_samples_are_numpys_expression_bit_for_bit():
    """The provider's sampling (the core's hermite_samples) gives exactly the
    numbers of numpy's w0 f[i] + w1 left[i] + w2 f[i+1] + w3 right[i] for a
    solve's tangents (n, 10, p) at 2,001 times; a step beyond the grid, or
    slopes of the wrong shape, are refused with the argument's name."""
    from flexspace_rs import _core
    from flexspace_rs.errors import InvalidParameterError
    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse

    sc = fs.Scenario.paper(family="spline", n_harmonics=8)
    tf = 12.0
    prov = NonlinearInverse(sc, tf)
    c = fs.Trajectory.spline(sc.y0, sc.yf, tf, 8).coeffs
    tan = prov._tangent(c, prov._solve(c))
    t = np.linspace(tan.t[0], tan.t[-1], 2001)
    i, w = tan.weights(t)
    for name in ("dq_dc", "du_dc", "q"):
        f = getattr(tan.inv, name)
        left, right = tan._step_slopes(name)
        ww = w.reshape((4, -1) + (1,) * (f.ndim - 1))
        want = ww[0] * f[i] + ww[1] * left[i] + ww[2] * f[i + 1] + ww[3] * right[i]
        assert np.array_equal(tan(name, t), want), name
    f = np.ones((5, 3))
    with pytest.raises(InvalidParameterError, match="idx"):
        _core.hermite_samples(f, f[1:], f[1:], np.array([4]), np.ones((4, 1)))
    with pytest.raises(InvalidParameterError, match="left"):
        _core.hermite_samples(f, f[2:], f[1:], np.array([0]), np.ones((4, 1)))
