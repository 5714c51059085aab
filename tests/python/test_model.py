"""The nonlinear model (MODEL.md Secs. 1-4) through the Python API: the physics
it must obey, checked by routes independent of the implementation."""

import numpy as np
import pytest

import flexspace_rs as fs
from conftest import Y0, YF


def random_state(rng, n_dof, q_scale=0.3):
    psi = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 3), rng.uniform(-q_scale, q_scale, n_dof - 5)])
    return psi


def test_paper_robot_defaults_are_table_1():
    p = fs.RobotParams()
    assert p.link_length == (5.0, 5.0) and p.link_density == (0.2, 0.2) and p.link_EI == (120.0, 120.0)
    assert p.tip_mass == (0.1, 0.1) and p.hub_inertia == (20.0, 20.0)
    assert (p.station_mass, p.station_inertia, p.mount_offset) == (330.0, 3125.0, (1.0, 1.0))
    assert (p.n_modes, p.zeta, p.root_convention) == (2, 0.01, "chord")
    assert p.total_mass == pytest.approx(332.2, abs=1e-12)


def test_python_and_core_defaults_are_the_same_robot():
    """Python always hands its own RobotParams to the core; a Rust user gets
    RobotParams::default(). Both must be the paper's robot."""
    core = fs._core.DEFAULT_ROBOT_PARAMS
    py = fs.RobotParams().to_dict()
    assert set(core) == set(py)
    for name, value in py.items():
        want = list(value) if isinstance(value, tuple) else value
        assert core[name] == want, name


@pytest.mark.parametrize("convention", ["chord", "tangent"])
def test_mass_matrix_spd_and_total_mass(convention):
    robot = fs.Robot(fs.RobotParams(root_convention=convention))
    rng = np.random.default_rng(0)
    for _ in range(30):
        M = robot.mass_matrix(random_state(rng, robot.n_dof))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0
        assert M[0, 0] == pytest.approx(332.2, abs=1e-10) and M[1, 1] == pytest.approx(332.2, abs=1e-10)


def test_bias_forces_are_the_christoffel_form_and_energy_is_quadratic(robot):
    rng = np.random.default_rng(1)
    n = robot.n_dof
    psi, dpsi = random_state(rng, n), rng.normal(size=n)
    h = 1e-6
    dM = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM.append((robot.mass_matrix(psi + e) - robot.mass_matrix(psi - e)) / (2 * h))
    dM = np.array(dM)  # dM[k, i, j] = dM_ij / dpsi_k
    christoffel = np.einsum("kij,j,k->i", dM, dpsi, dpsi) - 0.5 * np.einsum("ijk,j,k->i", dM, dpsi, dpsi)
    np.testing.assert_allclose(robot.bias_forces(psi, dpsi), christoffel, rtol=1e-6, atol=1e-6)
    M = robot.mass_matrix(psi)
    assert robot.kinetic_energy(psi, dpsi) == pytest.approx(0.5 * dpsi @ M @ dpsi, rel=1e-12)


def test_mass_matrix_rebuilt_column_by_column_from_the_dynamics(robot):
    # inverse_dynamics(psi, 0, e_j) - inverse_dynamics(psi, 0, 0) = M e_j.
    psi = random_state(np.random.default_rng(2), robot.n_dof)
    zero = np.zeros(robot.n_dof)
    base = robot.inverse_dynamics(psi, zero, zero)
    cols = [robot.inverse_dynamics(psi, zero, np.eye(robot.n_dof)[j]) - base for j in range(robot.n_dof)]
    np.testing.assert_allclose(np.array(cols).T, robot.mass_matrix(psi), atol=1e-12)


def test_lagrange_equations_by_finite_differences_of_the_energy(robot):
    # d/dt dL/d(dpsi) - dL/dpsi = B u - C dpsi along the true motion; with L = T - V
    # evaluated by the library's energy functions only.
    rng = np.random.default_rng(3)
    n = robot.n_dof
    psi, dpsi, u = random_state(rng, n, 0.1), 0.3 * rng.normal(size=n), rng.normal(size=2)
    ddpsi = robot.accelerations(psi, dpsi, u)
    h = 1e-5
    L = lambda p, d: robot.kinetic_energy(p, d) - robot.potential_energy(p)  # noqa: E731

    def dL_ddpsi(p, d):
        return np.array([(L(p, d + h * e) - L(p, d - h * e)) / (2 * h) for e in np.eye(n)])

    dt = 1e-4
    p_plus, d_plus = psi + dt * dpsi + 0.5 * dt**2 * ddpsi, dpsi + dt * ddpsi
    p_minus, d_minus = psi - dt * dpsi + 0.5 * dt**2 * ddpsi, dpsi - dt * ddpsi
    ddt = (dL_ddpsi(p_plus, d_plus) - dL_ddpsi(p_minus, d_minus)) / (2 * dt)
    dL_dpsi = np.array([(L(psi + h * e, dpsi) - L(psi - h * e, dpsi)) / (2 * h) for e in np.eye(n)])
    lhs = ddt - dL_dpsi
    rhs = robot.input_matrix() @ u - robot.damping_matrix() @ dpsi
    np.testing.assert_allclose(lhs, rhs, atol=2e-4 * (1 + np.abs(rhs).max()))


@pytest.mark.parametrize("convention", ["chord", "tangent"])
def test_energy_conserved_without_input_and_damping(convention):
    robot = fs.Robot(fs.RobotParams(zeta=0.0, root_convention=convention))
    rng = np.random.default_rng(4)
    psi0 = random_state(rng, robot.n_dof, 0.03)
    dpsi0 = 0.05 * rng.normal(size=robot.n_dof)
    t = np.linspace(0, 20, 81)
    sim = robot.simulate(t, psi0, dpsi0, rtol=1e-11, atol=1e-13)
    e = np.array([robot.kinetic_energy(p, d) + robot.potential_energy(p) for p, d in zip(sim.psi, sim.dpsi)])
    assert np.abs(e / e[0] - 1).max() < 1e-8


def test_momentum_and_centre_of_mass_conserved_under_torques(robot):
    t = np.linspace(0, 15, 151)
    u = np.column_stack([4 * np.sin(0.8 * t), -3 * np.cos(1.3 * t)])
    psi0 = robot.rest_state(Y0)
    sim = robot.simulate(t, psi0, controller=fs.FeedforwardTorque(t, u), rtol=1e-10, atol=1e-12)
    c0 = robot.center_of_mass(psi0)
    for p, d in zip(sim.psi, sim.dpsi):
        assert np.abs(robot.linear_momentum(p, d)).max() < 1e-8
        assert abs(robot.angular_momentum(p, d)) < 1e-7
        assert np.abs(robot.center_of_mass(p) - c0).max() < 1e-9
    assert np.abs(sim.v).max() > 1e-3  # the station really moved


def test_paper_station_figures_from_centre_of_mass(robot):
    # MODEL.md Sec. 1: with the centre of mass fixed and th0 held at zero the
    # station ends at (0.0339, 0.0118) m (the paper's four decimals).
    shift = robot.center_of_mass(robot.rest_state(YF)) - robot.center_of_mass(robot.rest_state(Y0))
    x0, y0 = -shift
    assert abs(x0 - 0.0339) < 1e-4 and abs(y0 - 0.0118) < 1e-4


def test_rk4_converges_at_fourth_order_on_the_robot(robot):
    psi0 = robot.rest_state(Y0)
    psi0[5] = 0.02
    t = np.array([0.0, 2.0])
    ref = robot.simulate(t, psi0, rtol=1e-12, atol=1e-14).psi[-1]
    errs = [np.abs(robot.simulate(t, psi0, method="rk4", step=h).psi[-1] - ref).max() for h in (0.02, 0.01, 0.005)]
    ratios = errs[0] / errs[1], errs[1] / errs[2]
    assert all(13 < r < 19 for r in ratios), ratios


def test_rk45_meets_its_tolerance_against_a_known_solution():
    # Damped linear free vibration has the exact solution expm(F t) x0.
    from scipy.linalg import expm

    robot = fs.Robot(fs.RobotParams(zeta=0.02))
    psi_ref = robot.rest_state(Y0)
    M = robot.mass_matrix(psi_ref)
    n = robot.n_dof
    Minv = np.linalg.inv(M)
    F = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ robot.stiffness_matrix(), -Minv @ robot.damping_matrix()]])
    x0 = np.zeros(2 * n)
    x0[5], x0[7] = 0.03, -0.02
    t = np.linspace(0, 5, 11)
    exact = np.array([expm(F * ti) @ x0 for ti in t])
    for rtol in (1e-6, 1e-9):
        sim = robot.simulate(t, x0[:n], x0[n:], rtol=rtol, atol=rtol * 1e-3, linearize_at=psi_ref)
        err = np.abs(sim.psi - exact[:, :n]).max()
        assert err < 50 * rtol * np.abs(x0).max(), (rtol, err)


def test_pd_controller_holds_a_configuration(robot):
    t = np.linspace(0, 30, 61)
    theta_goal = np.tile([0.2, 0.5], (t.size, 1))
    pd = fs.JointPD(200.0, 400.0, t, theta_goal, np.zeros_like(theta_goal))
    sim = robot.simulate(t, robot.rest_state(Y0), controller=pd)
    assert np.abs(sim.theta[-1] - [0.2, 0.5]).max() < 5e-3
    # Feed-forward plus PD is the sum of both torques.
    ff = fs.FeedforwardTorque(t, np.ones((t.size, 2)))
    both = robot.simulate(t[:3], robot.rest_state(Y0), controller=ff + pd)
    np.testing.assert_allclose(both.u[0], 1 + 200 * (np.array([0.2, 0.5]) - robot.rest_state(Y0)[3:5]))


def test_free_vibration_frequencies_against_scipy(robot):
    from scipy.linalg import eigh

    psi = robot.rest_state(Y0)
    w = robot.free_vibration_frequencies(psi)
    lam = eigh(robot.stiffness_matrix(), robot.mass_matrix(psi), eigvals_only=True)
    np.testing.assert_allclose(np.sqrt(np.sort(lam[lam > 1e-9])), w, rtol=1e-10)


@pytest.mark.parametrize(
    "field,value",
    [("link_length", (5.0, -1.0)), ("link_EI", (0.0, 1.0)), ("station_mass", float("nan")), ("n_modes", 7), ("zeta", -0.1),
     ("root_convention", "elbow"), ("tip_mass", (-1, 0))],
)
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(fs.InvalidParameterError, match=field):
        fs.RobotParams(**{field: value})


def test_bad_states_raise_clear_errors(robot):
    with pytest.raises(fs.InvalidParameterError, match=r"psi must have shape \(9,\), got \(7,\)"):
        robot.mass_matrix(np.zeros(7))
    with pytest.raises(fs.InvalidParameterError, match="finite"):
        robot.mass_matrix(np.full(9, np.nan))
    with pytest.raises(fs.InvalidParameterError, match="u must have shape"):
        robot.accelerations(np.zeros(9), np.zeros(9), np.zeros(3))
    with pytest.raises(ValueError):  # the error classes are ValueErrors too
        robot.output([1, 2])


def test_more_modes_supported(robot):
    for n in range(1, 7):
        r = fs.Robot(fs.RobotParams(n_modes=n))
        assert r.n_dof == 5 + 2 * n
        assert r.mass_matrix(np.zeros(r.n_dof)).shape == (r.n_dof, r.n_dof)
    # Frequencies converge from above as modes are added (Rayleigh-Ritz).
    w = [fs.Robot(fs.RobotParams(n_modes=n)).free_vibration_frequencies(np.r_[0, 0, 0, Y0[0], Y0[1] - Y0[0], np.zeros(2 * n)])[0] for n in (1, 2, 4)]
    assert w[0] >= w[1] >= w[2] - 1e-12
