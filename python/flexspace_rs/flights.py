"""Monte Carlo flights (issue 15): one plan flown on many nonlinear truth
models, open loop (its own torque u*) or closed loop (a tracking controller),
each from the planned state at the start of pre-actuation, as
:func:`flexspace_rs.compare.nonlinear_check` flies it.

Per model a flight reports the peak / bound of every bounded signal (q, u, v,
dv) and the tip error max |y - y_d|. On a truth model with more modes per link
than the planning model, q is the first n_modes modal coordinates of each link
(the sensor model of :mod:`flexspace_rs.tracking`); the extra modes start at 0.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._validate import as_float
from .control import Controller, FeedforwardTorque, check_controller
from .errors import InvalidParameterError
from .params import RobotParams
from .robot import Robot
from .scenario import GROUPS
from .tracking import TrackingController, measured_index

#: Error control of a flight's rk45 (the plan's own flight uses 1e-8).
FLIGHT_RTOL = 1e-7


@dataclass(frozen=True)
class Flight:
    """One model's flight.

    Attributes:
        params: the truth model flown.
        peaks: group -> (k,) max |x| / eps over the run (u: the torque applied).
        tip_error: (2,) max |y - y_d| [rad].
        worst: the largest peak / bound of all; holds: worst <= 1.
    """

    params: RobotParams
    peaks: dict[str, np.ndarray]
    tip_error: np.ndarray

    @property
    def worst(self) -> float:
        return float(max(v.max() for v in self.peaks.values()))

    @property
    def holds(self) -> bool:
        return self.worst <= 1.0


@dataclass(frozen=True)
class Flights:
    """A plan flown on many models, in the order of ``robots``.

    Attributes:
        flights: one :class:`Flight` per model; feedback: "none" or "tracking".
        bounds: group -> the bounds the peaks are measured against.
    """

    flights: tuple[Flight, ...]
    feedback: str
    bounds: dict[str, np.ndarray]

    @property
    def worst(self) -> np.ndarray:
        """(n,) each model's worst peak / bound."""
        return np.array([f.worst for f in self.flights])

    @property
    def violations(self) -> int:
        """How many models break a bound."""
        return int(np.sum(self.worst > 1.0))

    def group_peaks(self) -> dict[str, np.ndarray]:
        """group -> (n, k) every model's peaks."""
        return {g: np.array([f.peaks[g] for f in self.flights]) for g in GROUPS}

    def verdict(self) -> str:
        w = self.worst
        return (f"{len(w)} models, {self.violations} violating, worst peak / bound {w.max():.4f} "
                f"(median {np.median(w):.4f}), feedback: {self.feedback}")

    def to_dict(self) -> dict[str, Any]:
        return {"samples": len(self.flights), "violations": self.violations, "feedback": self.feedback,
                "worst_peak": float(self.worst.max()), "median_worst_peak": float(np.median(self.worst)),
                "worst": self.worst.tolist(),
                "tip_error_max_rad": float(max(f.tip_error.max() for f in self.flights)),
                "tip_errors": [f.tip_error.tolist() for f in self.flights],
                "peaks": {g: v.tolist() for g, v in self.group_peaks().items()}}


def fly_one(params: RobotParams, planned: RobotParams, t: np.ndarray, psi0: np.ndarray, dpsi0: np.ndarray,
            y_d: np.ndarray, controller: Controller, bounds: dict[str, np.ndarray], rtol: float = FLIGHT_RTOL,
            keep: bool = False) -> Any:
    """Fly ``controller`` on the truth model ``params`` from the planning
    model's state (psi0, dpsi0) (extra modes at rest): a :class:`Flight`, and
    the simulation too when ``keep``. A plain function of picklable values,
    for any Executor."""
    robot = Robot(params)
    index = measured_index(planned, params.n_modes).astype(int)
    nd = robot.n_dof
    y0 = np.zeros(2 * nd)
    y0[index] = np.concatenate([psi0, dpsi0])
    law = controller.on(params) if isinstance(controller, TrackingController) else controller
    sim = robot.simulate(t, y0[:nd], y0[nd:], controller=law, rtol=rtol)
    values = measured_signals(sim, planned)
    peaks = {g: np.abs(values[g]).max(axis=0) / bounds[g] for g in GROUPS}
    flight = Flight(params, peaks, np.abs(sim.y - y_d).max(axis=0))
    return (flight, sim) if keep else flight


def measured_signals(sim: Any, planned: RobotParams) -> dict[str, np.ndarray]:
    """group -> (m, k) the bounded signals of a flight ``sim`` of a truth model
    as the planning model ``planned`` sees them: q by the sensor model (the
    first n_modes modal coordinates of each link), the torque applied, the
    station's pose and rates."""
    truth_modes = (sim.psi.shape[-1] - 5) // 2
    q_index = measured_index(planned, truth_modes).astype(int)[5:5 + 2 * planned.n_modes]
    return {"q": sim.psi[:, q_index], "u": sim.u, "v": sim.v, "dv": sim.dpsi[:, :3]}


def fly(plan: Any, robots: Sequence[RobotParams], controller: Controller | None = None,
        executor: cf.Executor | None = None, rtol: float = FLIGHT_RTOL, bounds: dict[str, Any] | None = None) -> Flights:
    """Fly a plan on many nonlinear models.

    Args:
        plan: a :class:`flexspace_rs.Plan`.
        robots: the truth models (RobotParams), e.g. ``Uncertainty.sample(n, seed)``;
            each has at least the planning model's modes per link.
        controller: None for the plan's own torque u* (open loop), or a law
            built for the plan, e.g. :func:`flexspace_rs.tracking_controller`.
        executor: None (a thread per core: each flight runs in Rust with the
            GIL released) or any :class:`concurrent.futures.Executor`.
        rtol: the integrator's relative tolerance.
        bounds: group -> bounds to measure against (default: the plan's
            design bounds, those of a robust plan's original scenario).
    """
    from .compare import flight_reference
    from .planning.result import Plan

    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a flexspace_rs.Plan, got {type(plan).__name__}")
    robots = list(robots) if isinstance(robots, (list, tuple)) else robots
    if not isinstance(robots, list) or not robots:
        raise InvalidParameterError("robots must be a non-empty list of RobotParams (e.g. Uncertainty.sample(n, seed))")
    for i, r in enumerate(robots):
        if not isinstance(r, RobotParams):
            raise InvalidParameterError(f"robots[{i}] must be a RobotParams, got {type(r).__name__}")
        measured_index(plan.scenario.robot, r.n_modes)
    check_controller(controller)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise InvalidParameterError(f"executor must be a concurrent.futures.Executor, got {type(executor).__name__}")
    rtol = as_float("rtol", rtol, positive=True)
    design = design_scenario(plan)
    bounds = design.bounds() if bounds is None else {g: np.asarray(bounds[g], dtype=float) for g in GROUPS}
    ref = flight_reference(plan)
    law = controller if controller is not None else FeedforwardTorque(ref.t, ref.u, interpolation="cubic", breaks=(0.0, plan.tf))
    args: tuple = (plan.scenario.robot, ref.t, ref.psi[0], ref.dpsi[0], ref.y_d, law, bounds, rtol)
    if executor is None:
        with cf.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            flights = list(pool.map(lambda r: fly_one(r, *args), robots))
    else:
        futures = [executor.submit(fly_one, r, *args) for r in robots]
        flights = [f.result() for f in futures]
    return Flights(tuple(flights), "none" if controller is None else type(controller).__name__, bounds)


def worst_flight(plan: Any, flights: Flights, controller: Controller | None = None, rtol: float = FLIGHT_RTOL) -> tuple[Flight, Any, Any]:
    """The flight of the worst model of ``flights`` flown again, kept whole:
    (its Flight, its Simulation, the planned reference it followed)."""
    from .compare import flight_reference

    ref = flight_reference(plan)
    law = controller if controller is not None else FeedforwardTorque(ref.t, ref.u, interpolation="cubic", breaks=(0.0, plan.tf))
    worst = flights.flights[int(np.argmax(flights.worst))]
    flight, sim = fly_one(worst.params, plan.scenario.robot, ref.t, ref.psi[0], ref.dpsi[0], ref.y_d, law, flights.bounds,
                          rtol, keep=True)
    return flight, sim, ref


def design_scenario(plan: Any) -> Any:
    """The scenario whose bounds a plan must hold: a robust plan's original
    one (before its bounds were tightened), else the plan's own."""
    robust = getattr(plan, "robustness", None)
    return plan.scenario if robust is None else robust.scenario
