"""The planner on any output family linear in its coefficients (issue 9):
harmonics and clamped quintic B-splines, rest to rest as A c = b."""

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs.compare import flown_peak, nonlinear_check
from flexspace_rs.errors import InvalidParameterError
from flexspace_rs.planning import lift_coeffs, plan, plan_family_sweep
from flexspace_rs.planning.nonlinear_provider import constraint_free_directions
from flexspace_rs.planning.programs import project
from flexspace_rs.trajectory import rest_to_rest_constraints


@pytest.fixture(scope="module")
def paper():
    return fs.Scenario.paper()


@pytest.fixture(scope="module")
def spline_sweep(paper):
    return plan_family_sweep(paper, [8, 12], family="spline")


def test_scenario_family_defaults_validation_and_toml(paper):
    assert (paper.family, paper.size, paper.n_harmonics) == ("harmonic", 3, 3)
    s = paper.replace(family="spline", n_harmonics=14)
    assert s.size == 14
    back = fs.Scenario.from_toml(s.to_toml())
    assert (back.family, back.n_harmonics) == ("spline", 14)
    assert 'family = "spline"' in s.to_toml()
    with pytest.raises(InvalidParameterError, match="family must be one of"):
        paper.replace(family="bezier")
    with pytest.raises(InvalidParameterError, match=r"family_size must be an integer in 7\.\.60"):
        paper.replace(family="spline")  # n = 3 is too small for splines
    with pytest.raises(InvalidParameterError, match="planner.family"):
        fs.Scenario.from_toml(paper.to_toml().replace('family = "harmonic"', 'family = "wavelet"'))


@pytest.mark.parametrize("family,n", [("harmonic", 1), ("harmonic", 4), ("spline", 7), ("spline", 11)])
def test_projection_and_free_directions(family, n):
    A, b = rest_to_rest_constraints(family, n)
    rng = np.random.default_rng(n)
    c = rng.normal(size=2 * n)
    p = project(c, (A, b))
    assert np.allclose(A @ p, b, atol=1e-13)
    # Least-norm correction: c - p lies in the row space of A.
    assert np.allclose(p - c, A.T @ np.linalg.lstsq(A.T, p - c, rcond=None)[0])
    N = constraint_free_directions(n, family)
    assert N.shape == (2 * n, 2 * n - A.shape[0])
    assert np.allclose(A @ N, 0.0, atol=1e-12) and np.allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)


def test_spline_initial_coeffs_validated(paper):
    s = paper.replace(family="spline", n_harmonics=8)
    c = fs.Trajectory.spline(s.y0, s.yf, 10.0, 8).coeffs.copy()
    c[1, 0] = 0.3
    with pytest.raises(InvalidParameterError, match=r"initial_coeffs\[1, 0\] must be 0"):
        plan(s, initial_coeffs=c)
    with pytest.raises(InvalidParameterError, match=r"shape \(8, 2\)"):
        plan(s, initial_coeffs=np.zeros((3, 2)))


def test_spline_plan_holds_every_bound(spline_sweep):
    for step in spline_sweep.steps:
        p = step.plan
        assert p.trajectory.family == "spline" and p.coeffs.shape == (step.size, 2)
        assert p.verification.passed and step.verified
        worst = max(float(v.max()) for v in p.verification.fine_peaks.values())
        assert worst <= 1 + fs.planning.BOUND_TOL
        A, b = p.trajectory.constraints()
        assert np.allclose(A @ p.coeffs.ravel(), b, atol=1e-9)


def test_spline_tf_does_not_increase_and_respects_the_limit(spline_sweep):
    tf8, tf12 = spline_sweep.tf
    assert tf8 >= tf12 - 1e-3
    limit = spline_sweep.limit.limit
    assert limit == pytest.approx(10.67, abs=0.01)
    best = min(spline_sweep.tf)
    # The limit bounds the motion including its tails: a plan's tf may sit a little below.
    assert best > 0.95 * limit
    print(f"\nbest spline tf* = {best:.4f} s, {best / limit:.4f} of the limit {limit:.4f} s")
    assert spline_sweep.steps[1].warm and not spline_sweep.steps[0].warm


def test_lift_keeps_the_trajectory(spline_sweep, paper):
    p8 = spline_sweep.steps[0].plan
    c = lift_coeffs(p8, 16)
    t = fs.Trajectory(paper.y0, paper.yf, p8.tf, c, family="spline")
    s = np.linspace(0, p8.tf, 201)
    # Schoenberg's approximation: close to the previous output, not equal.
    assert np.abs(t.y_d(s) - p8.trajectory.y_d(s)).max() < 0.05 * np.abs(paper.delta).max()
    h = plan(paper.replace(n_harmonics=1))
    ch = lift_coeffs(h, 4)
    assert np.allclose(ch[:1], h.coeffs) and np.allclose(ch[1:], 0.0)


def test_harmonic_path_unchanged(paper):
    assert plan(paper).tf == pytest.approx(12.05, abs=0.01)
    sweep = plan_family_sweep(paper, [1, 3])
    assert sweep.tf[1] == pytest.approx(12.05, abs=0.01) and sweep.tf[0] >= sweep.tf[1]
    with pytest.raises(InvalidParameterError, match="strictly increasing"):
        plan_family_sweep(paper, [3, 1])


def test_linear_splines_come_within_one_percent_of_the_limit(paper):
    """The family closes the gap to the family-independent limit of the linear
    zero dynamics (continuation 20 -> 30 splines, ~20 s)."""
    sweep = plan_family_sweep(paper, [20, 30], family="spline")
    tf20, tf30 = sweep.tf
    limit = sweep.limit.limit
    assert tf30 <= tf20 + 1e-3
    assert all(s.verified for s in sweep.steps)
    print(f"\n30 splines: tf* = {tf30:.4f} s, {tf30 / limit:.4f} of the limit {limit:.4f} s")
    assert tf30 <= 1.01 * limit
    assert tf30 > 0.95 * limit  # the limit bounds the motion including its tails


def test_nonlinear_splines_reach_the_causal_optimum(paper):
    """With the nonlinear inverse, 14 splines plan the paper's case at or below
    10.0 s (a causal direct-collocation optimum of the nonlinear model sits at
    9.95 s), every bound held on the dense and the 4x grid and, flown open loop,
    on the simulated nonlinear robot (~35 s)."""
    step = plan_family_sweep(paper, [14], "nonlinear", family="spline", fly=flown_peak).steps[0]
    assert step.plan.inverse.method == "nonlinear"
    assert step.verified
    print(f"\n14 splines, nonlinear inverse: tf* = {step.tf:.4f} s, flown peak {step.flown_peak:.6f}")
    assert step.tf <= 10.0
    assert step.flown_peak <= 1.0
    check = nonlinear_check(step.plan)
    assert check.holds and check.tip_error.max() < 1e-5
