"""What the planning model may get wrong (issue 15): relative ranges of the
robot's parameters, a range of the modal damping and the truth model's number
of modes per link, sampled reproducibly into :class:`RobotParams`.

Every relative range r draws a factor uniform in [1 - r, 1 + r] on the
nominal value, independently for each link (or hub). zeta is drawn uniform in
its absolute range [lo, hi]. The sampled "truth" models have ``truth_modes``
assumed modes per link; the planning model's coordinates are measured on them
through the sensor model of :mod:`flexspace_rs.tracking` (the first n_modes
modal coordinates of each link).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_float, as_int
from .errors import InvalidParameterError
from .params import RobotParams

#: The relative ranges, each the half-width r of a factor uniform in [1 - r, 1 + r].
RELATIVE = ("EI", "density", "tip_mass", "hub_inertia")
#: The RobotParams pair each relative range scales.
PARAM_OF = {"EI": "link_EI", "density": "link_density", "tip_mass": "tip_mass", "hub_inertia": "hub_inertia"}


@dataclass(frozen=True)
class Uncertainty:
    """The set of robots a plan must hold on.

    Attributes:
        EI, density, tip_mass, hub_inertia: relative half-ranges in [0, 1) of
            the link EI, link density, tip masses and hub inertias (0: exact).
        zeta: (lo, hi) range of the modal damping ratio, 0 <= lo <= hi, or None
            for the nominal's zeta.
        truth_modes: modes per link of the sampled truth models (1..6, at least
            the planning model's), or None for the planning model's.
        torque_margin: the fraction of each torque bound eps_u that a robust
            plan leaves to the feedback (in [0, 1)).
    """

    EI: float = 0.0
    density: float = 0.0
    tip_mass: float = 0.0
    hub_inertia: float = 0.0
    zeta: tuple[float, float] | None = None
    truth_modes: int | None = None
    torque_margin: float = 0.1

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        for name in RELATIVE:
            put(name, _fraction(name, getattr(self, name)))
        put("torque_margin", _fraction("torque_margin", self.torque_margin))
        if self.zeta is not None:
            if isinstance(self.zeta, (str, bytes)) or np.ndim(self.zeta) != 1 or np.size(self.zeta) != 2:
                raise InvalidParameterError(f"zeta must be a range (lo, hi) or None, got {self.zeta!r}"[:200])
            lo, hi = (as_float(f"zeta[{i}]", v, nonnegative=True) for i, v in enumerate(self.zeta))
            if not lo <= hi:
                raise InvalidParameterError(f"zeta must be a range (lo, hi) with lo <= hi, got ({lo}, {hi})")
            put("zeta", (lo, hi))
        if self.truth_modes is not None:
            put("truth_modes", as_int("truth_modes", self.truth_modes, 1, 6))

    @property
    def size(self) -> float:
        """The largest relative range (0 for an exact model)."""
        return max(getattr(self, name) for name in RELATIVE)

    def check_model(self, nominal: RobotParams) -> None:
        """Refuse a truth model with fewer modes per link than the planning model ``nominal``."""
        if self.truth_modes is not None and self.truth_modes < nominal.n_modes:
            raise InvalidParameterError(
                f"truth_modes must be at least the planning model's n_modes = {nominal.n_modes}, got {self.truth_modes}")

    def sample(self, n: int, seed: int, nominal: RobotParams | None = None) -> list[RobotParams]:
        """n truth models drawn from the set about ``nominal`` (default the
        paper's robot); the same (n, seed) give the same models, and the first
        k of n are the models of (k, seed)."""
        nominal = RobotParams() if nominal is None else nominal
        if not isinstance(nominal, RobotParams):
            raise InvalidParameterError(f"nominal must be a RobotParams, got {type(nominal).__name__}")
        n = as_int("n", n, 1, 1_000_000)
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError(f"seed must be an integer >= 0, got {seed!r}"[:200])
        self.check_model(nominal)
        rng = np.random.default_rng(int(seed))
        # One row of 9 uniform draws per model, so that model i is the same for every n.
        draws = rng.uniform(-1.0, 1.0, size=(n, 2 * len(RELATIVE) + 1))
        modes = nominal.n_modes if self.truth_modes is None else self.truth_modes
        out = []
        for row in draws:
            changes: dict[str, Any] = {"n_modes": modes}
            for j, name in enumerate(RELATIVE):
                r = getattr(self, name)
                base = getattr(nominal, PARAM_OF[name])
                changes[PARAM_OF[name]] = tuple(float(b * (1.0 + r * row[2 * j + k])) for k, b in enumerate(base))
            if self.zeta is not None:
                lo, hi = self.zeta
                changes["zeta"] = lo + (hi - lo) * 0.5 * (row[-1] + 1.0)
            out.append(nominal.replace(**changes))
        return out

    def describe(self) -> str:
        """One line: the ranges, the damping and the truth model."""
        parts = [f"{name} +-{100 * getattr(self, name):g}%" for name in RELATIVE if getattr(self, name) > 0]
        if self.zeta is not None:
            parts.append(f"zeta in [{self.zeta[0]:g}, {self.zeta[1]:g}]")
        if self.truth_modes is not None:
            parts.append(f"{self.truth_modes} modes per link in the truth model")
        parts.append(f"{100 * self.torque_margin:g}% of eps_u left to the feedback")
        return ", ".join(parts) if parts else "none"

    def to_dict(self) -> dict[str, Any]:
        return {"EI": self.EI, "density": self.density, "tip_mass": self.tip_mass, "hub_inertia": self.hub_inertia,
                "zeta": None if self.zeta is None else list(self.zeta), "truth_modes": self.truth_modes,
                "torque_margin": self.torque_margin}


def _fraction(name: str, x: Any) -> float:
    v = as_float(name, x, nonnegative=True)  # NaN, inf and negatives are refused here
    if not v < 1.0:
        raise InvalidParameterError(f"{name} must be a relative range in [0, 1) (the factor 1 - {name} stays > 0), got {v}")
    return v


def check_uncertainty(x: Any) -> None:
    if x is not None and not isinstance(x, Uncertainty):
        raise InvalidParameterError(f"uncertainty must be a flexspace_rs.Uncertainty or None, got {type(x).__name__}")

