"""The benchmark's baseline (benches/baseline.py, an independent NumPy/SciPy
implementation of MODEL.md) computes the same things as flexspace_rs, to 1e-9.

Without this, the speed ratios in BENCHMARKS.md would compare two different
computations."""

from __future__ import annotations

import dataclasses
import importlib.util
import pathlib
import sys

import numpy as np
import pytest

import flexspace_rs as fs

ROOT = pathlib.Path(__file__).resolve().parents[2]
TOL = 1e-9


def _load_baseline():
    spec = importlib.util.spec_from_file_location("flexspace_baseline", ROOT / "benches" / "baseline.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up while it loads
    spec.loader.exec_module(mod)
    return mod


bl = _load_baseline()

CASES = {
    "paper": {},
    "tangent-3-modes": dict(
        root_convention="tangent", n_modes=3, tip_mass=(0.3, 0.7), mount_offset=(0.4, -1.2), zeta=0.02
    ),
}


def _pair(name):
    kw = CASES[name]
    return fs.Robot(fs.RobotParams(**kw)), bl.Params(**kw)


def _close(ours, theirs, tol=TOL):
    ours, theirs = np.asarray(ours), np.asarray(theirs)
    assert ours.shape == theirs.shape
    scale = max(np.abs(theirs).max(), 1e-300)
    err = np.abs(ours - theirs).max() / scale
    assert err <= tol, f"max relative difference {err:.2e} > {tol:.0e}"


def _states(n, count=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        psi = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 3), rng.uniform(-0.3, 0.3, n - 5)])
        yield psi, rng.uniform(-1, 1, n), rng.uniform(-5, 5, 2)


def test_both_models_default_to_table_1():
    """The baseline keeps its own copy of Table 1 (it shares no code with the
    package); the two copies and MODEL.md's numbers agree."""
    table_1 = dict(link_length=(5.0, 5.0), link_density=(0.2, 0.2), link_EI=(120.0, 120.0), tip_mass=(0.1, 0.1),
                   hub_inertia=(20.0, 20.0), station_mass=330.0, station_inertia=3125.0, mount_offset=(1.0, 1.0))
    ours, theirs = fs.RobotParams().to_dict(), dataclasses.asdict(bl.Params())
    assert ours == theirs
    assert {k: ours[k] for k in table_1} == table_1
    assert bl.Params().total_mass == pytest.approx(332.2, rel=1e-15)


@pytest.mark.parametrize("case", list(CASES))
def test_dynamics_agree(case):
    robot, p = _pair(case)
    for psi, dpsi, u in _states(robot.n_dof):
        _close(robot.mass_matrix(psi), bl.mass_matrix(p, psi))
        _close(robot.bias_forces(psi, dpsi), bl.bias_forces(p, psi, dpsi))
        _close(robot.accelerations(psi, dpsi, u), bl.accelerations(p, psi, dpsi, u))


def test_baseline_jacobians_match_complex_step():
    # The baseline's analytic Jacobians against its own complex-step route.
    for case in CASES:
        _, p = _pair(case)
        for psi, _, _ in _states(p.n, count=3, seed=1):
            _, J, _ = bl._jacobians(p, psi)
            _, Jc, _ = bl._jacobians_complex_step(p, psi)
            np.testing.assert_allclose(J, Jc, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", list(CASES))
def test_zero_dynamics_eigenvalues_agree(case):
    robot, p = _pair(case)
    y_ref = (bl.Y0 + bl.YF) / 2
    ours = np.sort_complex(fs.ZeroDynamics(robot, y_ref).eigenvalues)
    theirs = np.sort_complex(bl.zero_dynamics(p, y_ref)["eig"])
    _close(ours, theirs)


@pytest.mark.parametrize("torque", ["nonlinear", "linear"])
def test_stable_inverse_agrees(torque):
    robot, p = _pair("paper")
    tf = 11.0
    c = np.array([[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
    traj = fs.Trajectory(tuple(bl.Y0), tuple(bl.YF), tf, c)
    zd = fs.ZeroDynamics(robot, (bl.Y0 + bl.YF) / 2)
    t_start, t_end = fs.stable_inverse(robot, traj, t=[0.0], zero_dynamics=zd).horizon
    t = np.array([t_start, -0.7, 0.0, 0.3, 2.9, 5.5, 8.1, 10.99, tf, 12.5, t_end])
    ours = fs.stable_inverse(robot, traj, t=t, torque=torque, zero_dynamics=zd)
    zdb = bl.zero_dynamics(p)
    closed = bl.stable_inverse(p, t, tf, c, zdb, method="closed", torque=torque)
    for name in ("q", "v", "u"):
        _close(getattr(ours, name), closed[name])
    # The baseline's closed form against its own adaptive quadrature of (11)-(12).
    quad = bl.stable_inverse(p, t[1:8], tf, c, zdb, method="quadrature", torque=torque)
    _close(ours.q[1:8], quad["q"])


def test_simulations_agree():
    # Same model, same kind of integrator (RK45 at rtol 1e-10): trajectories
    # agree to the integration tolerance, not to 1e-9.
    robot, p = _pair("paper")
    psi0 = bl.rigid_psi(p, bl.Y0)
    psi0[5:] = (0.05, -0.01, 0.04, 0.01)
    dpsi0 = np.array([0.0, 0.0, 0.0, 0.3, -0.4, 0.1, 0.05, -0.1, 0.02])
    t = np.linspace(0.0, 2.0, 5)
    ours = robot.simulate(t, psi0, dpsi0, rtol=1e-10, atol=1e-12)
    theirs = bl.simulate(p, t, psi0, dpsi0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ours.psi, theirs["psi"], rtol=0, atol=1e-7)


def test_stable_inverse_derivatives_agree():
    # q, v, v' are affine in c, so the baseline gets them exactly; its u is
    # differenced centrally in c (error ~1e-10 here), ours is exact (dual numbers).
    robot, p = _pair("paper")
    tf = 12.24
    c = np.array([[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
    traj = fs.Trajectory(tuple(bl.Y0), tuple(bl.YF), tf, c)
    zd = fs.ZeroDynamics(robot, (bl.Y0 + bl.YF) / 2)
    t = np.linspace(-2.0, tf + 2.0, 41)
    ours = fs.stable_inverse(robot, traj, t=t, derivatives=True, zero_dynamics=zd)
    theirs = bl.stable_inverse_derivatives(p, t, tf, c, bl.zero_dynamics(p))
    for name in ("dq_dc", "dv_dc", "ddv_dc"):
        _close(getattr(ours, name), theirs[name])
    _close(ours.du_dc, theirs["du_dc"], tol=1e-7)
