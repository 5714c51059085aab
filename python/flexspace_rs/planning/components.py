"""The bounded components of a scenario, in one flat table.

The planner works on all bounded signals at once, stacked column-wise in the
order q (2 n_modes), u (2), v (3), v' (3), each divided by its bound so that a
value of 1.0 sits exactly on the bound (the paper's component-wise infinity
norms, MODEL.md Sec. 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario import GROUPS, Scenario
from .signals import Signals

#: Names of the components of v and v'.
STATION = ("x0", "y0", "th0")
STATION_RATE = ("dx0", "dy0", "dth0")


@dataclass(frozen=True)
class Components:
    """The flat table of bounded components.

    Attributes:
        names: (K,) component names ("q11", ..., "u1", "u2", "x0", ..., "dth0").
        groups: (K,) the group of each ("q", "u", "v", "dv").
        index: (K,) position within its group.
        eps: (K,) bounds (units of each component).
        columns: group -> (k,) column indices of that group.
    """

    names: tuple[str, ...]
    groups: tuple[str, ...]
    index: np.ndarray
    eps: np.ndarray
    columns: dict[str, np.ndarray]

    @classmethod
    def of(cls, scenario: Scenario) -> "Components":
        n = scenario.robot.n_modes
        per_group = {
            "q": tuple(f"q{k}{j}" for k in (1, 2) for j in range(1, n + 1)),
            "u": ("u1", "u2"),
            "v": STATION,
            "dv": STATION_RATE,
        }
        bounds = scenario.bounds()
        names, groups, index, eps, columns = [], [], [], [], {}
        for g in GROUPS:
            columns[g] = np.arange(len(names), len(names) + len(per_group[g]))
            for i, nm in enumerate(per_group[g]):
                names.append(nm)
                groups.append(g)
                index.append(i)
                eps.append(bounds[g][i])
        return cls(tuple(names), tuple(groups), np.array(index), np.array(eps), columns)

    @property
    def size(self) -> int:
        return len(self.names)

    def label(self, k: int) -> str:
        """'eps_q[0] (q11)': the bound of component k, as the scenario names it."""
        return f"eps_{self.groups[k]}[{self.index[k]}] ({self.names[k]})"

    def columns_of(self, groups: tuple[str, ...]) -> np.ndarray:
        """Column indices of ``groups``, in table order (empty for no groups)."""
        cols = [self.columns[g] for g in GROUPS if g in groups]
        return np.concatenate(cols) if cols else np.zeros(0, dtype=int)

    def stack(self, s: Signals) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(columns (k,), values (m, k), jacobian (m, k, p) or None) of the groups present in s."""
        present = tuple(g for g in GROUPS if g in s.values)
        cols = self.columns_of(present)
        x = np.hstack([s.values[g] for g in present])
        jac = np.concatenate([s.jacobians[g] for g in present], axis=1) if s.jacobians else None
        return cols, x, jac

    def peaks_by_group(self, ratios: np.ndarray) -> dict[str, np.ndarray]:
        """Per-component peak ratios (K,) split into groups."""
        return {g: np.asarray(ratios[self.columns[g]], dtype=float) for g in GROUPS}
