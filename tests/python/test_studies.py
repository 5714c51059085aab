"""Studies at scale: plan_many on every executor, warm starts, sweeps from the
CLI with resuming. Kept short (about 30 s): few, cheap points."""

import concurrent.futures as cf
import csv
import multiprocessing
import pickle
import sys
import threading

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import cli, studies
from flexspace_rs import sweeps as sweep
from flexspace_rs.report import sweeps as sweep_report

DEG = np.pi / 180.0
TF_TOL = 1e-3  # the planner's tolerance on tf [s]


@pytest.fixture(scope="module")
def batch():
    """Four scenarios, an infeasible one in the middle (the station angle must
    end near 0.0437 rad, above eps_v[2] = 0.01)."""
    s = fs.Scenario.paper()
    return [
        s.replace(yf=(30 * DEG, 140 * DEG)),
        s.replace(yf=(35 * DEG, 140 * DEG)),
        s.replace(eps_v=(0.042, 0.015, 0.01)),
        s,
    ]


@pytest.fixture(scope="module")
def serial(batch):
    return fs.plan_many(batch, workers=1, progress=False)


def _check_batch(outcomes, batch, reference=None):
    assert [o.index for o in outcomes] == list(range(len(batch)))
    assert [o.ok for o in outcomes] == [True, True, False, True]
    bad = outcomes[2]
    assert bad.plan is None and bad.error.type == "InfeasibleError"
    assert "eps_v[2]" in bad.error.message and bad.error.deterministic
    assert outcomes[0].scenario == batch[0]
    if reference is not None:
        for o, r in zip(outcomes, reference):
            if o.ok:
                assert abs(o.plan.tf - r.plan.tf) <= TF_TOL
                assert o.plan.active.name == r.plan.active.name


def test_serial_results_match_plan(batch, serial):
    _check_batch(serial, batch)
    p = fs.plan(batch[3])
    s = serial[3].plan
    assert s.tf == p.tf and s.status == p.status and s.active == p.active
    assert np.array_equal(s.coeffs, p.coeffs) and s.evaluations == len(p.history)
    assert s.verified and s.max_ratio <= 1 + 1e-6
    assert s.tf_bracket == p.tf_bracket
    assert s.int_u > 0 and s.int_q > 0
    assert 0 < serial[3].cpu_time <= serial[3].wall_time * 1.05 + 0.01


def test_summaries_and_scenarios_pickle(serial):
    for o in serial:
        back = pickle.loads(pickle.dumps(o))
        assert back.scenario == o.scenario and back.ok == o.ok
        if o.ok:
            assert back.plan.tf == o.plan.tf and np.array_equal(back.plan.coeffs, o.plan.coeffs)


def test_local_process_pool_gives_the_serial_results(batch, serial, capsys):
    out = fs.plan_many(batch, workers=2)  # progress bar on stderr
    _check_batch(out, batch, serial)
    err = capsys.readouterr().err
    assert "4/4 planned, 1 failed" in err and "plans/s" in err


def _nonlinear_q(trajectory):
    return fs.stable_inverse(fs.Robot(), trajectory, method="nonlinear").q


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork workers are used on Linux only")
def test_a_worker_forked_after_parallel_core_calls_runs_its_own():
    """fork() copies no threads: a worker forked from a process whose thread
    pool had started must not wait for the parent's threads (rayon's global
    pool did: this call never returned). Its result is the parent's, bit for bit."""
    trajectory = fs.plan(fs.Scenario.paper()).trajectory
    here = _nonlinear_q(trajectory)  # parallel work in this process first
    with cf.ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork")) as pool:
        there = pool.submit(_nonlinear_q, trajectory).result(timeout=120)
    assert np.array_equal(here, there)


def test_local_executor_forks_from_a_single_threaded_caller():
    ex = studies.local_executor(2)
    try:
        want = "fork" if sys.platform.startswith("linux") and threading.active_count() == 1 else None
        if want:
            assert ex._mp_context.get_start_method() == want
        assert ex.submit(sum, [1, 2]).result(timeout=60) == 3
    finally:
        ex.shutdown()


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed", reason="Dask distributed not installed (pip install 'flexspace_rs[distributed]')")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster


def test_dask_local_cluster_gives_the_serial_results(batch, serial, dask_cluster):
    from distributed import Client

    with Client(dask_cluster) as client:
        out = fs.plan_many(batch, executor=client.get_executor(), progress=False)
    _check_batch(out, batch, serial)


def test_sweep_on_dask_from_the_cli(tmp_path, dask_cluster, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 35.0]\n')
    out = tmp_path / "o"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--dask", dask_cluster.scheduler_address, "--quiet"]) == 0
    rows = _rows(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["optimal", "optimal"]
    assert abs(float(rows[0]["tf"]) - 11.0054) < 2e-3  # the serial batch's (30, 140) deg
    assert cli.main(["sweep", str(spec), "--out", str(out), "--dask", "nonsense://x", "--quiet"]) == 2
    assert "cannot reach the Dask scheduler at 'nonsense://x'" in capsys.readouterr().err


def test_any_executor_and_a_lost_task_is_that_item_s_failure(batch, serial):
    from concurrent.futures import Future, ThreadPoolExecutor

    with ThreadPoolExecutor(1) as ex:
        out = fs.plan_many(batch[:2], executor=ex, progress=False)
    assert [abs(o.plan.tf - r.plan.tf) <= TF_TOL for o, r in zip(out, serial)] == [True, True]

    class Flaky:  # an executor that loses the second task
        n = 0

        def submit(self, fn, *args):
            self.n += 1
            f = Future()
            if self.n == 2:
                f.set_exception(ConnectionError("worker lost"))
            else:
                f.set_result(fn(*args))
            return f

    out = fs.plan_many(batch[:2], executor=Flaky(), progress=False)
    assert out[0].ok and not out[1].ok
    assert out[1].error.type == "ConnectionError" and not out[1].error.deterministic


def test_warm_starts_give_the_same_tf_with_fewer_evaluations(batch, serial):
    s = fs.Scenario.paper()
    line = [s.replace(yf=(y1 * DEG, 140 * DEG)) for y1 in (30, 32, 34)]
    cold = fs.plan_many(line, workers=1, progress=False)
    warm = fs.plan_many(line, workers=1, progress=False, warm_start=True)
    assert [o.warm for o in warm] == [False, True, True]
    for c, w in zip(cold, warm):
        assert abs(c.plan.tf - w.plan.tf) <= TF_TOL
    assert sum(o.plan.evaluations for o in warm[1:]) < sum(o.plan.evaluations for o in cold[1:])
    # A larger harmonic family starts from the same trajectory (zero rows added); a smaller one from the bracket only.
    kw = studies.warm_kwargs(s.replace(n_harmonics=4), serial[3].plan)
    assert kw["initial_bracket"] == serial[3].plan.tf_bracket and kw["initial_coeffs"].shape == (4, 2)
    assert np.array_equal(kw["initial_coeffs"][:3], serial[3].plan.coeffs) and not kw["initial_coeffs"][3].any()
    assert set(studies.warm_kwargs(s.replace(n_harmonics=2), serial[3].plan)) == {"initial_bracket"}
    # The same scenario again from its own bracket: two evaluations.
    p = fs.plan(s, initial_bracket=serial[3].plan.tf_bracket, initial_coeffs=serial[3].plan.coeffs)
    assert abs(p.tf - serial[3].plan.tf) <= TF_TOL and len(p.history) <= 3


def test_a_tree_of_warm_starts_starts_each_item_from_its_parent_whatever_the_workers():
    """With ``parents``, item i starts from item parents[i]'s plan, and the
    outcome does not depend on the executor or on which item finished first."""
    s = fs.Scenario.paper()
    grid = [s.replace(yf=(y1 * DEG, y2 * DEG)) for y1 in (30, 33) for y2 in (138, 141)]  # 2 x 2, row by row
    parents = [None, 0, 0, 2]  # rows from their left neighbour, the second row's first from the first's
    serial = fs.plan_many(grid, workers=1, progress=False, warm_start=True, parents=parents)
    with cf.ThreadPoolExecutor(2) as ex:
        pooled = fs.plan_many(grid, executor=ex, progress=False, warm_start=True, parents=parents)
    assert [o.warm for o in serial] == [False, True, True, True]
    for a, b in zip(serial, pooled):
        assert a.ok and b.ok and a.plan.tf == b.plan.tf and np.array_equal(a.plan.coeffs, b.plan.coeffs)
    # Item 3 is the plan of its scenario started from item 2's (not item 1's, its predecessor in the list).
    again = fs.plan(grid[3], **studies.warm_kwargs(grid[3], serial[2].plan))
    assert again.tf == serial[3].plan.tf and np.array_equal(again.coeffs, serial[3].plan.coeffs)


def test_a_2d_sweep_warm_starts_as_a_tree_and_a_1d_sweep_as_chains():
    spec = sweep.parse_spec(SWEEP)
    todo = sorted(spec.order())
    assert sweep.run._grid_parents(spec, todo) == [None, 0, None, 2]  # two roots: rows 0 and 1 of 2
    five = sweep.parse_spec(SWEEP.replace("values = [30.0, 35.0]", "values = [30.0, 31.0, 32.0, 33.0, 34.0]"))
    assert sweep.run._grid_parents(five, list(range(10))) == [None, 0, 0, 2, None, 4, 4, 6, 6, 8]
    assert sweep.run._grid_parents(five, [6, 7, 8, 9]) == [None, 0, 0, 2]  # (3, 0)'s parent planned before
    line = sweep.parse_spec('[[axis]]\nquantity = "weights.W_u"\nvalues = [0.0, 0.02, 0.04]\n')
    assert sweep.run._grid_parents(line, [0, 1, 2]) is None


def test_plan_many_refuses_bad_arguments(batch):
    with pytest.raises(fs.InvalidParameterError, match="bad keyword argument"):
        fs.plan_many(batch[:1], workers=1, optoins=None)
    with pytest.raises(fs.InvalidParameterError, match="progress must be True, False or a callable"):
        fs.plan_many(batch[:1], workers=1, progress="yes")
    with pytest.raises(fs.InvalidParameterError, match="workers must be a positive integer"):
        fs.plan_many(batch[:1], workers=0)
    with pytest.raises(fs.InvalidParameterError, match="warm_start=True sets initial_coeffs"):
        fs.plan_many(batch[:1], workers=1, warm_start=True, initial_bracket=(10, 11))
    with pytest.raises(fs.InvalidParameterError, match="initial_bracket"):
        fs.plan(batch[0], initial_bracket=(12.0, 11.0))
    with pytest.raises(fs.InvalidParameterError, match="sum to 1"):
        fs.plan(batch[0], initial_coeffs=np.zeros((3, 2)))
    assert fs.plan_many([], workers=1, progress=False) == []


# ------------------------------------------------------------------ sweeps

SWEEP = """\
base = "paper"
name = "test"

[[axis]]
quantity = "maneuver.yf_deg[0]"
values = [30.0, 35.0]

[[axis]]
quantity = "yf_deg[1]"
start = 135.0
stop = 145.0
num = 2
"""


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _count_plans(monkeypatch):
    calls = []
    real = studies.plan

    def counting(scenario, **kw):
        calls.append(scenario)
        return real(scenario, **kw)

    monkeypatch.setattr(studies, "plan", counting)
    return calls


def test_sweep_from_the_cli_resumes_without_replanning(tmp_path, monkeypatch, capsys):
    spec, out = tmp_path / "s.toml", tmp_path / "out"
    spec.write_text(SWEEP)
    calls = _count_plans(monkeypatch)  # --workers 1 plans in this process
    args = ["sweep", str(spec), "--out", str(out), "--workers", "1"]
    assert cli.main(args + ["--max-points", "2"]) == 0  # an interrupted run: 2 of 4 points
    first = _rows(out / "sweep.csv")
    assert len(first) == 2 and len(calls) == 2
    assert "2 points left" in capsys.readouterr().out

    assert cli.main(args) == 0  # resumes: plans only the other two
    assert len(calls) == 4
    rows = _rows(out / "sweep.csv")
    assert [r["point"] for r in rows] == ["0", "1", "2", "3"]  # in point order once complete
    kept = {r["point"]: r for r in rows}
    for r in first:
        assert kept[r["point"]] == r  # untouched, runtime included
    io = capsys.readouterr()
    assert "2 in this run, 2 kept from before" in io.out and "[####" in io.err and "left" in io.err
    for r in rows:
        assert r["status"] == "optimal" and float(r["tf"]) > 5 and r["active"] and float(r["min_margin"]) >= -1e-6
        assert len(r["coeffs"].split()) == 6 and float(r["runtime_s"]) > 0
    assert sum(r["warm"] == "1" for r in rows) >= 2  # neighbours started from each other
    assert (out / "sweep_tf.png").stat().st_size > 10_000 and (out / "sweep.toml").exists()
    assert {r["maneuver.yf_deg[1]"] for r in rows} == {"135.0", "145.0"}

    # A line cut short by a crash is planned again; the rest is kept.
    text = (out / "sweep.csv").read_text()
    (out / "sweep.csv").write_text(text[: text.rindex("\n", 0, len(text) - 1) + 40])
    assert cli.main(args + ["--quiet"]) == 0
    assert len(calls) == 5 and len(_rows(out / "sweep.csv")) == 4

    # A different sweep into the same folder is refused; --force starts over.
    spec.write_text(SWEEP.replace("145.0", "150.0"))
    assert cli.main(args + ["--quiet"]) == 2
    assert "holds another sweep" in capsys.readouterr().err
    assert cli.main(args + ["--quiet", "--force", "--max-points", "1", "--no-figures"]) == 0
    assert len(_rows(out / "sweep.csv")) == 1


def test_sweep_records_failures_and_retries_only_the_unexpected(tmp_path, monkeypatch):
    # th0 must end near 2.50 deg (momentum): eps_th0 = 0.5 deg is infeasible for every tf.
    spec = sweep.parse_spec('[[axis]]\nquantity = "bounds.eps_th0_deg"\nvalues = [0.5, 2.64, 3.0]\n')
    real = studies.plan

    def flaky(scenario, **kw):
        if scenario.eps_v[2] == 3.0 * DEG:
            raise RuntimeError("worker lost")
        return real(scenario, **kw)

    monkeypatch.setattr(studies, "plan", flaky)
    r = sweep.run_sweep(spec, str(tmp_path), workers=1)
    assert [f.status for f in r.finished.values()] == ["infeasible", "optimal", "error"]
    assert "RuntimeError: worker lost" in r.finished[2].row["error"]
    monkeypatch.undo()
    calls = _count_plans(monkeypatch)
    r2 = sweep.run_sweep(spec, str(tmp_path), workers=1)
    assert len(calls) == 1 and calls[0].eps_v[2] == 3.0 * DEG  # only the "error" point again
    assert [f.status for f in r2.finished.values()] == ["infeasible", "optimal", "optimal"] and r2.complete
    assert [f.name for f in sweep_report.write_figures(str(tmp_path), r2)] == ["sweep_tf.png"]
    assert "infeasible 1, optimal 2" in sweep_report.summary_text(r2)


def test_weights_sweep_draws_the_pareto_front(tmp_path, capsys):
    spec = tmp_path / "w.toml"
    spec.write_text('[[axis]]\nquantity = "weights.W_u"\nvalues = [0.0, 0.02]\n[planner]\nweighted_tol = 0.1\ntf_tol = 0.01\n')
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"]) == 0
    rows = _rows(tmp_path / "o" / "sweep.csv")
    assert float(rows[1]["tf"]) >= float(rows[0]["tf"]) and float(rows[1]["int_u"]) < 0.9 * float(rows[0]["int_u"])
    assert float(rows[0]["J_e"]) == 0 and float(rows[1]["J_e"]) > 0
    for name in ("sweep_tf.png", "sweep_pareto.png"):
        assert (tmp_path / "o" / name).stat().st_size > 10_000
    assert list(sweep_report.pareto_front(np.array([1.0, 2, 3]), np.array([3.0, 4, 1]))) == [0, 2]


@pytest.mark.parametrize("text, message", [
    ('[[axis]]\nquantity = "bounds.eps_u_Nm"\nvalues = [1]\n', "bounds.eps_u_Nm has 2 entries: name one"),
    ('[[axis]]\nquantity = "bounds.eps_u_Nm[2]"\nvalues = [1]\n', r"eps_u_Nm\[2\] is out of range"),
    ('[[axis]]\nquantity = "eps_u_Nm[0]"\nvalues = [0.0, 5.0]\n', r"bounds.eps_u_Nm\[0\] = 0: eps_u\[0\] must be > 0"),
    ('[[axis]]\nquantity = "W_u"\nstart = 0.0\nstop = 1.0\n', r"axis\[0\].num: missing"),
    ('[[axis]]\nquantity = "planner.n_harmonics"\nvalues = [2.5]\n', r"axis\[0\].values\[0\] must be an integer"),
    ('[[axis]]\nquantity = "tip"\nvalues = [1]\n', "unknown quantity 'tip'"),
    ('[[axis]]\nquantity = "W_u"\nvalues = [1]\n[planner]\nspacng = 0.01\n', r"planner.spacng: unknown key"),
    ('axes = 1\n', "unknown key 'axes'"),
    ('base = "nowhere.toml"\n[[axis]]\nquantity = "W_u"\nvalues = [1]\n', "cannot read scenario file"),
])
def test_bad_sweep_files_exit_2_naming_the_key(tmp_path, capsys, text, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad input" in err and "Traceback" not in err
    assert pytest.importorskip("re").search(message, err), err


def test_sweep_help_documents_the_format(capsys):
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    out = capsys.readouterr().out
    assert "SWEEP.toml format" in out and "maneuver.yf_deg[i]" in out and "--max-points" not in out


def test_the_example_sweep_parses():
    import pathlib

    spec = sweep.load_spec(pathlib.Path(__file__).parents[2] / "examples" / "sweep_targets.toml")
    assert spec.shape == (4, 4) and spec.warm_start
    assert [a.quantity.name for a in spec.axes] == ["maneuver.yf_deg[0]", "maneuver.yf_deg[1]"]
    order = spec.order()
    assert sorted(order) == list(range(16))
    steps = [np.abs(np.subtract(np.unravel_index(a, (4, 4)), np.unravel_index(b, (4, 4)))).sum() for a, b in zip(order, order[1:])]
    assert max(steps) == 1  # a serpentine: each point next to the one before
