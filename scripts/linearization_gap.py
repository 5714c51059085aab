"""What the paper's linearization costs: replay each inverse's torque open loop
on the nonlinear robot and compare with what the inverse promised.

    python3 scripts/linearization_gap.py

Prints one row per inverse: the largest tip-angle error and the largest gap
between simulated and planned q (absolute and as a fraction of eps_q = 0.06).
"""

from __future__ import annotations

import numpy as np

import flexspace_rs as fs

DEG = np.pi / 180
Y0, YF = np.array([-45.0, 45.0]) * DEG, np.array([40.0, 140.0]) * DEG
TF, EPS_Q = 12.24, 0.06


def replay(robot, inv, controller=None, cubic=False):
    kw = dict(interpolation="cubic", breaks=(0.0, inv.trajectory.tf)) if cubic else {}
    ff = fs.FeedforwardTorque(inv.t, inv.u, **kw)
    ctrl = ff if controller is None else ff + controller
    return robot.simulate(inv.t, inv.psi[0], inv.dpsi[0], controller=ctrl, rtol=1e-11, atol=1e-13)


def main() -> None:
    robot = fs.Robot()
    tr = fs.Trajectory.cycloidal(Y0, YF, TF, 3)
    zd = robot.zero_dynamics((Y0 + YF) / 2)
    rows = []
    lin_model = fs.stable_inverse(robot, tr, zero_dynamics=zd, torque="linear", n_samples=20001)
    sim = robot.simulate(
        lin_model.t, lin_model.psi[0], lin_model.dpsi[0], controller=fs.FeedforwardTorque(lin_model.t, lin_model.u),
        linearize_at=zd.psi_ref, rtol=1e-11, atol=1e-13,
    )
    rows.append(("linear inverse -> LINEARIZED robot", sim, lin_model))
    lin = fs.stable_inverse(robot, tr, zero_dynamics=zd, n_samples=20001)
    rows.append(("linear inverse (paper) -> nonlinear robot", replay(robot, lin), lin))
    pd = fs.JointPD(50.0, 100.0, lin.t, lin.theta, lin.dpsi[:, 3:5])
    rows.append(("linear inverse + PD(50, 100) -> nonlinear robot", replay(robot, lin, pd), lin))
    for nodes in (2001, 4001):
        nl = fs.stable_inverse(robot, tr, method="nonlinear", nodes=nodes)
        rows.append((f"nonlinear inverse ({nodes} nodes) -> nonlinear robot", replay(robot, nl, cubic=True), nl))
    print(f"cycloid, tf = {TF} s, paper's maneuver; open-loop replay from the pre-actuation start")
    print(f"{'inverse -> model':52s} {'max |y - y_d| [rad]':>20s} {'max |q - q*|':>14s} {'/ eps_q':>8s}")
    for name, sim, inv in rows:
        tip = np.abs(sim.y - inv.y_d).max()
        gap = np.abs(sim.q - inv.q).max()
        print(f"{name:52s} {tip:20.2e} {gap:14.2e} {gap / EPS_Q:8.1%}")
    print(f"planned max |q1|: linear inverse {np.abs(lin.q[:, 0]).max():.4f}, nonlinear inverse {np.abs(nl.q[:, 0]).max():.4f} (bound {EPS_Q})")


if __name__ == "__main__":
    main()
