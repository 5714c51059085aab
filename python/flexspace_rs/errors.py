"""The exceptions of flexspace_rs.

Every error the library raises on purpose is a :class:`FlexspaceError`; each
also subclasses the built-in class that fits it, so ``except ValueError``
catches bad input as usual.
"""

from __future__ import annotations


class FlexspaceError(Exception):
    """Base class of every error raised by flexspace_rs."""


class InvalidParameterError(FlexspaceError, ValueError):
    """An argument has the wrong shape, is not finite, or is outside its physical range."""


class NotHyperbolicError(FlexspaceError, ArithmeticError):
    """The linearized zero dynamics have an eigenvalue on the imaginary axis:
    stable inversion has no bounded solution."""


class SingularMatrixError(FlexspaceError, ArithmeticError):
    """A matrix that must be invertible (mass matrix, zero-dynamics block) is singular."""


class ConvergenceError(FlexspaceError, ArithmeticError):
    """A numerical iteration (Schur, sign function, planner) did not converge."""


class IntegrationError(FlexspaceError, ArithmeticError):
    """The time integrator could not continue (step-size collapse, too many steps,
    non-finite state); the message gives the time."""


class InfeasibleError(FlexspaceError):
    """No maneuver of the family satisfies the bounds; the message names the bound and why."""


__all__ = [
    "FlexspaceError",
    "InvalidParameterError",
    "NotHyperbolicError",
    "SingularMatrixError",
    "ConvergenceError",
    "IntegrationError",
    "InfeasibleError",
]
