"""Causal minimum time by direct collocation (CasADi + IPOPT) against our plans (issue 14, item 3).

The problem (MODEL.md Sec. 7, the paper's case, made causal): move the tip
angles from y0 = (-45, 45) deg to yf = (40, 140) deg in the least time T with
the whole motion inside [0, T]: at rest in the initial equilibrium at t = 0
(station at the origin, q = 0, every rate 0), at rest in the final one at T
(tip angles yf, q = 0, arm rates 0; the station's pose and rates left
free: zero momentum with the arm at rest puts the station at rest),
|u| <= eps_u, |q| <= eps_q, |(x0, y0, th0)| <= eps_v, |station rates| <=
eps_dv, on the full nonlinear model (1) of MODEL.md Secs. 1-4, written in
CasADi in ``collocation_model.py`` (not the Rust core).

The cold start: that model integrated (CVODES) under a joint PD tracking a
cycloid of the tip angles over --T0.

The collocation: N intervals of length h = T / N, on each a Legendre
collocation polynomial of degree d for the state (psi, psi'), the torque
constant on each interval, the equations of motion imposed in implicit form
M(psi) psi'' + H + C psi' + K psi = B u at the d collocation points, the
bounds at every node (interval ends and collocation points) only.
Pure minimum time stalls from a cold start, so the solve is a chain of warm
starts, one progress line each (first on a coarse mesh, --coarse intervals,
whose answer interpolated starts stages 3-4 on each N; construction and
solve times of the table include the coarse solve's):
  1. T fixed at --T0, minimize the smoothing penalty P (torque energy,
     torque jumps and vibration energy, scaled by the bounds): a feasible,
     smooth start off the bounds;
  2. T free, minimize T + 1e-2 P;  3. T + 1e-4 P;  4. T alone (the answer).
A stage that runs out of --max-iter leaves the answer of the last stage
solved, marked not converged (*) in the table.

Replay: the collocation's piecewise-constant torque (zero after T) flown on
our nonlinear robot (fs.Robot.simulate, rk45), sampled every --spacing
seconds over [0, T] and --settle seconds beyond; peaks / bounds on that grid
show what the node-only bounds let through between the nodes.

Our side: fs.plan(fs.Scenario.paper(family="spline", n_harmonics=SIZE,
causal=True), inverse="nonlinear") (SIZE 30 by default, on graded knots: what
``flexspace plan --causal`` plans) when Scenario takes ``causal``; until then
our non-causal nonlinear plan, labelled so, with its actuation window
(pre-actuation + tf + post-actuation). Flown the same way from the start of
its window.

Output: one table, printed and written as JSON (--out). Columns: method, N or
family size, T (the causal time, or tf of a non-causal plan), the actuation
window, wall times (construction and solve separately for the collocation),
the worst peak / bound at the nodes or samples of the plan itself, the worst
peak / bound replayed on the dense grid and its signal, the residual |q| / eps_q
after the window.

    python3 benches/collocation.py --intervals 50 100 --degree 3
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    import casadi as ca
except ImportError:  # the optional `bench` extra
    sys.exit("benches/collocation.py needs casadi: pip install 'casadi>=3.6' (the bench extra of pyproject.toml)")

import flexspace_rs as fs
from flexspace_rs.compare import flight_reference
from flexspace_rs.robot import rigid_joint_angles

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from collocation_model import CasadiRobot  # noqa: E402

#: Names of the bounded signals of each group, in the order of the scenario's bounds.
SIGNALS = {"q": ("q11", "q12", "q21", "q22"), "u": ("u1", "u2"), "v": ("x0", "y0", "th0"), "dv": ("dx0", "dy0", "dth0")}
#: The warm-start chain: (name, T free?, weight of T, weight of the smoothing penalty P).
STAGES = (("feasible at T0", False, 0.0, 1.0), ("min T + 1e-2 P", True, 1.0, 1e-2),
          ("min T + 1e-4 P", True, 1.0, 1e-4), ("min T", True, 1.0, 0.0))


def log(message: str) -> None:
    print(message, flush=True)


def legendre_collocation(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tau (d+1,) = (0, Legendre points); C (d+1, d): the derivative at tau_j
    (j >= 1) of the interpolating polynomial through values at tau, times h;
    D (d+1,): its value at tau = 1."""
    tau = np.r_[0.0, ca.collocation_points(degree, "legendre")]
    C = np.zeros((degree + 1, degree))
    D = np.zeros(degree + 1)
    for r in range(degree + 1):
        basis = np.poly1d([1.0])
        for s in range(degree + 1):
            if s != r:
                basis *= np.poly1d([1.0, -tau[s]]) / (tau[r] - tau[s])
        D[r] = basis(1.0)
        C[r, :] = np.polyder(basis)(tau[1:])
    return tau, C, D


@dataclass
class Collocation:
    """The collocation's answer and its cost.

    Attributes:
        intervals, degree: N, d. T: [s]. u: (N, 2) torque on each interval [N m].
        t_nodes: (m,) node times; x_nodes: (m, 2 n_dof) states there.
        construction, solve: wall times [s] (solve summed over the stages).
        stages: one dict per stage (name, status, iterations, T, wall time).
        converged: IPOPT reported success at the last stage (pure minimum time).
        answer_stage: the stage the answer is from: the last one IPOPT solved.
    """

    intervals: int
    degree: int
    T: float
    u: np.ndarray
    t_nodes: np.ndarray
    x_nodes: np.ndarray
    construction: float
    solve: float
    stages: list[dict[str, Any]]
    converged: bool
    answer_stage: str


def solve_collocation(scenario: fs.Scenario, intervals: int, degree: int, T0: float, max_iter: int, print_level: int = 0,
                      ipopt: dict[str, Any] | None = None, coarse: Collocation | None = None) -> Collocation:
    """Build the NLP once (the stage weights are parameters) and run the
    warm-start chain: from the tracked cycloid through every stage, or, given
    a ``coarse`` solution, from it interpolated onto this mesh through the
    last two stages."""
    start = time.perf_counter()
    model = CasadiRobot(scenario.robot)
    n, nx, N = model.n_dof, 2 * model.n_dof, intervals
    tau, Cm, Dm = legendre_collocation(degree)
    cols = N * (degree + 1) + 1  # per interval its start and d collocation points, then the end

    # Every variable is scaled by its typical size (the bound where there is
    # one), every equation by the size of its terms: IPOPT scales neither.
    bounds = scenario.bounds()
    q_rate = 0.3  # [m/s]: 0.06 m at the arm's free frequencies
    x_scale = np.r_[bounds["v"], 1.0, 1.0, bounds["q"], bounds["dv"], 0.5, 0.5, np.full(2 * model.n_modes, q_rate)]
    rest0, restf = np.zeros(nx), np.zeros(nx)
    rest0[3:5] = rigid_joint_angles(scenario.y0)
    restf[3:5] = rigid_joint_angles(scenario.yf)
    M0 = np.array(model.mass_matrix(rest0[:n]))
    dyn_scale = np.abs(np.diag(M0)) * x_scale[n:]  # M psi'' with psi'' of the size of the rates over 1 s

    # One interval: kinematics and the implicit equations of motion (1) at the
    # collocation points, both multiplied by h; the state at the interval's end.
    Xs, us, h = ca.SX.sym("X", nx, degree + 1), ca.SX.sym("u", 2), ca.SX.sym("h")
    Xk, uk = ca.mtimes(ca.diag(ca.DM(x_scale)), Xs), us * ca.DM(bounds["u"])
    Xdot_h = ca.mtimes(Xk, ca.DM(Cm))  # h x' at the collocation points
    kin, dyn = [], []
    for j in range(degree):
        psi, dpsi = Xk[:n, j + 1], Xk[n:, j + 1]
        kin.append((Xdot_h[:n, j] - h * dpsi) / ca.DM(x_scale[:n]))
        dyn.append((ca.mtimes(model.mass_matrix(psi), Xdot_h[n:, j])
                    + h * (model.force(psi, dpsi) - ca.mtimes(ca.DM(model.input_matrix), uk))) / ca.DM(dyn_scale))
    interval = ca.Function("interval", [Xs, us, h], [ca.vertcat(*kin, *dyn), ca.mtimes(Xs, ca.DM(Dm))])

    T, X, U = ca.MX.sym("T"), ca.MX.sym("X", nx, cols), ca.MX.sym("U", 2, N)
    weights = ca.MX.sym("weights", 2)  # (weight of T, weight of P)
    residual, ends = interval.map(N)(X[:, :N * (degree + 1)], U, T / N)
    starts = X[:, degree + 1::degree + 1]  # the next interval's start, and the end
    g = ca.vertcat(ca.vec(residual), ca.vec(ends - starts))
    # The smoothing penalty P (U is the torque / eps_u, X the scaled state):
    # torque energy, torque jumps and vibration energy (q / eps_q at the
    # nodes), which keeps the first stages off the bounds.
    q_rows = np.arange(5, n)
    penalty = T / N * (ca.sumsqr(U) + ca.sumsqr(X[q_rows, :]) / (degree + 1)) + ca.sumsqr(U[:, 1:] - U[:, :-1])
    w = ca.vertcat(T, ca.vec(X), ca.vec(U))
    nlp = {"x": w, "p": weights, "f": weights[0] * T + weights[1] * penalty, "g": g}
    options = {"expand": True, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8, "ipopt.print_level": print_level, "print_time": False,
               **{f"ipopt.{k}": v for k, v in (ipopt or {}).items()}}
    solver = ca.nlpsol("collocation", "ipopt", nlp, options)

    # Bounds (scaled): every node within the scenario's bounds; rest at both ends.
    x_hi = np.r_[np.ones(3), np.inf, np.inf, np.ones(2 * model.n_modes), np.ones(3), np.full(2 + 2 * model.n_modes, np.inf)]
    X_lo, X_hi = np.tile(-x_hi[:, None], cols), np.tile(x_hi[:, None], cols)
    X_lo[:, 0] = X_hi[:, 0] = rest0 / x_scale
    # At T the arm is at rest in its final equilibrium. The station's pose is
    # free (within eps_v), and so are its rates: zero momentum and an arm at
    # rest imply the station is at rest, so fixing them would make the
    # constraints (nearly, to the discretization error) dependent.
    arm = np.r_[3:n, n + 3:nx]
    X_lo[arm, -1] = X_hi[arm, -1] = restf[arm] / x_scale[arm]
    U_hi = np.ones((2, N))
    t_unit = np.r_[(np.arange(N)[:, None] + tau[None, :]).ravel() / N, 1.0]  # node times / T
    construction = time.perf_counter() - start

    if coarse is None:
        T_start, chain = T0, STAGES
        X0, U0 = tracked_cycloid(model, scenario, T0, t_unit * T0, N, degree)
    else:
        T_start, chain = coarse.T, STAGES[2:]
        X0, U0 = refined(coarse, t_unit, N)
    guess = np.r_[T_start, (X0 / x_scale[:, None]).ravel(order="F"), (U0 / bounds["u"][:, None]).ravel(order="F")]
    lam_x = lam_g = None
    stages, solve_time, status = [], 0.0, ""
    answer, answer_stage = None, ""  # the last stage IPOPT solved, and its name
    T_max = 3.0 * T0
    for name, free, wT, wP in chain:
        lbx = np.r_[0.2 * T0 if free else T0, X_lo.ravel(order="F"), -U_hi.ravel(order="F")]
        ubx = np.r_[T_max if free else T0, X_hi.ravel(order="F"), U_hi.ravel(order="F")]
        args = dict(x0=guess, p=[wT, wP], lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        if lam_x is not None:
            args.update(lam_x0=lam_x, lam_g0=lam_g)
        t0 = time.perf_counter()
        sol = solver(**args)
        dt = time.perf_counter() - t0
        solve_time += dt
        stats = solver.stats()
        status = stats["return_status"]
        guess, lam_x, lam_g = np.array(sol["x"]).ravel(), np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
        stage = {"stage": name, "status": status, "success": bool(stats["success"]), "iterations": int(stats["iter_count"]),
                 "T": float(guess[0]), "wall_time": dt}
        stages.append(stage)
        log(f"  N = {N:4d}  stage {name:16s}  {status:28s}  {stage['iterations']:5d} iterations  T = {guess[0]:.4f} s  {dt:7.1f} s")
        if stats["success"]:
            answer, answer_stage = guess, name
        elif not free:
            break  # no feasible start: the chain cannot go on
    solved = answer is not None
    if not solved:
        answer, answer_stage = guess, f"none solved (the last iterate of {stages[-1]['stage']})"
    guess = answer
    T_opt = float(guess[0])
    x_nodes = guess[1:1 + nx * cols].reshape((cols, nx)) * x_scale
    u = guess[1 + nx * cols:].reshape((N, 2)) * bounds["u"]
    return Collocation(N, degree, T_opt, u, t_unit * T_opt, x_nodes, construction, solve_time, stages,
                       solved and answer_stage == STAGES[-1][0], answer_stage)


def refined(coarse: Collocation, t_unit: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """A coarse solution on a finer mesh: states interpolated linearly
    between the coarse nodes (in t / T), the torque of the coarse interval
    that holds each fine interval's midpoint."""
    s_coarse = coarse.t_nodes / coarse.T
    X = np.array([np.interp(t_unit, s_coarse, row) for row in coarse.x_nodes.T])
    k = np.minimum(((np.arange(N) + 0.5) / N * coarse.intervals).astype(int), coarse.intervals - 1)
    return X, coarse.u[k].T


def tracked_cycloid(model: CasadiRobot, scenario: fs.Scenario, T0: float, t_nodes: np.ndarray, N: int, degree: int,
                    kp: float = 50.0, kd: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """The cold start: our CasADi model (1) integrated (CVODES) under a joint
    PD, clipped to eps_u, tracking the rigid joint angles of a cycloid of the
    tip angles over T0. A state history consistent with the dynamics (nearly
    at rest at T0, not exactly): (states at the nodes (2 n_dof, m), torque per
    interval (2, N), the mean over its collocation points)."""
    n = model.n_dof
    x, t = ca.SX.sym("x", 2 * n), ca.SX.sym("t")
    s = ca.fmin(t / T0, 1.0)
    dy = ca.DM(rigid_joint_angles(np.subtract(scenario.yf, scenario.y0)))
    theta_ref = ca.DM(rigid_joint_angles(scenario.y0)) + dy * (s - ca.sin(2 * np.pi * s) / (2 * np.pi))
    dtheta_ref = dy * (1 - ca.cos(2 * np.pi * s)) / T0
    eps_u = ca.DM(scenario.eps_u)
    u = ca.fmax(-eps_u, ca.fmin(eps_u, kp * (theta_ref - x[3:5]) + kd * (dtheta_ref - x[n + 3:n + 5])))
    ode = ca.vertcat(x[n:], model.accelerations(x[:n], x[n:], u))
    flow = ca.integrator("cold_start", "cvodes", {"x": x, "t": t, "ode": ode}, 0.0, t_nodes[1:], {"abstol": 1e-10, "reltol": 1e-8})
    x0 = np.zeros(2 * n)
    x0[3:5] = rigid_joint_angles(scenario.y0)
    X = np.column_stack([x0, np.array(flow(x0=x0)["xf"])])
    torque = ca.Function("torque", [t, x], [u])
    U = np.column_stack([np.array(torque(tk, X[:, j])).ravel() for j, tk in enumerate(t_nodes)])
    per_interval = U[:, :N * (degree + 1)].reshape(2, N, degree + 1)[:, :, 1:].mean(axis=2)
    return X, per_interval


def piecewise_constant_torque(T: float, u: np.ndarray, jump: float = 1e-7) -> fs.FeedforwardTorque:
    """The collocation's torque as a table: constant on each interval, zero
    after T, each jump a ramp of ``jump`` seconds (linear interpolation)."""
    N = u.shape[0]
    edges = np.linspace(0.0, T, N + 1)
    t = np.r_[np.column_stack([edges[:-1], edges[1:] - jump]).ravel(), T]
    values = np.r_[np.repeat(u, 2, axis=0), np.zeros((1, 2))]
    return fs.FeedforwardTorque(t, values)


@dataclass(frozen=True)
class Replay:
    """A torque flown on our nonlinear robot, sampled on a uniform grid.

    Attributes:
        peaks: group -> (k,) max |x| / eps over the window; worst, worst_signal: the largest and its name.
        residual: max |q| / eps_q over the settling time after the window (the robot should stay at rest).
        tip_error: max |y - y_target| at the end of the window [rad].
        samples: grid points in the window.
    """

    peaks: dict[str, np.ndarray]
    worst: float
    worst_signal: str
    residual: float
    tip_error: float
    samples: int


def peak_ratios(values: dict[str, np.ndarray], bounds: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], float, str]:
    """group -> max |x| / eps per component, the worst ratio and its signal's name."""
    peaks = {g: np.abs(values[g]).max(axis=0) / bounds[g] for g in SIGNALS}
    group = max(peaks, key=lambda g: peaks[g].max())
    return peaks, float(peaks[group].max()), SIGNALS[group][int(np.argmax(peaks[group]))]


def replay(scenario: fs.Scenario, controller: fs.Controller, start: float, end: float, psi0: np.ndarray, dpsi0: np.ndarray,
           spacing: float, settle: float, max_step: float, rtol: float) -> Replay:
    """Fly ``controller`` on the nonlinear robot from (psi0, dpsi0) at ``start``;
    peaks / bounds on [start, end] every ``spacing`` s, residual vibration on [end, end + settle]."""
    robot = fs.Robot(scenario.robot)
    m = int(np.ceil((end - start) / spacing)) + 1
    window = np.linspace(start, end, m)
    after = np.linspace(end, end + settle, max(2, int(np.ceil(settle / spacing)) + 1))[1:]
    sim = robot.simulate(np.r_[window, after], psi0, dpsi0, controller=controller, rtol=rtol, atol=1e-12, max_step=max_step)
    inside = slice(0, m)
    values = {"q": sim.q[inside], "u": sim.u[inside], "v": sim.v[inside], "dv": sim.dpsi[inside, :3]}
    peaks, worst, name = peak_ratios(values, scenario.bounds())
    residual = float((np.abs(sim.q[m:]) / scenario.bounds()["q"]).max())
    tip_error = float(np.abs(sim.y[m - 1] - np.asarray(scenario.yf)).max())
    return Replay(peaks, worst, name, residual, tip_error, m)


def chained(previous: Collocation | None, col: Collocation) -> Collocation:
    """``col`` as the start of the next N, carrying the wall times and stages of every solve before it."""
    if previous is None:
        return col
    return dataclasses.replace(col, construction=col.construction + previous.construction, solve=col.solve + previous.solve,
                               stages=previous.stages + col.stages)


def collocation_row(scenario: fs.Scenario, col: Collocation, args: argparse.Namespace, coarse: Collocation | None) -> dict[str, Any]:
    """The table's row of a collocation: its own wall times plus those of the coarse solve it started from."""
    n = scenario.robot.n_dof
    x = col.x_nodes
    node_values = {"q": x[:, 5:n], "u": col.u, "v": x[:, :3], "dv": x[:, n:n + 3]}
    _, node_worst, node_signal = peak_ratios(node_values, scenario.bounds())
    rep = replay(scenario, piecewise_constant_torque(col.T, col.u), 0.0, col.T, x[0, :n], x[0, n:],
                 args.spacing, args.settle, col.T / col.intervals / 8, args.rtol)
    return {"method": f"direct collocation (CasADi + IPOPT, Legendre d = {col.degree})", "causal": True,
            "size": f"N = {col.intervals}", "T": col.T, "window": [0.0, col.T], "actuation": col.T,
            "construction_s": col.construction + (coarse.construction if coarse else 0.0),
            "solve_s": col.solve + (coarse.solve if coarse else 0.0), "converged": col.converged, "answer_stage": col.answer_stage,
            "stages": (coarse.stages if coarse else []) + col.stages,
            "started_from": None if coarse is None else {"intervals": coarse.intervals, "T": coarse.T, "construction_s": coarse.construction,
                                                    "solve_s": coarse.solve}, "plan_worst": node_worst, "plan_worst_signal": node_signal, "plan_checked_at": "nodes",
            **replay_fields(rep)}


def replay_fields(rep: Replay) -> dict[str, Any]:
    return {"replay_worst": rep.worst, "replay_worst_signal": rep.worst_signal,
            "replay_peaks": {g: v.tolist() for g, v in rep.peaks.items()}, "replay_samples": rep.samples,
            "residual_q": rep.residual, "tip_error_rad": rep.tip_error}


def causal_scenarios_exist() -> bool:
    """True once Scenario takes ``causal`` (issue 14, items 1-2)."""
    return "causal" in {f.name for f in dataclasses.fields(fs.Scenario)}


def our_row(size: int, args: argparse.Namespace) -> dict[str, Any]:
    """Our nonlinear spline plan (causal when the scenario takes it), flown the same way."""
    causal = causal_scenarios_exist()
    extra = {"causal": True} if causal else {}
    scenario = fs.Scenario.paper(family="spline", n_harmonics=size, **extra)
    t0 = time.perf_counter()
    plan = fs.plan(scenario, inverse="nonlinear")
    wall = time.perf_counter() - t0
    ref = flight_reference(plan)
    law = fs.FeedforwardTorque(ref.t, ref.u, interpolation="cubic", breaks=(0.0, plan.tf))
    start, end = float(ref.t[0]), float(ref.t[-1])
    spacing = float(np.min(np.diff(ref.t)))
    rep = replay(scenario, law, start, end, ref.psi[0], ref.dpsi[0], args.spacing, args.settle, spacing, args.rtol)
    label = "our causal plan" if causal else "our NON-causal plan (pre + tf + post)"
    log(f"  {label}, {size} splines: tf = {plan.tf:.4f} s, window [{start:.3f}, {end:.3f}] s, {wall:.1f} s")
    return {"method": f"{label}, nonlinear inverse", "causal": causal, "size": f"{size} splines", "T": plan.tf,
            "window": [start, end], "actuation": end - start, "construction_s": None, "solve_s": wall, "converged": plan.status == "optimal",
            "status": plan.status, "plan_worst": plan.max_ratio, "plan_worst_signal": plan.active.name,
            "plan_checked_at": f"dense grid + 4x (verification passed: {plan.verification.passed})", **replay_fields(rep)}


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'method':60s} {'size':>11s} {'T [s]':>8s} {'window [s]':>16s} {'build [s]':>9s} {'solve [s]':>9s} "
            f"{'plan peak':>9s} {'replay peak':>11s} {'signal':>6s} {'residual':>8s}")
    lines = [head, "-" * len(head)]
    for r in rows:
        build = "" if r["construction_s"] is None else f"{r['construction_s']:.1f}"
        T = f"{r['T']:.4f}" + ("" if r["converged"] else "*")
        lines.append(f"{r['method']:60s} {r['size']:>11s} {T:>8s} {r['window'][0]:7.3f}..{r['window'][1]:<7.3f} {build:>9s} "
                     f"{r['solve_s']:9.1f} {r['plan_worst']:9.4f} {r['replay_worst']:11.4f} {r['replay_worst_signal']:>6s} "
                     f"{r['residual_q']:8.2e}")
    lines.append("peaks are max |x| / bound (> 1 violates); * = not converged; residual: max |q| / eps_q after the window")
    return "\n".join(lines)


def ipopt_options(pairs: list[str]) -> dict[str, Any]:
    """KEY=VALUE strings as IPOPT options (ints and floats converted)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"--ipopt takes KEY=VALUE, got {pair!r}")
        out[key] = _number_or_text(value)
    return out


def _number_or_text(value: str) -> Any:
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--intervals", type=int, nargs="+", default=[50, 100], help="collocation intervals N, one solve each (default 50 100)")
    ap.add_argument("--degree", type=int, default=3, help="Legendre collocation degree d (default 3)")
    ap.add_argument("--coarse", type=int, default=20,
                    help="intervals of the coarse solve whose answer, interpolated, starts every N (0: each N from the "
                         "tracked cycloid through all four stages; default 20)")
    ap.add_argument("--chain", action="store_true",
                    help="start each N from the previous N's answer (the first from --coarse); wall times are then cumulative")
    ap.add_argument("--T0", type=float, default=15.0, help="fixed T of the first, feasibility stage [s] (default 15)")
    ap.add_argument("--max-iter", type=int, default=400, help="IPOPT iterations per stage (default 400; a stage that runs out leaves the answer of the last one solved)")
    ap.add_argument("--ipopt-print", type=int, default=0, help="IPOPT's print level (0 quiet, 5 one line per iteration)")
    ap.add_argument("--ipopt", nargs="*", default=[], metavar="KEY=VALUE",
                    help="extra IPOPT options, e.g. mu_strategy=adaptive (numbers are converted)")
    ap.add_argument("--family-size", type=int, default=30,
                    help="spline family size of our causal plan, on the causal default's graded knots (default 30: "
                         "flexspace plan --causal's)")
    ap.add_argument("--skip-ours", action="store_true", help="only the collocation")
    ap.add_argument("--spacing", type=float, default=1e-3, help="replay grid spacing [s] (default 1e-3)")
    ap.add_argument("--settle", type=float, default=5.0, help="zero-torque time after the window for the residual [s] (default 5)")
    ap.add_argument("--rtol", type=float, default=1e-9, help="replay integrator tolerance (default 1e-9)")
    ap.add_argument("--out", default="docs/collocation.json", help="JSON output (default docs/collocation.json)")
    args = ap.parse_args(argv)
    if args.degree < 1 or min(args.intervals) < 2 or (args.coarse and args.coarse < 2):
        ap.error("--degree must be >= 1, every --intervals and --coarse >= 2 (or --coarse 0)")
    for name in ("T0", "max_iter", "spacing", "settle", "rtol"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if not args.skip_ours:
        try:
            fs.Scenario.paper(family="spline", n_harmonics=args.family_size)
        except fs.InvalidParameterError as e:
            ap.error(f"--family-size: {e}")
    scenario = fs.Scenario.paper()
    log(f"load average {os.getloadavg()[0]:.2f}, casadi {ca.__version__}")
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"command": " ".join(["python3", "benches/collocation.py", *(argv if argv is not None else sys.argv[1:])]),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "casadi": ca.__version__}
    rows: list[dict[str, Any]] = []

    def record(row: dict[str, Any]) -> None:
        """Add a row and rewrite the JSON (a long run keeps what it has)."""
        rows.append(row)
        out.write_text(json.dumps({**meta, "load_average": os.getloadavg()[0], "rows": rows}, indent=2) + "\n")

    if not args.skip_ours:
        record(our_row(args.family_size, args))  # first: a minute or two, where the collocation takes many
    options = ipopt_options(args.ipopt)
    coarse = None
    if args.coarse:
        coarse = solve_collocation(scenario, args.coarse, args.degree, args.T0, args.max_iter, args.ipopt_print, options)
        log(f"  coarse N = {args.coarse}: construction {coarse.construction:.1f} s, solve {coarse.solve:.1f} s, T = {coarse.T:.4f} s")
    for N in args.intervals:
        col = solve_collocation(scenario, N, args.degree, args.T0, args.max_iter, args.ipopt_print, options, coarse)
        log(f"  N = {N}: construction {col.construction:.1f} s, solve {col.solve:.1f} s, T = {col.T:.4f} s, converged {col.converged}")
        record(collocation_row(scenario, col, args, coarse))
        if args.chain:
            coarse = chained(coarse, col)
    log(table(rows))
    log(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
