"""Junk fed to every binding of ``flexspace_rs._core`` directly and to the
public wrappers, one argument at a time (issue 6): wrong shapes, NaN, inf,
huge and tiny values, wrong dtypes, None, strings, nested and ragged lists,
0-d and empty arrays. Never a crash, never a pyo3 PanicException (a
BaseException that ``except Exception`` misses), only FlexspaceError /
ValueError / TypeError; and whatever succeeds hands back finite numbers."""

import time

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import _core
from conftest import Y0, YF

ALLOWED = (fs.FlexspaceError, ValueError, TypeError)

# numpy casts complex to float with only this warning: a silently wrong number.
pytestmark = pytest.mark.filterwarnings("error::numpy.exceptions.ComplexWarning")

JUNK = [
    None,
    "abc",
    "",
    b"\x00",
    0,
    -1,
    2**100,
    1.5,
    np.nan,
    np.inf,
    -np.inf,
    1e308,
    -1e308,
    1e-308,
    True,
    1 + 2j,
    {},
    {"a": 1},
    (),
    [],
    [[]],
    [1.0, [2.0]],
    [[1.0, 2.0], [3.0]],
    ["1", "2"],
    [None, None],
    np.array(3.0),
    np.zeros(0),
    np.zeros(1),
    np.zeros(2),
    np.zeros(3),
    np.zeros(7),
    np.zeros(9),
    np.zeros(10),
    np.zeros((2, 2)),
    np.zeros((9, 1)),
    np.zeros((3, 3, 3)),
    np.full(9, np.nan),
    np.full(9, np.inf),
    np.full(9, 1e300),
    np.full(2, 1e308),
    np.full(2, -1e-320),
    np.arange(9),
    np.ones(9, dtype=bool),
    np.ones(9, dtype=np.float32),
    np.ones(9, dtype=complex),
    np.array(["a"] * 9),
    np.array([object()] * 9, dtype=object),
    np.zeros(18)[::2],  # non-contiguous
    np.zeros((1, 2)),
    np.zeros((3, 2)),
    np.full((1, 2), np.nan),
    np.array([[0.5, 0.5], [0.5, 0.5]]),
    np.linspace(0.0, 1.0, 5),
    np.linspace(1.0, 0.0, 5),
]


def _ids(x):
    r = repr(x)
    return r if len(r) < 40 else r[:37] + "..."


def _finite(out):
    """Every float array (or float) inside a result is finite."""
    if isinstance(out, dict):
        return all(_finite(v) for v in out.values())
    if isinstance(out, (tuple, list)):
        return all(_finite(v) for v in out)
    if isinstance(out, np.ndarray) and out.dtype.kind == "f":
        return bool(np.all(np.isfinite(out)))
    if isinstance(out, float):
        return np.isfinite(out)
    return True


def _call(f, *args, **kwargs):
    """Call f; fail on a panic or an exception outside ALLOWED or a hang."""
    t0 = time.perf_counter()
    try:
        out = f(*args, **kwargs)
    except ALLOWED:
        return None
    except BaseException as e:  # noqa: BLE001 - the point of the test
        if type(e).__name__ == "PanicException" or not isinstance(e, Exception):
            pytest.fail(f"a Rust panic reached Python: {type(e).__name__}: {e}")
        pytest.fail(f"{type(e).__name__} (not a FlexspaceError, ValueError or TypeError): {e}")
    finally:
        assert time.perf_counter() - t0 < 10.0, "took more than 10 s"
    assert _finite(out), f"a non-finite result handed back: {out!r}"[:300]
    return out


def _fuzz(f, args: dict):
    """Replace each argument of f in turn by each junk value."""
    for name in args:
        for junk in JUNK:
            _call(f, **{**args, name: junk})


# ------------------------------------------------------------- the core bindings

ROBOT_ARGS = dict(
    link_length=(5.0, 5.0), link_density=(0.2, 0.2), link_EI=(120.0, 120.0), tip_mass=(0.1, 0.1),
    hub_inertia=(20.0, 20.0), station_mass=330.0, station_inertia=3125.0, mount_offset=(1.0, 1.0),
    n_modes=2, zeta=0.01, root_convention="chord",
)
PSI = np.array([0.01, -0.02, 0.03, -0.7, 1.5, 0.01, -0.002, 0.02, 0.001])
C = np.array([[1.0, 1.0]])


@pytest.fixture(scope="module")
def core():
    r = _core.Robot(**ROBOT_ARGS)
    return r, r.zero_dynamics([0.0, 1.0])


def test_core_robot_constructor():
    _fuzz(_core.Robot, ROBOT_ARGS)


#: The robot's state methods and good arguments, the same for the core's Robot
#: and the public wrapper (which adds rest_state).
ROBOT_METHODS = [
    ("mass_matrix", dict(psi=PSI)),
    ("bias_forces", dict(psi=PSI, dpsi=PSI)),
    ("inverse_dynamics", dict(psi=PSI, dpsi=PSI, ddpsi=PSI)),
    ("accelerations", dict(psi=PSI, dpsi=PSI, u=np.ones(2))),
    ("output", dict(psi=PSI)),
    ("kinetic_energy", dict(psi=PSI, dpsi=PSI)),
    ("potential_energy", dict(psi=PSI)),
    ("linear_momentum", dict(psi=PSI, dpsi=PSI)),
    ("angular_momentum", dict(psi=PSI, dpsi=PSI)),
    ("center_of_mass", dict(psi=PSI)),
    ("free_vibration_frequencies", dict(psi=PSI)),
    ("zero_dynamics", dict(y_ref=[0.0, 1.0])),
]


@pytest.mark.parametrize("method, args", ROBOT_METHODS)
def test_core_robot_methods(core, method, args):
    _fuzz(getattr(core[0], method), args)


def test_core_robot_matrices_take_no_junk(core):
    r = core[0]
    for m in ("damping_matrix", "stiffness_matrix", "input_matrix", "output_matrix", "beam_frequencies"):
        assert _finite(_call(getattr(r, m)))
        _call(getattr(r, m), None)  # an extra argument is a TypeError
    assert r.n_dof == 9


def test_core_simulate(core):
    r = core[0]
    t = np.linspace(0.0, 0.1, 3)
    ff = ("feedforward", np.array([0.0, 0.1]), np.ones((2, 2)))
    args = dict(t=t, psi0=np.zeros(9), dpsi0=np.zeros(9), parts=[ff], method="rk45", rtol=1e-8, atol=1e-10,
                max_step=np.inf, linear_psi_ref=None, max_steps=None)
    _fuzz(r.simulate, args)
    # Junk controller parts, item by item.
    pd = ("pd", [1.0, 1.0], [1.0, 1.0], np.array([0.0, 0.1]), np.zeros((2, 4)))
    cubic = ("feedforward", np.linspace(0.0, 0.1, 5), np.ones((5, 2)), [0.05])
    for part in (ff, pd, cubic):
        for i in range(len(part) + 1):
            for junk in JUNK:
                broken = part[:i] + (junk,) + part[i + 1:]
                _call(r.simulate, **{**args, "parts": [broken]})
        _call(r.simulate, **{**args, "parts": [part[:-1]]})
    for parts in (["feedforward"], [()], [[]], [None], [{}], [{0: "pd"}], "pd", [ff, 3], [("unknown",)]):
        _call(r.simulate, **{**args, "parts": parts})
    # rk4 with junk steps (passed as max_step).
    for junk in JUNK:
        _call(r.simulate, **{**args, "method": "rk4", "max_step": junk})


def test_core_stable_inverse(core):
    r, zd = core
    args = dict(zd=zd, y0=list(Y0), yf=list(YF), tf=12.24, coeffs=C, t=np.linspace(-2.0, 15.0, 7), torque="nonlinear",
                derivatives=True, family="harmonic")
    _fuzz(r.stable_inverse, args)


def test_core_nonlinear_stable_inverse(core):
    r, zd = core
    args = dict(zd=zd, y0=list(Y0), yf=list(YF), tf=12.24, coeffs=C, nodes=64, tol=1e-8, max_iter=30, anderson=4,
                warm_rho=None, warm_th0=None, family="harmonic")
    _fuzz(r.nonlinear_stable_inverse, args)
    for rho, th0 in ((np.zeros((3, 4)), None), (None, np.zeros(3)), (np.zeros((3, 4)), np.zeros(3)), (np.zeros((0, 0)), np.zeros(0))):
        _call(r.nonlinear_stable_inverse, **{**args, "warm_rho": rho, "warm_th0": th0})


def test_core_zero_dynamics(core):
    zd = core[1]
    assert _finite(_call(zd.matrices)) and _finite(_call(zd.eigenvalues))
    assert _finite(zd.psi_ref) and np.all(np.isfinite(zd.y_ref))
    for junk in JUNK:
        _call(zd.tail_lengths, junk)


def test_core_trajectory_samples():
    args = dict(y0=list(Y0), yf=list(YF), tf=12.24, coeffs=C, t=np.linspace(-1.0, 13.0, 5), family="harmonic")
    _fuzz(_core.trajectory_samples, args)
    spline = np.zeros((8, 2))
    spline[-3:] = 1.0
    _fuzz(_core.trajectory_samples, {**args, "coeffs": spline, "family": "spline"})


# ------------------------------------------------------------ the public wrappers

def test_public_robot_params():
    _fuzz(fs.RobotParams, ROBOT_ARGS)


def test_public_robot_methods(robot):
    for method, args in ROBOT_METHODS + [("rest_state", dict(y=[0.0, 1.0]))]:
        _fuzz(getattr(robot, method), args)
    _call(fs.Robot, "params")


def test_public_simulate_and_controllers(robot):
    t = np.linspace(0.0, 0.1, 3)
    ff = fs.FeedforwardTorque([0.0, 0.1], np.ones((2, 2)))
    _fuzz(robot.simulate, dict(t=t, psi0=np.zeros(9), dpsi0=None, controller=ff, method="rk45", rtol=1e-8, atol=1e-10,
                               max_step=np.inf, step=None, linearize_at=None, max_steps=100_000))
    _fuzz(robot.simulate, dict(t=t, psi0=np.zeros(9), method="rk4", step=0.01))
    _fuzz(fs.FeedforwardTorque, dict(t=np.linspace(0.0, 0.1, 5), u=np.ones((5, 2)), interpolation="cubic", breaks=(0.05,)))
    _fuzz(fs.JointPD, dict(kp=1.0, kd=1.0, t=[0.0, 0.1], theta_ref=np.zeros((2, 2)), dtheta_ref=np.zeros((2, 2))))


def test_public_trajectory(robot):
    _fuzz(fs.Trajectory, dict(y0=Y0, yf=YF, tf=12.24, coeffs=C, family="harmonic"))
    _fuzz(fs.Trajectory.cycloidal, dict(y0=Y0, yf=YF, tf=12.24, n_harmonics=2))
    _fuzz(fs.Trajectory.spline, dict(y0=Y0, yf=YF, tf=12.24, size=9))
    tr = fs.Trajectory.cycloidal(Y0, YF, 12.24)
    for junk in JUNK:
        _call(tr.sample, junk)
        _call(tr.with_tf, junk)
        _call(tr.with_coeffs, junk)


def test_public_zero_dynamics_and_stable_inverse(robot):
    zd = robot.zero_dynamics((Y0 + YF) / 2)
    _fuzz(fs.ZeroDynamics, dict(robot=robot, y_ref=(0.0, 1.0)))
    for junk in JUNK:
        _call(zd.tail_lengths, junk)
    tr = fs.Trajectory.cycloidal(Y0, YF, 12.24)
    _fuzz(fs.stable_inverse, dict(robot=robot, trajectory=tr, t=np.linspace(-2.0, 15.0, 9), linearize_at="midpoint",
                                  torque="nonlinear", derivatives=True, zero_dynamics=zd, n_samples=51))
    _fuzz(fs.stable_inverse, dict(robot=robot, trajectory=tr, zero_dynamics=zd, method="nonlinear", nodes=64, tol=1e-8,
                                  max_iter=30, anderson=4, warm_start=None))
