"""Bad input, one test per argument of each public function: the specific
exception class and a message that says what was expected and what came
(issue 6). Then the numerical edge cases: near non-hyperbolic zero dynamics,
extreme parameters, integrator failures, very short and very long tf, and the
zero maneuver."""

import time

import numpy as np
import pytest

import flexspace_rs as fs
from conftest import DEG, Y0, YF

E = fs.InvalidParameterError
Z9 = np.zeros(9)


@pytest.fixture(scope="module")
def zd(robot):
    return robot.zero_dynamics((Y0 + YF) / 2)


@pytest.fixture(scope="module")
def cycloid():
    return fs.Trajectory.cycloidal(Y0, YF, 12.24)


# ------------------------------------------------------------------ RobotParams

@pytest.mark.parametrize(
    "field, value, match",
    [
        ("link_length", (0.0, 5.0), r"link_length\[0\] must be > 0, got 0.0"),
        ("link_length", (5.0,), r"link_length must have shape \(2,\), got \(1,\)"),
        ("link_density", (0.2, -1.0), r"link_density\[1\] must be > 0, got -1.0"),
        ("link_EI", (120.0, np.nan), r"link_EI must be finite, got nan at index \(1,\)"),
        ("tip_mass", (-0.1, 0.1), r"tip_mass\[0\] must be >= 0, got -0.1"),
        ("hub_inertia", "20", r"hub_inertia must be an array of real numbers of shape \(2,\), got dtype <U2"),
        ("station_mass", 0.0, r"station_mass must be > 0, got 0.0"),
        ("station_mass", "330", r"station_mass must be a real number, got '330'"),
        ("station_inertia", np.inf, r"station_inertia must be finite, got inf"),
        ("mount_offset", (1.0, 1.0, 1.0), r"mount_offset must have shape \(2,\), got \(3,\)"),
        ("mount_offset", (1.0 + 1j, 1.0), r"mount_offset must be an array of real numbers .* complex128"),
        ("n_modes", 7, r"n_modes must be an integer in 1..6, got 7"),
        ("n_modes", 2.0, r"n_modes must be an integer in 1..6, got 2.0"),
        ("n_modes", True, r"n_modes must be an integer in 1..6, got True"),
        ("zeta", -0.01, r"zeta must be >= 0, got -0.01"),
        ("root_convention", "elbow", r"root_convention must be one of 'chord', 'tangent', got 'elbow'"),
        ("root_convention", None, r"root_convention must be one of 'chord', 'tangent', got None"),
    ],
)
def test_robot_params_refuse_each_bad_field(field, value, match):
    with pytest.raises(E, match=match):
        fs.RobotParams(**{field: value})


def test_replace_validates_again():
    with pytest.raises(E, match=r"zeta must be >= 0"):
        fs.RobotParams().replace(zeta=-1.0)


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(link_EI=(1e300, 120.0)), r"modal stiffness EI b\^4 l of link 1 mode 1 .* must be within 1e-100..1e100"),
        (dict(link_density=(0.2, 1e-300)), r"beam frequency of link 2 mode 1"),
        (dict(mount_offset=(1e200, 0.0)), r"inertia of the whole robot about the station's centre"),
    ],
)
def test_parameters_beyond_double_precision_are_refused_when_the_robot_is_built(changes, match):
    p = fs.RobotParams(**changes)
    with pytest.raises(E, match=match):
        fs.Robot(p)


def test_robot_wants_robot_params():
    with pytest.raises(E, match=r"params must be a RobotParams, got dict"):
        fs.Robot({"zeta": 0.01})


# ------------------------------------------------------------- Robot methods

@pytest.mark.parametrize(
    "method, args, match",
    [
        ("mass_matrix", (np.zeros(7),), r"psi must have shape \(9,\), got \(7,\)"),
        ("mass_matrix", (np.full(9, 1e200),), r"the state must be small enough for mass_matrix to be finite"),
        ("bias_forces", (Z9, np.r_[np.nan, np.zeros(8)]), r"dpsi must be finite, got nan at index \(0,\)"),
        ("bias_forces", (np.zeros((9, 1)), Z9), r"psi must have shape \(9,\), got \(9, 1\)"),
        ("inverse_dynamics", (Z9, Z9, np.zeros(10)), r"ddpsi must have shape \(9,\), got \(10,\)"),
        ("inverse_dynamics", (Z9, "0" * 9, Z9), r"dpsi must be an array of real numbers"),
        ("output", (None,), r"psi must be an array of real numbers of shape \(9,\), got dtype object"),
        ("accelerations", (Z9, Z9, np.zeros(3)), r"u must have shape \(2,\), got \(3,\)"),
        ("accelerations", (Z9, Z9, [np.inf, 0.0]), r"u must be finite, got inf"),
        ("accelerations", (np.full(9, 1e200), np.full(9, 1e200), [1.0, 1.0]), r"mass matrix M\(psi\) is singular"),
        ("kinetic_energy", (Z9, [[0.0] * 9, [0.0] * 8]), r"dpsi must be convertible to a float64 array"),
        ("potential_energy", (Z9 + 0j,), r"psi must be an array of real numbers .* complex128"),
        ("linear_momentum", (np.zeros(0), Z9), r"psi must have shape \(9,\), got \(0,\)"),
        ("angular_momentum", (Z9, 0.0), r"dpsi must have shape \(9,\), got \(\)"),
        ("center_of_mass", (np.full(9, np.nan),), r"psi must be finite, got nan"),
        ("free_vibration_frequencies", (np.full(9, True),), r"psi must be an array of real numbers .* dtype bool"),
        ("rest_state", ([0.0, 1.0, 2.0],), r"y must have shape \(2,\), got \(3,\)"),
        ("zero_dynamics", ([0.0, np.nan],), r"y_ref must be finite"),
    ],
)
def test_robot_methods_refuse_each_bad_argument(robot, method, args, match):
    cls = fs.SingularMatrixError if "singular" in match else E
    with pytest.raises(cls, match=match):
        getattr(robot, method)(*args)


T = np.linspace(0.0, 1.0, 5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=[0.0, 1.0, 0.5]), r"t must be strictly increasing, got t\[2\] = 0.5 after t\[1\] = 1.0"),
        (dict(t=[]), r"t must have at least one time, got an empty array"),
        (dict(t=[[0.0, 1.0]]), r"t must have shape \(n,\), got \(1, 2\)"),
        (dict(psi0=np.zeros(5)), r"psi0 must have shape \(9,\), got \(5,\)"),
        (dict(dpsi0=np.full(9, np.inf)), r"dpsi0 must be finite, got inf"),
        (dict(controller="pd"), r"controller must be a FeedforwardTorque, JointPD, their sum or None, got str"),
        (dict(method="euler"), r"method must be one of 'rk45', 'rk4', got 'euler'"),
        (dict(rtol=0.0), r"rtol must be > 0, got 0.0"),
        (dict(rtol=2.0), r"rtol must be in \(0, 1\), got 2"),
        (dict(atol=-1e-9), r"atol must be > 0, got -1e-09"),
        (dict(max_step=0.0), r"max_step must be > 0, got 0.0"),
        (dict(max_step="big"), r"max_step must be a real number, got 'big'"),
        (dict(method="rk4", max_step=0.1), r"max_step is for method='rk45'; rk4 takes a fixed step="),
        (dict(step=0.1), r"step is for method='rk4'"),
        (dict(method="rk4", step=-0.1), r"step must be > 0, got -0.1"),
        (dict(t=[0.0, 100.0], method="rk4", step=1e-9), r"step must be large enough for at most 2e6 RK4 steps over t, got 1e-9 s \(1.000e11 steps"),
        (dict(linearize_at=np.zeros(2)), r"linearize_at must have shape \(9,\), got \(2,\)"),
        (dict(max_steps=0), r"max_steps must be an integer in 1..1000000000, got 0"),
    ],
)
def test_simulate_refuses_each_bad_argument(robot, kwargs, match):
    args = dict(t=T, psi0=Z9)
    args.update(kwargs)
    with pytest.raises(E, match=match):
        robot.simulate(**args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=[0.0, 0.0]), r"t must be strictly increasing"),
        (dict(u=np.zeros((3, 2))), r"u must have shape \(2, 2\), got \(3, 2\)"),
        (dict(interpolation="spline"), r"interpolation must be one of 'linear', 'cubic', got 'spline'"),
        (dict(breaks=(0.5,)), r"breaks are for interpolation='cubic'"),
        (dict(interpolation="cubic", breaks="abc"), r"breaks must be an array of real numbers"),
        (dict(interpolation="cubic", breaks=[np.nan]), r"breaks must be finite"),
    ],
)
def test_feedforward_torque_refuses_each_bad_argument(kwargs, match):
    args = dict(t=[0.0, 1.0], u=np.zeros((2, 2)))
    args.update(kwargs)
    with pytest.raises(E, match=match):
        fs.FeedforwardTorque(**args)


def test_cubic_breaks_must_be_table_times(robot):
    ff = fs.FeedforwardTorque(np.linspace(0, 1, 5), np.zeros((5, 2)), interpolation="cubic", breaks=(0.3,))
    with pytest.raises(E, match=r"breaks must be times that are among the table's times, got 0.3"):
        robot.simulate(T, Z9, controller=ff)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kp=-1.0), r"kp\[0\] must be >= 0, got -1.0"),
        (dict(kd=(1.0, 2.0, 3.0)), r"kd must have shape \(2,\), got \(3,\)"),
        (dict(t=[]), r"t must have at least one time"),
        (dict(theta_ref=np.zeros((3, 2))), r"theta_ref must have shape \(2, 2\), got \(3, 2\)"),
        (dict(dtheta_ref=np.full((2, 2), np.nan)), r"dtheta_ref must be finite"),
    ],
)
def test_joint_pd_refuses_each_bad_argument(kwargs, match):
    args = dict(kp=1.0, kd=1.0, t=[0.0, 1.0], theta_ref=np.zeros((2, 2)), dtheta_ref=np.zeros((2, 2)))
    args.update(kwargs)
    with pytest.raises(E, match=match):
        fs.JointPD(**args)


def test_controllers_add_only_to_controllers():
    ff = fs.FeedforwardTorque([0.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(TypeError):
        ff + 1.0


# ------------------------------------------------------------------ Trajectory

@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(y0=(0.0, 1.0, 2.0)), r"y0 must have shape \(2,\), got \(3,\)"),
        (dict(yf=(np.nan, 1.0)), r"yf must be finite, got nan"),
        (dict(tf=0.0), r"tf must be > 0, got 0.0"),
        (dict(tf="12"), r"tf must be a real number, got '12'"),
        (dict(tf=np.inf), r"tf must be finite, got inf"),
        (dict(coeffs=[[0.5, 1.0], [0.4, 0.0]]), r"coeffs\[:, 0\] must sum to 1 .* got a sum of 0.9"),
        (dict(coeffs=[1.0, 1.0]), r"coeffs must have shape \(n, 2\), got \(2,\)"),
        (dict(coeffs=np.zeros((0, 2))), r"coeffs must have shape \(n, 2\) with n >= 1, got \(0, 2\)"),
        (dict(family="poly"), r"family must be one of 'harmonic', 'spline', got 'poly'"),
        (dict(family="spline"), r"a spline trajectory needs n >= 7 coefficients per output, got n = 1"),
        (dict(family="spline", coeffs=np.ones((8, 2))), r"coeffs\[0, 0\] must be 0 .* got 1"),
    ],
)
def test_trajectory_refuses_each_bad_argument(kwargs, match):
    args = dict(y0=Y0, yf=YF, tf=10.0, coeffs=[[1.0, 1.0]])
    args.update(kwargs)
    with pytest.raises(E, match=match):
        fs.Trajectory(**args)


def test_trajectory_constructors_and_samples_refuse_bad_input(cycloid):
    with pytest.raises(E, match=r"n_harmonics must be an integer in 1..10000, got 0"):
        fs.Trajectory.cycloidal(Y0, YF, 10.0, 0)
    with pytest.raises(E, match=r"size must be an integer in 7..400, got 5"):
        fs.Trajectory.spline(Y0, YF, 10.0, 5)
    with pytest.raises(E, match=r"t must be finite, got nan"):
        cycloid.sample([0.0, np.nan])
    with pytest.raises(E, match=r"t must be an array of real numbers"):
        cycloid.y_d("now")
    with pytest.raises(E, match=r"tf must be > 0, got -1.0"):
        cycloid.with_tf(-1.0)
    with pytest.raises(E, match=r"coeffs\[:, 1\] must sum to 1"):
        cycloid.with_coeffs([[1.0, 0.0]])


def test_a_maneuver_too_fast_for_double_precision_is_refused_not_returned_as_inf():
    tr = fs.Trajectory.cycloidal(Y0, YF, 1e-200)
    with pytest.raises(E, match=r"the maneuver's peak acceleration .* must be finite and <= 1e150 rad/s\^2 .*tf = 1e-200 s"):
        tr.sample([5e-201])


# --------------------------------------------------------------- ZeroDynamics

def test_zero_dynamics_refuse_bad_input(robot, zd):
    with pytest.raises(E, match=r"robot must be a flexspace_rs.Robot, got RobotParams"):
        fs.ZeroDynamics(fs.RobotParams(), (0.0, 1.0))
    with pytest.raises(E, match=r"y_ref must have shape \(2,\), got \(\)"):
        fs.ZeroDynamics(robot, 1.0)
    for decay in (0.0, 1.0, 5e-324, -1.0):
        with pytest.raises(E, match=r"decay must be in \[1e-300, 1\)"):
            zd.tail_lengths(decay)
    with pytest.raises(E, match=r"decay must be a real number, got 'small'"):
        zd.tail_lengths("small")


def test_non_hyperbolic_zero_dynamics_name_the_eigenvalue():
    robot = fs.Robot(fs.RobotParams(root_convention="tangent", zeta=0.0))
    with pytest.raises(fs.NotHyperbolicError, match=r"zero dynamics are not hyperbolic: eigenvalue .*i has \|Re\| <= 1.0e-9"):
        robot.zero_dynamics((0.0, 1.0))
    with pytest.raises(ArithmeticError):  # the built-in base class catches it too
        fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 10.0))


# ---------------------------------------------------------------- stable_inverse

@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=np.zeros((2, 2))), r"t must have shape \(n,\), got \(2, 2\)"),
        (dict(t=[0.0, np.inf]), r"t must be finite, got inf"),
        (dict(linearize_at="middle"), r"linearize_at must be one of 'midpoint', 'start', 'end', got 'middle'"),
        (dict(linearize_at=(0.0, 1.0, 2.0)), r"linearize_at must have shape \(2,\), got \(3,\)"),
        (dict(torque="quadratic"), r"torque must be one of 'nonlinear', 'linear', got 'quadratic'"),
        (dict(derivatives="yes"), r"derivatives must be True or False, got 'yes'"),
        (dict(zero_dynamics="zd"), r"zero_dynamics must be a ZeroDynamics or None, got str"),
        (dict(n_samples=1), r"n_samples must be an integer in 2..10000000, got 1"),
        (dict(method="exact"), r"method must be one of 'linear', 'nonlinear', got 'exact'"),
        (dict(warm_start=(np.zeros((3, 4)), np.zeros(3))), r"warm_start is for method='nonlinear'"),
        (dict(method="nonlinear", nodes=8), r"nodes must be an integer in 16..1000000, got 8"),
        (dict(method="nonlinear", tol=0.0), r"tol must be > 0, got 0.0"),
        (dict(method="nonlinear", max_iter=0), r"max_iter must be an integer in 1..100000, got 0"),
        (dict(method="nonlinear", anderson=51), r"anderson must be an integer in 0..50, got 51"),
        (dict(method="nonlinear", warm_start="abc"), r"warm_start must be the \(rho, th0\) pair"),
        (dict(method="nonlinear", warm_start=(np.zeros((3, 4)), np.zeros(4))), r"warm_start th0 must have shape \(3,\), got \(4,\)"),
        (dict(method="nonlinear", warm_start=(np.zeros((3, 4)), np.zeros(3))), r"warm_start \(from a solve on the same grid\) must have shape"),
        (dict(method="nonlinear", t=[0.0]), r"pass nodes=N instead of t"),
        (dict(method="nonlinear", directions=np.zeros((5, 1))), r"directions must have shape \(\d+, n\), got \(5, 1\)"),
        (dict(method="nonlinear", torque="linear"), r"torque='linear' is for method='linear'"),
    ],
)
def test_stable_inverse_refuses_each_bad_argument(robot, cycloid, kwargs, match):
    with pytest.raises(E, match=match):
        fs.stable_inverse(robot, cycloid, **kwargs)


def test_stable_inverse_refuses_bad_robot_trajectory_and_foreign_zero_dynamics(robot, cycloid, zd):
    with pytest.raises(E, match=r"robot must be a flexspace_rs.Robot, got str"):
        fs.stable_inverse("robot", cycloid)
    with pytest.raises(E, match=r"trajectory must be a flexspace_rs.Trajectory, got tuple"):
        fs.stable_inverse(robot, (Y0, YF, 12.24))
    other = fs.Robot(fs.RobotParams(zeta=0.02))
    with pytest.raises(E, match=r"zero_dynamics was built for another robot"):
        fs.stable_inverse(other, cycloid, zero_dynamics=zd)
    # The same through the core binding, which cannot see Python identities.
    with pytest.raises(E, match=r"zero dynamics must be built from this robot"):
        other._core.stable_inverse(zd._core, list(Y0), list(YF), 12.24, cycloid.coeffs, np.zeros(1), "linear", False)


def test_a_tf_too_long_for_the_matrix_exponential_is_refused_not_a_hang(robot, zd):
    t0 = time.perf_counter()
    for tf in (1e30, 1e100):
        with pytest.raises(E, match=r"tf must be at most .* s for these zero dynamics \(\|J\| tf <= 1e20"):
            fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, tf), t=[0.0], zero_dynamics=zd)
    assert time.perf_counter() - t0 < 1.0


def test_the_nonlinear_grid_is_checked_before_it_is_built(robot, zd):
    # tf >> tails: a tail of 1 grid step (a panic on a slice before issue 6).
    with pytest.raises(E, match=r"nodes must be at least \d+ for tf = 1e4 s \(the pre-actuation tail of .* needs 3 grid steps\), got 2001"):
        fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 1e4), method="nonlinear", zero_dynamics=zd)
    # Tails of thousands of seconds on a millisecond step: millions of nodes.
    slow = fs.Robot(fs.RobotParams(root_convention="tangent"))
    with pytest.raises(E, match=r"the nonlinear inverse's grid must be at most 1000000 nodes .* got [\d.]+e6 nodes"):
        fs.stable_inverse(slow, fs.Trajectory.cycloidal(Y0, YF, 1e-2), method="nonlinear")


def test_a_diverging_nonlinear_iteration_is_a_convergence_error(robot, zd):
    with pytest.raises(fs.ConvergenceError, match=r"nonlinear stable inversion did not converge: the iteration diverged"):
        fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 0.1), method="nonlinear", zero_dynamics=zd)
    with pytest.raises(fs.ConvergenceError, match=r"relative residual .* after 1 iterations"):
        fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 12.24), method="nonlinear", zero_dynamics=zd,
                          nodes=200, max_iter=1, tol=1e-15)


# ---------------------------------------------------------- Scenario and plan

@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(robot={}), r"robot must be a RobotParams, got dict"),
        (dict(y0=(0.0,)), r"y0 must have shape \(2,\), got \(1,\)"),
        (dict(yf=(-45.0 * DEG, 45.0 * DEG)), r"yf must differ from y0"),
        (dict(eps_q=(0.06, 0.06, 0.06)), r"eps_q must have 4 entries"),
        (dict(eps_u=(10.0, -6.0)), r"eps_u\[1\] must be > 0, got -6.0"),
        (dict(eps_v=(0.042, 0.015, 0.0)), r"eps_v\[2\] must be > 0, got 0.0"),
        (dict(eps_dv=(0.01, np.nan, 0.008)), r"eps_dv must be finite"),
        (dict(W_q=-1.0), r"W_q must be >= 0, got -1.0"),
        (dict(W_u="1"), r"W_u must be a real number, got '1'"),
        (dict(n_harmonics=13), r"n_harmonics must be an integer in 1..12, got 13"),
        (dict(linearize_at="centre"), r"linearize_at must be one of 'midpoint', 'start', 'end', got 'centre'"),
        (dict(torque="cubic"), r"torque must be one of 'nonlinear', 'linear', got 'cubic'"),
    ],
)
def test_scenario_refuses_each_bad_field(changes, match):
    with pytest.raises(E, match=match):
        fs.Scenario.paper(**changes)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(spacing=0.0), r"spacing must be > 0, got 0.0"),
        (dict(tf_tol=-1.0), r"tf_tol must be > 0"),
        (dict(tf_guess=np.nan), r"tf_guess must be finite"),
        (dict(tf_min=10.0, tf_max=5.0), r"tf_min must be < tf_max, got 10.0 and 5.0"),
        (dict(search="golden"), r"search must be one of 'brent', 'bisection', got 'golden'"),
        (dict(weighted_tol=0.0), r"weighted_tol must be > 0"),
        (dict(max_evaluations=2), r"max_evaluations must be an integer in 3..10000, got 2"),
        (dict(loop="fast"), r"loop must be a LoopOptions, got str"),
    ],
)
def test_planner_options_refuse_each_bad_field(kwargs, match):
    with pytest.raises(E, match=match):
        fs.PlannerOptions(**kwargs)


def test_plan_refuses_bad_arguments_before_planning():
    t0 = time.perf_counter()
    with pytest.raises(E, match=r"scenario must be a flexspace_rs.Scenario, got str"):
        fs.plan("paper")
    with pytest.raises(E, match=r"options must be a PlannerOptions, got dict"):
        fs.plan(fs.Scenario.paper(), options={"spacing": 0.01})
    with pytest.raises(E, match=r"inverse"):
        fs.plan(fs.Scenario.paper(), inverse="exact")
    assert time.perf_counter() - t0 < 5.0


def test_an_impossible_station_bound_is_infeasible_with_the_reason():
    with pytest.raises(fs.InfeasibleError, match=r"eps_v\[0\] \(station x0\) .* no maneuver time is feasible"):
        fs.plan(fs.Scenario.paper(eps_v=(1e-6, 0.015, 0.046)))


# ============================================================ numerical edges

def test_tiny_damping_with_the_tangent_convention_is_refused_fast_or_split():
    t0 = time.perf_counter()
    with pytest.raises(fs.NotHyperbolicError, match=r"not hyperbolic"):
        fs.Robot(fs.RobotParams(root_convention="tangent", zeta=1e-12)).zero_dynamics((0.0, 1.0))
    robot = fs.Robot(fs.RobotParams(root_convention="tangent", zeta=1e-6))
    zd = robot.zero_dynamics((0.0, 1.0))
    assert zd.n_stable + zd.n_unstable == 8
    inv = fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 10.0), t=np.linspace(-5.0, 20.0, 101), zero_dynamics=zd)
    assert np.all(np.isfinite(inv.psi)) and np.all(np.isfinite(inv.u))
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize(
    "changes",
    [dict(station_mass=1e-12), dict(link_EI=(1e12, 1e12)), dict(link_length=(1e-6, 1e-6)), dict(link_EI=(1e-12, 1e-12)),
     dict(hub_inertia=(0.0, 0.0), tip_mass=(0.0, 0.0)), dict(station_inertia=1e90), dict(n_modes=6)],
)
def test_extreme_parameters_give_a_clear_error_or_a_finite_answer(changes):
    robot = fs.Robot(fs.RobotParams(**changes))
    M = robot.mass_matrix(robot.rest_state((0.3, 1.2)))
    assert np.all(np.isfinite(M)) and np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * np.abs(M).max())
    try:
        inv = fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 12.24), n_samples=201)
    except (fs.NotHyperbolicError, fs.SingularMatrixError, fs.ConvergenceError) as e:
        assert str(e)  # a clear message, no NaN handed back
        return
    for x in (inv.q, inv.u, inv.v, inv.psi, inv.dpsi):
        assert np.all(np.isfinite(x))


def test_integrator_failures_are_integration_errors_with_the_time(robot):
    t = np.linspace(0.0, 10.0, 11)
    huge = fs.FeedforwardTorque([0.0, 10.0], np.full((2, 2), 1e12))
    with pytest.raises(fs.IntegrationError, match=r"integration failed at t = 0\.\d+: more than 2000 steps needed \(max_steps\)"):
        robot.simulate(t, Z9, controller=huge, max_steps=2000)
    stiff = fs.Robot(fs.RobotParams(link_EI=(1e15, 1e15)))
    small = fs.FeedforwardTorque([0.0, 10.0], np.ones((2, 2)))
    with pytest.raises(fs.IntegrationError, match=r"integration failed at t = [\d.e-]+: more than 2000 steps"):
        stiff.simulate(t, Z9, controller=small, rtol=1e-13, atol=1e-13, max_steps=2000)
    with pytest.raises(fs.IntegrationError, match=r"integration failed at t = 0: step size collapsed"):
        robot.simulate(t, Z9, np.full(9, 1e150))
    with pytest.raises(fs.IntegrationError, match=r"integration failed at t = 0.1: mass matrix M\(psi\) became singular"):
        robot.simulate(t, Z9, controller=huge, method="rk4", step=0.1)


@pytest.mark.parametrize("tf", [1e-3, 1e4])
def test_very_short_and_very_long_tf_linear(robot, zd, tf):
    tr = fs.Trajectory.cycloidal(Y0, YF, tf)
    y, dy, ddy = tr.sample(np.linspace(-1.0, tf + 1.0, 101))
    assert np.all(np.isfinite(ddy))
    inv = fs.stable_inverse(robot, tr, zero_dynamics=zd, n_samples=401)
    for x in (inv.q, inv.u, inv.v, inv.dv, inv.psi):
        assert np.all(np.isfinite(x))
    np.testing.assert_allclose(inv.psi @ robot.output_matrix().T, inv.y_d, atol=1e-9)
    # Times far outside the horizon: the tails have decayed to exactly zero.
    far = fs.stable_inverse(robot, tr, t=[-1e300, -1e9, tf + 1e9, 1e300], zero_dynamics=zd)
    assert np.all(far.q == 0) and np.all(far.u == 0)
    np.testing.assert_allclose(far.v[-1], inv.v[-1], atol=1e-12)
    assert far.t[0] == -1e300 and far.t[-1] == 1e300


def test_very_long_tf_nonlinear_with_enough_nodes(robot, zd):
    inv = fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 1e4), method="nonlinear", nodes=21000, zero_dynamics=zd)
    assert np.all(np.isfinite(inv.q)) and np.abs(inv.q).max() < 1e-6


def test_very_short_tf_nonlinear_says_why_it_cannot(robot, zd):
    with pytest.raises(fs.ConvergenceError, match=r"the iteration diverged .*try a longer tf"):
        fs.stable_inverse(robot, fs.Trajectory.cycloidal(Y0, YF, 1e-3), method="nonlinear", zero_dynamics=zd)


@pytest.mark.parametrize("method", ["linear", "nonlinear"])
def test_a_zero_maneuver_gives_zero_motion_not_nan(robot, method):
    tr = fs.Trajectory(Y0, Y0, 12.24, [[0.7, 1.5], [0.3, -0.5]])
    kw = dict(derivatives=True) if method == "linear" else {}
    inv = fs.stable_inverse(robot, tr, method=method, **kw)
    for x in (inv.q, inv.dq, inv.u, inv.v, inv.dv, inv.ddv):
        assert np.all(x == 0.0), x
    np.testing.assert_array_equal(inv.y_d, np.tile(Y0, (inv.t.size, 1)))
    if method == "linear":
        assert np.all(np.isfinite(inv.du_dc)) and np.all(inv.dq_dc == 0.0)


def test_the_invariant_subspaces_of_a_hard_robot_are_accurate():
    # Found by test_properties: nalgebra's SVD of the unstable projector of this
    # robot returned a singular vector off by 7e-3 rad, so X_u was not invariant
    # (A X_u - X_u J_u = 2.3) and every inverse built on it silently wrong. The
    # bases now come from a column-pivoted QR of the projectors; the boundary
    # still refuses an inaccurate basis with a ConvergenceError.
    from scipy.linalg import schur

    p = fs.RobotParams(link_length=(1.0, 8.0), link_density=(1.0, 1.0), link_EI=(10.0, 10.0), tip_mass=(0.0, 0.0),
                       hub_inertia=(1.0, 1.0), station_mass=100.0, station_inertia=100.0, mount_offset=(0.0, 0.0),
                       n_modes=2, zeta=0.0625)
    zd = fs.Robot(p).zero_dynamics((0.3, 1.2))
    scale = np.abs(zd.A).max()
    for X, J, sort in ((zd.X_s, zd.J_s, "lhp"), (zd.X_u, zd.J_u, "rhp")):
        assert np.abs(zd.A @ X - X @ J).max() <= 1e-10 * scale
        _, Z, k = schur(zd.A, output="real", sort=sort)
        np.testing.assert_allclose(Z[:, :k] @ Z[:, :k].T, X @ X.T, atol=1e-9)
