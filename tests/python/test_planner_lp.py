"""The planner's minimax LPs in the core (src/lp.rs): closed forms, clarabel as
the reference on random LPs of the planner's shape, and bad input."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest

from flexspace_rs import _core
from flexspace_rs.errors import ConvergenceError, InvalidParameterError
from flexspace_rs.planning.programs import LP_MAX_ITERATIONS, LP_TOL, Csc, minimax_rows, null_basis, solve_minimax
from flexspace_rs.trajectory import rest_to_rest_constraints


def test_chebyshev_center_of_points_on_a_line():
    # min r s.t. |x - a_i| <= r: r* = (max a - min a) / 2 at the midpoint.
    a = np.array([0.3, -1.2, 2.5, 0.9])
    A = np.vstack([np.column_stack([np.ones(4), -np.ones(4)]), np.column_stack([-np.ones(4), -np.ones(4)])])
    b = np.concatenate([a, -a])
    x, it = _core.inequality_lp(A, b, np.array([0.0, 1.0]), 1e-10, 100)
    assert abs(x[1] - 1.85) < 1e-9 and abs(x[0] - 0.65) < 1e-9
    assert 1 <= it < 100


def _clarabel_minimax(G, h, delta):
    """min r s.t. |h + G z| <= r, |z|_inf <= delta by clarabel at tight tolerances."""
    R, n = G.shape
    A = np.vstack([np.hstack([G, -np.ones((R, 1))]), np.hstack([-G, -np.ones((R, 1))]),
                   np.hstack([np.eye(n), np.zeros((n, 1))]), np.hstack([-np.eye(n), np.zeros((n, 1))])])
    b = np.concatenate([-h, h, np.full(2 * n, delta)])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-11
    q = np.zeros(n + 1)
    q[-1] = 1.0
    sol = clarabel.DefaultSolver(Csc.zeros(n + 1), q, Csc.from_dense(A), b,
                                 [clarabel.NonnegativeConeT(A.shape[0])], s).solve()
    return float(sol.x[-1])


@pytest.mark.parametrize("seed", range(6))
def test_minimax_lps_match_clarabel(seed):
    # The planner's shape: a few to 40 free coefficients, rows = peaks of signals
    # that the trust box keeps from vanishing together (eq = no equalities: c = z).
    rng = np.random.default_rng(seed)
    n = [3, 6, 12, 25, 40, 40][seed]
    R = [5, 40, 120, 300, 80, 600][seed]
    G = rng.normal(size=(R, n))
    h = rng.normal(size=R)
    delta = [0.05, 0.5, 2.0, 10.0, 1.0, 0.3][seed]
    sub = solve_minimax(G, h, np.zeros(n), delta, (np.zeros((0, n)), np.zeros(0)))
    z = sub.c
    # Feasible: every row and the box hold at the returned point, with r its objective.
    assert np.max(np.abs(h + G @ z)) <= sub.value + 1e-8
    assert np.max(np.abs(z)) <= delta + 1e-8
    assert abs(sub.value - _clarabel_minimax(G, h, delta)) < 1e-7 * max(1.0, sub.value)


def test_minimax_keeps_the_equalities():
    # Harmonic column sums (the default equalities): the solution stays on them exactly.
    rng = np.random.default_rng(7)
    p = 6
    c_lin = np.zeros(p)
    c_lin[0] = c_lin[1] = 1.0
    sub = solve_minimax(rng.normal(size=(30, p)), rng.normal(size=30), c_lin, 0.5)
    assert abs(sub.c[0::2].sum() - 1) < 1e-12 and abs(sub.c[1::2].sum() - 1) < 1e-12


def test_an_infeasible_lp_is_a_convergence_error():
    # x <= -1 and -x <= -1 (x >= 1): no point.
    with pytest.raises(ConvergenceError, match="did not converge"):
        _core.inequality_lp(np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]), np.array([1.0]), 1e-9, 100)


@pytest.mark.parametrize("args, named", [
    ((np.ones((2, 1)), np.ones(3), np.ones(1), 1e-9, 50), "A"),  # rows of A against b
    ((np.array([[np.nan]]), np.ones(1), np.ones(1), 1e-9, 50), "A"),
    ((np.ones((1, 1)), np.ones(1), np.ones(1), 0.0, 50), "tol"),
    ((np.ones((1, 1)), np.ones(1), np.ones(1), 1e-9, 0), "max_iter"),
])
def test_bad_input_is_an_invalid_parameter_naming_it(args, named):
    with pytest.raises(InvalidParameterError, match=named):
        _core.inequality_lp(*args)


def test_non_finite_rows_fail_the_subproblem_not_the_process():
    G = np.ones((3, 6))
    G[1, 2] = np.inf
    c_lin = np.zeros(6)
    c_lin[0] = c_lin[1] = 1.0
    with pytest.raises(ConvergenceError, match="not solved"):
        solve_minimax(G, np.zeros(3), c_lin, 1.0)


def test_a_core_lp_failure_falls_back_to_clarabel(monkeypatch):
    # When the core's LP fails (no convergence, singular normal equations) the
    # subproblem is solved by clarabel instead, to the same optimum.
    rng = np.random.default_rng(11)
    G, h = rng.normal(size=(200, 12)), rng.normal(size=200)
    eq = (np.zeros((0, 12)), np.zeros(0))
    ours = solve_minimax(G, h, np.zeros(12), 0.7, eq)
    assert ours.status == "Solved"

    def fail(*args):
        raise ConvergenceError("the interior-point LP did not converge")

    monkeypatch.setattr(_core, "minimax_lp", fail)
    fallback = solve_minimax(G, h, np.zeros(12), 0.7, eq)
    assert fallback.status.startswith("clarabel ")
    assert abs(fallback.value - ours.value) < 1e-7 * max(1.0, ours.value)
    assert np.max(np.abs(h + G @ fallback.c)) <= fallback.value + 1e-7


def test_the_core_builds_the_same_minimax_lp():
    # _core.minimax_lp forms the rows of minimax_rows itself (G N in the core):
    # the same LP, so the same solution as the generic LP on those rows.
    rng = np.random.default_rng(5)
    E, _ = rest_to_rest_constraints("spline", 12)
    N = null_basis(E)
    box = N[np.abs(N).max(axis=1) > 0]
    G, h = rng.normal(size=(150, 24)), rng.normal(size=150)
    x, _ = _core.minimax_lp(G, h, N, box, 0.4, LP_TOL, LP_MAX_ITERATIONS)
    A, b, q = minimax_rows(G, h, N, box, 0.4)
    y, _ = _core.inequality_lp(A, b, q, LP_TOL, LP_MAX_ITERATIONS)
    assert x.shape == (N.shape[1] + 1,)
    assert abs(x[-1] - y[-1]) < 1e-9 * max(1.0, y[-1])
    assert np.max(A @ x - b) < 1e-8


@pytest.mark.parametrize("args, named", [
    ((np.ones((3, 4)), np.ones(2), np.eye(4), np.eye(4), 0.5), "G"),  # rows of G against h
    ((np.ones((3, 4)), np.ones(3), np.eye(5), np.eye(5), 0.5), "G"),  # columns of G against N
    ((np.ones((3, 4)), np.ones(3), np.eye(4), np.eye(3), 0.5), "trust_box"),
    ((np.ones((3, 4)), np.ones(3), np.eye(4), np.eye(4), 0.0), "delta"),
    ((np.ones((3, 4)), np.ones(3), np.eye(4), np.eye(4), np.inf), "delta"),
    ((np.full((3, 4), np.nan), np.ones(3), np.eye(4), np.eye(4), 0.5), "G"),
])
def test_bad_minimax_input_is_an_invalid_parameter_naming_it(args, named):
    with pytest.raises(InvalidParameterError, match=named):
        _core.minimax_lp(*args, LP_TOL, LP_MAX_ITERATIONS)
