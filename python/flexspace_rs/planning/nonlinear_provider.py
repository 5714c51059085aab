"""The nonlinear stable inverse behind the planner's narrow interface.

Same calls as :class:`~flexspace_rs.planning.provider.LinearizedInverse`, but
the signals are those of the exact bounded solution of the nonlinear zero
dynamics (``stable_inverse(..., method="nonlinear")``), so that a plan's bounds
hold on the nonlinear robot itself. Nothing is affine in the coefficients any
more: every group is re-evaluated, and the derivatives with respect to the
coefficients are the exact tangents of the solve's fixed point
(``stable_inverse(..., directions=N)``) along an orthonormal basis N of the
directions that keep the family's rest-to-rest equalities A c = b (the null
space of A: column sums for harmonics, fixed end entries for splines).

Each solve lives on its own uniform grid (0 and tf on nodes); values at other
times come from piecewise cubic Hermite interpolation (q with q', v with v',
v' with v'') and cubic splines for u, never across the kinks at 0 and tf, so
the interpolation is fourth-order accurate like the solve itself.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable

import numpy as np
from scipy.linalg import solve_banded

from .. import _core
from ..inversion import NonlinearSolver, StableInverse, stable_inverse
from ..scenario import GROUPS, Scenario
from ..trajectory import Trajectory, rest_to_rest_constraints
from .programs import null_basis
from .signals import Signals, family_constraints, family_trajectory, model_of

#: Nodes of the planner's nonlinear solves during the tf search.
SEARCH_NODES = 1201
#: Nodes of the solve a nonlinear plan is refined and verified on: on the
#: paper's case the peaks of the 40-spline plan move by 8e-5 from 1,201 to
#: 2,001 nodes and 1.5e-5 from 2,001 to 4,001 (fourth order: ~1e-6 left at
#: 4,001); the 20-spline plan's by 1e-9.
FINE_NODES = 4001

#: Relative residual of the search's solves (SEARCH_NODES): their signals move
#: by at most 6e-9 of their bounds from those at the default 1e-11 (the
#: 20-spline smooth start at tf = 12 s, paper's case), three orders below the
#: loop's resolution (1e-5 in r), and a warm solve needs ~20 fixed-point
#: iterations instead of ~31 (the cold 20-spline plan: the same loops, tf* the
#: same to 2e-10 s). The finer solve that refines and verifies a plan keeps 1e-11.
SEARCH_TOL = 1e-9

#: The derivative solves of a coefficient set are reused for any other set
#: within this distance (max norm): the sequential convex loop's late steps are
#: short, its values are always exact, and the trust region absorbs the
#: tiny Jacobian error, so this saves most derivative solves near convergence.
JACOBIAN_REUSE = 5e-3


def constraint_free_directions(n: int, family: str = "harmonic") -> np.ndarray:
    """(2 n, 2 n - rank A) orthonormal directions in c.ravel() that keep the
    family's rest-to-rest equalities A c = b: a basis of the null space of A
    (harmonics: 2 (n - 1), both column sums kept; splines: 2 (n - 6))."""
    A, _ = rest_to_rest_constraints(family, n)
    return null_basis(A)


#: The signals sampled by cubic Hermite interpolation: (values, derivatives).
_HERMITE = {
    "q": ("q", "dq"),
    "dq": ("dq", "ddq"),
    "v": ("v", "dv"),
    "dv": ("dv", "ddv"),
    "psi": ("psi", "dpsi"),
    "dpsi": ("dpsi", "ddpsi"),
}


def spline_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The node slopes of the not-a-knot cubic spline through (x, y) along
    y's first axis (x increasing, at least 4 nodes): scipy's CubicSpline
    system (the same tridiagonal equations and end conditions), solved for
    all of y's columns at once without its input checks and polynomial
    form; with them, the spline is the cubic Hermite interpolant."""
    n = x.size
    dx = np.diff(x)
    dxr = dx.reshape((n - 1,) + (1,) * (y.ndim - 1))
    slope = np.diff(y, axis=0) / dxr
    A = np.zeros((3, n))
    b = np.empty(y.shape)
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    d = x[2] - x[0]  # not-a-knot at the start
    A[1, 0], A[0, 1] = dx[1], d
    b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
    d = x[-1] - x[-3]  # and at the end
    A[1, -1], A[-1, -2] = dx[-2], d
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    return solve_banded((1, 1), A, b.reshape(n, -1), overwrite_ab=True, overwrite_b=True,
                        check_finite=False).reshape(y.shape)


class _Pieces:
    """Interpolation of one solve's signals that never crosses 0 or tf.

    Every signal is a cubic Hermite interpolant of each grid step, evaluated
    directly from the step's two nodes (0 and tf are nodes, so no step
    crosses them): a signal with its derivative (:data:`_HERMITE`) with that
    derivative as the slopes (no fit to build); the others (u and the
    tangents) with the slopes of the not-a-knot cubic spline on each of the
    three pieces (pre-actuation, [0, tf], post-actuation,
    :func:`spline_slopes`), found once when first asked: scipy's CubicSpline
    of each piece, at a fraction of its cost."""

    def __init__(self, inv: StableInverse) -> None:
        t, tf = inv.t, inv.trajectory.tf
        k0 = int(np.argmin(np.abs(t)))
        kf = int(np.argmin(np.abs(t - tf)))
        self.cuts = [(0, k0), (k0, kf), (kf, t.size - 1)]
        self.t, self.tf = t, tf
        self.inv = inv
        #: name -> (slopes at each step's left node, at its right node), each (n - 1, ...).
        self._slopes: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def _step_slopes(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name not in self._slopes:
            if name in _HERMITE:
                df = getattr(self.inv, _HERMITE[name][1])
                self._slopes[name] = (df[:-1], df[1:])
            else:
                values = getattr(self.inv, name)
                if values is None:
                    raise ValueError(f"this solve has no {name}")
                left = np.empty((values.shape[0] - 1,) + values.shape[1:])
                right = np.empty_like(left)
                for a, b in self.cuts:
                    x, y = self.t[a:b + 1], values[a:b + 1]
                    # (A piece of fewer than 4 nodes, possible on a coarse grid: scipy's own end cases.)
                    if x.size >= 4:
                        s = spline_slopes(x, y)
                    else:
                        from scipy.interpolate import CubicSpline  # rare; scipy.interpolate alone takes ~1 s to import

                        s = CubicSpline(x, y, axis=0)(x, 1)
                    left[a:b], right[a:b] = s[:-1], s[1:]
                self._slopes[name] = (left, right)
        return self._slopes[name]

    def weights(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(step index i (m,), Hermite weights (4, m)) of the times t on this
        solve's grid: what :meth:`__call__` needs of t, the same for every
        signal (and for every solve on the same grid), found once per call of
        the provider instead of once per signal."""
        nodes = self.t
        i = np.clip(np.searchsorted(nodes, t, side="right") - 1, 0, nodes.size - 2)
        h = nodes[i + 1] - nodes[i]
        s = (t - nodes[i]) / h
        s2 = s * s
        s3 = s2 * s
        return i, np.stack([2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * h, 3 * s2 - 2 * s3, (s3 - s2) * h])

    def __call__(self, name: str, t: np.ndarray, at: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Signal ``name`` at times t (``at``: :meth:`weights` of t on this grid, if known)."""
        f = getattr(self.inv, _HERMITE[name][0] if name in _HERMITE else name)
        left, right = self._step_slopes(name)
        i, w = self.weights(t) if at is None else at
        # w0 f[i] + w1 left[i] + w2 f[i+1] + w3 right[i] by the core, rows of
        # the trailing axes flattened: one pass, the same numbers as numpy's
        # expression (4.3 -> 1.0 ms for tangents of 2,000 samples x 4 x 78).
        shape = np.shape(i) + f.shape[1:]
        if f[0].size == 0:  # (no directions)
            return np.zeros(shape)
        rows = lambda a: a.reshape(a.shape[0], -1)  # noqa: E731
        out = _core.hermite_samples(rows(f), rows(left), rows(right), np.ravel(i), np.reshape(w, (4, -1)))
        return out.reshape(shape)


class NonlinearInverse:
    """The nonlinear stable inverse at one final time tf (see the module doc).

    Attributes:
        tf, horizon, n_harmonics, family, constraints: as for the linearized provider.
        affine_groups: empty: no group is affine in c.
        resolution: peak-ratio changes below this are not resolved (the
            sequential convex loop's convergence floor).
        nodes: grid nodes of each nonlinear solve.
        solves: how many nonlinear solves this provider has run.
        tangent_solves: how many solves with tangents it has run (derivatives).
    """

    affine_groups: frozenset = frozenset()
    #: The smallest change of a peak ratio the sequential convex loop resolves
    #: on these signals: the solve's residual (1e-11), the interpolation
    #: between its nodes and the reused Jacobian (:data:`JACOBIAN_REUSE`) leave
    #: the true peak ratios of nearby trials scattered by a few 1e-7 and the
    #: model's prediction biased by ~2e-6 near convergence (measured on the
    #: paper's case, 10 splines). 1e-5 in r is ~5e-5 s in tf.
    resolution = 1e-5

    def __init__(self, scenario: Scenario, tf: float, nodes: int = SEARCH_NODES) -> None:
        self.scenario = scenario
        self.tf = float(tf)
        self.robot, self.zero_dynamics = model_of(scenario)
        t_pre, t_post = self.zero_dynamics.tail_lengths()
        self.horizon = (-t_pre, self.tf + t_post)
        self.n_harmonics = scenario.n_harmonics
        self.family = scenario.family
        self.constraints = family_constraints(scenario)
        self.nodes = int(nodes)
        self.tol = SEARCH_TOL if self.nodes <= SEARCH_NODES else 1e-11
        self.solves = 0
        self._cache: dict[bytes, _Pieces] = {}
        self._warm: tuple[np.ndarray, np.ndarray] | None = None
        self._solver: NonlinearSolver | None = None
        self._dirs = constraint_free_directions(self.n_harmonics, self.family)
        #: (c, solve with tangents) of the last derivative evaluation.
        self._jac_ref: tuple[np.ndarray, _Pieces] | None = None
        #: Derivative solves run (each one linear solve per direction).
        self.tangent_solves = 0

    def trajectory(self, c: np.ndarray) -> Trajectory:
        return family_trajectory(self.scenario, self.tf, c)

    def _solve(self, c: np.ndarray) -> _Pieces:
        c = np.ascontiguousarray(np.reshape(c, -1), dtype=float)
        key = c.tobytes()
        if key not in self._cache:
            trajectory = self.trajectory(c)
            if self._solver is None:
                # Before the first derivatives: one-shot solves (a provider
                # that never asks for derivatives, such as the refining and
                # verifying ones, would not pay back the solver's setup).
                inv = stable_inverse(
                    self.robot, trajectory, method="nonlinear", nodes=self.nodes, tol=self.tol,
                    zero_dynamics=self.zero_dynamics, warm_start=self._warm,
                )
            else:
                # From the last tangents' first-order prediction at c (the
                # solver's start without a warm one): a trial's chord then
                # starts O(step^2) from its fixed point.
                inv = self._solver.solve(trajectory)
            self.solves += 1
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = _Pieces(inv)
            self._warm = inv.warm_start()
        return self._cache[key]

    def _tangent(self, c: np.ndarray, base: _Pieces) -> _Pieces:
        """The solve at c with its tangents along the constraint-free directions
        (warm-started from the converged base: its iteration stops at once).
        From the first one on, the solves go through this provider's
        :class:`~flexspace_rs.inversion.NonlinearSolver` (its grid and the
        family's columns kept), whose chord steps use the last tangents'
        factorization."""
        trajectory = self.trajectory(c)
        if self._solver is None:
            self._solver = NonlinearSolver(
                self.robot, trajectory, zero_dynamics=self.zero_dynamics, nodes=self.nodes, tol=self.tol,
            )
        inv = self._solver.solve(trajectory, warm_start=base.inv.warm_start(), directions=self._dirs)
        self.tangent_solves += 1
        return _Pieces(inv)

    def signals(self, c: np.ndarray, t: np.ndarray, derivatives: bool = False, groups: Iterable[str] = GROUPS) -> Signals:
        """q, u, v, v' at times t (m,) [s] for coefficients c, with their exact
        derivatives along the directions that keep A c = b when asked."""
        groups = tuple(groups)
        t = np.asarray(t, dtype=float)
        c = np.reshape(np.asarray(c, dtype=float), -1)
        base = self._solve(c)
        at = base.weights(t)
        values = {g: base(g, t, at) for g in groups}
        jac = {}
        if derivatives:
            ref = self._jac_ref
            if ref is None or np.abs(ref[0] - c).max() > JACOBIAN_REUSE:
                ref = self._jac_ref = (c.copy(), self._tangent(c, base))
            names = {"q": "dq_dc", "u": "du_dc", "v": "dv_dc", "dv": "ddv_dc"}
            at_ref = at if np.array_equal(ref[1].t, base.t) else None  # (one grid per provider: always)
            # Directional derivatives D (m, k, p) along the orthonormal
            # directions N: the Jacobian D N^T acts right on every feasible step.
            # One product for the groups side by side (m stacked (k, p) blocks,
            # k = 10 for all four) instead of one per group: a quarter of the
            # calls, the same numbers (each entry the same dot product over p);
            # the 45-spline step of the main job spent 2.9 s in these products, 1.8 s now.
            D = [ref[1](names[g], t, at_ref) for g in groups]
            if D:
                J = np.concatenate(D, axis=1) @ self._dirs.T
                ends = np.cumsum([d.shape[1] for d in D])
                jac = {g: J[:, e - d.shape[1]:e] for g, d, e in zip(groups, D, ends)}
        return Signals(t=t, values=values, jacobians=jac)

    def inverse(self, c: np.ndarray, t: np.ndarray) -> StableInverse:
        """The nonlinear stable inverse of c, interpolated to times t."""
        base = self._solve(c)
        t = np.asarray(t, dtype=float)
        y, dy, ddy = base.inv.trajectory.sample(t)
        names = ("q", "dq", "ddq", "v", "dv", "ddv", "theta", "psi", "dpsi", "ddpsi", "u")
        at = base.weights(t)
        fields = {name: base(name, t, at) for name in names}
        return replace(base.inv, t=t, y_d=y, dy_d=dy, ddy_d=ddy, horizon=self.horizon, **fields)
