"""Causal rest-to-rest: every motion inside [0, tf] (issue 14).

The stable inverse is non-causal: its internal state qbar = (q, q') of the zero
dynamics (8) leaves its equilibrium before t = 0 (the unstable part, integrated
backward from +inf, the pre-actuation of (11)) and settles after tf (the stable
part, the post-actuation of (12)). Outside [0, tf] the desired output is at
rest, so the zero dynamics are unforced there: on t <= 0 the state lies on the
unstable manifold of the initial equilibrium (its stable part is zero at
t = 0, identically in c), on t >= tf on the stable manifold of the final one.
The motion is causal when these tails vanish, i.e. when qbar(0) and qbar(tf)
are the equilibria (q = q' = 0 at rest, linear or nonlinear model alike): one
equality per hyperbolic eigen-direction, n_u at t = 0 and n_s at tf.

Which equalities. Near the equilibrium the unstable manifold is tangent to the
columns X_u of (10) and is the graph of a map over its q half whenever the
position block X_uq (n_q x n_u) is invertible; likewise the stable manifold
over X_sq. With n_u = n_s = n_q (hyperbolic, non-minimum-phase in every mode
pair) the velocity rows are then implied, and the causal conditions are exactly

    q(0) = 0 (n_u rows),   q(tf) = 0 (n_s rows),

the rows of the whole state at 0 and tf that do not vanish identically. The
rank test (:func:`check_position_blocks`: smallest singular value of X_uq and
X_sq above :data:`RANK_TOL` of their largest) checks that choice for the robot
at hand; the paper's robot has 3.1e-3 / 0.64 and 3.1e-3 / 0.65 (condition ~200).
The tests check the whole state (q and q') at 0 and tf against the equilibrium.

- Linear inverse: q* (13) is affine in c at fixed tf, so the rows are constant
  equalities A_c c = b_c, appended to the family's rest-to-rest (A, b): the
  convex subproblems keep all of them exactly (their null space).
- Nonlinear inverse: q(0), q(tf) of the fixed point depend on c nonlinearly;
  :meth:`CausalInverse.equalities` linearizes them at c through the tangents
  the provider already computes, and :meth:`CausalInverse.onto_constraints`
  moves any c back onto the manifold by chord and Newton steps (least-norm, keeping
  A c = b) before it is surveyed.

The torque is then the rest torque (zero) outside [0, tf]; the bounds are
checked on [0, tf] only (the provider's horizon).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable

import numpy as np

from ..errors import ConvergenceError, InfeasibleError, InvalidParameterError
from ..inversion import StableInverse, stable_inverse
from ..scenario import FAMILY_SIZES, GROUPS, Scenario
from ..trajectory import Trajectory, rest_to_rest_constraints
from .programs import null_basis, project
from .signals import InverseProvider, Signals, model_of

#: Smallest singular value of X_uq and X_sq relative to their largest below
#: which q(0) = 0 (q(tf) = 0) would not pin the unstable (stable) part.
RANK_TOL = 1e-8
#: Singular values of the causal rows (on the free directions) below this
#: fraction of the largest are dropped (the rank test of :meth:`CausalInverse._rows`).
SVD_TOL = 1e-11
#: |q(0)| / eps_q and |q(tf)| / eps_q at which a coefficient set counts as causal.
CAUSAL_TOL = 1e-10
#: Newton steps of :meth:`CausalInverse.onto_constraints` before it gives up.
MAX_NEWTON = 12


def causal_equalities_count(scenario: Scenario) -> int:
    """n_u + n_s: the causal equalities of the scenario (one per hyperbolic eigen-direction)."""
    _, zd = model_of(scenario)
    return zd.n_unstable + zd.n_stable


def free_coefficients(family: str, n: int) -> int:
    """Coefficients of the family of size n left free by its rest-to-rest equalities (2 n - rank A)."""
    A, _ = rest_to_rest_constraints(family, n)
    return 2 * n - (np.linalg.matrix_rank(A) if A.size else 0)


def smallest_causal_size(family: str, equalities: int) -> int | None:
    """The smallest size of the family whose free coefficients exceed ``equalities`` (None: none allowed does)."""
    lo, hi = FAMILY_SIZES[family]
    return next((n for n in range(lo, hi + 1) if free_coefficients(family, n) > equalities), None)


def check_causal_size(scenario: Scenario) -> None:
    """InfeasibleError when the scenario's family has too few free coefficients
    for the causal equalities (it needs more than their number, so that some
    freedom is left to the planner), naming the smallest size that can."""
    m = causal_equalities_count(scenario)
    free = free_coefficients(scenario.family, scenario.size)
    if free > m:
        return
    n_min = smallest_causal_size(scenario.family, m)
    fix = f"the smallest {scenario.family} family that can is family_size = {n_min}" if n_min else \
        f"no {scenario.family} family size allowed ({FAMILY_SIZES[scenario.family]}) can"
    raise InfeasibleError(
        f"a causal plan needs more free coefficients than its {m} causal equalities (n_u + n_s: the pre- and "
        f"post-actuation removed): the {scenario.family} family of size {scenario.size} has {free} after rest to "
        f"rest; {fix}")


def check_position_blocks(scenario: Scenario) -> None:
    """The rank test behind the choice of rows (module doc): InvalidParameterError if it fails."""
    _, zd = model_of(scenario)
    n_q = zd.X_u.shape[0] // 2
    if zd.n_unstable != n_q or zd.n_stable != n_q:
        raise InvalidParameterError(
            f"causal plans need as many unstable and stable zero-dynamics modes as elastic coordinates ({n_q}); this "
            f"robot has {zd.n_unstable} unstable and {zd.n_stable} stable")
    for name, X in (("X_uq", zd.X_u[:n_q]), ("X_sq", zd.X_s[:n_q])):
        sv = np.linalg.svd(X, compute_uv=False)
        if sv[-1] < RANK_TOL * sv[0]:
            raise InvalidParameterError(
                f"causal plans: the position block {name} of the zero dynamics' invariant basis (10) is singular "
                f"(singular values {sv[-1]:.3g} / {sv[0]:.3g}), so q = 0 does not pin the internal state")


class CausalInverse:
    """An inverse provider whose plans are causal (see the module doc).

    Same calls as the provider it wraps, with its horizon cut to [0, tf] (the
    planner's grids, peaks and verification live there), and:

    Attributes:
        inner: the wrapped provider (linear or nonlinear).
        family_constraints: (A, b), the family's rest-to-rest equalities.
        constraints: (A, b) with the causal rows appended (linear inverse: exact,
            constant), or the family's alone (nonlinear: see :meth:`equalities`).
    """

    def __init__(self, inner: InverseProvider) -> None:
        self.inner = inner
        self.scenario: Scenario = inner.scenario
        check_position_blocks(self.scenario)
        self.tf = inner.tf
        self.horizon = (0.0, inner.tf)
        self.tail_modes = None
        self.n_harmonics = inner.n_harmonics
        self.family = inner.family
        self.affine_groups = inner.affine_groups
        self.family_constraints = inner.constraints
        self._ends = np.array([0.0, inner.tf])
        self._eps = np.tile(np.asarray(self.scenario.eps_q, dtype=float), 2)
        self._affine = "q" in inner.affine_groups
        #: The causal equalities of the linear inverse (13) at this tf, exact:
        #: the linear inverse's constraints, and the nonlinear one's first guess.
        self.linear_constraints = self._rows(*self._linear_residual(), self._c_mid())
        self.constraints = self.linear_constraints if self._affine else self.family_constraints
        #: G of the last linearization (:meth:`equalities`): the chord of the Newton steps.
        self._chord: np.ndarray | None = None

    def __getattr__(self, name: str):
        # Everything else (resolution, solves, robot, zero_dynamics, ...) is the wrapped provider's.
        return getattr(self.__dict__["inner"], name)

    def _c_mid(self) -> np.ndarray:
        return project(np.zeros(2 * self.n_harmonics), self.family_constraints)

    def _linear_residual(self) -> tuple[np.ndarray, np.ndarray]:
        """(g, G) of the linear inverse (13) at the family's least-norm coefficients (exact: q* is affine in c)."""
        robot, zd = model_of(self.scenario)
        inv = stable_inverse(robot, self.inner.trajectory(self._c_mid()), t=self._ends, torque="linear",
                             derivatives=True, zero_dynamics=zd)
        g = inv.q.reshape(-1) / self._eps
        return g, inv.dq_dc.reshape(g.size, -1) / self._eps[:, None]

    def residual(self, c: np.ndarray, derivatives: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """(g (2 n_q,), G (2 n_q, 2 n) or None): (q(0), q(tf)) / eps_q of the
        wrapped inverse at c and its derivative in c."""
        s = self.inner.signals(c, self._ends, derivatives=derivatives, groups=("q",))
        g = s.values["q"].reshape(-1) / self._eps
        G = s.jacobians["q"].reshape(g.size, -1) / self._eps[:, None] if derivatives else None
        return g, G

    def equalities(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(E, e): the family's equalities A c' = b and the causal ones
        linearized at c, G (c' - c) = -g(c) (see :meth:`_rows`); for the linear
        inverse, exact and constant (one null basis for the whole loop)."""
        if self._affine:
            return self.constraints
        c = project(np.asarray(c, dtype=float).ravel(), self.family_constraints)
        g, G = self.residual(c, derivatives=True)
        self._chord = G
        return self._rows(g, G, c)

    def _rows(self, g: np.ndarray, G: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The family's (A, b) and G (c' - c) = -g as orthonormal rows W
        orthogonal to A's (well conditioned next to them): with G N = U S V^T
        on the null basis N of A, W = V^T N^T and W c' = W c - S^-1 U^T g.

        The rank test: directions with a singular value below :data:`SVD_TOL`
        of the largest are dropped. They come from the long-tf limit, where
        q(0) and q(tf) depend on c through ever higher derivatives of y_d at 0
        and tf weighted by (lambda tf)^-k: their residual u_k^T g is then as
        small as S_k (the tails themselves vanish along them), while their row
        would only carry round-off."""
        A, b = self.family_constraints
        N = null_basis(A)
        U, S, Vt = np.linalg.svd(G @ N, full_matrices=False)
        keep = S > SVD_TOL * S[0]
        U, S, Vt = U[:, keep], S[keep], Vt[keep]
        W = Vt @ N.T
        return np.vstack([A, W]), np.concatenate([b, W @ c - (U.T @ g) / S])

    def onto_constraints(self, c: np.ndarray) -> np.ndarray:
        """c (2 n,) moved onto the causal equalities: for the linear inverse the
        least-norm projection; for the nonlinear one, from that projection,
        least-norm (chord, then Newton) steps on g(c) = 0 that keep A c = b, until
        |g| <= CAUSAL_TOL. Raises ConvergenceError when they do not get there
        (or the inverse cannot follow)."""
        c = project(project(np.asarray(c, dtype=float).ravel(), self.family_constraints), self.linear_constraints)
        if self._affine:
            return c
        # Chord steps with the last linearization's G (a trial lies near it; no
        # tangent solve), then Newton steps with G at the iterate.
        for k in range(MAX_NEWTON):
            g, _ = self.residual(c)
            if float(np.abs(g).max()) <= CAUSAL_TOL:
                return c
            chord = self._chord is not None and k < MAX_NEWTON // 2
            c = project(c, self._rows(g, self._chord, c) if chord else self.equalities(c))
        g, _ = self.residual(c)
        if float(np.abs(g).max()) <= CAUSAL_TOL:
            return c
        raise ConvergenceError(f"the causal equalities could not be met from this start: |q(0), q(tf)| / eps_q = "
                               f"{float(np.abs(g).max()):.3g} after {MAX_NEWTON} Newton steps")

    def trajectory(self, c: np.ndarray) -> Trajectory:
        return self.inner.trajectory(c)

    def signals(self, c: np.ndarray, t: np.ndarray, derivatives: bool = False, groups: Iterable[str] = GROUPS) -> Signals:
        return self.inner.signals(c, t, derivatives=derivatives, groups=groups)

    def inverse(self, c: np.ndarray, t: np.ndarray) -> StableInverse:
        """The wrapped provider's inverse at t, its horizon [0, tf]."""
        return replace(self.inner.inverse(c, t), horizon=self.horizon)


def causal(provider: InverseProvider) -> InverseProvider:
    """The causal version of a provider when its scenario asks for it (``Scenario.causal``), else the provider."""
    return CausalInverse(provider) if provider.scenario.causal else provider
