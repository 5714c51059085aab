"""End-to-end benchmark: flexspace_rs (Rust core through its Python API) against
the independent NumPy/SciPy baseline of benches/baseline.py, side by side in one
run, on the paper's robot.

    python3 benches/bench.py            # full run, rewrites the table in BENCHMARKS.md
    python3 benches/bench.py --quick    # seconds; prints, writes nothing (a test runs it)

Every figure is the median over repeated runs; ours and the baseline's runs are
interleaved so that a change in the machine's load hits both. Ratios are
baseline / ours. tests/python/test_baseline.py checks that both compute the same
thing (to 1e-9).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import pathlib
import platform
import re
import shlex
import statistics
import subprocess
import sys
import time
import types
from dataclasses import dataclass, field

import numpy as np
import scipy

import flexspace_rs as fs

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
BEGIN, END = "<!-- bench.py:begin -->", "<!-- bench.py:end -->"


def load_baseline():
    spec = importlib.util.spec_from_file_location("flexspace_baseline", HERE / "baseline.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


bl = load_baseline()

DEG = np.pi / 180
Y0, YF = bl.Y0, bl.YF
MID = (Y0 + YF) / 2
COEFFS = np.array([[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]])
TF = 12.24


def lively_state():
    """The state benches/kernels.rs uses: arm at y = Y0, both links bent, every joint and mode moving."""
    psi = bl.rigid_psi(bl.Params(), Y0)
    psi[5:] = (0.05, -0.01, 0.04, 0.01)
    dpsi = np.array([0.0, 0.0, 0.0, 0.3, -0.4, 0.1, 0.05, -0.1, 0.02])
    return psi, dpsi


@dataclass
class Row:
    name: str
    what: str
    ours: list = field(default_factory=list)
    base: list = field(default_factory=list)
    note: str = ""

    @property
    def ratio(self):
        if not self.ours or not self.base:
            return None
        return statistics.median(self.base) / statistics.median(self.ours)


def calibrate(f, min_time):
    """Calls of f per sample so that one sample takes about min_time [s]."""
    t0 = time.perf_counter()
    f()
    dt = time.perf_counter() - t0
    return max(1, int(min_time / max(dt, 1e-9)))


def sample(f, n):
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def compare(row, ours, base, repeats, min_time):
    """Median time per call of ours and base, interleaved run by run."""
    n_o = calibrate(ours, min_time)
    n_b = calibrate(base, min_time) if base is not None else 0
    for _ in range(repeats):
        row.ours.append(sample(ours, n_o))
        if base is not None:
            row.base.append(sample(base, n_b))
    return row


# --------------------------------------------------------------------------- the paper plan
class BaselineInverse:
    """The planner's inverse interface (flexspace_rs.planning.provider.LinearizedInverse)
    served by the baseline: the same planner code, driven by NumPy/SciPy signals."""

    affine_groups = frozenset({"q", "v", "dv"})

    def __init__(self, scenario, tf, cache):
        from flexspace_rs.planning.provider import family_constraints, family_trajectory

        if scenario.family != "harmonic":
            raise ValueError("the baseline inverse covers the harmonic family (5) only")
        self.scenario, self.tf = scenario, float(tf)
        self._traj = family_trajectory
        if "zd" not in cache:
            cache["p"] = bl.Params(**scenario.robot.to_dict())
            cache["zd"] = bl.zero_dynamics(cache["p"], np.asarray(scenario.reference_output()), np.asarray(scenario.y0), np.asarray(scenario.yf))
        self.p, self.zd = cache["p"], cache["zd"]
        start, end = bl.horizon(self.zd, 0.0, 1e-6)
        self.horizon = (start, self.tf + end)
        ev = self.zd["eig"]
        self.tail_modes = (ev[ev.real > 0], ev[ev.real < 0])
        self.n_harmonics = scenario.n_harmonics
        self.family = scenario.family
        self.constraints = family_constraints(scenario)

    def trajectory(self, c):
        return self._traj(self.scenario, self.tf, c)

    def signals(self, c, t, derivatives=False, groups=("q", "u", "v", "dv")):
        from flexspace_rs.planning.provider import Signals

        groups = tuple(groups)
        torque = self.scenario.torque if "u" in groups else "linear"
        c = np.reshape(c, (-1, 2))
        t = np.asarray(t, float)
        if derivatives:
            r = bl.stable_inverse_derivatives(self.p, t, self.tf, c, self.zd, torque=torque)
            names = {"q": "dq_dc", "u": "du_dc", "v": "dv_dc", "dv": "ddv_dc"}
            jac = {g: r[names[g]] for g in groups}
        else:
            r = bl.stable_inverse(self.p, t, self.tf, c, self.zd, method="closed", torque=torque)
            jac = {}
        return Signals(t=t, values={g: r[g] for g in groups}, jacobians=jac)

    def inverse(self, c, t):
        r = bl.stable_inverse(self.p, np.asarray(t, float), self.tf, np.reshape(c, (-1, 2)), self.zd, method="closed",
                              torque=self.scenario.torque)
        return types.SimpleNamespace(horizon=self.horizon, trajectory=self.trajectory(c), **r)


def baseline_plan(scenario):
    """flexspace_rs.plan with every inverse evaluation done by the baseline."""
    import importlib

    plan_module = importlib.import_module("flexspace_rs.planning.plan")  # the module, not the function
    cache = {}
    real = plan_module.inverse_provider
    plan_module.inverse_provider = lambda sc, tf, inverse="linear": BaselineInverse(sc, tf, cache)
    try:
        return fs.plan(scenario)
    finally:
        plan_module.inverse_provider = real


# --------------------------------------------------------------------------- the benchmark
def run(quick):
    repeats = 3 if quick else 7
    min_time = 0.01 if quick else 0.2
    rows = []
    robot, p = fs.Robot(), bl.Params()
    psi, dpsi = lively_state()
    u = np.array([1.5, -0.7])

    rows.append(compare(Row("mass_matrix", "M(psi), one state"),
                        lambda: robot.mass_matrix(psi), lambda: bl.mass_matrix(p, psi), repeats, min_time))
    rows.append(compare(Row("accelerations", "forward dynamics, one state"),
                        lambda: robot.accelerations(psi, dpsi, u), lambda: bl.accelerations(p, psi, dpsi, u),
                        repeats, min_time))
    rows.append(compare(Row("zero_dynamics", "(6)-(10) at the midpoint"),
                        lambda: fs.ZeroDynamics(robot, MID), lambda: bl.zero_dynamics(p, MID), repeats, min_time))

    horizon = 3.0 if quick else 30.0
    t_sim = np.linspace(0.0, horizon, int(10 * horizon) + 1)
    sim = robot.simulate(t_sim, psi, dpsi, rtol=1e-8, atol=1e-10)
    row = Row("simulate", f"{horizon:g} s, RK45 rtol 1e-8 atol 1e-10, u = 0",
              note=f"ours {sim.steps} steps / {sim.evaluations} evaluations")
    rows.append(compare(row, lambda: robot.simulate(t_sim, psi, dpsi, rtol=1e-8, atol=1e-10),
                        lambda: bl.simulate(p, t_sim, psi, dpsi, rtol=1e-8, atol=1e-10), 1 if quick else 3, 0.0))

    zd = fs.ZeroDynamics(robot, MID)
    zdb = bl.zero_dynamics(p, MID)
    traj = fs.Trajectory(tuple(Y0), tuple(YF), TF, COEFFS)
    start, end = fs.stable_inverse(robot, traj, t=[0.0], zero_dynamics=zd).horizon
    m = 2000
    t_inv = np.linspace(start, end, m)
    rows.append(compare(Row("stable_inverse", f"q, v, u ... on {m} times, nonlinear torque"),
                        lambda: fs.stable_inverse(robot, traj, t=t_inv, zero_dynamics=zd),
                        lambda: bl.stable_inverse(p, t_inv, TF, COEFFS, zdb, method="closed"), repeats, min_time))
    rows.append(compare(Row("stable_inverse_derivatives", f"the same with d/dc of q, v, v', u ({m} times)",
                            note="baseline: exact for q, v, v' (affine), central differences for u"),
                        lambda: fs.stable_inverse(robot, traj, t=t_inv, derivatives=True, zero_dynamics=zd),
                        lambda: bl.stable_inverse_derivatives(p, t_inv, TF, COEFFS, zdb), repeats, min_time))

    # Batches: parallel in Rust against the loop of single calls, both ours.
    n_batch = 4 if quick else 16
    rng = np.random.default_rng(0)
    psi0s = psi + np.concatenate([np.zeros((n_batch, 5)), rng.uniform(-0.02, 0.02, (n_batch, 4))], axis=1)
    dpsi0s = np.tile(dpsi, (n_batch, 1))
    t_b = np.linspace(0.0, 1.0 if quick else 5.0, 51)
    if hasattr(robot, "simulate_many"):
        rows.append(compare(Row("simulate_many", f"{n_batch} states x {t_b[-1]:g} s, vs a loop of simulate",
                                note=f"ratio = loop / batch on {os.cpu_count()} cores"),
                            lambda: robot.simulate_many(t_b, psi0s, dpsi0s),
                            lambda: [robot.simulate(t_b, a, b) for a, b in zip(psi0s, dpsi0s)], repeats, min_time))
    if hasattr(fs, "stable_inverse_many"):
        trajs = [traj.with_tf(tf) for tf in np.linspace(10.0, 14.0, n_batch)]
        rows.append(compare(Row("stable_inverse_many", f"{n_batch} trajectories x {m} times with derivatives, vs a loop",
                                note=f"ratio = loop / batch on {os.cpu_count()} cores"),
                            lambda: fs.stable_inverse_many(robot, trajs, t_inv, derivatives=True, zero_dynamics=zd),
                            lambda: [fs.stable_inverse(robot, tr, t=t_inv, derivatives=True, zero_dynamics=zd)
                                     for tr in trajs], repeats, min_time))

    # The whole paper plan.
    if not hasattr(fs, "plan") or not hasattr(fs, "Scenario"):
        rows.append(Row("plan", "fs.plan(fs.Scenario.paper())", note="skipped: flexspace_rs.plan does not exist yet"))
    else:
        scenario = fs.Scenario.paper()
        result = fs.plan(scenario)
        row = Row("plan", "fs.plan(fs.Scenario.paper()), whole search",
                  note=f"tf* = {result.tf:.4f} s")
        if quick:
            row.ours.append(sample(lambda: fs.plan(scenario), 1))
            row.note += "; baseline plan left out in --quick"
        else:
            bres = baseline_plan(scenario)
            row.note += f" (baseline-driven planner: {bres.tf:.4f} s)"
            compare(row, lambda: fs.plan(scenario), lambda: baseline_plan(scenario), 3, 0.0)
        rows.append(row)
    return rows


def fmt_time(x):
    if x is None:
        return "-"
    for unit, s in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        if x >= s:
            return f"{x / s:.3g} {unit}"
    return f"{x:.3g} s"


def table(rows):
    out = ["| kernel | what | ours (median) | baseline (median) | baseline / ours | note |",
           "|---|---|---:|---:|---:|---|"]
    for r in rows:
        o = fmt_time(statistics.median(r.ours)) if r.ours else "-"
        b = fmt_time(statistics.median(r.base)) if r.base else "-"
        ratio = f"{r.ratio:.1f}x" if r.ratio is not None else "-"
        out.append(f"| {r.name} | {r.what} | {o} | {b} | {ratio} | {r.note} |")
    return "\n".join(out)


def machine():
    model, cores = platform.processor() or "?", os.cpu_count()
    try:
        info = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        m = re.search(r"Model name:\s*(.+)", info)
        model = m.group(1).strip() if m else model
    except (OSError, subprocess.CalledProcessError):
        pass
    return f"{model}, {cores} cores"


def report(rows, argv, load0, load1):
    cmd = "python3 " + " ".join(shlex.quote(a) for a in ["benches/bench.py", *argv])
    return "\n".join([
        BEGIN,
        f"Command: `{cmd}` ({datetime.date.today().isoformat()})  ",
        f"Machine: {machine()}; Python {platform.python_version()}, NumPy {np.__version__}, "
        f"SciPy {scipy.__version__}; load average {load0:.2f} before, {load1:.2f} after (other jobs share the cores).",
        "",
        table(rows),
        END,
    ])


def write(path, block):
    text = path.read_text() if path.exists() else "# Benchmarks\n\n"
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    path.write_text(text)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="few repeats and short inputs (seconds); writes nothing")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"), help="where the table goes (full runs only)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    rows = run(args.quick)
    block = report(rows, argv, load0, os.getloadavg()[0])
    print(block)
    if not args.quick:
        write(pathlib.Path(args.out), block)
    return rows


if __name__ == "__main__":
    main()
