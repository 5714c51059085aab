"""The paper's closed-form stable inverse with pre- and post-actuation
(MODEL.md Sec. 6, the paper's (11)-(15)) and the exact inverse of the nonlinear
zero dynamics, computed in the Rust core. The zero dynamics they invert are
those of :mod:`.zero_dynamics`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from . import _core
from ._validate import as_array, as_choice, as_float, as_int, as_vector, shared_options
from .errors import InvalidParameterError
from .trajectory import Trajectory
from .zero_dynamics import HYPERBOLIC_TOL, TAIL_DECAY, LinearizeAt, ZeroDynamics, linearization_point, robot_core  # noqa: F401 (re-exported)

#: Most grid nodes of the nonlinear inverse (about 4 kB each; the core refuses more).
MAX_NODES = _core.MAX_NODES


def reference_output(trajectory: Trajectory, linearize_at: LinearizeAt) -> tuple[float, float]:
    """The tip angles at which to linearize ``trajectory`` (see :func:`linearization_point`)."""
    return linearization_point(linearize_at, trajectory.y0, trajectory.yf)


@dataclass(frozen=True, kw_only=True)
class InverseSamples:
    """The signals of a stable inverse, one row per time: the one list of its
    sample fields (the core returns exactly these keys), shared by
    :class:`StableInverse` and, with a leading axis over trajectories, by
    :class:`StableInverseBatch`.

    Attributes:
        t: (m,) [s], before 0 is pre-actuation, after tf post-actuation.
        y_d, dy_d, ddy_d: (m, 2) desired tip angles and their time derivatives.
        q, dq, ddq: (m, 2 n_modes) elastic coordinates q* = T_q(C) (13) and
            their time derivatives (from (9)-(12) and (8)).
        v, dv, ddv: (m, 3) station (x0, y0, th0) v* = T_v(C), dv* = T_v'(C)
            (14) from momentum, and ddv.
        theta: (m, 2) joint angles theta* = T_y y_d - G q*.
        psi, dpsi, ddpsi: (m, n_dof) the full coordinates psi* = (v*, theta*, q*).
        u: (m, 2) the torque u* = T_u(C) (15) [N m].
        dq_dc, dv_dc, ddv_dc, du_dc: (m, width, 2 n) derivatives of q, v, dv
            and u with respect to the flattened coefficients c (index 2 i + k
            for c[i, k]; ``dv_dc`` is d v / d c, ``ddv_dc`` d dv / d c), or
            None; with ``directions`` (nonlinear method), (m, width, p)
            derivatives along its p columns.
    """

    t: np.ndarray
    y_d: np.ndarray
    dy_d: np.ndarray
    ddy_d: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    v: np.ndarray
    dv: np.ndarray
    ddv: np.ndarray
    theta: np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    ddpsi: np.ndarray
    u: np.ndarray
    dq_dc: np.ndarray | None = None
    dv_dc: np.ndarray | None = None
    ddv_dc: np.ndarray | None = None
    du_dc: np.ndarray | None = None


#: The options of stable_inverse's closed form, which stable_inverse_many shares
#: (with stable_inverse's defaults).
BATCH_OPTIONS = ("linearize_at", "torque", "derivatives", "zero_dynamics", "n_samples")

#: The sampled signals and their coefficient derivatives (None when not asked for).
SIGNALS = tuple(f.name for f in dataclasses.fields(InverseSamples) if not f.name.endswith("_dc"))
DERIVATIVES = tuple(f.name for f in dataclasses.fields(InverseSamples) if f.name.endswith("_dc"))


@dataclass(frozen=True, kw_only=True)
class StableInverse(InverseSamples):
    """The stable inverse of a trajectory, sampled at ``t``: the signals of
    :class:`InverseSamples`, and

    Attributes:
        horizon: (t_start, t_end) where the tails have decayed to TAIL_DECAY.
        trajectory, zero_dynamics, torque, method: what was inverted, and how.
    """

    horizon: tuple[float, float]
    trajectory: Trajectory
    zero_dynamics: ZeroDynamics
    torque: str
    method: str = "linear"
    #: For method="nonlinear": fixed-point iterations, the relative residual after
    #: each, the largest |v row| and |q row| of (1) at the nodes, and the
    #: converged remainder and station angle (a warm start for a neighbour).
    iterations: int = 0
    history: np.ndarray | None = None
    residual_v: float = 0.0
    residual_q: float = 0.0
    rho: np.ndarray | None = None
    th0: np.ndarray | None = None
    #: Most iterations the tangent solve of any direction took (derivatives only).
    tangent_iterations: int = 0

    def warm_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The state that warm-starts a nonlinear solve of a neighbouring trajectory."""
        return None if self.rho is None else (self.rho, self.th0)


def default_times(zd: ZeroDynamics, tf: float, n: int = 2001) -> np.ndarray:
    """About ``n`` times over the whole horizon [-t_pre, tf + t_post], nearly
    uniform, with 0 and tf among them (the desired jerk jumps there)."""
    pre, post = zd.tail_lengths()
    span = pre + tf + post
    pieces = []
    for a, b in ((-pre, 0.0), (0.0, tf), (tf, tf + post)):
        if b > a:
            k = max(2, int(round((n - 1) * (b - a) / span)) + 1)
            pieces.append(np.linspace(a, b, k))
    t = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
    return t


def stable_inverse(
    robot: Any,
    trajectory: Trajectory,
    t: Any = None,
    linearize_at: LinearizeAt = "midpoint",
    torque: str = "nonlinear",
    derivatives: bool = False,
    zero_dynamics: ZeroDynamics | None = None,
    n_samples: int = 2001,
    method: str = "linear",
    nodes: int = 2001,
    tol: float = 1e-11,
    max_iter: int = 200,
    anderson: int = 6,
    warm_start: tuple[np.ndarray, np.ndarray] | None = None,
    directions: Any = None,
) -> StableInverse:
    """The stable inverse of ``trajectory``: the paper's closed form (11)-(15)
    (``method="linear"``), or the exact bounded solution of the nonlinear zero
    dynamics (``method="nonlinear"``).

    Args:
        robot: a :class:`flexspace_rs.Robot`.
        trajectory: a :class:`flexspace_rs.Trajectory`.
        t: (m,) times [s]; default ``n_samples`` points over the whole horizon
            with 0 and tf among them. Linear method only.
        linearize_at: "midpoint", "start", "end" or tip angles (2,) [rad]: the
            reference of the zero dynamics (for "nonlinear", only of the
            iteration's operator; the result does not depend on it).
        torque: "nonlinear" (theta rows of (1)) or "linear" (of M_ref psi'').
            The nonlinear method always uses the nonlinear equations.
        derivatives: also return the coefficient derivatives. For the nonlinear
            method they are the exact tangent of its fixed point (one linear
            solve per direction, not a difference of solves).
        zero_dynamics: reuse a ZeroDynamics (then ``linearize_at`` is ignored).
        method: "linear" (the paper's) or "nonlinear".
        nodes: target number of grid nodes of the nonlinear method (uniform,
            0 and tf on nodes); its error falls like nodes^-4.
        tol: relative residual of the v and q rows of (1) at which the nonlinear
            iteration stops (relative to the largest elastic force |K q|).
        max_iter, anderson: iteration limit and Anderson memory (0: plain Picard).
        warm_start: ``previous.warm_start()`` of a solve on the same grid
            (same tf and nodes): a neighbouring trajectory converges faster.
        directions: (2 n, p) directions in ``coeffs.ravel()`` along which the
            nonlinear method differentiates (default: every coefficient);
            implies ``derivatives``.

    Raises:
        NotHyperbolicError: the zero dynamics at the reference are not hyperbolic.
        ConvergenceError: the nonlinear iteration did not converge (the message
            gives the residual reached).
    """
    robot_core(robot)
    if not isinstance(trajectory, Trajectory):
        raise InvalidParameterError(f"trajectory must be a flexspace_rs.Trajectory, got {type(trajectory).__name__}")
    method = as_choice("method", method, ("linear", "nonlinear"))
    torque, (zero_dynamics,) = _torque_and_zero_dynamics(robot, (trajectory,), linearize_at, torque, derivatives, zero_dynamics)
    if method == "nonlinear":
        if torque != "nonlinear":
            raise InvalidParameterError("torque='linear' is for method='linear'; the nonlinear method always uses the nonlinear equations")
        return _nonlinear(robot, trajectory, t, zero_dynamics, derivatives, nodes, tol, max_iter, anderson, warm_start, directions)
    if directions is not None:
        raise InvalidParameterError("directions is for method='nonlinear'; the linear inverse returns every coefficient's derivative")
    if warm_start is not None:
        raise InvalidParameterError("warm_start is for method='nonlinear'; the linear inverse is in closed form")
    if t is None:
        t = default_times(zero_dynamics, trajectory.tf, as_int("n_samples", n_samples, 2, 10_000_000))
    t = as_vector("t", t)
    d = robot._core.stable_inverse(
        zero_dynamics._core, list(trajectory.y0), list(trajectory.yf), trajectory.tf, trajectory.coeffs, t, torque, bool(derivatives),
        trajectory.core_family,
    )
    return StableInverse(trajectory=trajectory, zero_dynamics=zero_dynamics, torque=torque, **d)


def _torque_and_zero_dynamics(robot, trajectories, linearize_at, torque, derivatives,
                              zero_dynamics) -> tuple[str, list[ZeroDynamics]]:
    """The checked torque and the zero dynamics of each trajectory, for
    stable_inverse and stable_inverse_many: ``zero_dynamics`` for all, or each
    trajectory's own at ``linearize_at``, built once per distinct reference."""
    torque = as_choice("torque", torque, ("nonlinear", "linear"))
    if not isinstance(derivatives, (bool, np.bool_)):
        raise InvalidParameterError(f"derivatives must be True or False, got {derivatives!r}"[:120])
    if zero_dynamics is None:
        built: dict[tuple[float, float], ZeroDynamics] = {}
        zds = []
        for tr in trajectories:
            y_ref = reference_output(tr, linearize_at)
            if y_ref not in built:
                built[y_ref] = ZeroDynamics(robot, y_ref)
            zds.append(built[y_ref])
        return torque, zds
    if not isinstance(zero_dynamics, ZeroDynamics):
        raise InvalidParameterError(f"zero_dynamics must be a ZeroDynamics or None, got {type(zero_dynamics).__name__}")
    if zero_dynamics.robot is not robot:
        raise InvalidParameterError("zero_dynamics was built for another robot")
    return torque, [zero_dynamics] * len(trajectories)


def _nonlinear(robot, trajectory, t, zd, derivatives, nodes, tol, max_iter, anderson, warm_start, directions) -> StableInverse:
    if t is not None:
        raise InvalidParameterError("method='nonlinear' computes on its own uniform grid: pass nodes=N instead of t")
    nc = trajectory.coeffs.size
    if directions is not None:
        directions = as_array("directions", directions, (nc, None))
    elif derivatives:
        directions = np.eye(nc)
    options = _nonlinear_options(nodes, tol, max_iter, anderson)
    rho, th0 = _warm_state(warm_start, zd)
    d = robot._core.nonlinear_stable_inverse(
        zd._core, list(trajectory.y0), list(trajectory.yf), trajectory.tf, trajectory.coeffs, *options, rho, th0,
        trajectory.core_family, directions,
    )
    return StableInverse(trajectory=trajectory, zero_dynamics=zd, torque="nonlinear", method="nonlinear", **d)


def _nonlinear_options(nodes, tol, max_iter, anderson) -> tuple[int, float, int, int]:
    return (
        as_int("nodes", nodes, _core.MIN_NODES, MAX_NODES),
        as_float("tol", tol, positive=True),
        as_int("max_iter", max_iter, 1, _core.MAX_ITERATIONS),
        as_int("anderson", anderson, 0, _core.MAX_ANDERSON),
    )


def _warm_state(warm_start, zd) -> tuple[np.ndarray | None, np.ndarray | None]:
    if warm_start is None:
        return None, None
    try:
        rho, th0 = warm_start
    except (TypeError, ValueError):
        raise InvalidParameterError("warm_start must be the (rho, th0) pair of StableInverse.warm_start()") from None
    rho = as_array("warm_start rho", rho, (None, zd.N.shape[0]))
    return rho, as_array("warm_start th0", th0, (rho.shape[0],))


class NonlinearSolver:
    """Repeated nonlinear stable inverses (``stable_inverse(...,
    method="nonlinear")``) of the members of one family at one final time:
    the same ends, tf and size as ``trajectory``, any coefficients.

    The grid, its operator and the family's exact columns are built once,
    and after a solve with ``directions`` the next solves take chord steps
    with that solve's factorization (a trial near it converges in a few
    steps instead of ~20 Picard/Anderson ones), falling back to the plain
    iteration when the chord does not converge. The result is that of
    :func:`stable_inverse` with the same options, to its tolerance.
    """

    def __init__(self, robot, trajectory: Trajectory, *, linearize_at: LinearizeAt = "midpoint",
                 zero_dynamics: ZeroDynamics | None = None, nodes: int = 2001, tol: float = 1e-11, max_iter: int = 200,
                 anderson: int = 6) -> None:
        self.robot = robot
        self.trajectory = trajectory
        _, (self.zero_dynamics,) = _torque_and_zero_dynamics(robot, (trajectory,), linearize_at, "nonlinear", False, zero_dynamics)
        options = _nonlinear_options(nodes, tol, max_iter, anderson)
        self._core = _core.NonlinearSolver(
            robot._core, self.zero_dynamics._core, list(trajectory.y0), list(trajectory.yf), trajectory.tf, trajectory.coeffs,
            *options, trajectory.core_family,
        )

    def solve(self, trajectory: Trajectory, *, warm_start: tuple[np.ndarray, np.ndarray] | None = None,
              directions: Any = None) -> StableInverse:
        """The nonlinear stable inverse of ``trajectory`` (this solver's family,
        ends and tf), warm-started and with tangents along ``directions`` (2 n,
        p) as in :func:`stable_inverse`. Without ``warm_start``, after a solve
        with directions, the iteration starts from that solve's state moved
        to these coefficients along its tangents (first order in the step's
        part along the directions); before one, cold."""
        ref = self.trajectory
        if (trajectory.core_family, trajectory.tf, trajectory.coeffs.shape, tuple(trajectory.y0), tuple(trajectory.yf)) != (
                ref.core_family, ref.tf, ref.coeffs.shape, tuple(ref.y0), tuple(ref.yf)):
            raise InvalidParameterError(
                "trajectory must have this solver's family, size, ends and tf (and knots) "
                f"({ref.core_family}, {ref.coeffs.shape[0]}, tf = {ref.tf}); make a NonlinearSolver for it"
            )
        if directions is not None:
            directions = as_array("directions", directions, (trajectory.coeffs.size, None))
        rho, th0 = _warm_state(warm_start, self.zero_dynamics)
        d = self._core.solve(trajectory.coeffs, rho, th0, directions)
        return StableInverse(trajectory=trajectory, zero_dynamics=self.zero_dynamics, torque="nonlinear", method="nonlinear", **d)


@dataclass(frozen=True, kw_only=True)
class StableInverseBatch(InverseSamples):
    """Stable inverses of n trajectories at the same times ``t`` (m,): every
    array of :class:`InverseSamples` with a leading axis of length n (``t`` is
    shared), ``horizon`` (n, 2). ``batch[i]`` is trajectory i's
    :class:`StableInverse`."""

    horizon: np.ndarray
    trajectories: tuple[Trajectory, ...]
    zero_dynamics: tuple[ZeroDynamics, ...]
    torque: str

    def __len__(self) -> int:
        return len(self.trajectories)

    def __getitem__(self, i: int) -> StableInverse:
        if not -len(self) <= i < len(self):
            raise IndexError(f"batch index {i} out of range for {len(self)} trajectories")
        arrays = {k: self.t if k == "t" else getattr(self, k)[i] for k in SIGNALS}
        derivs = {k: None if getattr(self, k) is None else getattr(self, k)[i] for k in DERIVATIVES}
        return StableInverse(horizon=tuple(float(x) for x in self.horizon[i]), trajectory=self.trajectories[i],
                             zero_dynamics=self.zero_dynamics[i], torque=self.torque, **arrays, **derivs)


def stable_inverse_many(
    robot: Any,
    trajectories: Sequence[Trajectory],
    t: Any = None,
    **options: Any,
) -> StableInverseBatch:
    """:func:`stable_inverse` (the closed form) of many trajectories in one call,
    in parallel across the cores with the GIL released; exactly the loop of
    single calls, stacked.

    Args:
        trajectories: n :class:`Trajectory` of one family with the same number
            of coefficients (for example other coefficients or other tf).
        t: (m,) times [s] shared by all; default ``n_samples`` points over the
            union of their horizons.
        options: the closed form's options of :func:`stable_inverse`
            (linearize_at, torque, derivatives, zero_dynamics, n_samples) with
            its defaults; ``zero_dynamics`` is one ZeroDynamics for all, by
            default each trajectory's own at ``linearize_at`` (built once per
            distinct reference).
    """
    options = shared_options("stable_inverse_many", stable_inverse, BATCH_OPTIONS, options)
    robot_core(robot)
    trajectories = tuple(trajectories) if isinstance(trajectories, (list, tuple)) else (trajectories,)
    if not trajectories or not all(isinstance(tr, Trajectory) for tr in trajectories):
        raise InvalidParameterError("trajectories must be a non-empty sequence of flexspace_rs.Trajectory")
    first = trajectories[0]
    for i, tr in enumerate(trajectories):
        if tr.core_family != first.core_family or tr.coeffs.shape != first.coeffs.shape:
            raise InvalidParameterError(
                f"trajectories must share one family and coefficient shape to be stacked: trajectory {i} is "
                f"{tr.family} {tr.coeffs.shape}, trajectory 0 {first.family} {first.coeffs.shape}"
            )
    torque, zds = _torque_and_zero_dynamics(robot, trajectories, options["linearize_at"], options["torque"],
                                            options["derivatives"], options["zero_dynamics"])
    if t is None:
        n = as_int("n_samples", options["n_samples"], 2, 10_000_000)
        pre = max(zd.tail_lengths()[0] for zd in zds)
        end = max(tr.tf + zd.tail_lengths()[1] for tr, zd in zip(trajectories, zds))
        t = np.linspace(-pre, end, n)
    t = as_vector("t", t)
    d = robot._core.stable_inverse_many(
        [zd._core for zd in zds],
        np.array([tr.y0 for tr in trajectories]), np.array([tr.yf for tr in trajectories]),
        np.array([tr.tf for tr in trajectories]), np.ascontiguousarray([tr.coeffs for tr in trajectories]),
        t, torque, bool(options["derivatives"]), first.core_family,
    )
    return StableInverseBatch(trajectories=trajectories, zero_dynamics=tuple(zds), torque=torque, **d)
