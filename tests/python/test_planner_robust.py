"""The planner on its own: the spline family's smooth start and knot insertion,
the tf search's range and its handling of failed loops, the planner's bounds
on its own work, and every library error reaching a CLI user as exit 2."""

import time

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import errors
from flexspace_rs.cli import EXIT_BAD, main
from flexspace_rs.planning import PlannerOptions, plan
from flexspace_rs.planning import programs, scp
from flexspace_rs.planning.grid import MAX_GRID_POINTS, dense_grid, grid_size
from flexspace_rs.planning.nonlinear_provider import NonlinearInverse
from flexspace_rs.planning.provider import inverse_provider
from flexspace_rs.planning.splines import embed, knot_insertion, nested, nested_sizes, smooth_start

Y0, YF = (-np.pi / 4, np.pi / 2), (np.pi / 4, 0.0)


def _random_spline(n, rng):
    c = smooth_start(n)
    c[3:-3] += rng.normal(scale=0.3, size=(n - 6, 2))
    return c


@pytest.mark.parametrize("n,n_large", [(7, 9), (7, 13), (10, 20), (10, 40), (12, 40), (15, 25), (25, 45)])
def test_knot_insertion_is_the_same_spline(n, n_large):
    """Boehm's insertion into the nested larger family: y_d, dy_d, ddy_d agree
    to 1e-12 (relative to their size) at many times, evaluated by the core."""
    rng = np.random.default_rng(n * 100 + n_large)
    c = _random_spline(n, rng)
    a = fs.Trajectory(Y0, YF, 9.0, c, "spline")
    b = fs.Trajectory(Y0, YF, 9.0, embed(c, n_large), "spline")
    t = np.concatenate([np.linspace(-0.5, 9.5, 4001), 9.0 * rng.random(500)])
    for x, y in zip(a.sample(t), b.sample(t)):
        assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(x).max())
    T = knot_insertion(n, n_large)
    assert T.shape == (n_large, n)
    np.testing.assert_allclose(T.sum(axis=1), 1.0, atol=1e-14)  # a partition of unity maps to one


def test_knot_insertion_needs_nested_knots():
    assert nested(10, 40) and nested(12, 40) and not nested(20, 40) and not nested(10, 10 + 7)
    with pytest.raises(errors.InvalidParameterError, match="nested"):
        knot_insertion(20, 40)
    assert nested_sizes(40) == [10, 12] and nested_sizes(20) == [10] and nested_sizes(18) == []


@pytest.mark.parametrize("n", [7, 10, 20, 40, 60])
def test_smooth_start_is_the_quintic_profile_and_the_nonlinear_inverse_follows_it(n):
    """sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 exactly, rest to rest; the nonlinear
    inverse converges on it at every size (the Greville ramp's steep ends make
    it diverge from 20 splines at tf = 10 s)."""
    c = smooth_start(n)
    tf = 10.0
    tr = fs.Trajectory(Y0, YF, tf, c, "spline")  # validates the rest-to-rest entries
    s = np.linspace(0, 1, 801)
    y = tr.y_d(s * tf)
    sigma = 10 * s**3 - 15 * s**4 + 6 * s**5
    np.testing.assert_allclose(y, np.asarray(Y0) + np.outer(sigma, np.subtract(YF, Y0)), atol=1e-12)
    sc = fs.Scenario.paper(family="spline", n_harmonics=n)
    prov = NonlinearInverse(sc, tf)
    sig = prov.signals(c, np.linspace(*prov.horizon, 400), groups=("q",))
    assert np.all(np.isfinite(sig.values["q"]))
    if n >= 20:
        ramp = fs.Trajectory.spline(sc.y0, sc.yf, tf, n).coeffs
        with pytest.raises(errors.ConvergenceError):
            NonlinearInverse(sc, tf).signals(ramp, np.array([0.0]), groups=("q",))


@pytest.mark.parametrize("n", [7, 8, 11, 20, 30, 41])
@pytest.mark.parametrize("grading", [0.0, 0.5, 1.0])
def test_smooth_start_is_the_quintic_profile_on_graded_knots_too(n, grading):
    """The same exactness on every knot grading (the causal default is 1), by
    the core's family; and scipy's B-spline basis agrees with the coefficients."""
    from scipy.interpolate import BSpline

    from flexspace_rs.trajectory import spline_knots

    c = smooth_start(n, grading)
    assert np.all(c[:3] == 0.0) and np.all(c[-3:] == 1.0)
    tf = 7.0
    tr = fs.Trajectory(Y0, YF, tf, c, "spline", knot_grading=grading)
    s = np.linspace(0, 1, 601)
    sigma = 10 * s**3 - 15 * s**4 + 6 * s**5
    np.testing.assert_allclose(tr.y_d(s * tf), np.asarray(Y0) + np.outer(sigma, np.subtract(YF, Y0)), atol=1e-12)
    np.testing.assert_allclose(BSpline(spline_knots(n, grading), c[:, 0], 5)(s), sigma, atol=1e-12)


def test_a_smaller_nested_plan_is_feasible_in_the_larger_family():
    """The 10-spline plan, knot-inserted, has the same peaks in the 20-spline
    family at its tf* (so tf*(20) <= tf*(10)), and the warm plan confirms it."""
    small = plan(fs.Scenario.paper(family="spline", n_harmonics=10))
    sc20 = fs.Scenario.paper(family="spline", n_harmonics=20)
    c = embed(small.coeffs, 20)
    for n, cc, s in ((10, small.coeffs, small.scenario), (20, c, sc20)):
        prov = inverse_provider(s, small.tf)
        t = dense_grid(prov)
        sig = prov.signals(cc, t)
        if n == 10:
            ref = sig
        else:
            for g in ("q", "u", "v", "dv"):  # the same trajectory, integrated over other knot spans
                x, y = sig.values[g], ref.values[g]
                assert np.abs(x - y).max() <= 1e-8 * np.abs(y).max(), g
    big = plan(sc20, initial_coeffs=c, initial_bracket=small.tf_bracket)
    assert big.tf <= small.tf and big.verification.passed


# ------------------------------------------------------------ the tf range


def test_tf_max_is_never_exceeded():
    """Issue: tf_max = 5 returned 8.29 s (the search started at tf_guess = 10 unclamped)."""
    with pytest.raises(errors.InfeasibleError, match="tf_max = 5"):
        plan(fs.Scenario.paper(), options=PlannerOptions(tf_max=5))
    with pytest.raises(errors.InfeasibleError, match="tf_max = 11"):
        plan(fs.Scenario.paper(), options=PlannerOptions(tf_max=11, tf_guess=30))


def test_tf_guess_is_clamped_into_the_range():
    """tf_min = 20, tf_max = 30 returned 12.05 s; the smallest feasible tf in range is tf_min."""
    p = plan(fs.Scenario.paper(), options=PlannerOptions(tf_min=20, tf_max=30))
    assert 20.0 <= p.tf <= 30.0
    p = plan(fs.Scenario.paper(), options=PlannerOptions(tf_min=12.5, tf_max=13.0, tf_guess=1.0))
    assert 12.5 <= p.tf <= 13.0


# ------------------------------------------------- failed loops and subproblems


def test_a_failed_subproblem_is_not_shown_feasible_and_the_search_goes_on(monkeypatch):
    """clarabel's InsufficientProgress at some tf ends that tf's loop, not the search."""
    real = programs.solve_minimax
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] <= 2:
            raise errors.ConvergenceError("clarabel could not solve a planning subproblem: status InsufficientProgress")
        return real(*a, **k)

    monkeypatch.setattr(scp, "solve_minimax", flaky)
    p = plan(fs.Scenario.paper())
    assert p.history[0].status == "subproblem_failed"
    assert abs(p.tf - 12.053) < 2e-3 and p.verification.passed


def test_tiny_eps_q_is_planned_and_tiny_eps_dv_names_its_bound():
    """Issue cases: eps_q = 1e-4 on every mode is feasible (tf* ~ 296 s, its
    first loop at tf = 10 s fails in clarabel); eps_dv = 1e-12 is infeasible,
    and the error names the bound that forces it."""
    sc = fs.Scenario.paper()
    p = plan(sc.replace(eps_q=(1e-4,) * len(sc.eps_q)))
    assert 280 < p.tf < 310 and p.verification.passed
    with pytest.raises(errors.InfeasibleError, match=r"eps_dv\[\d\]"):
        plan(sc.replace(eps_dv=(1e-12, 1e-12, 1e-12)))


def test_a_start_the_nonlinear_inverse_cannot_follow_is_not_an_error():
    """The Greville ramp given as the start at 20 splines: the nonlinear inverse
    diverges on it, so the loop falls back to the family's default start."""
    sc = fs.Scenario.paper(family="spline", n_harmonics=20)
    ramp = fs.Trajectory.spline(sc.y0, sc.yf, 10.0, 20).coeffs
    seen = []
    p = plan(sc, inverse="nonlinear", initial_coeffs=ramp, options=PlannerOptions(tf_min=10.5, tf_max=10.6, tf_guess=10.6),
             progress=seen.append)
    assert seen[0].start == "the family's default start"
    assert p.verification.passed and 10.5 <= p.tf <= 10.6
    assert all(e.status in ("converged", "stalled", "trust_region_collapsed") for e in p.history)


# --------------------------------------------------------- bounded work


def test_the_dense_grid_is_counted_before_it_is_built_and_capped():
    prov = inverse_provider(fs.Scenario.paper(), 12.0)
    for spacing in (0.003, 0.01, 0.05):
        assert grid_size(prov.horizon, prov.tf, spacing, tail_modes=prov.tail_modes) == dense_grid(prov, spacing).size
    t = time.perf_counter()
    with pytest.raises(errors.InvalidParameterError, match=r"spacing = 1e-09 s .* cap of 100,000") as e:
        plan(fs.Scenario.paper(), options=PlannerOptions(spacing=1e-9))
    assert time.perf_counter() - t < 1.0
    assert f"{MAX_GRID_POINTS:,}" in str(e.value)


def test_a_very_light_arm_is_refused_at_once_with_the_reason():
    """link_density = 1e-9: its zero dynamics decay over ~1e5 s; the planner
    says so within a second instead of growing its working set for minutes."""
    sc = fs.Scenario.paper().replace(robot=fs.RobotParams(link_density=(1e-9, 1e-9)))
    t = time.perf_counter()
    with pytest.raises(errors.FlexspaceError, match="post-actuation"):
        plan(sc)
    assert time.perf_counter() - t < 5.0


# ------------------------------------------------------- errors in the CLI


def _raiser(cls):
    def fake(*a, **k):
        raise cls(f"a {cls.__name__} raised inside planning")

    return fake


@pytest.mark.parametrize("cls", [c for c in vars(errors).values()
                                 if isinstance(c, type) and issubclass(c, errors.FlexspaceError)])
@pytest.mark.parametrize("argv", [["--inverse", "linear", "--family", "harmonic", "--size", "3"], []])
def test_every_library_error_in_planning_reaches_the_cli_user_as_exit_2(cls, argv, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(fs.planning, "plan", _raiser(cls))
    code = main(["plan", *argv, "--out", str(tmp_path / "o"), "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert code == EXIT_BAD
    assert f"a {cls.__name__} raised inside planning" in err
    assert "internal error" not in err
