"""The planner's survey in the core (src/survey.rs) against the Python survey
through the provider's signals (the reference, kept in the product for the
nonlinear inverse), and the planner's work on the paper's case pinned."""

from __future__ import annotations

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import _core
from flexspace_rs.errors import InvalidParameterError
from flexspace_rs.planning.components import Components
from flexspace_rs.planning.fixed_tf import FixedTf, survey_by_signals
from flexspace_rs.planning.grid import local_peaks
from flexspace_rs.planning.plan import initial_guess
from flexspace_rs.planning.provider import inverse_provider
from flexspace_rs.planning.scp import _grid_level, _grid_violations

DEG = np.pi / 180


def _problem(family: str, n: int, tf: float, seed: int, y_shift: float = 0.0) -> tuple[FixedTf, np.ndarray]:
    rng = np.random.default_rng(seed)
    sc = fs.Scenario.paper(family=family, n_harmonics=n, yf=(40.0 * DEG + y_shift, 140.0 * DEG - y_shift))
    prov = inverse_provider(sc, tf)
    c0 = initial_guess(sc).ravel()
    prob = FixedTf(prov, Components.of(sc), 0.01, c0)
    # A random coefficient set on the family's equalities A c = b.
    A, b = prov.constraints
    c = c0 + 0.3 * rng.standard_normal(c0.size)
    c = c + A.T @ np.linalg.solve(A @ A.T, b - A @ c)
    return prob, c


CASES = [("harmonic", 3, 12.05, 0, 0.0), ("harmonic", 5, 10.0, 1, 5 * DEG), ("spline", 10, 11.7, 2, 0.0),
         ("spline", 14, 14.0, 3, -8 * DEG)]


def _same(a, b):
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("family,n,tf,seed,shift", CASES)
@pytest.mark.parametrize("floor", [None, 0.3])
@pytest.mark.parametrize("derivatives", [False, True])
def test_core_survey_is_the_python_survey(family, n, tf, seed, shift, floor, derivatives):
    prob, c = _problem(family, n, tf, seed, shift)
    for cols, X in ((prob.affine_cols, prob.affine_dense(c)), (prob.other_cols, prob.other_dense(c))):
        got = prob.survey(c, X, cols, floor=floor, derivatives=derivatives)
        ref = survey_by_signals(prob, c, X, cols, floor=floor, derivatives=derivatives)
        assert got.peak_t.size == ref.peak_t.size > 0
        np.testing.assert_array_equal(got.cols, ref.cols)
        np.testing.assert_array_equal(got.peak_col, ref.peak_col)
        for name in ("ratios", "times", "peak_t", "peak_ratio"):
            _same(getattr(got, name), getattr(ref, name))
        if derivatives:
            _same(got.peak_h, ref.peak_h)
            _same(got.peak_G, ref.peak_G)
        else:
            assert got.peak_h is None and got.peak_G is None
        # Refinement only ever raises a peak above its grid value, never above
        # the true signal: the refined values are the inverse's at the refined times.
        assert np.all(got.ratios >= np.abs(X / prob.comps.eps[cols]).max(axis=0) - 1e-15)


def test_refined_peaks_are_the_inverse_at_their_times():
    prob, c = _problem("harmonic", 3, 12.05, 4)
    s = prob.survey(c, prob.affine_dense(c), prob.affine_cols, derivatives=True)
    cs, V, J = prob.evaluate(c, s.peak_t, prob.affine_groups, derivatives=True)
    k = np.searchsorted(cs, s.peak_col)
    eps = prob.comps.eps[s.peak_col]
    _same(s.peak_h, V[np.arange(k.size), k] / eps)
    _same(s.peak_G, J[np.arange(k.size), k, :] / eps[:, None])
    _same(s.peak_ratio, np.abs(s.peak_h))


def test_grid_peaks_are_the_local_peaks_of_each_column():
    rng = np.random.default_rng(5)
    R = rng.standard_normal((300, 7))
    R[40:45, 2] = 2.5  # a plateau
    R[:, 3] = 0.0  # zeros are no peaks above a floor
    floors = np.array([0.0, 0.5, 1.0, 1e-12, 2.0, 0.1, 3.0])
    idx, col = _core.grid_peaks_of(R, floors)
    ref_i = np.concatenate([local_peaks(R[:, k], floors[k]) for k in range(7)])
    ref_c = np.concatenate([np.full(local_peaks(R[:, k], floors[k]).size, k) for k in range(7)])
    np.testing.assert_array_equal(idx, ref_i)
    np.testing.assert_array_equal(col, ref_c)
    prob, c = _problem("spline", 10, 11.7, 6)
    i2, c2 = _grid_violations(prob, prob.affine_dense(c), 0.2)
    assert i2.size and set(c2) <= set(prob.affine_cols)


def _survey_args(prob, c, **changes):
    prov = prob.provider
    X = prob.affine_dense(c)
    cols = prob.affine_cols
    args = dict(grid=prob.grid, X=X, groups=prob.affine_groups, comp_groups=[prob.comps.groups[k] for k in cols],
                comp_index=prob.comps.index[cols], eps=prob.comps.eps[cols], floor=None, rounds=3, derivatives=True)
    args.update(changes)
    return lambda: prov.survey(c, **args)


@pytest.mark.parametrize("change,named", [
    (lambda m, k: dict(eps=-np.ones(k)), "eps"),
    (lambda m, k: dict(comp_groups=["w"] * k), "groups"),
    (lambda m, k: dict(comp_index=np.full(k, 7)), "index"),
    (lambda m, k: dict(comp_index=-np.ones(k, dtype=int)), "index"),
    (lambda m, k: dict(rounds=-1), "rounds"),
    (lambda m, k: dict(rounds=10_000), "rounds"),
    (lambda m, k: dict(floor=float("nan")), "floor"),
    (lambda m, k: dict(grid=np.zeros(m)), "grid"),
    (lambda m, k: dict(X=np.full((m, k), np.nan)), "values"),
    (lambda m, k: dict(X=np.zeros((10, k))), "values"),
    (lambda m, k: dict(eps=np.ones(3)), "components"),
])
def test_core_survey_refuses_bad_input_naming_it(change, named):
    prob, c = _problem("harmonic", 3, 12.05, 7)
    _survey_args(prob, c)()  # the unchanged arguments are fine
    with pytest.raises(InvalidParameterError, match=named):
        _survey_args(prob, c, **change(prob.grid.size, prob.affine_cols.size))()


def test_grid_peaks_refuses_a_shape_mismatch():
    with pytest.raises(InvalidParameterError, match="values"):
        _core.grid_peaks_of(np.zeros((5, 3)), np.zeros(2))


@pytest.mark.parametrize("family,n,tf,seed,shift", CASES)
@pytest.mark.parametrize("scale", [0.5, 1.001])
def test_exchange_round_is_the_three_calls_it_replaces(family, n, tf, seed, shift, scale):
    """The exchange's one core call (the affine values, their grid samples at the
    level, or the survey when there are none) gives exactly what the affine
    map, the grid peaks and the core survey give one after the other: at half
    the grid maximum (violations) and just above it (a survey with peaks)."""
    prob, c = _problem(family, n, tf, seed, shift)
    X = np.array(prob.affine_dense(c))
    level = scale * np.abs(X / prob.comps.eps[prob.affine_cols]).max()
    idx, col = _grid_violations(prob, X, level)
    ref = prob.survey(c, X, prob.affine_cols, floor=0.9 * level, derivatives=True)
    prob._last_affine = None
    got_idx, got_col, sv = prob.exchange_round(c, _grid_level(level), floor=0.9 * level)
    np.testing.assert_array_equal(prob.affine_dense(c), X)  # the round's values, kept for the point
    np.testing.assert_array_equal(got_idx, idx)
    np.testing.assert_array_equal(got_col, col)
    if scale < 1:
        assert idx.size and sv is None
        return
    assert idx.size == 0 and sv.peak_t.size > 0
    for name in ("cols", "ratios", "times", "peak_t", "peak_col", "peak_ratio", "peak_h", "peak_G"):
        np.testing.assert_array_equal(getattr(sv, name), getattr(ref, name))


def test_exchange_round_refuses_bad_input_naming_it():
    prob, c = _problem("harmonic", 3, 12.05, 7)
    _, groups, index, eps = prob._survey_components(prob.affine_cols)
    prov = prob.provider
    args = dict(c=c, grid=prob.grid, x_ref=prob._X_ref, jac=prob._J_ref, dc=c - prob.c_ref, level=1.0,
                comp_groups=groups, comp_index=index, eps=eps, floor=None, rounds=3)
    prov.round(**args)
    for change, named in ((dict(level=float("nan")), "level"), (dict(x_ref=prob._X_ref[:5]), "x_ref"),
                          (dict(jac=prob._J_ref[:, :, :2]), "jac"), (dict(dc=np.full(c.size, np.inf)), "dc"),
                          (dict(rounds=-2), "rounds")):
        with pytest.raises(InvalidParameterError, match=named):
            prov.round(**{**args, **change})


#: tf* of the paper's case at c18103a (before the core survey), and its number of LPs.
PAPER_TF = 12.053003861285452
#: 34 since the minimax LPs are the core's (src/lp.rs; 32 with clarabel's): the
#: first LP at tf = 10 s has a non-unique optimum (10 rows, 6 coefficients) and
#: the interior-point method returns another point of it, from which the
#: exchange takes one more round at two of the five tf (same tf* to 4e-9 s).
PAPER_LPS = 34
#: tf* at c18103a of two more of the README's scenarios (linear inverse).
BEFORE = {"spline10": (dict(family="spline", n_harmonics=10), 11.724018304223522),
          "weighted": (dict(W_q=20.0, W_u=0.3), 14.978329348399491)}


def test_paper_plan_tf_and_lp_count_pinned():
    p = fs.plan(fs.Scenario.paper())
    assert abs(p.tf - PAPER_TF) < 1e-6
    # A regression guard on the planner's work: the convex subproblems of the
    # whole search (a change that adds LPs shows here, not as a time).
    assert sum(e.subproblems for e in p.history) == PAPER_LPS
    assert p.verification.passed


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_tf_unchanged_by_the_core_survey(name):
    changes, tf = BEFORE[name]
    p = fs.plan(fs.Scenario.paper(**changes))
    assert abs(p.tf - tf) < 1e-6
