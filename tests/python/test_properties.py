"""Property-based tests (hypothesis) over random but physical robots, states
and trajectories (issue 6): nothing raises but the documented errors, and the
physical invariants hold for every draw, not only for the paper's robot."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexspace_rs as fs

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
#: What the inverse may raise on a physical robot: documented, with a message.
DOCUMENTED = (fs.NotHyperbolicError, fs.SingularMatrixError, fs.ConvergenceError)


def real(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def log_uniform(lo, hi):
    return real(np.log10(lo), np.log10(hi)).map(lambda e: float(10.0**e))


@st.composite
def robot_params(draw, n_modes=st.integers(1, 3), convention=st.sampled_from(["chord", "tangent"])):
    pair = lambda s: st.tuples(s, s)  # noqa: E731
    return fs.RobotParams(
        link_length=draw(pair(real(1.0, 10.0))),
        link_density=draw(pair(log_uniform(0.05, 5.0))),
        link_EI=draw(pair(log_uniform(10.0, 1e5))),
        tip_mass=draw(pair(real(0.0, 2.0))),
        hub_inertia=draw(pair(real(0.0, 50.0))),
        station_mass=draw(log_uniform(50.0, 1e4)),
        station_inertia=draw(log_uniform(100.0, 1e5)),
        mount_offset=draw(pair(real(-2.0, 2.0))),
        n_modes=draw(n_modes),
        zeta=draw(st.one_of(st.just(0.0), real(0.0, 0.1))),
        root_convention=draw(convention),
    )


@st.composite
def states(draw, n_dof, q_scale=0.2):
    psi = np.array(
        [draw(real(-1.0, 1.0)) for _ in range(2)]
        + [draw(real(-np.pi, np.pi)) for _ in range(3)]
        + [draw(real(-q_scale, q_scale)) for _ in range(n_dof - 5)]
    )
    dpsi = np.array([draw(real(-1.0, 1.0)) for _ in range(n_dof)])
    return psi, dpsi


@st.composite
def robot_and_state(draw):
    robot = fs.Robot(draw(robot_params()))
    psi, dpsi = draw(states(robot.n_dof))
    return robot, psi, dpsi


@st.composite
def trajectories(draw, tf=real(2.0, 30.0)):
    n = draw(st.integers(1, 4))
    c = np.array([[draw(real(-1.0, 1.0)) for _ in range(2)] for _ in range(n)])
    c[0] += 1.0 - c.sum(axis=0)  # columns sum to 1
    y0 = (draw(real(-np.pi, np.pi)), draw(real(-np.pi, np.pi)))
    dy = (draw(real(-1.5, 1.5)), draw(real(-1.5, 1.5)))
    return fs.Trajectory(y0, (y0[0] + dy[0], y0[1] + dy[1]), draw(tf), c)


@SETTINGS
@given(robot_and_state())
def test_mass_matrix_is_spd_and_the_kinetic_energy_its_quadratic_form(case):
    robot, psi, dpsi = case
    M = robot.mass_matrix(psi)
    scale = np.abs(M).max()
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13 * scale)
    assert np.linalg.eigvalsh(M).min() > 0
    # No mass: the diagonal of x0, y0 is the total mass.
    assert M[0, 0] == pytest.approx(robot.params.total_mass, rel=1e-12)
    T = robot.kinetic_energy(psi, dpsi)
    assert T == pytest.approx(0.5 * dpsi @ M @ dpsi, rel=1e-10, abs=1e-12 * scale)
    assert T >= 0
    # The dynamics invert each other: M psi'' + H + C psi' + K psi = B u.
    u = np.array([1.0, -2.0])
    ddpsi = robot.accelerations(psi, dpsi, u)
    np.testing.assert_allclose(robot.inverse_dynamics(psi, dpsi, ddpsi), robot.input_matrix() @ u,
                               atol=1e-8 * max(1.0, np.abs(M @ ddpsi).max()))


@SETTINGS
@given(robot_params(), st.tuples(real(-10.0, 10.0), real(-10.0, 10.0)), st.tuples(real(-np.pi, np.pi), real(-np.pi, np.pi)))
def test_momentum_is_conserved_from_rest_under_any_torque(params, u, y):
    robot = fs.Robot(params)
    psi0 = robot.rest_state(y)
    t = np.linspace(0.0, 0.5, 6)
    ff = fs.FeedforwardTorque([0.0, 0.5], np.array([u, u]))
    try:
        sim = robot.simulate(t, psi0, controller=ff, rtol=1e-10, atol=1e-12)
    except fs.IntegrationError as e:  # documented: says when
        assert "integration failed at t = " in str(e)
        return
    m = params.total_mass
    c0 = robot.center_of_mass(psi0)
    # Scale of the motion: a momentum of the order of m |v| for the fastest point.
    speed = np.abs(sim.dpsi).max() * (1.0 + sum(params.link_length) + np.abs(params.mount_offset).sum())
    for k in range(t.size):
        p = robot.linear_momentum(sim.psi[k], sim.dpsi[k])
        h = robot.angular_momentum(sim.psi[k], sim.dpsi[k])
        assert np.abs(p).max() <= 1e-7 * m * speed + 1e-12
        assert abs(h) <= 1e-7 * m * speed * (1.0 + sum(params.link_length)) + 1e-12
        np.testing.assert_allclose(robot.center_of_mass(sim.psi[k]), c0, atol=1e-8 * (1.0 + sum(params.link_length)))


@SETTINGS
@given(robot_params(convention=st.just("chord")), st.integers(0, 2**32 - 1))
def test_energy_is_conserved_without_input_and_damping(params, seed):
    robot = fs.Robot(params.replace(zeta=0.0))
    rng = np.random.default_rng(seed)
    psi0 = robot.rest_state(rng.uniform(-np.pi, np.pi, 2))
    psi0[5:] = rng.uniform(-0.05, 0.05, robot.n_dof - 5)
    dpsi0 = rng.uniform(-0.2, 0.2, robot.n_dof)
    t = np.linspace(0.0, 0.5, 3)
    sim = robot.simulate(t, psi0, dpsi0, rtol=1e-11, atol=1e-13)
    energy = [robot.kinetic_energy(p, d) + robot.potential_energy(p) for p, d in zip(sim.psi, sim.dpsi)]
    assert np.ptp(energy) <= 1e-7 * max(energy[0], 1e-12)


@SETTINGS
@given(robot_params(n_modes=st.integers(1, 2)), trajectories())
def test_stable_inverse_reproduces_the_output_and_stays_finite(params, tr):
    robot = fs.Robot(params)
    try:
        inv = fs.stable_inverse(robot, tr, n_samples=301, derivatives=True)
    except DOCUMENTED as e:
        assert str(e)
        return
    # y_d = D psi* exactly (theta* = T_y y_d - G q*), and y_d is the trajectory's own.
    np.testing.assert_allclose(inv.psi @ robot.output_matrix().T, inv.y_d, atol=1e-10)
    np.testing.assert_allclose(inv.y_d, tr.y_d(inv.t), atol=1e-12)
    for x in (inv.q, inv.dq, inv.ddq, inv.v, inv.dv, inv.ddv, inv.u, inv.du_dc, inv.dq_dc):
        assert np.all(np.isfinite(x))
    # Rest to rest: the tails have decayed at both ends of the horizon.
    qmax = np.abs(inv.q).max()
    assert np.abs(inv.q[[0, -1]]).max() <= 1e-5 * qmax + 1e-300
    # Linear in the coefficients: q = dq_dc . c.
    np.testing.assert_allclose(inv.dq_dc @ tr.coeffs.ravel(), inv.q, atol=1e-9 * max(qmax, 1e-300))


@SETTINGS
@given(trajectories(tf=real(0.5, 100.0)))
def test_trajectories_are_rest_to_rest(tr):
    y, dy, ddy = tr.sample([-1.0, 0.0, tr.tf, tr.tf + 1.0])
    np.testing.assert_allclose(y[:2], [tr.y0, tr.y0], atol=1e-12)
    np.testing.assert_allclose(y[2:], [tr.yf, tr.yf], atol=1e-9)
    assert np.abs(dy).max() <= 1e-9 and np.abs(ddy).max() <= 1e-6 / tr.tf**2


@SETTINGS
@given(robot_params(n_modes=st.just(2), convention=st.just("chord")))
def test_zero_dynamics_split_without_surprises(params):
    robot = fs.Robot(params)
    try:
        zd = robot.zero_dynamics((0.3, 1.2))
    except DOCUMENTED as e:
        assert str(e)
        return
    assert zd.n_stable + zd.n_unstable == 8
    # The invariant subspaces are invariant: A X = X J.
    np.testing.assert_allclose(zd.A @ zd.X_s, zd.X_s @ zd.J_s, atol=1e-8 * np.abs(zd.A).max())
    np.testing.assert_allclose(zd.A @ zd.X_u, zd.X_u @ zd.J_u, atol=1e-8 * np.abs(zd.A).max())
    pre, post = zd.tail_lengths()
    assert 0 <= pre < np.inf and 0 <= post < np.inf
