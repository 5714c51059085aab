"""The robot's nonlinear dynamics (MODEL.md Secs. 2-4, the paper's (1)-(3)) and
its simulation under the torque laws of :mod:`.control`, a thin layer over the
Rust core ``flexspace_rs._core``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from . import _core
from ._validate import as_array, as_choice, as_float, as_int, as_pair, shared_options
from .errors import InvalidParameterError
from .control import Controller, FeedforwardTorque, JointPD, SumController, check_controller, check_increasing  # noqa: F401 (re-exported)
from .params import RobotParams
from .zero_dynamics import ZeroDynamics


#: T_y of theta = T_y y - G q (MODEL.md Sec. 5): the joint angles of tip angles y at q = 0.
T_Y = np.array([[1.0, 0.0], [-1.0, 1.0]])

#: The integration options of Robot.simulate, which simulate_many shares (with
#: simulate's defaults).
INTEGRATION_OPTIONS = ("method", "rtol", "atol", "max_step", "step", "linearize_at", "max_steps")


def rigid_joint_angles(y: Any) -> np.ndarray:
    """theta = T_y y = (y1, y2 - y1): the joint angles [rad] that put the tips
    at y with straight links; y (..., 2), also rates and accelerations."""
    return np.asarray(y, dtype=float) @ T_Y.T


def _max_step(x: Any) -> float:
    """rk45's max_step: a number > 0, or inf for no limit."""
    if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)) and x == np.inf:
        return np.inf
    return as_float("max_step", x, positive=True)


@dataclass(frozen=True)
class Simulation:
    """A sampled simulation. Arrays have one row per time.

    Attributes:
        t: (m,) [s]; psi, dpsi: (m, n_dof) [m, rad]; u: (m, 2) [N m];
        y: (m, 2) tip angles [rad]; steps, rejected, evaluations: integrator counters.

    From :meth:`Robot.simulate_many` every array but t has a leading axis over
    the initial states, (n, m, ...), and the counters are (n,) arrays.
    """

    t: np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    u: np.ndarray
    y: np.ndarray
    steps: int
    rejected: int
    evaluations: int

    @property
    def q(self) -> np.ndarray:
        return self.psi[..., 5:]

    @property
    def v(self) -> np.ndarray:
        return self.psi[..., :3]

    @property
    def theta(self) -> np.ndarray:
        return self.psi[..., 3:5]


class Robot:
    """The flexible space robot: nonlinear dynamics (1) of MODEL.md.

    ``Robot()`` is the paper's robot. All arrays are float64, SI units, radians;
    psi = (x0, y0, th0, th1, th2, q11..q1n, q21..q2n).
    """

    def __init__(self, params: RobotParams | None = None) -> None:
        if params is None:
            params = RobotParams()
        if not isinstance(params, RobotParams):
            raise InvalidParameterError(f"params must be a RobotParams, got {type(params).__name__}")
        self.params = params
        self._core = _core.Robot(**params.to_dict())

    def __repr__(self) -> str:
        return f"Robot({self.params!r})"

    @property
    def n_dof(self) -> int:
        """Number of generalized coordinates, 5 + 2 n_modes."""
        return self._core.n_dof

    def _state(self, name: str, x: Any) -> np.ndarray:
        return as_array(name, x, (self.n_dof,))

    def mass_matrix(self, psi: Any) -> np.ndarray:
        """M(psi) of (1), (n_dof, n_dof), symmetric positive definite. psi: (n_dof,)."""
        return self._core.mass_matrix(self._state("psi", psi))

    def bias_forces(self, psi: Any, dpsi: Any) -> np.ndarray:
        """H(psi, dpsi) of (1): centrifugal and Coriolis terms, (n_dof,)."""
        return self._core.bias_forces(self._state("psi", psi), self._state("dpsi", dpsi))

    def inverse_dynamics(self, psi: Any, dpsi: Any, ddpsi: Any) -> np.ndarray:
        """M psi'' + H + C psi' + K psi: the generalized force that produces ddpsi, (n_dof,)."""
        return self._core.inverse_dynamics(self._state("psi", psi), self._state("dpsi", dpsi), self._state("ddpsi", ddpsi))

    def damping_matrix(self) -> np.ndarray:
        """C: modal damping 2 zeta w m on the q block, (n_dof, n_dof)."""
        return self._core.damping_matrix()

    def stiffness_matrix(self) -> np.ndarray:
        """K: EI b^4 l on the q diagonal, (n_dof, n_dof)."""
        return self._core.stiffness_matrix()

    def input_matrix(self) -> np.ndarray:
        """B = [0; I_2; 0], (n_dof, 2)."""
        return self._core.input_matrix()

    def output_matrix(self) -> np.ndarray:
        """D of (3), (2, n_dof): y1 = th1 + w1(l1)/l1, y2 = th1 + th2 + w2(l2)/l2."""
        return self._core.output_matrix()

    def output(self, psi: Any) -> np.ndarray:
        """Tip angles y = D psi [rad], (2,)."""
        return self._core.output(self._state("psi", psi))

    def accelerations(self, psi: Any, dpsi: Any, u: Any) -> np.ndarray:
        """Forward dynamics psi'' = M^-1 (B u - H - C dpsi - K psi), (n_dof,). u: (2,) [N m]."""
        return self._core.accelerations(self._state("psi", psi), self._state("dpsi", dpsi), as_array("u", u, (2,)))

    def kinetic_energy(self, psi: Any, dpsi: Any) -> float:
        """T = 1/2 dpsi^T M dpsi [J]."""
        return self._core.kinetic_energy(self._state("psi", psi), self._state("dpsi", dpsi))

    def potential_energy(self, psi: Any) -> float:
        """V = 1/2 q^T K_qq q [J]."""
        return self._core.potential_energy(self._state("psi", psi))

    def linear_momentum(self, psi: Any, dpsi: Any) -> np.ndarray:
        """Total linear momentum [kg m/s], (2,)."""
        return self._core.linear_momentum(self._state("psi", psi), self._state("dpsi", dpsi))

    def angular_momentum(self, psi: Any, dpsi: Any) -> float:
        """Angular momentum about the system centre of mass [kg m^2/s]."""
        return self._core.angular_momentum(self._state("psi", psi), self._state("dpsi", dpsi))

    def center_of_mass(self, psi: Any) -> np.ndarray:
        """System centre of mass [m], (2,)."""
        return self._core.center_of_mass(self._state("psi", psi))

    def free_vibration_frequencies(self, psi: Any) -> np.ndarray:
        """Natural frequencies [rad/s] of the free-floating unactuated robot at psi, ascending, (2 n_modes,)."""
        return self._core.free_vibration_frequencies(self._state("psi", psi))

    def beam_frequencies(self) -> np.ndarray:
        """Clamped-beam frequencies w_kj = sqrt(EI b^4 / rho) [rad/s], link-major, (2 n_modes,)."""
        return self._core.beam_frequencies()

    def rest_state(self, y: Sequence[float]) -> np.ndarray:
        """psi at rest with the station at the origin, q = 0 and tip angles y [rad]."""
        psi = np.zeros(self.n_dof)
        psi[3:5] = rigid_joint_angles(as_pair("y", y))
        return psi

    def zero_dynamics(self, y_ref: Sequence[float]):
        """The linearized zero dynamics at rest at tip angles y_ref [rad] (MODEL.md Sec. 5)."""
        return ZeroDynamics(self, y_ref)

    def simulate(
        self,
        t: Any,
        psi0: Any,
        dpsi0: Any | None = None,
        controller: Controller | None = None,
        method: str = "rk45",
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step: float = np.inf,
        step: float | None = None,
        linearize_at: Any | None = None,
        max_steps: int = 1_000_000,
    ) -> Simulation:
        """Integrate the robot from (psi0, dpsi0) at t[0], sampled at the times t.

        Args:
            t: (m,) strictly increasing output times [s].
            psi0, dpsi0: (n_dof,) initial state; dpsi0 defaults to rest.
            controller: a FeedforwardTorque, JointPD or their sum; None is zero torque.
            method: "rk45" (adaptive Dormand-Prince 5(4), dense output) or
                "rk4" (fixed step ``step``, default the smallest spacing of t).
            rtol, atol, max_step: error control of "rk45".
            max_steps: most steps "rk45" may attempt before it gives up with an
                IntegrationError (the time reached is in the message).
            linearize_at: None for the nonlinear equations (1), or a psi_ref
                (n_dof,) to integrate M(psi_ref) psi'' + C psi' + K psi = B u.
        """
        t = as_array("t", t, (None,))
        check_increasing("t", t)
        psi0 = self._state("psi0", psi0)
        dpsi0 = np.zeros(self.n_dof) if dpsi0 is None else self._state("dpsi0", dpsi0)
        check_controller(controller)
        method, rtol, atol, h, ref, max_steps = self._integration(t, method, rtol, atol, max_step, step, linearize_at, max_steps)
        parts = [] if controller is None else controller._parts()
        d = self._core.simulate(t, psi0, dpsi0, parts, method, rtol, atol, h, ref, max_steps)
        return Simulation(**d)

    def simulate_many(
        self,
        t: Any,
        psi0: Any,
        dpsi0: Any | None = None,
        controller: Controller | Sequence[Controller] | None = None,
        **options: Any,
    ) -> Simulation:
        """:meth:`simulate` from many initial states in one call, in parallel
        across the cores (the GIL released): exactly the loop of single calls.

        Args:
            psi0, dpsi0: (n, n_dof) initial states; dpsi0 defaults to rest.
            controller: None (zero torque), one law for every state, or a
                sequence of n laws, one per state.
            t: as for :meth:`simulate`, shared by all.
            options: the integration options of :meth:`simulate` (method,
                rtol, atol, max_step, step, linearize_at, max_steps) with its
                defaults, shared by all.

        Returns:
            A :class:`Simulation` whose arrays have a leading axis of length n.
        """
        options = shared_options("simulate_many", Robot.simulate, INTEGRATION_OPTIONS, options)
        t = as_array("t", t, (None,))
        check_increasing("t", t)
        psi0 = as_array("psi0", psi0, (None, self.n_dof))
        n = psi0.shape[0]
        if n == 0:
            raise InvalidParameterError(f"psi0 must have shape (n, {self.n_dof}) with n >= 1, got (0, {self.n_dof})")
        dpsi0 = np.zeros_like(psi0) if dpsi0 is None else as_array("dpsi0", dpsi0, (n, self.n_dof))
        laws = list(controller) if isinstance(controller, (list, tuple)) else [controller]
        if len(laws) not in (1, n):
            raise InvalidParameterError(f"controller must be one law or a sequence of {n} (one per initial state), got {len(laws)}")
        for law in laws:
            check_controller(law)
        method, rtol, atol, h, ref, max_steps = self._integration(t, **options)
        parts = [[] if law is None else law._parts() for law in laws]
        d = self._core.simulate_many(t, psi0, dpsi0, parts, method, rtol, atol, h, ref, max_steps)
        return Simulation(**d)

    def _integration(self, t, method, rtol, atol, max_step, step, linearize_at, max_steps):
        """The checked integration options of simulate and simulate_many:
        (method, rtol, atol, step or max_step, psi_ref or None, max_steps)."""
        method = as_choice("method", method, ("rk45", "rk4"))
        rtol = as_float("rtol", rtol, positive=True)
        atol = as_float("atol", atol, positive=True)
        if method == "rk4":
            if step is None:
                step = float(np.min(np.diff(t))) if t.size > 1 else 1.0
            h = as_float("step", step, positive=True)
            if _max_step(max_step) != np.inf:
                raise InvalidParameterError("max_step is for method='rk45'; rk4 takes a fixed step=")
        else:
            if step is not None:
                raise InvalidParameterError("step is for method='rk4'; use max_step to limit rk45's steps")
            h = _max_step(max_step)
        ref = None if linearize_at is None else self._state("linearize_at", linearize_at)
        max_steps = as_int("max_steps", max_steps, 1, _core.MAX_STEPS)
        return method, rtol, atol, h, ref, max_steps
