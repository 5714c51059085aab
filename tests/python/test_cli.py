"""The ``flexspace`` command end to end: outputs, exit codes, messages."""

import json
import os
import subprocess
import sys

import pytest

from flexspace_rs.cli import EXIT_BAD, EXIT_OK, main
from flexspace_rs.output_folder import MARKER
from flexspace_rs.report import FIGURES, ROBOT_FIGURES
from flexspace_rs.scenario import Scenario


def test_scenario_paper_prints_the_paper_case(capsys):
    assert main(["scenario", "--paper"]) == EXIT_OK
    out = capsys.readouterr().out
    assert Scenario.from_toml(out) == Scenario.paper()


def test_scenario_checks_a_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    Scenario.paper(n_harmonics=4).save(path)
    assert main(["scenario", str(path)]) == EXIT_OK
    assert Scenario.from_toml(capsys.readouterr().out).n_harmonics == 4


def test_plan_end_to_end_writes_every_output(tmp_path, capsys):
    """The paper's method alone (the default plan is the nonlinear one beside it:
    tests/python/test_best_plan.py)."""
    out = tmp_path / "out"
    assert main(["plan", "--inverse", "linear", "--family", "harmonic", "--size", "3", "--out", str(out)]) == EXIT_OK
    cap = capsys.readouterr()
    assert "tf* = 12.0" in cap.out and "Table 2" in cap.out and "active constraint" in cap.out
    assert "[  bracket]" in cap.err  # progress on stderr
    names = sorted(os.listdir(out))
    assert names == sorted([f for f, _ in FIGURES + ROBOT_FIGURES] + ["plan.json", "report.md", MARKER])  # no temporary files
    for f, _ in FIGURES:
        with open(out / f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    d = json.loads((out / "plan.json").read_text())
    assert 11.9 <= d["plan"]["tf"] <= 12.5
    assert d["plan"]["verification"]["passed"] is True
    assert d["cycloid"]["violated"] and d["table2"]["stable_inversion"]["q_L2"] < d["table2"]["pd"]["q_L2"]
    assert set(d["nonlinear_check"]["simulated_margins"]) == {"q", "u", "v", "dv"}
    md = (out / "report.md").read_text()
    assert all(f"]({f})" in md for f, _ in FIGURES)


def test_plan_from_a_file_without_figures(tmp_path, capsys):
    scen = tmp_path / "n1.toml"
    Scenario.paper(n_harmonics=1).save(scen)
    js = tmp_path / "nums.json"
    out = tmp_path / "o"
    assert main(["plan", str(scen), "--out", str(out), "--json", str(js), "--no-figures", "--quiet"]) == EXIT_OK
    cap = capsys.readouterr()
    assert cap.err == ""
    assert json.loads(js.read_text())["scenario"]["n_harmonics"] == 1
    assert sorted(os.listdir(out)) == [MARKER, "report.md"]


def test_infeasible_scenario_exits_2_and_names_the_bound(tmp_path, capsys):
    scen = tmp_path / "tight.toml"
    Scenario.paper(eps_v=(0.042, 0.015, 0.040)).save(scen)
    assert main(["plan", str(scen), "--out", str(tmp_path / "o"), "--no-figures"]) == EXIT_BAD
    err = capsys.readouterr().err
    assert "infeasible scenario" in err and "eps_v[2] (station th0)" in err and "momentum" in err
    assert "Traceback" not in err


def test_non_hyperbolic_zero_dynamics_exit_2(tmp_path, capsys):
    import flexspace_rs as fs

    scen = tmp_path / "tangent.toml"
    Scenario.paper(robot=fs.RobotParams(root_convention="tangent", zeta=0.0)).save(scen)
    assert main(["plan", str(scen), "--out", str(tmp_path / "o"), "--no-figures"]) == EXIT_BAD
    err = capsys.readouterr().err
    assert "cannot be planned by stable inversion" in err and "not hyperbolic" in err


@pytest.mark.parametrize(
    "argv, words",
    [
        (["plan", "missing.toml"], "cannot read scenario file"),
        (["plan", "--harmonics", "0"], "n_harmonics must be an integer in 1..12"),
        (["plan", "--spacing", "-1"], "spacing must be > 0"),
        (["scenario", "missing.toml"], "cannot read scenario file"),
    ],
)
def test_bad_input_exits_2(argv, words, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == EXIT_BAD
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_bad_key_in_a_file_exits_2(tmp_path, capsys):
    scen = tmp_path / "bad.toml"
    scen.write_text(Scenario.paper().to_toml().replace("W_u = 0.0", "W_uu = 0.0"))
    assert main(["plan", str(scen), "--out", str(tmp_path)]) == EXIT_BAD
    assert "unknown key weights.W_uu" in capsys.readouterr().err


def test_help_teaches(capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for words in ("examples:", "units:", "exit codes:", "flexspace scenario --paper", "degrees"):
        assert words in out


def test_python_dash_m_runs_the_cli():
    r = subprocess.run([sys.executable, "-m", "flexspace_rs", "scenario", "--paper"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "[bounds]" in r.stdout
    r = subprocess.run([sys.executable, "-m", "flexspace_rs", "plan", "--harmonics", "99"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
