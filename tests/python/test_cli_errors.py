"""The CLI's failure modes (issue 6): bad input gives a message and exit code
2, never a traceback; outputs are written atomically; an interrupted run
leaves no half-written file; an existing output folder is not clobbered."""

import json
import os
import subprocess
import sys

import pytest

import flexspace_rs as fs
from flexspace_rs import report
from flexspace_rs.cli import EXIT_BAD, EXIT_OK, main
from flexspace_rs.scenario import Scenario, write_text_atomic
from flexspace_rs.output_folder import MARKER, mark

INTERRUPTED = 130


def _toml(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _paper_toml():
    return Scenario.paper().to_toml()


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda t: t + "\n[[[broken", "scenario"),  # not TOML at all
        (lambda t: t.replace("link_EI = [120.0, 120.0]", "link_EI = [nan, 120.0]"), "link_EI must be finite"),
        (lambda t: t.replace("link_EI = [120.0, 120.0]", "link_EI = [1e300, 120.0]"), "modal stiffness"),
        (lambda t: t.replace("link_EI = [120.0, 120.0]", "link_EI = [-1.0, 120.0]"), "link_EI[0] must be > 0"),
        (lambda t: t.replace("link_EI = [120.0, 120.0]", 'link_EI = ["stiff", 120.0]'), "link_EI"),
        (lambda t: t.replace("n_modes = 2", "n_modes = 2.5"), "n_modes"),
        (lambda t: t.replace('root_convention = "chord"', 'root_convention = "elbow"'), "root_convention"),
    ],
)
def test_a_bad_scenario_file_exits_2_with_a_message(tmp_path, capsys, edit, words):
    text = _paper_toml()
    changed = edit(text)
    assert changed != text, "the edit did not apply: the TOML layout changed"
    path = _toml(tmp_path, changed)
    out = tmp_path / "o"
    assert main(["plan", path, "--out", str(out), "--no-figures", "--quiet"]) == EXIT_BAD
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err, err
    assert not out.exists() or os.listdir(out) == []


@pytest.mark.parametrize(
    "argv, words",
    [
        (["plan", "--size", "0"], "must be an integer"),
        (["plan", "--family", "spline", "--size", "3"], "must be an integer in 7.."),
        (["plan", "--spacing", "nan"], "spacing must be finite"),
        (["plan", "--harmonics", "3", "--size", "4"], "disagree"),
    ],
)
def test_bad_options_exit_2_with_a_message(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(argv + ["--no-figures", "--quiet"]) == EXIT_BAD
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err, err


def test_unparsable_arguments_exit_2_with_the_usage(capsys):
    for argv in (["plan", "--no-such-option"], ["plan", "--harmonics", "three"], ["frobnicate"], []):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "usage:" in err and "Traceback" not in err


def test_an_output_path_that_is_a_file_exits_2(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    assert main(["plan", "--out", str(blocker), "--no-figures", "--quiet"]) == EXIT_BAD
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err
    assert blocker.read_text() == "not a folder"


def test_the_installed_command_never_shows_a_traceback(tmp_path):
    bad = _toml(tmp_path, _paper_toml().replace("zeta = 0.01", "zeta = -1.0"))
    r = subprocess.run([sys.executable, "-m", "flexspace_rs", "plan", bad, "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_BAD and "zeta must be >= 0" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------- atomic writes

def test_atomic_write_leaves_the_old_file_and_no_temporary_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "plan.json"
    target.write_text("old, complete")

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(target, "new")
    assert target.read_text() == "old, complete"
    assert sorted(os.listdir(tmp_path)) == ["plan.json"]  # no .tmp- left behind


def test_an_interrupted_json_dump_writes_nothing(tmp_path, monkeypatch):
    class Half:
        def to_dict(self):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        report.write_json(str(tmp_path / "plan.json"), Half())
    assert os.listdir(tmp_path) == []


# -------------------------------------------------------------- interrupted runs

def _interrupt(*a, **k):
    raise KeyboardInterrupt


def test_an_interrupted_plan_exits_130_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(fs.planning, "plan", _interrupt)
    out = tmp_path / "o"
    assert main(["plan", "--out", str(out), "--no-figures"]) == INTERRUPTED
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() or os.listdir(out) == []


def _import_cut_short(*a, **k):
    # What an extension module does when a SIGINT cuts its import short (scipy's pybind11 ones, which the
    # first plan's search imports): the KeyboardInterrupt re-raised as ImportError("initialization failed").
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as e:
        raise ImportError("initialization failed") from e


def test_ctrl_c_inside_an_extensions_import_exits_130_not_as_an_internal_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(fs.planning, "plan", _import_cut_short)
    out = tmp_path / "o"
    assert main(["plan", "--out", str(out), "--no-figures"]) == INTERRUPTED
    err = capsys.readouterr().err
    assert "interrupted" in err and "internal error" not in err
    assert not out.exists() or os.listdir(out) == []
    # An ImportError of its own is still an internal error.
    monkeypatch.setattr(fs.planning, "plan", lambda *a, **k: (_ for _ in ()).throw(ImportError("no module named x")))
    assert main(["plan", "--out", str(out), "--no-figures"]) != INTERRUPTED
    assert "internal error (ImportError)" in capsys.readouterr().err


def test_an_interrupted_plan_leaves_a_previous_run_untouched(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    out.mkdir()
    (out / "plan.json").write_text('{"previous": true}')
    mark(str(out), "plan", ["plan.json"])  # a previous run's folder
    monkeypatch.setattr(fs.planning, "plan", _interrupt)
    assert main(["plan", "--out", str(out), "--no-figures", "--quiet", "--force"]) == INTERRUPTED
    assert json.loads((out / "plan.json").read_text()) == {"previous": True}
    assert sorted(os.listdir(out)) == [MARKER, "plan.json"]
    assert sorted(os.listdir(tmp_path)) == ["o"]  # no staging folder left behind


@pytest.fixture(scope="module")
def quick_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scen") / "n1.toml"
    Scenario.paper(n_harmonics=1).save(path)
    return str(path)


def test_an_interruption_between_outputs_leaves_no_temporary_file(tmp_path, capsys, monkeypatch, quick_scenario):
    monkeypatch.setattr(report, "write_report", _interrupt)
    out = tmp_path / "o"
    assert main(["plan", quick_scenario, "--out", str(out), "--no-figures", "--quiet"]) == INTERRUPTED
    names = os.listdir(out) if out.exists() else []
    assert not [n for n in names if n.startswith(".tmp-")], names
    assert not [n for n in os.listdir(tmp_path) if ".partial-" in n]
    for n in names:  # whatever is there is whole
        if n.endswith(".json"):
            json.loads((out / n).read_text())


def test_an_interruption_between_outputs_never_mixes_two_runs(tmp_path, capsys, monkeypatch, quick_scenario):
    out = tmp_path / "o"
    out.mkdir()
    (out / "report.md").write_text("# report of a previous run\n")
    (out / "plan.json").write_text('{"previous": true}')
    mark(str(out), "plan", ["report.md", "plan.json"])  # a previous run's folder
    monkeypatch.setattr(report, "write_report", _interrupt)
    assert main(["plan", quick_scenario, "--out", str(out), "--no-figures", "--quiet", "--force"]) == INTERRUPTED
    old = json.loads((out / "plan.json").read_text()) == {"previous": True}
    assert old, "plan.json is the new run's while report.md is the previous run's"


def test_an_existing_output_folder_is_not_clobbered_without_force(tmp_path, capsys, quick_scenario):
    out = tmp_path / "o"
    assert main(["plan", quick_scenario, "--out", str(out), "--no-figures", "--quiet"]) == EXIT_OK
    first = (out / "report.md").read_text()
    code = main(["plan", quick_scenario, "--out", str(out), "--no-figures", "--quiet"])
    assert code == EXIT_BAD and "--force" in capsys.readouterr().err
    assert (out / "report.md").read_text() == first
    assert main(["plan", quick_scenario, "--out", str(out), "--no-figures", "--quiet", "--force"]) == EXIT_OK
