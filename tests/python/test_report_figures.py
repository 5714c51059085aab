"""The report's figures drawn on two cores (report.figures.run_jobs): the same
files byte for byte as drawn one after the other, results in order, and a
failed figure's error raised in the caller."""

import os
import sys
import time

import pytest

import flexspace_rs as fs
from flexspace_rs import compare, report
from flexspace_rs.report import figures

on_linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="figures are drawn on a forked child on Linux only")
pytestmark = pytest.mark.usefixtures("no_hang")


@pytest.fixture(scope="module")
def study():
    return compare.study(fs.plan(fs.Scenario.paper()))


def _files(folder):
    return {f: (folder / f).read_bytes() for f in sorted(os.listdir(folder))}


def _pid_after(seconds):
    time.sleep(seconds)
    return os.getpid()


def _fail():
    raise ValueError("this figure's own error")


@on_linux
def test_the_report_drawn_on_two_cores_is_the_report_drawn_on_one_byte_for_byte(study, tmp_path, monkeypatch):
    def extra(d):
        return report.write_inverse_comparison(d, study, study)

    out = {}
    for mode, safe in (("one", False), ("two", True)):
        monkeypatch.setattr(figures, "fork_is_safe", lambda safe=safe: safe)
        (tmp_path / mode).mkdir()
        paths = report.write_report(str(tmp_path / mode), study, headline="head", extra=(extra,))
        out[mode] = ([os.path.relpath(p, tmp_path / mode) for p in paths], _files(tmp_path / mode))
    names, files = out["one"]
    assert names[:9] == [name for name, _ in report.FIGURES] + [name for name, _ in report.ROBOT_FIGURES][:1]
    assert names[-2:] == ["report.md", "linear_vs_nonlinear.png"] and len(names) == 12
    assert out["two"][0] == names and out["two"][1].keys() == files.keys()
    assert [f for f in files if out["two"][1][f] != files[f]] == []


@on_linux
def test_jobs_run_here_and_on_a_child_their_results_in_order(monkeypatch):
    monkeypatch.setattr(figures, "fork_is_safe", lambda: True)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    pids = figures.run_jobs([lambda: _pid_after(0.2)] * 6)
    assert len(pids) == 6 and os.getpid() in pids and len(set(pids)) == 2  # both took some
    assert figures.run_jobs([lambda k=k: k * k for k in range(7)]) == [k * k for k in range(7)]


def test_jobs_run_here_when_a_fork_is_not_safe(monkeypatch):
    monkeypatch.setattr(figures, "fork_is_safe", lambda: False)
    assert set(figures.run_jobs([lambda: _pid_after(0.0)] * 3)) == {os.getpid()}


@pytest.mark.parametrize("safe", [False, True])
def test_a_failed_figure_raises_its_error_here(tmp_path, monkeypatch, safe):
    monkeypatch.setattr(figures, "fork_is_safe", lambda: safe and sys.platform.startswith("linux"))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    later = tmp_path / "later"
    with pytest.raises(ValueError, match="this figure's own error"):
        figures.run_jobs([lambda: _pid_after(0.1), _fail, lambda: later.write_text("drawn")])
    assert later.exists() == safe  # on two cores the others are drawn first; alone it stops at the error
