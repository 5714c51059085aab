"""flexspace_rs: optimal motion planning of flexible space robots by stable inversion.

A rigid space station carries a planar arm of two flexible links. The library
plans the fastest maneuver of the tip angles that keeps link vibration, joint
torque and station motion within bounds, using the non-causal stable inverse of
the non-minimum-phase zero dynamics (pre- and post-actuation).
"""

from ._startup import install_startup_guard as _install_startup_guard

_install_startup_guard()  # first: the flexspace command exits 130, not a traceback, on Ctrl-C while importing

from ._memory import keep_large_buffers as _keep_large_buffers  # noqa: E402

_keep_large_buffers()  # the dense grids' buffers reused from the heap, not fresh pages per call (glibc)

from .errors import (  # noqa: E402
    ConvergenceError,
    FlexspaceError,
    InfeasibleError,
    IntegrationError,
    InvalidParameterError,
    NotHyperbolicError,
    SingularMatrixError,
)
from .params import RobotParams
from .control import Controller, FeedforwardTorque, JointPD
from .robot import Robot, Simulation
from .zero_dynamics import ZeroDynamics
from .inversion import StableInverse, StableInverseBatch, stable_inverse, stable_inverse_many
from .trajectory import Trajectory
from .scenario import Scenario
from .planning import (
    ActiveConstraint,
    BestPlan,
    Plan,
    PlannerOptions,
    TfEvaluation,
    Verification,
    energy_cost,
    plan,
    plan_best,
)
from .compare import (
    CycloidComparison,
    EnergyComparison,
    NonlinearCheck,
    Study,
    cycloid_comparison,
    energy_comparison,
    nonlinear_check,
    causal_flight,
    study,
)
from .studies import Outcome, PlanFailure, PlanSummary, local_executor, plan_many
from .io import load_plan
from .uncertainty import Uncertainty
from .tracking import TrackingController, tracking_controller
from .flights import Flight, Flights, fly
from .robustness import RobustPlan, Robustness, robust_plan

__version__ = "0.1.0"

__all__ = [
    "ActiveConstraint",
    "BestPlan",
    "CycloidComparison",
    "EnergyComparison",
    "NonlinearCheck",
    "Outcome",
    "Plan",
    "PlanFailure",
    "PlanSummary",
    "PlannerOptions",
    "Scenario",
    "Study",
    "TfEvaluation",
    "Verification",
    "cycloid_comparison",
    "energy_comparison",
    "energy_cost",
    "nonlinear_check",
    "causal_flight",
    "plan",
    "plan_best",
    "plan_many",
    "local_executor",
    "load_plan",
    "study",
    "ConvergenceError",
    "Controller",
    "FeedforwardTorque",
    "FlexspaceError",
    "InfeasibleError",
    "IntegrationError",
    "InvalidParameterError",
    "JointPD",
    "NotHyperbolicError",
    "Robot",
    "RobotParams",
    "Simulation",
    "SingularMatrixError",
    "StableInverse",
    "StableInverseBatch",
    "Trajectory",
    "ZeroDynamics",
    "stable_inverse",
    "stable_inverse_many",
    "Uncertainty",
    "TrackingController",
    "tracking_controller",
    "Flight",
    "Flights",
    "fly",
    "RobustPlan",
    "Robustness",
    "robust_plan",
]
