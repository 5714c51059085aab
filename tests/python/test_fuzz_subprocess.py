"""Property fuzzing of every public entry point in a child process under a
memory limit and a time limit (issue 19): RobotParams, Robot, Trajectory,
stable_inverse, stable_inverse_many, simulate, simulate_many, Scenario,
Scenario.from_toml, PlannerOptions, plan (tiny options), plan_many and the
CLI get random shapes, dtypes, magnitudes (huge integers, nan, inf, negative,
0), strings, None and options of the wrong type (hypothesis, fixed seed,
bounded examples; the child is ``fuzz_child.py``). A crash (a Rust abort
under the memory limit, a segfault), a hang, or any exception that is not a
FlexspaceError fails it."""

import os
import subprocess
import sys

import flexspace_rs as fs

HERE = os.path.dirname(os.path.abspath(__file__))
MEMORY_MIB = 4096  # the child's address space: far above what any refused input may take
PER_CALL_S = 30.0  # one call slower than this is a hang
TOTAL_S = 300.0  # the whole child (it takes about 20 s on this machine)


def test_every_entry_point_survives_random_input_under_a_memory_limit():
    env = {**os.environ, "MPLBACKEND": "Agg", "FUZZ_SCALE": "1",
           "PYTHONPATH": os.path.dirname(os.path.dirname(fs.__file__)) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, os.path.join(HERE, "fuzz_child.py"), str(MEMORY_MIB), str(PER_CALL_S)],
                       capture_output=True, text=True, timeout=TOTAL_S, env=env)
    lines = r.stdout.splitlines()
    failures = [ln for ln in lines if ln.startswith("FAIL")]
    assert r.returncode == 0, f"the child died with {r.returncode} (a negative value is a signal):\n" + \
        "\n".join(lines[-20:]) + r.stderr[-3000:]
    assert not failures, "\n".join(failures)
    assert lines and lines[-1].startswith("DONE"), r.stdout[-2000:] + r.stderr[-2000:]
    assert int(lines[-1].split()[1]) > 900  # every entry point was called (about 970 calls)
