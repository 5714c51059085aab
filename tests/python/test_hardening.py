"""Issue 19, second hardening round: one test per class of failure (items 1,
2 Python-side, 6, 7, 8), on the examples of the issue and their neighbours."""

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import cli, studies
from flexspace_rs import sweeps as sweep
from flexspace_rs.output_folder import check_out_dir, mark

PYTHON_DIR = os.path.dirname(os.path.dirname(fs.__file__))
HUGE = 2**2000


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": PYTHON_DIR + os.pathsep + os.environ.get("PYTHONPATH", ""), "MPLBACKEND": "Agg"}


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """cwd = tmp/home/work/deep with a file in each folder, HOME = tmp/home."""
    home = tmp_path / "home"
    deep = home / "work" / "deep"
    deep.mkdir(parents=True)
    for d in (tmp_path, home, home / "work", deep):
        (d / "precious.txt").write_text("keep me\n")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(deep)
    return tmp_path


def _snapshot(root):
    return sorted((p, open(os.path.join(p, f)).read()) for p, _, fs_ in os.walk(root) for f in fs_)


# ---------------------------------------------------------- 1. dangerous --out

DANGEROUS = ["", " ", ".", "./", "..", "../..", "/", "~", "@cwd", "@home", "@above_home"]


def _resolve(out, root):
    return {"~": str(root / "home"), "@cwd": os.getcwd(), "@home": str(root / "home"),
            "@above_home": str(root)}.get(out, out)


@pytest.mark.parametrize("force", [[], ["--force"]])
@pytest.mark.parametrize("out", DANGEROUS)
@pytest.mark.parametrize("command", ["plan", "sweep"])
def test_a_dangerous_out_is_refused_with_or_without_force(workdir, capsys, command, out, force, monkeypatch):
    monkeypatch.setattr(studies, "plan", _never)  # refused before anything is planned
    monkeypatch.setattr(fs.planning, "plan", _never)
    before = _snapshot(workdir)
    spec = workdir / "s.toml"
    spec.write_text('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 35.0]\n')
    args = ["plan"] if command == "plan" else ["sweep", str(spec), "--workers", "1"]
    code = cli.main(args + ["--out", _resolve(out, workdir), "--quiet", "--no-figures"] + force)
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD, err
    assert "--out" in err and "Traceback" not in err
    assert re.search(r"is empty|filesystem root|home folder|current folder|not written by flexspace", err), err
    spec.unlink()
    assert _snapshot(workdir) == before  # nothing replaced, nothing added


def _never(*a, **k):
    raise AssertionError("planned although --out was refused")


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_a_folder_of_other_files_is_refused_naming_them(workdir, capsys, force, monkeypatch):
    monkeypatch.setattr(fs.planning, "plan", _never)
    mine = workdir / "results"
    mine.mkdir()
    (mine / "thesis.tex").write_text("\\begin{document}")
    (mine / "data").mkdir()
    assert cli.main(["plan", "--out", str(mine), "--quiet"] + force) == cli.EXIT_BAD
    err = capsys.readouterr().err
    assert "'data'" in err and "'thesis.tex'" in err and "not written by flexspace" in err
    assert (mine / "thesis.tex").read_text() == "\\begin{document}"
    # A flexspace folder that also holds a file of the user's is no longer all flexspace's.
    mark(str(mine), "plan", ["report.md"])
    (mine / "thesis.tex").unlink()
    (mine / "data").rmdir()
    (mine / "report.md").write_text("old")
    (mine / "notes.txt").write_text("mine")
    assert cli.main(["plan", "--out", str(mine), "--quiet"] + force) == cli.EXIT_BAD
    err = capsys.readouterr().err
    assert "'notes.txt'" in err and "report.md" not in err


@pytest.mark.parametrize("json_arg", ["", " ", ".", "@out/plan.json", "@out/sub/x.json"])
def test_a_json_path_that_cannot_survive_is_refused_before_planning(workdir, capsys, monkeypatch, json_arg):
    monkeypatch.setattr(fs.planning, "plan", _never)
    out = workdir / "o"
    js = json_arg.replace("@out", str(out))
    assert cli.main(["plan", "--out", str(out), "--json", js, "--quiet"]) == cli.EXIT_BAD
    assert "--json" in capsys.readouterr().err


def test_a_sweep_never_writes_into_the_folder_of_its_own_spec(workdir, capsys, monkeypatch):
    monkeypatch.setattr(studies, "plan", _never)
    folder = workdir / "study"
    folder.mkdir()
    (folder / "sweep.toml").write_text('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 35.0]\n')
    args = ["sweep", str(folder / "sweep.toml"), "--out", str(folder), "--workers", "1", "--quiet"]
    for force in ([], ["--force"]):
        assert cli.main(args + force) == cli.EXIT_BAD
        assert "'sweep.toml'" in capsys.readouterr().err
    assert (folder / "sweep.toml").read_text().startswith("[[axis]]")
    with pytest.raises(fs.InvalidParameterError, match="out_dir is empty"):
        sweep.run_sweep(sweep.load_spec(folder / "sweep.toml"), "", workers=1)


def test_check_out_dir_accepts_new_empty_and_flexspace_folders(workdir):
    assert check_out_dir("plan-out") == os.path.abspath("plan-out")
    (workdir / "empty").mkdir()
    assert check_out_dir(str(workdir / "empty")) == str(workdir / "empty")
    (workdir / "old").mkdir()
    (workdir / "old" / "plan.json").write_text("{}")
    (workdir / "old" / ".tmp-x.json").write_text("")  # an interrupted atomic write
    mark(str(workdir / "old"), "plan", ["plan.json"])
    assert check_out_dir(str(workdir / "old")) == str(workdir / "old")
    os.symlink(os.getcwd(), workdir / "link")  # the cwd under another name
    with pytest.raises(fs.InvalidParameterError, match="current folder"):
        check_out_dir(str(workdir / "link"))
    with pytest.raises(fs.InvalidParameterError, match="not a folder"):
        check_out_dir("precious.txt")
    for junk in (None, 3, b"plan-out", "a\0b", ["plan-out"]):
        with pytest.raises(fs.InvalidParameterError, match="--out"):
            check_out_dir(junk)


# ---------------------------------------------------------- 2. Python-side caps

@pytest.mark.parametrize("axes, size", [
    (("num = 10000", "num = 10000"), "10,000 x 10,000 = 100,000,000"),
    (("num = 400", "num = 400"), "400 x 400 = 160,000"),
    (("num = 10000", "values = " + str([110.0 + k for k in range(11)])), "10,000 x 11 = 110,000"),
])
def test_a_huge_sweep_grid_is_refused_before_any_scenario_is_built(axes, size):
    text = (f'[[axis]]\nquantity = "maneuver.yf_deg[0]"\nstart = 25.0\nstop = 40.0\n{axes[0]}\n'
            f'[[axis]]\nquantity = "maneuver.yf_deg[1]"\n'
            + (axes[1] if axes[1].startswith("values") else f"start = 110.0\nstop = 155.0\n{axes[1]}") + "\n")
    t0 = time.perf_counter()
    with pytest.raises(fs.InvalidParameterError) as e:
        sweep.parse_spec(text)
    assert time.perf_counter() - t0 < 1.0
    msg = str(e.value)
    assert "axis[0].num x axis[1]" in msg and size in msg and f"{sweep.MAX_POINTS:,}" in msg


def test_a_huge_spec_made_in_python_is_refused_too():
    spec = sweep.parse_spec('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0]\n')
    big = sweep.Axis(spec.axes[0].quantity, tuple(np.linspace(20, 40, 1000)))
    huge = sweep.SweepSpec(spec.base, (big, sweep.Axis(sweep.quantity("maneuver.yf_deg[1]", spec.base), big.values)),
                           spec.options)
    t0 = time.perf_counter()
    with pytest.raises(fs.InvalidParameterError, match="1,000 x 1,000 = 1,000,000 points, more than the cap"):
        huge.points()
    assert time.perf_counter() - t0 < 1.0


def _limited(code: str, *args: str, mem_gib: int = 4, timeout: float = 120.0, cwd=None) -> subprocess.CompletedProcess:
    """Run ``code`` in a child python under an address-space limit."""
    pre = f"import resource\nresource.setrlimit(resource.RLIMIT_AS, ({mem_gib} << 30, {mem_gib} << 30))\n"
    return subprocess.run([sys.executable, "-c", pre + code, *args], capture_output=True, text=True,
                          timeout=timeout, env=_env(), cwd=cwd)


CLI = "import sys\nfrom flexspace_rs.cli import main\nsys.exit(main(sys.argv[1:]))\n"


def test_a_grid_past_its_cap_is_bad_input_before_any_allocation(tmp_path):
    r = _limited(CLI, "plan", "--spacing", "1e-9", "--out", str(tmp_path / "o"), "--quiet", "--no-figures", cwd=tmp_path)
    assert r.returncode == cli.EXIT_BAD, r.stderr
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr
    assert "bad input: spacing = 1e-09" in r.stderr and "100,000 samples" in r.stderr  # the argument, the size, the cap


def test_out_of_memory_is_bad_input_not_an_internal_error(tmp_path, monkeypatch, capsys):
    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr("flexspace_rs.planning.plan", exhausted)
    code = cli.main(["plan", "--inverse", "linear", "--family", "harmonic", "--size", "3", "--out", str(tmp_path / "o"),
                     "--quiet", "--no-figures"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD, err
    assert "out of memory" in err and "internal error" not in err and "--spacing" in err


def test_a_sweep_whose_configuration_fails_every_point_stops_with_exit_2(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 32.0, 34.0, 36.0]\n'
                    '[planner]\nspacing = 1e-9\n')
    for workers in ("1", "2"):
        out = tmp_path / f"o{workers}"
        r = _limited(CLI, "sweep", str(spec), "--out", str(out), "--workers", workers, "--quiet", cwd=tmp_path)
        assert r.returncode == cli.EXIT_BAD, r.stderr
        assert "would fail every point" in r.stderr and "Traceback" not in r.stderr
        rows = (out / "sweep.csv").read_text().splitlines()
        assert len(rows) == 1  # the header: no row says "error"


def test_a_sweep_stops_on_a_configuration_error_but_not_on_one_bad_point(tmp_path, monkeypatch):
    spec = sweep.parse_spec('[set]\n"planner.n_harmonics" = 1\n'
                            '[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0, 32.0, 34.0]\n')

    def out_of_memory(scenario, **kw):
        raise MemoryError

    monkeypatch.setattr(studies, "plan", out_of_memory)
    with pytest.raises(fs.InvalidParameterError, match="MemoryError.*would fail every point"):
        sweep.run_sweep(spec, str(tmp_path / "a"), workers=1)
    real = fs.planning.plan

    def first_only(scenario, **kw):  # one bad point among good ones is that point's row
        if scenario.yf[0] == spec.points()[0].scenario.yf[0]:
            raise fs.InvalidParameterError("this point only")
        return real(scenario, **kw)

    monkeypatch.setattr(studies, "plan", first_only)
    r = sweep.run_sweep(spec, str(tmp_path / "b"), workers=1)
    assert [f.status for f in r.finished.values()] == ["invalid", "optimal", "optimal"] and r.complete


# ---------------------------------------------------- 6. errors of the wrong type

@pytest.mark.parametrize("opt, values, name", [
    ("--pd", ["inf", "300"], "--pd KP"), ("--pd", ["400", "nan"], "--pd KD"), ("--pd", ["1e400", "1"], "--pd KP"),
    ("--check-pd", ["-1", "0"], "--check-pd KP"),
])
def test_cli_gains_are_checked_before_planning(tmp_path, capsys, monkeypatch, opt, values, name):
    monkeypatch.setattr(fs.planning, "plan", _never)
    assert cli.main(["plan", opt, *values, "--out", str(tmp_path / "o"), "--quiet"]) == cli.EXIT_BAD
    assert name in capsys.readouterr().err


@pytest.mark.parametrize("field", ["station_mass", "station_inertia", "zeta", "n_modes"])
@pytest.mark.parametrize("value", [HUGE, -HUGE, 10**400])
def test_huge_integers_are_invalid_parameters(field, value):
    with pytest.raises(fs.InvalidParameterError, match=field):
        fs.RobotParams(**{field: value})


@pytest.mark.parametrize("make", [
    lambda: fs.RobotParams(link_length=(HUGE, 5.0)),
    lambda: fs.Trajectory((0.0, 0.0), (1.0, 1.0), HUGE, np.array([[1.0, 1.0]])),
    lambda: fs.Trajectory((0.0, 0.0), (1.0, 1.0), 10.0, [[HUGE, 1.0]]),
    lambda: fs.Scenario.paper(W_q=HUGE),
    lambda: fs.Scenario.paper(eps_q=(HUGE, 1.0, 1.0, 1.0)),
    lambda: fs.Scenario.paper(n_harmonics=HUGE),
    lambda: fs.PlannerOptions(tf_max=HUGE),
    lambda: fs.PlannerOptions(max_evaluations=HUGE),
])
def test_huge_integers_anywhere_are_invalid_parameters(make):
    with pytest.raises(fs.InvalidParameterError):
        make()


@pytest.mark.parametrize("key", ["station_mass = 330.0", "W_q = 0.0", "eps_th0_deg = ", "family_size = 3", "y0_deg = ["])
def test_a_400_digit_number_in_toml_is_an_invalid_parameter(key, tmp_path, capsys):
    text = fs.Scenario.paper().to_toml()
    line = next(ln for ln in text.splitlines() if ln.startswith(key))
    big = "9" * 400
    new = re.sub(r"(= \[?)-?[0-9.e+-]+", lambda m: m.group(1) + big, line, count=1)
    with pytest.raises(fs.InvalidParameterError, match=key.split()[0]):
        fs.Scenario.from_toml(text.replace(line, new))
    path = tmp_path / "big.toml"
    path.write_text(text.replace(line, new))
    assert cli.main(["plan", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == cli.EXIT_BAD
    assert "internal error" not in capsys.readouterr().err


def test_a_400_digit_number_in_a_sweep_file_is_an_invalid_parameter():
    for text in ('[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [' + "9" * 400 + "]\n",
                 '[set]\n"weights.W_u" = ' + "9" * 400 + '\n[[axis]]\nquantity = "maneuver.yf_deg[0]"\nvalues = [30.0]\n',
                 '[[axis]]\nquantity = "maneuver.yf_deg[0]"\nstart = 1\nstop = ' + "9" * 400 + "\nnum = 2\n"):
        with pytest.raises(fs.InvalidParameterError):
            sweep.parse_spec(text)


@pytest.fixture
def no_planning(monkeypatch):
    calls = []

    def record(*a, **k):
        calls.append(a)
        raise AssertionError("planned before the arguments were checked")

    monkeypatch.setattr(studies, "plan_one", record)
    return calls


@pytest.mark.parametrize("kw, name", [
    (dict(chains="2", warm_start=True), "chains"), (dict(chains=0, warm_start=True), "chains"),
    (dict(chains=2.5, warm_start=True), "chains"), (dict(on_outcome=5), "on_outcome"),
    (dict(on_outcome="print"), "on_outcome"), (dict(progress=3), "progress"), (dict(warm_start="yes"), "warm_start"),
    (dict(seeds=7), "seeds"), (dict(seeds=np.array(0)), "seeds"), (dict(seeds=[1, 2]), "seeds"), (dict(options=5), "options"),
    (dict(options={"tf_max": 5}), "options"), (dict(inverse="exact"), "inverse"), (dict(workers="2"), "workers"),
    (dict(parents=[None, 0]), "parents is for warm_start=True"),
    (dict(parents=[None, 0], chains=2, warm_start=True), "chains or parents"),
    (dict(parents=[None], warm_start=True), "parents must have one entry per scenario"),
    (dict(parents=[None, 1], warm_start=True), r"parents\[1\] must be None or the index of an earlier"),
    (dict(parents=[0, None], warm_start=True), r"parents\[0\]"), (dict(parents=[None, True], warm_start=True), r"parents\[1\]"),
    (dict(parents=[None, 0.0], warm_start=True), r"parents\[1\]"), (dict(parents="ab", warm_start=True), "parents must be a list"),
])
def test_plan_many_refuses_options_of_the_wrong_type_up_front(kw, name, no_planning):
    s = fs.Scenario.paper(n_harmonics=1)
    with pytest.raises(fs.InvalidParameterError, match=name):
        fs.plan_many([s, s], **{"workers": 1, **kw})
    assert no_planning == []


@pytest.mark.parametrize("bad", [fs.Scenario.paper(), "paper", 5, None, {"a": 1}, [fs.Scenario.paper(), "x"]])
def test_plan_many_refuses_a_single_scenario_and_non_scenarios_clearly(bad, no_planning):
    with pytest.raises(fs.InvalidParameterError, match="scenario"):
        fs.plan_many(bad, workers=1)
    assert no_planning == []


@pytest.mark.parametrize("progress", [3, "yes", [print]])
def test_plan_refuses_a_progress_of_the_wrong_type_before_planning(progress, monkeypatch):
    monkeypatch.setattr(sys.modules["flexspace_rs.planning.plan"], "inverse_provider", _never)
    with pytest.raises(fs.InvalidParameterError, match="progress"):
        fs.plan(fs.Scenario.paper(), progress=progress)


# --------------------------------------------------------------- 7. interrupts

def _console_script(tmp_path) -> str:
    """A console script like the one pip writes for ``flexspace``."""
    path = tmp_path / "flexspace"
    path.write_text("import re\nimport sys\nfrom flexspace_rs.cli import main\nif __name__ == '__main__':\n"
                    "    sys.argv[0] = re.sub(r'(-script\\.pyw|\\.exe)?$', '', sys.argv[0])\n    sys.exit(main())\n")
    return str(path)


def _wait_until_importing_numpy(pid: int, timeout: float = 30.0) -> None:
    """Return once the child has numpy mapped: it is inside flexspace_rs's imports."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        try:
            with open(f"/proc/{pid}/maps") as f:
                if "numpy" in f.read():
                    return
        except OSError:
            return
        time.sleep(0.001)


def _sigint_default() -> None:
    """In the child before exec: SIGINT as a terminal gives it. A test run started
    in the background of a non-interactive shell inherits SIGINT ignored, and
    Python then installs no KeyboardInterrupt handler for the child to keep."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs /proc to see the child's imports")
@pytest.mark.parametrize("how", ["module", "script"])
def test_ctrl_c_early_exits_130_without_a_traceback(tmp_path, how):
    cmd = [sys.executable, "-m", "flexspace_rs"] if how == "module" else [sys.executable, _console_script(tmp_path)]
    for delay in (0.0, 0.02, 0.05, 0.1, 0.2, 0.4):
        p = subprocess.Popen(cmd + ["plan", "--out", str(tmp_path / "o"), "--quiet"], env=_env(), cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
        _wait_until_importing_numpy(p.pid)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
        assert p.returncode == 130, (delay, p.returncode, err)
        assert "Traceback" not in err and "KeyboardInterrupt" not in err and "interrupted" in err, (delay, err)


def test_importing_the_library_leaves_ctrl_c_alone():
    r = subprocess.run([sys.executable, "-c", "import signal, flexspace_rs\n"
                        "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler"],
                       env=_env(), capture_output=True, text=True, timeout=120, preexec_fn=_sigint_default)
    assert r.returncode == 0, r.stderr


# ----------------------------------------------------------- 8. small things

@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_output_folders_follow_the_umask(tmp_path, umask):
    scen = tmp_path / "n1.toml"
    fs.Scenario.paper(n_harmonics=1).save(scen)
    code = (f"import os\nos.umask({umask})\n" + CLI)
    r = subprocess.run([sys.executable, "-c", code, "plan", str(scen), "--out", str(tmp_path / "o"), "--quiet",
                        "--no-figures"], env=_env(), capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert os.stat(tmp_path / "o").st_mode & 0o777 == 0o777 & ~umask


@pytest.mark.parametrize("zeta", [1e4, 1e6, 1e9])
def test_an_over_damped_arm_is_told_to_lower_zeta(zeta):
    with pytest.raises(fs.NotHyperbolicError) as e:
        fs.plan(fs.Scenario.paper(robot=fs.RobotParams(zeta=zeta)))
    msg = str(e.value)
    assert "over-damped arm, zeta >> 1" in msg and "lower zeta" in msg


def test_an_undamped_tangent_arm_is_still_told_to_add_damping():
    with pytest.raises(fs.NotHyperbolicError, match="add damping or use the chord convention"):
        fs.plan(fs.Scenario.paper(robot=fs.RobotParams(root_convention="tangent", zeta=0.0)))


DOUBLED = re.compile(r"\b(the|a|an|to|of|is|in|and|at|or|be|for)\s+\1\b", re.IGNORECASE)


@pytest.mark.parametrize("linearize_at", ["midpoint", "start", "end", (0.1, 1.0)])
def test_infeasible_messages_have_no_doubled_words(linearize_at):
    s = fs.Scenario.paper(eps_v=(0.042, 0.015, 0.040), linearize_at=linearize_at)
    with pytest.raises(fs.InfeasibleError) as e:
        fs.plan(s)
    assert not DOUBLED.search(str(e.value)), str(e.value)
