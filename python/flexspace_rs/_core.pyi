"""Type stubs of the compiled Rust core (src/python/). Use the public API in
flexspace_rs instead: these are its thin, unvalidated building blocks.

Arrays are float64, SI units, radians; psi = (x0, y0, th0, th1, th2, q11..q1n, q21..q2n).
"""

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

HYPERBOLIC_TOL: float
TAIL_DECAY: float
#: Largest |A X - X J| / |A| accepted for the invariant bases of the zero dynamics.
INVARIANCE_TOL: float
#: Most f64 values one call returns (2 GiB); larger outputs are refused up front.
MAX_OUTPUT_VALUES: int
#: Fewest and most grid nodes of the nonlinear inverse.
MIN_NODES: int
MAX_NODES: int
#: Most fixed-point iterations and longest Anderson memory of the nonlinear inverse.
MAX_ITERATIONS: int
MAX_ANDERSON: int
#: Most steps (accepted and rejected) of one adaptive simulation.
MAX_STEPS: int
#: Most RK4 steps of one simulation.
MAX_RK4_STEPS: float
#: Largest |J| tf the inverse's matrix exponentials may see.
MAX_EXPONENT: float
#: Most assumed modes per link.
MAX_MODES: int
#: The core's RobotParams::default(), by the Python field names.
DEFAULT_ROBOT_PARAMS: dict[str, object]

class ZeroDynamics:
    """The linearized zero dynamics (6)-(10) at rest at tip angles y_ref."""

    @property
    def y_ref(self) -> tuple[float, float]: ...
    @property
    def psi_ref(self) -> Array: ...
    def matrices(self) -> dict[str, Array]: ...
    def eigenvalues(self) -> Array: ...  # (2 nq, 2): (re, im) rows
    def tail_lengths(self, decay: float) -> tuple[float, float]: ...

class Robot:
    """The robot's nonlinear dynamics (1)."""

    def __init__(
        self,
        link_length: Sequence[float],
        link_density: Sequence[float],
        link_EI: Sequence[float],
        tip_mass: Sequence[float],
        hub_inertia: Sequence[float],
        station_mass: float,
        station_inertia: float,
        mount_offset: Sequence[float],
        n_modes: int,
        zeta: float,
        root_convention: str,
    ) -> None: ...
    @property
    def n_dof(self) -> int: ...
    def mass_matrix(self, psi: Array) -> Array: ...  # (n_dof, n_dof)
    def bias_forces(self, psi: Array, dpsi: Array) -> Array: ...  # (n_dof,)
    def inverse_dynamics(self, psi: Array, dpsi: Array, ddpsi: Array) -> Array: ...
    def accelerations(self, psi: Array, dpsi: Array, u: Array) -> Array: ...
    def damping_matrix(self) -> Array: ...
    def stiffness_matrix(self) -> Array: ...
    def input_matrix(self) -> Array: ...  # (n_dof, 2)
    def output_matrix(self) -> Array: ...  # (2, n_dof)
    def output(self, psi: Array) -> Array: ...  # (2,)
    def kinetic_energy(self, psi: Array, dpsi: Array) -> float: ...
    def potential_energy(self, psi: Array) -> float: ...
    def linear_momentum(self, psi: Array, dpsi: Array) -> Array: ...  # (2,)
    def angular_momentum(self, psi: Array, dpsi: Array) -> float: ...
    def center_of_mass(self, psi: Array) -> Array: ...  # (2,)
    def free_vibration_frequencies(self, psi: Array) -> Array: ...  # [rad/s]
    def beam_frequencies(self) -> Array: ...  # [rad/s]
    # The long signatures below mirror src/python/robot.rs argument for argument;
    # the public, validated versions are in robot.py and inversion.py.
    def simulate(
        self, t: Array, psi0: Array, dpsi0: Array, parts: list[tuple[Any, ...]], method: str, rtol: float, atol: float,
        max_step: float, linear_psi_ref: Array | None = None, max_steps: int | None = None,
    ) -> dict[str, Any]: ...  # t, psi, dpsi, u, y, steps, rejected, evaluations
    def simulate_many(  # one parts list per initial state (or one for all); (n, ...) arrays
        self, t: Array, psi0: Array, dpsi0: Array, parts: list[list[tuple[Any, ...]]], method: str, rtol: float, atol: float,
        max_step: float, linear_psi_ref: Array | None = None, max_steps: int | None = None,
    ) -> dict[str, Any]: ...
    def zero_dynamics(self, y_ref: Sequence[float]) -> ZeroDynamics: ...
    def stable_inverse(
        self, zd: ZeroDynamics, y0: Sequence[float], yf: Sequence[float], tf: float, coeffs: Array, t: Array,
        torque: str, derivatives: bool, family: str = "harmonic",
    ) -> dict[str, Any]: ...
    def stable_inverse_many(  # one row of y0s, yfs, tfs, coeffs per trajectory; arrays stacked (n, ...)
        self, zds: list[ZeroDynamics], y0s: Array, yfs: Array, tfs: Array, coeffs: Array, t: Array,
        torque: str, derivatives: bool, family: str,
    ) -> dict[str, Any]: ...
    def nonlinear_stable_inverse(
        self, zd: ZeroDynamics, y0: Sequence[float], yf: Sequence[float], tf: float, coeffs: Array,
        nodes: int, tol: float, max_iter: int, anderson: int, warm_rho: Array | None = None, warm_th0: Array | None = None,
        family: str = "harmonic", directions: Array | None = None,
    ) -> dict[str, Any]: ...

class NonlinearSolver:
    """Repeated nonlinear stable inverses of one family at one tf (src/python/nonlinear.rs)."""

    def __init__(
        self, robot: Robot, zd: ZeroDynamics, y0: Sequence[float], yf: Sequence[float], tf: float, coeffs: Array,
        nodes: int, tol: float, max_iter: int, anderson: int, family: str = "harmonic",
    ) -> None: ...
    def solve(
        self, coeffs: Array, warm_rho: Array | None = None, warm_th0: Array | None = None, directions: Array | None = None,
    ) -> dict[str, Any]: ...
    @property
    def has_chord(self) -> bool: ...

def trajectory_samples(
    y0: Sequence[float], yf: Sequence[float], tf: float, coeffs: Array, t: Array, family: str = "harmonic"
) -> tuple[Array, Array, Array]: ...

# ---- The tracking controller (src/python/controllers.rs; flexspace_rs.tracking) ----
#
# A simulate part ("tracking", t (m,), x_ref (m, nx), gains (m, 2 nx), index (nx,), breaks):
# u_fb = -K(t) (x[index] - x_ref(t)), K's two rows side by side in `gains`, the
# measured entries `index` of y = (psi, dpsi) as floats, cubic interpolation
# between `breaks` (empty: linear). Added to a "feedforward" part it is u*(t) - K(t) (x - x*(t)).

def tracking_linearization(
    robot: Robot, psi: Array, dpsi: Array, u: Array, rel_step: float
) -> tuple[Array, Array]: ...  # A (m, nx, nx), B (m, nx, 2) of x' = f(x, u) at psi, dpsi (m, n_dof), u (m, 2)
def riccati_sweep(
    t: Array, A: Array, B: Array, Q: Array, R: Array, Qf: Array
) -> Array: ...  # K (m, 2, nx) of the finite-horizon LQR, swept backward from P(t_m) = Qf

# The planner's survey (src/survey.rs, bindings src/python/survey.rs).

def hermite_samples(f: Array, left: Array, right: Array, idx: Array, w: Array) -> Array:
    """(m, r): w[0] f[idx] + w[1] left[idx] + w[2] f[idx + 1] + w[3] right[idx], summed in that
    order; f (n, r) node values, left and right (n - 1, r) step slopes, idx (m,) int64 steps, w (4, m)."""
    ...

def grid_peaks_of(values: Array, floors: Array) -> tuple[Array, Array]:
    """(sample indices, components): the local peaks of |values[:, k]| (m, k) at or above floors[k] (k,)."""
    ...

def planner_survey(
    robot: Robot,
    zd: ZeroDynamics,
    y0: Sequence[float],
    yf: Sequence[float],
    tf: float,
    coeffs: Array,
    family: str,
    torque: str,
    grid: Array,
    values: Array,
    groups: Sequence[str],
    index: Sequence[int],
    eps: Sequence[float],
    floor: float | None,
    rounds: int,
    derivatives: bool,
) -> dict[str, Array]:
    """Peaks of the components (groups[i], index[i], bounded by eps[i]) with dense
    values (m, k) on grid (m,), refined on the closed-form inverse of the family
    member: ratios, times (k,); peak_t, peak_component, peak_ratio (P,); with
    derivatives peak_h (P,) and peak_G (P, n_c)."""
    ...

def planner_round(
    robot: Robot,
    zd: ZeroDynamics,
    y0: Sequence[float],
    yf: Sequence[float],
    tf: float,
    coeffs: Array,
    family: str,
    torque: str,
    grid: Array,
    x_ref: Array,
    jac: Array,
    dc: Array,
    level: float,
    groups: Sequence[str],
    index: Sequence[int],
    eps: Sequence[float],
    floor: float | None,
    rounds: int,
) -> dict[str, Array]:
    """One exchange round of the fixed-tf loop at coeffs: values (m, k) =
    x_ref + jac dc of the affine components (groups[i], index[i], eps[i]) on
    grid; then grid_idx, grid_component (the samples with |x| / eps >= level)
    or, when there are none, the survey of planner_survey with derivatives."""
    ...

# The planner's minimax LPs (src/lp.rs, bindings src/python/survey.rs).

def inequality_lp(a: Array, b: Array, c: Array, tol: float, max_iter: int) -> tuple[Array, int]:
    """(x (n,), iterations): min c'x s.t. a x <= b (a (m, n) dense, b (m,), c (n,)) by
    the core's primal-dual interior-point method, to tol (0, 1e-3] relative on the
    residuals and the duality gap. Raises InvalidParameterError (shapes, non-finite
    entries, tol, max_iter), ConvergenceError (not solved in max_iter iterations, or
    an infeasible or unbounded LP) and SingularMatrixError (normal equations a' D a
    that cannot be factored at the start, even regularized)."""
    ...

def minimax_lp(g: Array, h: Array, null_basis: Array, trust_box: Array, delta: float, tol: float,
               max_iter: int) -> tuple[Array, int]:
    """(x = (z, r) (k + 1,), iterations): the planner's minimax LP min r s.t.
    |h + g null_basis z| <= r, |trust_box z| <= delta, r >= 0 (g (R, p), h (R,),
    null_basis (p, k), trust_box (nb, k)), built and solved in the core as
    inequality_lp would solve its rows. Raises as inequality_lp, and
    InvalidParameterError for a delta not finite and positive."""
    ...
