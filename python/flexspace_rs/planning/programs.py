"""The convex subproblems of the sequential convex loop: the minimax LPs by
the core's interior-point method (``src/lp.rs``), the energy SOCPs by clarabel.

Every subproblem lives in the flattened coefficients c (2 n,), linearized
around a point c_lin, with the trajectory family's rest-to-rest equalities
A c = b (:func:`flexspace_rs.trajectory.rest_to_rest_constraints`: the column
sums sum_i c_ik = 1 of (5) for harmonics, the six fixed end entries per output
for splines; the harmonic ones by default) and a box trust region |c - c_lin|_inf <= delta. The constraint rows are the
working-set samples, already divided by their bounds: row i says
``|h_i + G_i (c - c_lin)| <= level``.

- :func:`solve_minimax`: min r s.t. every row <= r (an LP; the W = 0 problem),
  in the free coordinates z of c = c_lin + N z (N an orthonormal basis of the
  null space of A): the equalities hold by construction and the LP, whose
  cost grows like rows x variables^2, loses rank(A) variables.
- :func:`solve_energy`: min J_e (4) by quadrature s.t. every row <= 1, with
  second-order cones for |q(t_j)|_2 and |u(t_j)|_2 (an SOCP; W > 0).

clarabel form: min 1/2 x'Px + q'x s.t. A x + s = b, s in the cones, the cones
covering A's rows in order (zero cone, nonnegative cone, second-order cones);
P is CSC and only its upper triangle is read.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import clarabel
import numpy as np

from .. import _core
from ..errors import ConvergenceError, FlexspaceError
from ..trajectory import rest_to_rest_constraints

_OK = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)


@dataclass(frozen=True)
class Subproblem:
    """The solution of one convex subproblem.

    Attributes:
        c: (2 n,) coefficients.
        value: predicted objective: the peak ratio r (minimax) or J_e (energy).
        status: the solver's status, as a string ("Solved" for an LP the core
            solved, "clarabel <status>" for one that fell back to clarabel).
        rows: number of constraint rows.
        solve_time: [s].
    """

    c: np.ndarray
    value: float
    status: str
    rows: int
    solve_time: float


def _settings(equilibrate: bool = True) -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False  # clarabel prints by default
    s.equilibrate_enable = equilibrate
    return s


Equalities = tuple[np.ndarray, np.ndarray]


def _equalities(p: int, eq: Equalities | None) -> Equalities:
    """(A, b) of the rest-to-rest equalities on c (p,): ``eq`` or the harmonic column sums."""
    if eq is None:
        return rest_to_rest_constraints("harmonic", p // 2)
    A, b = np.asarray(eq[0], dtype=float), np.asarray(eq[1], dtype=float)
    if A.ndim != 2 or A.shape[1] != p or b.shape != (A.shape[0],):
        raise ValueError(f"equalities (A, b) must be (m, {p}) and (m,), got {A.shape} and {b.shape}")
    return A, b


def project(c: np.ndarray, eq: Equalities | None = None) -> np.ndarray:
    """c (2 n,) moved (by at most the solver's tolerance) onto A c = b exactly, by
    the least-norm correction c + A^T (A A^T)^-1 (b - A c) (harmonic sums by default)."""
    c = np.array(c, dtype=float).ravel()
    A, b = _equalities(c.size, eq)
    if A.shape[0] == 0:
        return c
    return c + _least_norm(A) @ (b - A @ c)


def _least_norm(A: np.ndarray) -> np.ndarray:
    """A^T (A A^T)^-1 (p, m), read-only and cached like :func:`null_basis`
    (two projections per LP, always onto the same few A)."""
    A = np.ascontiguousarray(A, dtype=float)
    return _least_norm_of(A.tobytes(), *A.shape)


@functools.lru_cache(maxsize=32)
def _least_norm_of(A_bytes: bytes, m: int, p: int) -> np.ndarray:
    A = np.frombuffer(A_bytes).reshape(m, p)
    P = np.linalg.solve(A @ A.T, A).T
    P.setflags(write=False)
    return P


@dataclass(frozen=True)
class Csc:
    """A matrix in the compressed sparse column arrays clarabel reads
    (column j's entries are data[indptr[j]:indptr[j + 1]], rows ascending)."""

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    shape: tuple[int, int]
    has_canonical_format: bool = True  # sorted rows, no duplicates

    @classmethod
    def from_entries(cls, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]) -> "Csc":
        """From (row, column, value) entries, each position at most once (zeros kept)."""
        order = np.lexsort((rows, cols))
        counts = np.bincount(cols, minlength=shape[1])
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(indptr, rows[order].astype(np.int64), np.asarray(vals, dtype=float)[order], shape)

    @classmethod
    def from_dense(cls, A: np.ndarray) -> "Csc":
        """The nonzero entries of a dense matrix."""
        cols, rows = np.nonzero(A.T)  # column-major order, rows ascending within a column
        return cls.from_entries(rows, cols, A[rows, cols], A.shape)

    @classmethod
    def zeros(cls, n: int) -> "Csc":
        return cls(np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), (n, n))


def _solve(P: Csc, q, A: Csc, b, cones, equilibrate: bool = True) -> tuple[np.ndarray, str, float]:
    """Solve; a problem that fails without equilibration is solved once more with it
    (causal spline plans with graded knots: InsufficientProgress otherwise at 30-40 splines)."""
    solver = clarabel.DefaultSolver(P, q, A, b, cones, _settings(equilibrate))
    sol = solver.solve()
    status = str(sol.status).split(".")[-1]
    if sol.status not in _OK and not equilibrate:
        return _solve(P, q, A, b, cones, equilibrate=True)
    if sol.status not in _OK:
        raise ConvergenceError(f"clarabel could not solve a planning subproblem: status {status}")
    return np.asarray(sol.x), status, float(sol.solve_time)


def null_basis(E: np.ndarray) -> np.ndarray:
    """(p, p - rank E) orthonormal basis of the null space of E (m, p), read-only
    and cached (the planner asks for the same few E over and over)."""
    E = np.ascontiguousarray(E, dtype=float)
    if E.shape[0] == 0:
        return np.eye(E.shape[1])
    return _null_basis(E.tobytes(), *E.shape)


@functools.lru_cache(maxsize=32)
def _null_basis(E_bytes: bytes, m: int, p: int) -> np.ndarray:
    from scipy.linalg import null_space

    N = null_space(np.frombuffer(E_bytes).reshape(m, p))
    N[np.abs(N) < 1e-15] = 0.0  # exact unit columns for the spline family
    N.setflags(write=False)
    return N


#: The minimax LPs' tolerance (duality gap and primal residual, relative) and
#: iteration cap in the core's interior-point method (``src/lp.rs``); it takes
#: 10-20 iterations on the planner's LPs.
LP_TOL = 1e-9
LP_MAX_ITERATIONS = 200


def solve_minimax(G: np.ndarray, h: np.ndarray, c_lin: np.ndarray, delta: float, eq: Equalities | None = None) -> Subproblem:
    """min r over (c, r) s.t. |h_i + G_i (c - c_lin)| <= r, E c = e, |c - c_lin| <= delta.

    Solved in z with c = c_lin + N z (c_lin must satisfy E c = e; see :func:`project`),
    by the core's dense interior-point method (``src/lp.rs``: a few dozen
    variables against up to thousands of dense rows, where a sparse conic
    solver spends most of its time on bookkeeping).

    Args:
        G: (R, p) row gradients, h: (R,) row values at c_lin (both divided by the bounds).
        c_lin: (p,) linearization point; delta: trust-region half-width.
        eq: (E, e), the rest-to-rest equalities E c = e (default: the harmonic column sums).

    Raises:
        ConvergenceError: the LP was not solved (non-finite rows, or neither
            the core nor clarabel solved it).
    """
    t0 = time.perf_counter()
    R, p = G.shape
    if not (np.isfinite(G).all() and np.isfinite(h).all()):
        raise ConvergenceError(f"a planning subproblem (an LP of {R} rows) was not solved: non-finite rows")
    E, e = _equalities(p, eq)
    c_lin = project(c_lin, (E, e))
    N = null_basis(E)
    k = N.shape[1]
    # The box |N z| <= delta: rows of N that are zero (fixed entries) drop out.
    box = N[np.abs(N).max(axis=1, initial=0.0) > 0]
    x, status = minimax_lp(G, h, N, box, float(delta))
    return Subproblem(c=project(c_lin + N @ x[:k], (E, e)), value=float(x[-1]), status=status, rows=2 * R + 2 * box.shape[0] + 1,
                      solve_time=time.perf_counter() - t0)


def minimax_rows(G: np.ndarray, h: np.ndarray, N: np.ndarray, box: np.ndarray, delta: float):
    """(A, b, q) of the minimax LP min q'x s.t. A x <= b in x = (z, r): the rows
    +-(h + G N z) - r <= 0, the trust box +-box z <= delta, and r >= 0 (keeps
    the LP bounded with an empty working set). The core builds the same LP
    itself (``src/lp.rs``, ``solve_minimax_lp``)."""
    R, k = G.shape[0], N.shape[1]
    nb = box.shape[0]
    A = np.zeros((2 * R + 2 * nb + 1, k + 1))
    A[:R, :k] = G @ N
    A[R:2 * R, :k] = -A[:R, :k]
    A[:2 * R, k] = -1.0
    A[2 * R:2 * R + nb, :k] = box
    A[2 * R + nb:2 * R + 2 * nb, :k] = -box
    A[-1, k] = -1.0
    b = np.concatenate([-h, h, np.full(2 * nb, float(delta)), [0.0]])
    q = np.zeros(k + 1)
    q[-1] = 1.0
    return A, b, q


def lp_core(G: np.ndarray, h: np.ndarray, N: np.ndarray, box: np.ndarray, delta: float) -> tuple[np.ndarray, str]:
    """The minimax LP (:func:`minimax_rows`) by the core's interior-point
    method, which builds it too (G N as one single-threaded product in the
    core: numpy's threaded BLAS waited ~12 ms per product for a core on a
    loaded 2-core machine), and by :func:`lp_clarabel` when that fails (no
    convergence or singular normal equations): (x, status), status "Solved"
    or "clarabel <status>"."""
    try:
        x, _ = _core.minimax_lp(G, h, N, box, delta, LP_TOL, LP_MAX_ITERATIONS)
        return x, "Solved"
    except FlexspaceError:
        x, status = lp_clarabel(G, h, N, box, delta)
        return x, f"clarabel {status}"


def lp_clarabel(G: np.ndarray, h: np.ndarray, N: np.ndarray, box: np.ndarray, delta: float) -> tuple[np.ndarray, str]:
    """The same LP by clarabel: unequilibrated first (the rows are already
    divided by their bounds and z is O(1), so equilibration only costs time),
    then with equilibration when that fails (see :func:`_solve`).

    Raises:
        ConvergenceError: neither solved it.
    """
    A, b, q = minimax_rows(G, h, N, box, delta)
    x, status, _ = _solve(Csc.zeros(A.shape[1]), q, Csc.from_dense(A), b, [clarabel.NonnegativeConeT(A.shape[0])], equilibrate=False)
    return x, status


#: The solver of the minimax LPs (G, h, N, box, delta) -> (x, status): :func:`lp_core`;
#: benches/planner_bench.py swaps in :func:`lp_clarabel` to time the plan
#: with clarabel's LPs in the same run.
minimax_lp = lp_core


@dataclass(frozen=True)
class Quadrature:
    """J_e (4) by quadrature, linearized at c_lin.

    J_e ~ sum_j w_j (W_q |q_j + Q_j (c - c_lin)|_2 + W_u |u_j + U_j (c - c_lin)|_2).

    Attributes:
        w: (M,) quadrature weights [s]; W_q, W_u: the weights of (4).
        q, Q: (M, nq) and (M, nq, p); u, U: (M, 2) and (M, 2, p).
    """

    w: np.ndarray
    W_q: float
    W_u: float
    q: np.ndarray
    Q: np.ndarray
    u: np.ndarray
    U: np.ndarray

    def value(self, q: np.ndarray, u: np.ndarray) -> float:
        """J_e for sampled q (M, nq) and u (M, 2)."""
        return float(self.w @ (self.W_q * np.linalg.norm(q, axis=1) + self.W_u * np.linalg.norm(u, axis=1)))


def solve_energy(G: np.ndarray, h: np.ndarray, c_lin: np.ndarray, delta: float, quad: Quadrature, level: float = 1.0,
                 eq: Equalities | None = None) -> Subproblem:
    """min J_e(c) (linearized, by quadrature) s.t. |h_i + G_i (c - c_lin)| <= level, E c = e, trust box.

    Variables x = (c (p), s (M) if W_q > 0, z (M) if W_u > 0), with the epigraph
    cones (s_j, q_j(c)) and (z_j, u_j(c)) of Eq. (4).
    """
    R, p = G.shape
    M = quad.w.size
    parts = [("q", quad.W_q, quad.q, quad.Q), ("u", quad.W_u, quad.u, quad.U)]
    parts = [pt for pt in parts if pt[1] > 0]
    n = p + M * len(parts)
    E, e = _equalities(p, eq)
    m = E.shape[0]
    I = np.eye(p)
    g0 = h - G @ c_lin
    Z = lambda r: np.zeros((r, n - p))  # noqa: E731
    A_lin = np.vstack(
        [
            np.hstack([E, Z(m)]),
            np.hstack([G, Z(R)]),
            np.hstack([-G, Z(R)]),
            np.hstack([I, Z(p)]),
            np.hstack([-I, Z(p)]),
        ]
    )
    b_lin = np.concatenate([e, level - g0, level + g0, c_lin + delta, -(c_lin - delta)])
    cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(2 * R + 2 * p)]
    # Entries (rows, columns, values) of A: the dense linear block's nonzeros,
    # then each epigraph cone's rows below it (every Jacobian entry kept).
    lin_c, lin_r = np.nonzero(A_lin.T)
    ent_r, ent_c, ent_v, rhs = [lin_r], [lin_c], [A_lin[lin_r, lin_c]], [b_lin]
    top = A_lin.shape[0]
    q = np.zeros(n)
    for k, (_, W, val, jac) in enumerate(parts):
        d = val.shape[1]
        off = p + k * M
        q[off:off + M] = W * quad.w
        # Cone j: (epigraph_j, val_j + jac_j (c - c_lin)) = b - A x, rows j (1 + d) ...
        rows = M * (1 + d)
        head = np.arange(M) * (1 + d)
        body = (head[:, None] + 1 + np.arange(d)[None, :]).ravel()  # (M d,)
        ent_r.append(top + np.concatenate([head, np.repeat(body, p)]))
        ent_c.append(np.concatenate([off + np.arange(M), np.tile(np.arange(p), M * d)]))
        ent_v.append(np.concatenate([-np.ones(M), -jac.reshape(M * d * p)]))
        b = np.zeros(rows)
        b[body] = (val - np.einsum("jdp,p->jd", jac, c_lin)).ravel()
        cones.extend(clarabel.SecondOrderConeT(1 + d) for _ in range(M))
        rhs.append(b)
        top += rows
    A_all = Csc.from_entries(np.concatenate(ent_r), np.concatenate(ent_c), np.concatenate(ent_v), (top, n))
    x, status, t = _solve(Csc.zeros(n), q, A_all, np.concatenate(rhs), cones)
    return Subproblem(c=project(x[:p], (E, e)), value=float(q @ x), status=status, rows=A_all.shape[0], solve_time=t)
