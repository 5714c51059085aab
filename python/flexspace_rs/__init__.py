"""flexspace_rs: optimal motion planning of flexible space robots by stable inversion.

A rigid space station carries a planar arm of two flexible links. The library
plans the fastest maneuver of the tip angles that keeps link vibration, joint
torque and station motion within bounds, using the non-causal stable inverse of
the non-minimum-phase zero dynamics (pre- and post-actuation).
"""

from .errors import (
    ConvergenceError,
    FlexspaceError,
    InfeasibleError,
    IntegrationError,
    InvalidParameterError,
    NotHyperbolicError,
    SingularMatrixError,
)
from .inversion import StableInverse, StableInverseBatch, ZeroDynamics, stable_inverse, stable_inverse_many
from .params import RobotParams
from .robot import Controller, FeedforwardTorque, JointPD, Robot, Simulation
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
    study,
)
from .studies import Outcome, PlanFailure, PlanSummary, plan_many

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
    "plan",
    "plan_best",
    "plan_many",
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
]
