"""The robot's physical parameters (paper, Table 1): one frozen, validated
dataclass, converted once to the Rust core."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from . import _core
from ._validate import as_choice, as_float, as_int, as_pair

Pair = tuple[float, float]


@dataclass(frozen=True)
class RobotParams:
    """Parameters of the station and its two-link flexible arm, SI units.

    Pairs are (link 1, link 2). ``RobotParams()`` is the paper's robot with
    MODEL.md's defaults (two clamped-free modes per link, zeta = 0.01, the
    "chord" convention for link 2's root angle).

    Attributes:
        link_length: l_k [m], > 0.
        link_density: rho_k [kg/m], > 0.
        link_EI: bending stiffness EI_k [N m^2], > 0.
        tip_mass: m_ek [kg], >= 0 (joint-2 housing on link 1, payload on link 2).
        hub_inertia: I_bk [kg m^2], >= 0 (massless hubs turning with each link root).
        station_mass: m0 [kg], > 0.
        station_inertia: I0 [kg m^2], > 0.
        mount_offset: (d, h) [m]: joint 1 in the station's body frame.
        n_modes: assumed modes per link, 1..6.
        zeta: modal damping ratio, >= 0.
        root_convention: "chord" (a2 = th0 + th1 + th2) or "tangent"
            (a2 also turns with link 1's tip slope).
    """

    link_length: Pair = (5.0, 5.0)
    link_density: Pair = (0.2, 0.2)
    link_EI: Pair = (120.0, 120.0)
    tip_mass: Pair = (0.1, 0.1)
    hub_inertia: Pair = (20.0, 20.0)
    station_mass: float = 330.0
    station_inertia: float = 3125.0
    mount_offset: Pair = (1.0, 1.0)
    n_modes: int = 2
    zeta: float = 0.01
    root_convention: str = field(default="chord")

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        for name in ("link_length", "link_density", "link_EI"):
            put(name, as_pair(name, getattr(self, name), positive=True))
        for name in ("tip_mass", "hub_inertia"):
            put(name, as_pair(name, getattr(self, name), nonnegative=True))
        put("mount_offset", as_pair("mount_offset", self.mount_offset))
        put("station_mass", as_float("station_mass", self.station_mass, positive=True))
        put("station_inertia", as_float("station_inertia", self.station_inertia, positive=True))
        put("n_modes", as_int("n_modes", self.n_modes, 1, _core.MAX_MODES))
        put("zeta", as_float("zeta", self.zeta, nonnegative=True))
        put("root_convention", as_choice("root_convention", self.root_convention, ("chord", "tangent")))

    @property
    def n_dof(self) -> int:
        """Number of generalized coordinates, 5 + 2 n_modes."""
        return 5 + 2 * self.n_modes

    @property
    def total_mass(self) -> float:
        """Station, links and tip masses [kg]."""
        return self.station_mass + sum(r * l + m for r, l, m in zip(self.link_density, self.link_length, self.tip_mass))

    def replace(self, **changes: Any) -> "RobotParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
