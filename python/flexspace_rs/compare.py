"""The comparisons of the paper's Sec. 4, and the honest check of a plan.

- :func:`cycloid_comparison`: the "heuristic sinusoidal acceleration profile"
  (the cycloid, c = (1, 0, ..., 0)) at the same tf: its peaks against the
  bounds (Fig. 5: it breaks the bound on q).
- :func:`energy_comparison`: Table 2, on the cycloid: the L2 norms
  ``||x||_2 = sqrt(int |x(t)|^2 dt)`` of q and u for the stable inverse and for
  a PD controller on the joint angles tracking the rigid reference
  theta_ref = T_y y_d = (y1, y2 - y1), simulated on the nonlinear model (1).
- :func:`nonlinear_check`: the planned torque u* fed forward to the nonlinear
  model (1) from the inverse's state at the start of pre-actuation (optionally
  with a light PD on the planned joint angles), and every bound's peak on that
  response next to the planned one (MODEL.md Sec. 6: the inverse is exact only
  for the linearized zero dynamics).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_float, as_pair
from .errors import InvalidParameterError
from .inversion import StableInverse
from .planning.grid import DEFAULT_SPACING, dense_grid, subdivide
from .planning.nonlinear_provider import FINE_NODES
from .planning.provider import inverse_provider, model_of
from .planning.result import Plan
from .control import FeedforwardTorque, JointPD
from .robot import Simulation, rigid_joint_angles
from .scenario import GROUPS, Scenario, margins
from .trajectory import Trajectory

#: Default PD gains of Table 2's comparison: kp [N m/rad], kd [N m s/rad] per
#: joint. With them the tips follow the cycloid of the paper's case within
#: about 3.5 deg (y1) and 2.2 deg (y2).
PD_KP = (400.0, 400.0)
PD_KD = (300.0, 300.0)

#: The paper's values (Sec. 4, Table 2).
PAPER_TF = 12.24
PAPER_TABLE2 = {"stable_inversion": (184.9e-3, 14.73), "pd": (222.8e-3, 16.45)}


def l2_norm(t: np.ndarray, x: np.ndarray) -> float:
    """sqrt(int |x(t)|_2^2 dt) by the trapezoid rule. t: (m,) [s]; x: (m, k)."""
    return float(np.sqrt(np.trapezoid(np.sum(np.asarray(x) ** 2, axis=1), t)))


def _peaks(values: dict[str, np.ndarray], scenario: Scenario) -> dict[str, np.ndarray]:
    eps = scenario.bounds()
    return {g: np.abs(values[g]).max(axis=0) / eps[g] for g in GROUPS}


def _violations(peaks: dict[str, np.ndarray], scenario: Scenario) -> list[str]:
    from .planning.components import Components

    comps = Components.of(scenario)
    flat = np.concatenate([peaks[g] for g in GROUPS])
    return [comps.label(k) for k in range(comps.size) if flat[k] > 1.0]


def _fine_times(scenario: Scenario, tf: float, spacing: float) -> np.ndarray:
    return subdivide(dense_grid(inverse_provider(scenario, tf), spacing), 4)


def _peaks_dict(p: dict[str, np.ndarray]) -> dict[str, list[float]]:
    return {g: np.asarray(v).tolist() for g, v in p.items()}


# ---------------------------------------------------------------- the cycloid


@dataclass(frozen=True)
class CycloidComparison:
    """The cycloid at the plan's tf.

    Attributes:
        tf: [s]; trajectory: the cycloid; inverse: its stable inverse (whole horizon).
        peaks: group -> (k,) max |x| / eps on a grid 4x finer than the planner's.
        violated: labels of the bounds it breaks (ratio > 1).
    """

    tf: float
    trajectory: Trajectory
    inverse: StableInverse
    peaks: dict[str, np.ndarray]
    violated: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {"tf": self.tf, "coeffs": self.trajectory.coeffs.tolist(), "peaks": _peaks_dict(self.peaks),
                "violated": list(self.violated)}


def cycloid_comparison(scenario: Scenario, tf: float, spacing: float = DEFAULT_SPACING) -> CycloidComparison:
    """The paper's heuristic trajectory at tf [s] against the scenario's bounds."""
    tf = as_float("tf", tf, positive=True)
    robot, zd = model_of(scenario)
    traj = Trajectory.cycloidal(scenario.y0, scenario.yf, tf, scenario.family_size)
    from .inversion import stable_inverse

    inv = stable_inverse(robot, traj, t=_fine_times(scenario, tf, spacing), torque=scenario.torque, zero_dynamics=zd)
    peaks = _peaks({g: getattr(inv, g) for g in GROUPS}, scenario)
    return CycloidComparison(tf, traj, inv, peaks, _violations(peaks, scenario))


# -------------------------------------------------------------------- Table 2


@dataclass(frozen=True)
class EnergyComparison:
    """Table 2: L2 norms of q [m s^1/2] and u [N m s^1/2] on the cycloid at tf.

    Attributes:
        tf: [s]. si_q, si_u: stable inversion, over its whole horizon.
        pd_q, pd_u: the PD controller, over [0, t_end] from rest at y0.
        kp, kd: the PD gains per joint [N m/rad], [N m s/rad].
        t_end: [s] end of both integrations (the inverse's horizon end).
        pd_tip_error: (2,) max |y - y_d| of the PD run [rad].
        pd: the PD simulation; si: the stable inverse.
    """

    tf: float
    si_q: float
    si_u: float
    pd_q: float
    pd_u: float
    kp: tuple[float, float]
    kd: tuple[float, float]
    t_end: float
    pd_tip_error: np.ndarray
    pd: Simulation
    si: StableInverse

    @property
    def si_below_pd(self) -> bool:
        """The paper's finding: stable inversion below PD in both norms."""
        return self.si_q < self.pd_q and self.si_u < self.pd_u

    def to_dict(self) -> dict[str, Any]:
        return {
            "tf": self.tf, "t_end": self.t_end,
            "stable_inversion": {"q_L2": self.si_q, "u_L2": self.si_u},
            "pd": {"q_L2": self.pd_q, "u_L2": self.pd_u, "kp": list(self.kp), "kd": list(self.kd),
                   "tip_error_max_rad": self.pd_tip_error.tolist()},
            "paper": {"tf": PAPER_TF, "stable_inversion": list(PAPER_TABLE2["stable_inversion"]),
                      "pd": list(PAPER_TABLE2["pd"])},
        }


def _gains(name: str, x: Any) -> tuple[float, float]:
    return as_pair(name, (x, x) if np.ndim(x) == 0 else x, nonnegative=True)


def energy_comparison(
    scenario: Scenario,
    tf: float,
    kp: Any = PD_KP,
    kd: Any = PD_KD,
    spacing: float = DEFAULT_SPACING,
    rtol: float = 1e-8,
) -> EnergyComparison:
    """Table 2 on the cycloid at tf [s]: stable inversion against joint PD.

    The PD run starts at rest at y0 (station at the origin, q = 0) at t = 0 and
    tracks theta_ref(t) = T_y y_d(t) = (y1, y2 - y1) and its rate with
    u = kp (theta_ref - theta) + kd (dtheta_ref - dtheta) [N m]; both norms
    are integrated up to the end of the inverse's horizon, tf + t_post.

    Args:
        kp, kd: gains, one number or one per joint (defaults PD_KP, PD_KD).
    """
    tf = as_float("tf", tf, positive=True)
    kp, kd = _gains("kp", kp), _gains("kd", kd)
    cyc = cycloid_comparison(scenario, tf, spacing)
    si = cyc.inverse
    t_end = float(si.t[-1])
    robot, _ = model_of(scenario)
    t = si.t[si.t >= 0.0]
    if t[0] > 0:
        t = np.concatenate([[0.0], t])
    y_d, dy_d, _ = cyc.trajectory.sample(t)
    theta_ref, dtheta_ref = rigid_joint_angles(y_d), rigid_joint_angles(dy_d)
    pd = robot.simulate(t, robot.rest_state(scenario.y0), controller=JointPD(kp, kd, t, theta_ref, dtheta_ref), rtol=rtol)
    return EnergyComparison(
        tf=tf,
        si_q=l2_norm(si.t, si.q),
        si_u=l2_norm(si.t, si.u),
        pd_q=l2_norm(pd.t, pd.q),
        pd_u=l2_norm(pd.t, pd.u),
        kp=kp,
        kd=kd,
        t_end=t_end,
        pd_tip_error=np.abs(pd.y - y_d).max(axis=0),
        pd=pd,
        si=si,
    )


# ------------------------------------------------------------ nonlinear check


@dataclass(frozen=True)
class NonlinearCheck:
    """The plan flown on the nonlinear model (1).

    Attributes:
        planned: group -> (k,) the plan's peaks |x| / eps.
        simulated: group -> (k,) the peaks on the simulated response (u: the
            torque applied, feed-forward plus PD).
        tip_error: (2,) max |y - y_d| [rad] over the run.
        q_deviation: max |q - q*| / eps_q over the run.
        kp, kd: the PD gains used (0: pure feed-forward).
        simulation: the run, over the inverse's whole horizon.
        reference: the planned inverse on the same times.
    """

    planned: dict[str, np.ndarray]
    simulated: dict[str, np.ndarray]
    tip_error: np.ndarray
    q_deviation: float
    kp: tuple[float, float]
    kd: tuple[float, float]
    simulation: Simulation
    reference: StableInverse

    @property
    def planned_margins(self) -> dict[str, np.ndarray]:
        """:func:`~flexspace_rs.scenario.margins` of the planned peaks."""
        return margins(self.planned)

    @property
    def simulated_margins(self) -> dict[str, np.ndarray]:
        """:func:`~flexspace_rs.scenario.margins` of the flown peaks."""
        return margins(self.simulated)

    @property
    def holds(self) -> bool:
        """Every bound holds on the simulated response."""
        return all(float(v.max()) <= 1.0 for v in self.simulated.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "kp": list(self.kp), "kd": list(self.kd),
            "planned_peaks": _peaks_dict(self.planned),
            "simulated_peaks": _peaks_dict(self.simulated),
            "planned_margins": _peaks_dict(self.planned_margins),
            "simulated_margins": _peaks_dict(self.simulated_margins),
            "tip_error_max_rad": self.tip_error.tolist(),
            "q_deviation_max": self.q_deviation,
            "holds": self.holds,
        }


def flight_reference(plan: Plan, spacing: float = DEFAULT_SPACING) -> StableInverse:
    """The planned inverse a flight of the plan follows: its u*, and psi*, dpsi*
    from the start of pre-actuation, on a grid about as fine as ``spacing``."""
    sc = plan.scenario
    robot, zd = model_of(sc)
    from .inversion import stable_inverse

    if plan.inverse.method == "nonlinear":
        # The plan promises the nonlinear inverse: fly its own torque, on its
        # own uniform grid (0 and tf are nodes), at least as fine as the one
        # the plan was refined and verified on.
        pre, post = zd.tail_lengths()
        nodes = int(min(20001, max(FINE_NODES, (pre + plan.tf + post) / spacing)))
        ref = stable_inverse(robot, plan.trajectory, method="nonlinear", nodes=nodes, zero_dynamics=zd)
    else:
        t = _fine_times(sc, plan.tf, spacing)
        ref = stable_inverse(robot, plan.trajectory, t=t, torque=sc.torque, zero_dynamics=zd)
    return ref


def nonlinear_check(plan: Plan, kp: Any = 0.0, kd: Any = 0.0, spacing: float = DEFAULT_SPACING, rtol: float = 1e-8) -> NonlinearCheck:
    """Fly the plan's u* on the nonlinear model from psi*, dpsi* at the start of pre-actuation.

    Args:
        plan: a :class:`Plan`.
        kp, kd: optional PD on the planned joint angles theta*(t) (0: feed-forward only).
    """
    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a flexspace_rs.Plan, got {type(plan).__name__}")
    kp, kd = _gains("kp", kp), _gains("kd", kd)
    sc = plan.scenario
    robot, _ = model_of(sc)
    ref = flight_reference(plan, spacing)
    ctrl = FeedforwardTorque(ref.t, ref.u, interpolation="cubic", breaks=(0.0, plan.tf))
    if kp[0] > 0 or kp[1] > 0 or kd[0] > 0 or kd[1] > 0:
        ctrl = ctrl + JointPD(kp, kd, ref.t, ref.theta, ref.dpsi[:, 3:5])
    sim = robot.simulate(ref.t, ref.psi[0], ref.dpsi[0], controller=ctrl, rtol=rtol)
    simulated = _peaks({"q": sim.q, "u": sim.u, "v": sim.v, "dv": sim.dpsi[:, :3]}, sc)
    return NonlinearCheck(
        planned={g: np.asarray(v) for g, v in plan.peaks.items()},
        simulated=simulated,
        tip_error=np.abs(sim.y - ref.y_d).max(axis=0),
        q_deviation=float((np.abs(sim.q - ref.q) / np.asarray(sc.eps_q)).max()),
        kp=kp,
        kd=kd,
        simulation=sim,
        reference=ref,
    )


def flown_peak(plan: Plan) -> float:
    """The largest |x| / eps of any bounded signal of ``plan`` flown open loop
    on the simulated nonlinear robot (:func:`nonlinear_check`); <= 1: every bound holds there."""
    return max(float(v.max()) for v in nonlinear_check(plan).simulated.values())


@dataclass(frozen=True)
class CausalFlight:
    """A plan flown on the simulated nonlinear robot as a causal command: from
    rest in the initial equilibrium at t = 0, the planned torque on [0, tf],
    zero torque after (issue 14).

    Attributes:
        tf: [s]; after: [s] flown after tf with zero torque.
        peaks: group -> (k,) simulated peak |x| / eps on [0, tf].
        tip_error: (2,) max |y - y_d| on [0, tf] [rad].
        residual_q, residual_dq: max |q| / eps_q and max |q'| [m/s] on (tf, tf + after]:
            the vibration left after the command ends.
        simulation: the flight.
    """

    tf: float
    after: float
    peaks: dict[str, np.ndarray]
    tip_error: np.ndarray
    residual_q: float
    residual_dq: float
    simulation: Simulation

    @property
    def holds(self) -> bool:
        """Every bound held on [0, tf]."""
        return all(float(v.max()) <= 1.0 for v in self.peaks.values())


def causal_flight(plan: Plan, after: float = 5.0, spacing: float = DEFAULT_SPACING, rtol: float = 1e-10) -> CausalFlight:
    """Fly ``plan`` causally (see :class:`CausalFlight`): its torque truncated to
    [0, tf], from rest. A causal plan stays at rest after tf; a non-causal one,
    whose pre- and post-actuation are cut off, leaves the arm vibrating.

    The torque is the plan's own inverse (nonlinear plans: the nonlinear
    inverse on at least :data:`FINE_NODES` nodes, see :func:`flight_reference`).
    """
    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a flexspace_rs.Plan, got {type(plan).__name__}")
    after = as_float("after", after, positive=True)
    sc = plan.scenario
    robot, _ = model_of(sc)
    ref = flight_reference(plan, spacing)
    inside = (ref.t >= 0.0) & (ref.t <= plan.tf)
    t_in = ref.t[inside]
    t_after = plan.tf + np.linspace(0.0, after, max(2, int(round(after / spacing))) + 1)[1:]
    t = np.concatenate([t_in, t_after])
    u = np.vstack([ref.u[inside], np.zeros((t_after.size, 2))])
    # The torque table jumps to zero after tf: the last sample before and the
    # first after are both kinks, so no stencil crosses them.
    ctrl = FeedforwardTorque(t, u, interpolation="cubic", breaks=(float(t_in[0]), float(t_in[-1]), float(t_after[0])))
    sim = robot.simulate(t, robot.rest_state(sc.y0), controller=ctrl, rtol=rtol, atol=1e-12)
    during = t <= plan.tf
    eps_q = np.asarray(sc.eps_q)
    q, dq = sim.q, sim.dpsi[:, 5:]
    peaks = _peaks({"q": q[during], "u": sim.u[during], "v": sim.v[during], "dv": sim.dpsi[during, :3]}, sc)
    return CausalFlight(
        tf=plan.tf, after=after, peaks=peaks,
        tip_error=np.abs(sim.y[during] - ref.y_d[inside]).max(axis=0),
        residual_q=float((np.abs(q[~during]) / eps_q).max()),
        residual_dq=float(np.abs(dq[~during]).max()),
        simulation=sim,
    )


# ------------------------------------------------------------------ together


@dataclass(frozen=True)
class Study:
    """A plan with every comparison the paper makes, and the nonlinear check.

    Attributes:
        plan: the :class:`Plan`.
        cycloid: the cycloid at the plan's tf.
        table2: Table 2 at the plan's tf.
        table2_paper_tf: Table 2 at the paper's tf* = 12.24 s (its own
            figures are for that tf), or None when the scenario is not the paper's.
        check: the plan flown on the nonlinear model.
        wall_time: [s] of the comparisons.
    """

    plan: Plan
    cycloid: CycloidComparison
    table2: EnergyComparison
    table2_paper_tf: EnergyComparison | None
    check: NonlinearCheck
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": scenario_dict(self.plan.scenario),
            "plan": self.plan.to_dict(),
            "cycloid": self.cycloid.to_dict(),
            "table2": self.table2.to_dict(),
            "table2_paper_tf": self.table2_paper_tf.to_dict() if self.table2_paper_tf else None,
            "nonlinear_check": self.check.to_dict(),
            "comparisons_wall_time": self.wall_time,
        }


def scenario_dict(s: Scenario) -> dict[str, Any]:
    """The scenario's fields as plain Python (radians)."""
    return {
        "robot": s.robot.to_dict(), "y0": list(s.y0), "yf": list(s.yf), "eps_q": list(s.eps_q),
        "eps_u": list(s.eps_u), "eps_v": list(s.eps_v), "eps_dv": list(s.eps_dv), "W_q": s.W_q, "W_u": s.W_u,
        "family": s.family,
        "family_size": s.family_size,
        "n_harmonics": s.family_size,  # the old name, for readers of older plan files
        "linearize_at": s.linearize_at if isinstance(s.linearize_at, str) else list(s.linearize_at),
        "torque": s.torque,
        "causal": s.causal,
        "knot_grading": s.knot_grading,  # None: the default (uniform; graded for causal splines)
    }


def study(plan: Plan, kp: Any = PD_KP, kd: Any = PD_KD, check_kp: Any = 0.0, check_kd: Any = 0.0) -> Study:
    """Run every comparison on a plan (cycloid, Table 2, nonlinear check).

    Args:
        kp, kd: PD gains of Table 2's comparison. check_kp, check_kd: the
            optional light PD of the nonlinear check (0: feed-forward only).
    """
    import time

    t0 = time.perf_counter()
    sc = plan.scenario
    is_paper = _is_paper_case(sc)
    return Study(
        plan=plan,
        cycloid=cycloid_comparison(sc, plan.tf),
        table2=energy_comparison(sc, plan.tf, kp, kd),
        table2_paper_tf=energy_comparison(sc, PAPER_TF, kp, kd) if is_paper else None,
        check=nonlinear_check(plan, check_kp, check_kd),
        wall_time=time.perf_counter() - t0,
    )


def _is_paper_case(s: Scenario) -> bool:
    """The paper's robot, maneuver and bounds (the weights and n may differ)."""
    p = Scenario.paper()
    keys = ("robot", "y0", "yf", "eps_q", "eps_u", "eps_v", "eps_dv", "linearize_at", "torque")
    return all(getattr(s, k) == getattr(p, k) for k in keys)
