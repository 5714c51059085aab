"""Linearized zero dynamics (MODEL.md Sec. 5) and the paper's closed-form stable
inverse with pre- and post-actuation (Sec. 6), computed in the Rust core."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

from . import _core
from ._validate import as_array, as_choice, as_float, as_int, as_pair
from .errors import InvalidParameterError
from .trajectory import Trajectory

#: Relative decay of the pre/post-actuation tails at which the horizon is cut.
TAIL_DECAY = _core.TAIL_DECAY
#: |Re lambda| < HYPERBOLIC_TOL * |lambda|max makes the zero dynamics non-hyperbolic.
HYPERBOLIC_TOL = _core.HYPERBOLIC_TOL
#: Most grid nodes of the nonlinear inverse (about 4 kB each; the core refuses more).
MAX_NODES = _core.MAX_NODES

LinearizeAt = Union[str, Sequence[float]]

_MATRICES = (
    "M_ref M_v1 M_q1 M_y1 M_v2 M_q2 M_q3 M_q4 M_y2 T_y G N E A B_z X_s X_u J_s J_u B_s B_u S_q S_y"
).split()


class ZeroDynamics:
    """The linearized zero dynamics at rest at tip angles ``y_ref`` [rad].

    Attributes (numpy arrays): the matrices of (6)-(8) ``M_v1, M_q1, M_y1,
    M_v2, M_q2, M_q3, M_q4, M_y2``, ``T_y``, ``G`` (theta = T_y y - G q),
    ``N``, ``E``, ``A`` and ``B_z`` of (8), the real orthonormal invariant
    bases ``X_s``, ``X_u`` and ``J_s``, ``J_u``, ``B_s``, ``B_u`` of (10), and
    the station maps ``S_q``, ``S_y`` (v = S_q q + S_y (y_d - y_d(0))).

    Raises:
        NotHyperbolicError: an eigenvalue of A lies on the imaginary axis.
    """

    def __init__(self, robot: Any, y_ref: Sequence[float]) -> None:
        from .robot import Robot

        if not isinstance(robot, Robot):
            raise InvalidParameterError(f"robot must be a flexspace_rs.Robot, got {type(robot).__name__}")
        self.robot = robot
        self.y_ref = as_pair("y_ref", y_ref)
        self._core = robot._core.zero_dynamics(list(self.y_ref))
        for name, m in self._core.matrices().items():
            m.setflags(write=False)
            setattr(self, name, m)
        ev = self._core.eigenvalues()
        self.eigenvalues = ev[:, 0] + 1j * ev[:, 1]
        self.psi_ref = self._core.psi_ref

    @property
    def n_stable(self) -> int:
        return int(np.sum(self.eigenvalues.real < 0))

    @property
    def n_unstable(self) -> int:
        return int(np.sum(self.eigenvalues.real > 0))

    def tail_lengths(self, decay: float = TAIL_DECAY) -> tuple[float, float]:
        """(t_pre, t_post) [s]: where ||exp(-J_u t)|| and ||exp(J_s t)|| fall below ``decay``."""
        decay = as_float("decay", decay)
        if not 1e-300 <= decay < 1:
            raise InvalidParameterError(f"decay must be in [1e-300, 1), got {decay}")
        return self._core.tail_lengths(decay)

    def __repr__(self) -> str:
        return f"ZeroDynamics(y_ref={self.y_ref}, {self.n_stable} stable / {self.n_unstable} unstable)"


def reference_output(trajectory: Trajectory, linearize_at: LinearizeAt) -> tuple[float, float]:
    """The tip angles at which to linearize: "midpoint" (default), "start", "end", or a pair [rad]."""
    if isinstance(linearize_at, str):
        choice = as_choice("linearize_at", linearize_at, ("midpoint", "start", "end"))
        y0, yf = np.asarray(trajectory.y0), np.asarray(trajectory.yf)
        y = {"midpoint": (y0 + yf) / 2, "start": y0, "end": yf}[choice]
        return float(y[0]), float(y[1])
    return as_pair("linearize_at", linearize_at)


@dataclass(frozen=True)
class StableInverse:
    """The stable inverse of a trajectory, sampled at ``t``. One row per time.

    Attributes:
        t: (m,) [s], before 0 is pre-actuation, after tf post-actuation.
        y_d, dy_d, ddy_d: (m, 2) desired tip angles and derivatives.
        q, dq, ddq: (m, 2 n_modes) elastic coordinates q* and derivatives.
        v, dv, ddv: (m, 3) station (x0, y0, th0) from momentum.
        theta: (m, 2) joint angles theta* = T_y y_d - G q*.
        psi, dpsi, ddpsi: (m, n_dof) the full coordinates.
        u: (m, 2) the torque u* [N m].
        horizon: (t_start, t_end) where the tails have decayed to TAIL_DECAY.
        dq_dc, dv_dc, ddv_dc, du_dc: (m, width, 2 n) derivatives with respect
            to the flattened coefficients (index 2 i + k for c[i, k]), or None;
            with ``directions`` (nonlinear method), (m, width, p) derivatives
            along its p columns.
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
    horizon: tuple[float, float]
    trajectory: Trajectory
    zero_dynamics: ZeroDynamics
    torque: str
    dq_dc: np.ndarray | None = None
    dv_dc: np.ndarray | None = None
    ddv_dc: np.ndarray | None = None
    du_dc: np.ndarray | None = None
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
    from .robot import Robot

    if not isinstance(robot, Robot):
        raise InvalidParameterError(f"robot must be a flexspace_rs.Robot, got {type(robot).__name__}")
    if not isinstance(trajectory, Trajectory):
        raise InvalidParameterError(f"trajectory must be a flexspace_rs.Trajectory, got {type(trajectory).__name__}")
    torque = as_choice("torque", torque, ("nonlinear", "linear"))
    method = as_choice("method", method, ("linear", "nonlinear"))
    if not isinstance(derivatives, (bool, np.bool_)):
        raise InvalidParameterError(f"derivatives must be True or False, got {derivatives!r}"[:120])
    if zero_dynamics is None:
        zero_dynamics = ZeroDynamics(robot, reference_output(trajectory, linearize_at))
    elif not isinstance(zero_dynamics, ZeroDynamics):
        raise InvalidParameterError(f"zero_dynamics must be a ZeroDynamics or None, got {type(zero_dynamics).__name__}")
    elif zero_dynamics.robot is not robot:
        raise InvalidParameterError("zero_dynamics was built for another robot")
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
    t = as_array("t", np.atleast_1d(t), (None,))
    d = robot._core.stable_inverse(
        zero_dynamics._core, list(trajectory.y0), list(trajectory.yf), trajectory.tf, trajectory.coeffs, t, torque, bool(derivatives),
        trajectory.family,
    )
    return StableInverse(trajectory=trajectory, zero_dynamics=zero_dynamics, torque=torque, **d)


def _nonlinear(robot, trajectory, t, zd, derivatives, nodes, tol, max_iter, anderson, warm_start, directions) -> StableInverse:
    if t is not None:
        raise InvalidParameterError("method='nonlinear' computes on its own uniform grid: pass nodes=N instead of t")
    nc = trajectory.coeffs.size
    if directions is not None:
        directions = as_array("directions", directions, (nc, None))
    elif derivatives:
        directions = np.eye(nc)
    nodes = as_int("nodes", nodes, 16, MAX_NODES)
    tol = as_float("tol", tol, positive=True)
    max_iter = as_int("max_iter", max_iter, 1, 100_000)
    anderson = as_int("anderson", anderson, 0, 50)
    rho = th0 = None
    if warm_start is not None:
        try:
            rho, th0 = warm_start
        except (TypeError, ValueError):
            raise InvalidParameterError("warm_start must be the (rho, th0) pair of StableInverse.warm_start()") from None
        rho = as_array("warm_start rho", rho, (None, zd.N.shape[0]))
        th0 = as_array("warm_start th0", th0, (rho.shape[0],))
    d = robot._core.nonlinear_stable_inverse(
        zd._core, list(trajectory.y0), list(trajectory.yf), trajectory.tf, trajectory.coeffs, nodes, tol, max_iter, anderson, rho, th0,
        trajectory.family, directions,
    )
    return StableInverse(trajectory=trajectory, zero_dynamics=zd, torque="nonlinear", method="nonlinear", **d)


_BATCH_ARRAYS = ("t y_d dy_d ddy_d q dq ddq v dv ddv theta psi dpsi ddpsi u").split()
_BATCH_DERIVATIVES = ("dq_dc", "dv_dc", "ddv_dc", "du_dc")


@dataclass(frozen=True)
class StableInverseBatch:
    """Stable inverses of n trajectories at the same times ``t`` (m,): every
    array of :class:`StableInverse` with a leading axis of length n (``t`` is
    shared), ``horizon`` (n, 2). ``batch[i]`` is trajectory i's
    :class:`StableInverse`."""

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
    horizon: np.ndarray
    trajectories: tuple[Trajectory, ...]
    zero_dynamics: tuple[ZeroDynamics, ...]
    torque: str
    dq_dc: np.ndarray | None = None
    dv_dc: np.ndarray | None = None
    ddv_dc: np.ndarray | None = None
    du_dc: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.trajectories)

    def __getitem__(self, i: int) -> StableInverse:
        if not -len(self) <= i < len(self):
            raise IndexError(f"batch index {i} out of range for {len(self)} trajectories")
        arrays = {k: self.t if k == "t" else getattr(self, k)[i] for k in _BATCH_ARRAYS}
        derivs = {k: None if getattr(self, k) is None else getattr(self, k)[i] for k in _BATCH_DERIVATIVES}
        return StableInverse(horizon=tuple(float(x) for x in self.horizon[i]), trajectory=self.trajectories[i],
                             zero_dynamics=self.zero_dynamics[i], torque=self.torque, **arrays, **derivs)


def stable_inverse_many(
    robot: Any,
    trajectories: Sequence[Trajectory],
    t: Any = None,
    linearize_at: LinearizeAt = "midpoint",
    torque: str = "nonlinear",
    derivatives: bool = False,
    zero_dynamics: ZeroDynamics | None = None,
    n_samples: int = 2001,
) -> StableInverseBatch:
    """:func:`stable_inverse` (the closed form) of many trajectories in one call,
    in parallel across the cores with the GIL released; exactly the loop of
    single calls, stacked.

    Args:
        trajectories: n :class:`Trajectory` of one family with the same number
            of coefficients (for example other coefficients or other tf).
        t: (m,) times [s] shared by all; default ``n_samples`` points over the
            union of their horizons.
        zero_dynamics: one ZeroDynamics for all; default, each trajectory's
            own at ``linearize_at`` (built once per distinct reference).
        linearize_at, torque, derivatives, n_samples: as for :func:`stable_inverse`.
    """
    from .robot import Robot

    if not isinstance(robot, Robot):
        raise InvalidParameterError(f"robot must be a flexspace_rs.Robot, got {type(robot).__name__}")
    trajectories = tuple(trajectories) if isinstance(trajectories, (list, tuple)) else (trajectories,)
    if not trajectories or not all(isinstance(tr, Trajectory) for tr in trajectories):
        raise InvalidParameterError("trajectories must be a non-empty sequence of flexspace_rs.Trajectory")
    first = trajectories[0]
    for i, tr in enumerate(trajectories):
        if tr.family != first.family or tr.coeffs.shape != first.coeffs.shape:
            raise InvalidParameterError(
                f"trajectories must share one family and coefficient shape to be stacked: trajectory {i} is "
                f"{tr.family} {tr.coeffs.shape}, trajectory 0 {first.family} {first.coeffs.shape}"
            )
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
    elif not isinstance(zero_dynamics, ZeroDynamics):
        raise InvalidParameterError(f"zero_dynamics must be a ZeroDynamics or None, got {type(zero_dynamics).__name__}")
    elif zero_dynamics.robot is not robot:
        raise InvalidParameterError("zero_dynamics was built for another robot")
    else:
        zds = [zero_dynamics] * len(trajectories)
    if t is None:
        n = as_int("n_samples", n_samples, 2, 10_000_000)
        pre = max(zd.tail_lengths()[0] for zd in zds)
        end = max(tr.tf + zd.tail_lengths()[1] for tr, zd in zip(trajectories, zds))
        t = np.linspace(-pre, end, n)
    t = as_array("t", np.atleast_1d(t), (None,))
    d = robot._core.stable_inverse_many(
        [zd._core for zd in zds],
        np.array([tr.y0 for tr in trajectories]), np.array([tr.yf for tr in trajectories]),
        np.array([tr.tf for tr in trajectories]), np.ascontiguousarray([tr.coeffs for tr in trajectories]),
        t, torque, bool(derivatives), first.family,
    )
    return StableInverseBatch(trajectories=trajectories, zero_dynamics=tuple(zds), torque=torque, **d)
