"""The child process of test_fuzz_subprocess.py (not a test module itself).

Run as ``python fuzz_child.py MEMORY_MIB SECONDS_PER_CALL``: it caps its own
address space first (``RLIMIT_AS``), then feeds each public entry point
random values drawn by hypothesis (fixed seed, bounded examples, no
shrinking): wrong shapes and dtypes, huge integers, nan, inf, negative, 0,
strings, None, and options of the wrong type, one argument at a time with
the others valid. Every exception that is not a FlexspaceError, and every
call slower than SECONDS_PER_CALL, is printed as one line "FAIL ..."; a
crash (a Rust abort, a segfault) ends the process with a signal. The last
line is "DONE n" with the number of calls made.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import signal
import sys
import tempfile
import time

LIMIT_MIB, PER_CALL = int(sys.argv[1]), float(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (LIMIT_MIB << 20, LIMIT_MIB << 20))

import numpy as np  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings, strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

import flexspace_rs as fs  # noqa: E402
from flexspace_rs import cli  # noqa: E402

HUGE = 2**2000
CALLS = 0


class TooSlow(BaseException):
    pass


def _alarm(signum, frame):  # noqa: ANN001
    raise TooSlow


signal.signal(signal.SIGALRM, _alarm)


def _short(x) -> str:  # noqa: ANN001
    r = repr(x).replace("\n", " ")
    return r if len(r) <= 160 else r[:157] + "..."


def _args(a: tuple, k: dict) -> str:
    return ", ".join([_short(x)[:80] for x in a] + [f"{n}={_short(v)[:120]}" for n, v in k.items()])


def call(name: str, f, *a, **k):  # noqa: ANN001, ANN201
    """f(*a, **k); only a FlexspaceError (or success) is allowed."""
    global CALLS
    CALLS += 1
    signal.setitimer(signal.ITIMER_REAL, PER_CALL)
    t0 = time.perf_counter()
    try:
        return f(*a, **k)
    except fs.FlexspaceError:
        return None
    except TooSlow:
        print(f"FAIL {name}: slower than {PER_CALL} s with {_args(a, k)}", flush=True)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # noqa: BLE001 (a pyo3 PanicException is a BaseException)
        print(f"FAIL {name}: {type(e).__name__}: {_short(str(e))} with {_args(a, k)} "
              f"after {time.perf_counter() - t0:.2f} s", flush=True)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return None


#: FUZZ_SCALE=10 explores ten times as many examples, FUZZ_RANDOM=1 other ones
#: each run (by hand; the test uses 1 and the fixed seed).
SCALE = float(os.environ.get("FUZZ_SCALE", "1"))
RANDOM = os.environ.get("FUZZ_RANDOM") == "1"


def run(examples: int):  # noqa: ANN201
    return settings(max_examples=max(1, int(examples * SCALE)), derandomize=not RANDOM, deadline=None, database=None,
                    phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck))


# ------------------------------------------------------------------ values

SPECIAL = [None, "", "abc", "1.0", b"x", True, False, 0, -1, 1, 2, 7, 10**6, 2**63, -(2**63), 2**64, HUGE, -HUGE,
           0.0, -0.0, -1.0, 1e-300, 1e-9, 1e9, 1e300, 1.7e308, -1e308, float("nan"), float("inf"), float("-inf"),
           1 + 2j, {}, {"a": 1}, (), [], [[]], [1.0, [2.0]], [None, None], ["1", "2"], object()]
scalars = st.one_of(
    st.sampled_from(SPECIAL),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
)
DTYPES = [np.float64, np.float32, np.int64, np.int8, np.uint64, np.bool_, np.complex128]
arrays = st.sampled_from(DTYPES).flatmap(
    lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=12)))
values = st.one_of(scalars, arrays, st.lists(scalars, max_size=4), st.lists(st.lists(scalars, max_size=3), max_size=3))
# Real arrays of sane sizes and any magnitude: what a time grid or a state may be.
reals = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False) | st.sampled_from([np.nan, np.inf, 0.0, 1e300])
real_arrays = hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, min_side=0, max_side=40), elements=reals)

P = fs.RobotParams()
ROBOT = fs.Robot()
PAPER = fs.Scenario.paper()
QUICK = fs.Scenario.paper(n_harmonics=1)
Y0, YF = PAPER.y0, PAPER.yf
C3 = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
TRAJ = fs.Trajectory(Y0, YF, 12.0, C3)
TINY = fs.PlannerOptions(max_evaluations=3, tf_tol=0.5)


def kwargs_of(cls) -> list[str]:  # noqa: ANN001
    return [f for f in cls.__dataclass_fields__ if f != "loop"]


# ---------------------------------------------------------- entry points

@run(120)
@given(st.sampled_from(kwargs_of(fs.RobotParams)), values)
def fuzz_robot_params(field, v):  # noqa: ANN001
    p = call("RobotParams", fs.RobotParams, **{field: v})
    if p is not None:
        call("Robot", fs.Robot, p)


@run(40)
@given(st.sampled_from(["link_length", "link_density", "link_EI", "tip_mass", "hub_inertia", "station_mass",
                        "station_inertia", "zeta"]),
       st.floats(min_value=1e-9, max_value=1e9), st.integers(1, 6))
def fuzz_extreme_robots(field, x, n_modes):  # noqa: ANN001
    v = (x, x) if isinstance(getattr(P, field), tuple) else x
    p = call("RobotParams", fs.RobotParams, **{field: v, "n_modes": n_modes})
    r = call("Robot", fs.Robot, p) if p is not None else None
    if r is not None:
        call("stable_inverse(extreme robot)", fs.stable_inverse, r, TRAJ, n_samples=200)


@run(20)
@given(values)
def fuzz_robot(v):  # noqa: ANN001
    call("Robot", fs.Robot, v)


@run(80)
@given(st.sampled_from(["y0", "yf", "tf", "coeffs", "family"]), values)
def fuzz_trajectory(field, v):  # noqa: ANN001
    kw = dict(y0=Y0, yf=YF, tf=12.0, coeffs=C3, family="harmonic")
    kw[field] = v
    call("Trajectory", fs.Trajectory, **kw)


INVERSE_ARGS = ["t", "linearize_at", "torque", "derivatives", "zero_dynamics", "n_samples", "method", "nodes", "tol",
                "max_iter", "anderson", "warm_start", "directions"]


@run(100)
@given(st.sampled_from(INVERSE_ARGS), st.one_of(values, real_arrays))
def fuzz_stable_inverse(arg, v):  # noqa: ANN001
    if arg in ("n_samples", "nodes") and isinstance(v, int) and 10**5 < v < 2**63:
        v = 10**5  # the Rust-side memory caps are another change's (issue 19 item 2)
    kw = {arg: v}
    if arg in ("nodes", "tol", "max_iter", "anderson", "warm_start", "directions"):
        kw["method"] = "nonlinear"
    call("stable_inverse", fs.stable_inverse, ROBOT, TRAJ, **kw)


@run(40)
@given(st.sampled_from(["trajectories", "t", "n_samples", "linearize_at", "derivatives"]), st.one_of(values, real_arrays))
def fuzz_stable_inverse_many(arg, v):  # noqa: ANN001
    if arg == "n_samples" and isinstance(v, int) and 10**5 < v < 2**63:
        v = 10**5
    kw = {"trajectories": [TRAJ, TRAJ], "n_samples": 300}
    kw[arg] = v
    call("stable_inverse_many", fs.stable_inverse_many, ROBOT, **kw)


SIM_ARGS = ["t", "psi0", "dpsi0", "controller", "method", "rtol", "atol", "max_step", "step", "linearize_at",
            "max_steps"]


@run(80)
@given(st.sampled_from(SIM_ARGS), st.one_of(values, real_arrays))
def fuzz_simulate(arg, v):  # noqa: ANN001
    kw = dict(t=np.linspace(0.0, 0.05, 6), psi0=ROBOT.rest_state(Y0), max_steps=20_000)
    if arg == "step":
        kw["method"] = "rk4"
        if isinstance(v, float) and 0 < v < 1e-5:
            v = 1e-5  # a step count cap is the Rust change's (simulate sizes)
    if arg == "t" and isinstance(v, np.ndarray) and v.size and np.all(np.isfinite(v)):
        v = np.clip(v, -1.0, 1.0)  # integrating over 1e12 s is slow, not wrong
    kw[arg] = v
    call("simulate", ROBOT.simulate, **kw)
    if arg in ("t", "psi0", "controller"):
        call("simulate_many", ROBOT.simulate_many, **{**kw, "psi0": kw["psi0"] if arg == "psi0" else
                                                        np.stack([kw["psi0"]] * 2)})


@run(100)
@given(st.sampled_from(list(fs.Scenario.__dataclass_fields__)), values)
def fuzz_scenario(field, v):  # noqa: ANN001
    call("Scenario", fs.Scenario.paper, **{field: v})


TOKENS = ["9" * 400, "-" + "9" * 400, "nan", "inf", "-inf", '"x"', "[]", "[1, 2]", "[1e400, 2]", "true", "{}",
          "1e400", "0", "-1", "1e-400", "0.0", "[" + "9" * 400 + ", 1]", '""', "[[1]]", "1979-05-27", "2"]
TOML_LINES = [i for i, ln in enumerate(PAPER.to_toml().splitlines()) if " = " in ln]


@run(120)
@given(st.sampled_from(TOML_LINES), st.sampled_from(TOKENS), st.booleans())
def fuzz_from_toml(line, token, drop):  # noqa: ANN001
    lines = PAPER.to_toml().splitlines()
    key = lines[line].split(" = ")[0]
    lines[line] = "" if drop and token == "2" else f"{key} = {token}"
    call("Scenario.from_toml", fs.Scenario.from_toml, "\n".join(lines))


@run(60)
@given(st.sampled_from(kwargs_of(fs.PlannerOptions)), values)
def fuzz_planner_options(field, v):  # noqa: ANN001
    call("PlannerOptions", fs.PlannerOptions, **{field: v})


@run(25)
@given(st.sampled_from(["scenario", "options", "progress", "inverse", "initial_coeffs", "initial_bracket"]), values)
def fuzz_plan(arg, v):  # noqa: ANN001
    kw = {"options": TINY}
    if arg == "scenario":
        call("plan", fs.plan, v, **kw)
        return
    kw[arg] = v
    call("plan", fs.plan, QUICK, **kw)


@run(30)
@given(st.sampled_from(["scenarios", "progress", "chains", "on_outcome", "seeds", "warm_start", "options", "inverse",
                        "workers"]), values)
def fuzz_plan_many(arg, v):  # noqa: ANN001
    kw = {"workers": 1, "progress": False, "options": TINY}
    scenarios = [QUICK]
    if arg == "scenarios":
        scenarios = v
    else:
        kw[arg] = v
        if arg == "chains":
            kw["warm_start"] = True
    if isinstance(kw["workers"], int) and kw["workers"] > 2:
        kw["workers"] = 2  # a pool of 2**70 processes is refused by the OS, not by us: stay small
    call("plan_many", fs.plan_many, scenarios, **kw)


FLAGS = ["--out", "--force", "--family", "--size", "--harmonics", "--json", "--no-figures", "--pd", "--check-pd",
         "--search", "--spacing", "--quiet", "--inverse", "--workers", "--max-points", "--debug", "--paper"]
ARGS = ["", ".", "/", "~", "..", "o", "spline", "harmonic", "both", "nonlinear", "0", "-1", "1", "2", "1e-12", "nan",
        "inf", "9" * 400, "x", "QUICK", "SWEEP", "BADSWEEP"]


@run(40)
@given(st.sampled_from(["plan", "sweep", "scenario", "bogus"]),
       st.lists(st.tuples(st.sampled_from(FLAGS), st.sampled_from(ARGS)), max_size=4), st.booleans())
def fuzz_cli(command, pairs, positional):  # noqa: ANN001
    argv = [command] + (["QUICK" if command != "sweep" else "SWEEP"] if positional else [])
    for flag, arg in pairs:
        argv += [flag, arg]
    if command == "plan" and "--out" not in argv:
        argv += ["--out", "o"]
    argv = [{"QUICK": QUICK_FILE, "SWEEP": SWEEP_FILE, "BADSWEEP": BAD_SWEEP}.get(a, a) for a in argv]
    if "--no-figures" not in argv:
        argv.append("--no-figures")
    if "--quiet" not in argv:
        argv.append("--quiet")
    if "--spacing" in argv:  # a planning run on the paper's case with a fine grid is slow, not wrong
        argv[argv.index("--spacing") + 1] = "1e-12"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = call("cli.main", cli.main, argv)
        except SystemExit as e:  # argparse: usage errors exit 2
            code = e.code
    if code not in (0, 2, None):
        print(f"FAIL cli.main {argv}: exit {code}: {_short(err.getvalue()[-300:])}", flush=True)


if __name__ == "__main__":
    home = tempfile.mkdtemp(prefix="fuzz-home-")
    os.environ["HOME"] = home
    os.chdir(tempfile.mkdtemp(prefix="fuzz-cwd-", dir=home))
    QUICK_FILE = os.path.abspath("quick.toml")
    fs.Scenario.paper(n_harmonics=1, eps_v=(0.042, 0.015, 0.040)).save(QUICK_FILE)  # infeasible: fails fast
    SWEEP_FILE = os.path.abspath("s.toml")
    with open(SWEEP_FILE, "w") as f:
        f.write('base = "quick.toml"\n[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 35.0]\n')
    BAD_SWEEP = os.path.abspath("bad.toml")
    with open(BAD_SWEEP, "w") as f:
        f.write('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nstart = 1\nstop = 2\nnum = 10000\n'
                '[[axis]]\nquantity = "maneuver.yf_deg[1]"\nstart = 1\nstop = 2\nnum = 10000\n')
    which = sys.argv[3:] or [n for n in dict(globals()) if n.startswith("fuzz_")]
    for name in which:
        t0 = time.perf_counter()
        globals()[name]()
        print(f"# {name}: {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"DONE {CALLS}", flush=True)
