"""Feedback that keeps a plan near its promise (issue 15): the planned torque
u*(t) plus a time-varying LQR on the linearization about the planned
trajectory,

    u = u*(t) - K(t) (x - x*(t)),   x = (psi, dpsi) of the planning model,

K(t) = R^-1 B(t)^T P(t) from the Riccati equation swept backward on the
plan's grid, -P' = A^T P + P A - P B R^-1 B^T P + Q, P(t_end) = Q_f, with
A(t), B(t) the Jacobians of the nonlinear dynamics (1) at (x*(t), u*(t)).

Measurement assumption: the full state of the planning model's coordinates
(station pose and rates, joint angles and rates, the elastic coordinates q and
their rates) is measured without noise. On a truth model with more modes per
link, the sensor model measures its first n_modes modal coordinates of each
link (the extra modes are unmeasured). A user with only joint encoders and tip
sensors (the tip angles y) would need an observer, e.g. a time-varying
Kalman filter on the same linearization, to estimate q and the rates; it is
not built here.

The linearization, the Riccati sweep and the gain table's evaluation inside
the integrator are in the Rust core (``src/simulate/tracking.rs``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import _core
from ._validate import as_array, as_float
from .control import Controller, FeedforwardTorque
from .errors import InvalidParameterError
from .params import RobotParams
from .robot import Robot


def measured_index(planned: RobotParams, truth_modes: int) -> np.ndarray:
    """Sensor model: the entries of a truth model's state y = (psi, dpsi), with
    ``truth_modes`` modes per link, that hold the planning model's coordinates
    (station, joints, the first n_modes modal coordinates of each link)."""
    n, N = planned.n_modes, int(truth_modes)
    if N < n:
        raise InvalidParameterError(f"the truth model must have at least the planning model's {n} modes per link, got {N}")
    psi = list(range(5)) + list(range(5, 5 + n)) + list(range(5 + N, 5 + N + n))
    nd = 5 + 2 * N
    return np.array(psi + [nd + i for i in psi], dtype=float)


def linearization(robot: Robot, psi: np.ndarray, dpsi: np.ndarray, u: np.ndarray, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """A = df/dx and B = df/du of x' = f(x, u) = (dpsi, psi''(psi, dpsi, u)) of
    (1), by central differences in the core (the nodes in parallel): for one
    state psi, dpsi (n_dof,), u (2,): A (2 nd, 2 nd), B (2 nd, 2); for m states
    (m, n_dof), (m, 2): A (m, 2 nd, 2 nd), B (m, 2 nd, 2). Column j of A takes
    the step rel_step * max(1, |x_j|); psi'' is affine in u, so B is exact."""
    nd = robot.n_dof
    one = np.ndim(u) == 1
    psi, dpsi, u = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (psi, dpsi, u))
    psi, dpsi = as_array("psi", psi, (None, nd)), as_array("dpsi", dpsi, (psi.shape[0], nd))
    u = as_array("u", u, (psi.shape[0], 2))
    A, B = _core.tracking_linearization(robot._core, psi, dpsi, u, as_float("rel_step", rel_step, positive=True))
    return (A[0], B[0]) if one else (A, B)


def riccati_sweep(t: np.ndarray, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, Qf: np.ndarray) -> np.ndarray:
    """Gains K(t_i) = R^-1 B(t_i)^T P(t_i) (m, 2, nx) of the finite-horizon LQR
    on the grid t (m,): -P' = A^T P + P A - P B R^-1 B^T P + Q swept backward
    from P(t_m) = Qf by RK4 with A, B (m, nx, nx), (m, nx, 2) linear between the
    nodes, each interval cut into substeps short against the closed loop
    A - B K (RK4 needs |h lambda| below 2.8; the sweep's rates are twice the
    closed loop's). In the core (``src/simulate/tracking.rs``)."""
    return _core.riccati_sweep(*(np.ascontiguousarray(x, dtype=float) for x in (t, A, B, Q, R, Qf)))


#: Default emphasis of the LQR weights on each group of coordinates (times
#: Bryson's 1 / bound^2): the elastic coordinates and their rates first (the
#: bound a wrong stiffness breaks), the joints lightly, the station lightest
#: (internal torques cannot move the centre of mass, so its drift is not
#: worth torque).
EMPHASIS = {"q": 1000.0, "joint": 0.1, "station": 0.001, "torque": 10.0}


def bryson_weights(scenario: Any, emphasis: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Default Q, R by Bryson's rule, each coordinate weighed by emphasis /
    (its bound)^2: the station pose and rates by eps_v, eps_dv; the joints at
    1 deg and 1 deg/s; q by eps_q and the q rates by eps_q times the first beam
    frequency; the torques by eps_u (R)."""
    e = dict(EMPHASIS, **(emphasis or {}))
    n = scenario.robot.n_modes
    w1 = float(Robot(scenario.robot).beam_frequencies().min())
    deg = np.pi / 180
    scale = np.array([e["station"]] * 3 + [e["joint"]] * 2 + [e["q"]] * (2 * n))
    pos = np.concatenate([scenario.eps_v, [deg, deg], scenario.eps_q])
    vel = np.concatenate([scenario.eps_dv, [deg, deg], np.asarray(scenario.eps_q) * w1])
    Q = np.diag(np.concatenate([scale / pos**2, scale / vel**2]))
    R = np.diag(e["torque"] / np.asarray(scenario.eps_u) ** 2)
    return Q, R


@dataclass(frozen=True, eq=False)
class TrackingController(Controller):
    """u = u*(t) - K(t) (x_meas - x*(t)), evaluated inside the Rust simulation.

    Attributes:
        t: (m,) grid [s]; u_ref: (m, 2) u*; x_ref: (m, nx) x* = (psi*, dpsi*) of
            the planning model; gains: (m, 2, nx) K.
        planned: the planning model's RobotParams; truth_modes: the modes per
            link of the model it flies (the sensor model; see :meth:`on`).
        breaks: kinks of the tables (0 and tf), for cubic interpolation.
    """

    t: np.ndarray
    u_ref: np.ndarray
    x_ref: np.ndarray
    gains: np.ndarray
    planned: RobotParams
    truth_modes: int
    breaks: tuple[float, ...] = ()

    def on(self, truth: RobotParams) -> "TrackingController":
        """The same law measuring a truth model ``truth`` (its first n_modes modes)."""
        measured_index(self.planned, truth.n_modes)  # refuses fewer modes
        return replace(self, truth_modes=truth.n_modes)

    @property
    def feedforward(self) -> FeedforwardTorque:
        return FeedforwardTorque(self.t, self.u_ref, interpolation="cubic", breaks=self.breaks)

    def _parts(self) -> list[tuple]:
        m, nx = self.x_ref.shape
        index = measured_index(self.planned, self.truth_modes)
        k = np.ascontiguousarray(self.gains.reshape(m, 2 * nx))
        return self.feedforward._parts() + [("tracking", self.t, self.x_ref, k, index, list(self.breaks))]


def tracking_controller(plan: Any, Q: Any = None, R: Any = None, Qf: Any = None, spacing: float | None = None) -> TrackingController:
    """The plan's tracking controller: u*(t) plus a time-varying LQR about the plan.

    Args:
        plan: a :class:`flexspace_rs.Plan`.
        Q: (nx, nx) state weight, nx = 2 n_dof of the planning model, or a
            number scaling the default (:func:`bryson_weights` with
            :data:`EMPHASIS`); R: (2, 2) torque weight or None for the default; Qf: terminal weight (default 0: the gains build up
            backward from the end of post-actuation within the closed loop's
            time constant).
        spacing: grid spacing [s] of the flight reference (default the planner's).
    """
    from .compare import flight_reference
    from .planning.grid import DEFAULT_SPACING
    from .planning.result import Plan

    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a flexspace_rs.Plan, got {type(plan).__name__}")
    sc = plan.scenario
    robot = Robot(sc.robot)
    nx = 2 * robot.n_dof
    Q0, R0 = bryson_weights(sc)
    if Q is None or np.ndim(Q) == 0:
        Q = Q0 * (1.0 if Q is None else as_float("Q", Q, positive=True))
    else:
        Q = as_array("Q", Q, (nx, nx))
    R = R0 if R is None else as_array("R", R, (2, 2))
    Qf = np.zeros((nx, nx)) if Qf is None else as_array("Qf", Qf, (nx, nx))
    for name, M in (("Q", Q), ("Qf", Qf)):
        if not np.allclose(M, M.T) or np.linalg.eigvalsh(0.5 * (M + M.T)).min() < -1e-12 * max(1.0, np.abs(M).max()):
            raise InvalidParameterError(f"{name} must be symmetric positive semidefinite")
    if not np.allclose(R, R.T) or np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0:
        raise InvalidParameterError("R must be symmetric positive definite")
    ref = flight_reference(plan, DEFAULT_SPACING if spacing is None else as_float("spacing", spacing, positive=True))
    A, B = linearization(robot, ref.psi, ref.dpsi, ref.u)
    K = riccati_sweep(ref.t, A, B, Q, R, Qf)
    x_ref = np.ascontiguousarray(np.hstack([ref.psi, ref.dpsi]))
    return TrackingController(ref.t, ref.u, x_ref, K, sc.robot, sc.robot.n_modes, (0.0, plan.tf))
