"""The fastest plan the robot can fly, from a cold call and from the main
command: nonlinear spline plans of 10, 20 and 40 splines per tip angle, each
flown open loop on the simulated nonlinear robot, tf* non-increasing in the
size, and `flexspace plan`'s default next to the paper's method.

Inherently long (minutes): every plan is a full nonlinear tf search."""

import json
import os

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs.cli import EXIT_OK, main
from flexspace_rs.compare import nonlinear_check

#: Flown open loop, the replay of a nonlinear plan is exact to ~1e-6 of its bounds.
FLIGHT_TOL = 1e-4


@pytest.fixture(scope="module")
def cold():
    """tf* -> plan of the cold nonlinear calls (10 and 20 splines)."""
    return {n: fs.plan(fs.Scenario.paper(family="spline", n_harmonics=n), inverse="nonlinear") for n in (10, 20)}


@pytest.fixture(scope="module")
def cli40(tmp_path_factory):
    """`flexspace plan --family spline --size 40 --inverse nonlinear`: its exit code and plan.json."""
    out = tmp_path_factory.mktemp("cli40") / "o"
    code = main(["plan", "--family", "spline", "--size", "40", "--inverse", "nonlinear", "--out", str(out),
                 "--no-figures", "--quiet"])
    return code, json.loads((out / "plan.json").read_text())


def _assert_flown_within_bounds(p):
    check = nonlinear_check(p)
    for g in ("q", "u", "v", "dv"):
        assert check.simulated[g].max() <= 1.0 + FLIGHT_TOL, g
        np.testing.assert_allclose(check.simulated[g], check.planned[g], atol=FLIGHT_TOL)


@pytest.mark.parametrize("n", [10, 20])
def test_cold_nonlinear_spline_plans_hold_on_the_nonlinear_robot(cold, n):
    p = cold[n]
    assert p.inverse.method == "nonlinear" and p.verification.passed and p.status == "optimal"
    assert p.active.ratio == pytest.approx(1.0, abs=1e-3)
    assert all(e.status != "iteration_limit" for e in p.history)  # every loop stopped on a measured criterion
    _assert_flown_within_bounds(p)


def test_the_cold_20_spline_plan_keeps_its_tf(cold):
    # Pinned before the tangents became one banded solve (exact to rounding
    # where GMRES stopped at 1e-8): the plan must not move.
    assert cold[20].tf == pytest.approx(9.7634, abs=1e-4)


def test_tf_does_not_increase_with_the_size_and_40_splines_reach_the_continuation(cold, cli40):
    code, d = cli40
    assert code == EXIT_OK
    tf10, tf20, tf40 = cold[10].tf, cold[20].tf, d["plan"]["tf"]
    print(f"\ncold nonlinear spline plans: tf*(10) = {tf10:.4f}, tf*(20) = {tf20:.4f}, tf*(40) = {tf40:.4f} s")
    assert tf40 <= tf20 <= tf10
    assert tf40 <= 9.64  # the continuation of sizes 10..40 reached 9.622 s
    assert d["plan"]["verification"]["passed"] is True
    flown = d["nonlinear_check"]["simulated_margins"]  # 1 - peak / bound, flown open loop
    assert min(min(v) for v in flown.values()) >= -FLIGHT_TOL


def test_the_default_plan_is_the_fastest_flyable_next_to_the_papers(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["plan", "--out", str(out), "--no-figures", "--quiet", "--budget", "1"]) == EXIT_OK
    text = capsys.readouterr().out
    first = text.splitlines()[:6]
    assert first[0].startswith("Fastest plan that holds on the nonlinear robot: 10 quintic B-splines")
    assert any("flown open loop on the simulated nonlinear robot" in ln and "holds every bound" in ln for ln in first)
    paper = next(ln for ln in first if ln.startswith("The paper's method (3 harmonics, linear inverse)"))
    assert "tf* = 12.05" in paper and "breaks q11" in paper
    d = json.loads((out / "plan.json").read_text())
    p = json.loads((out / "plan_paper.json").read_text())
    assert d["plan"]["tf"] < p["plan"]["tf"] - 1.0
    md = (out / "report.md").read_text()
    assert md.index("Fastest plan that holds") < md.index("Plan: n = 10 quintic B-splines")
    # `flexspace show` of the main job's plan file rebuilds the same report: headline, both plans, every number.
    again = tmp_path / "again"
    assert main(["show", str(out / "plan.json"), "--out", str(again), "--no-figures", "--quiet"]) == EXIT_OK
    assert capsys.readouterr().out == text
    assert sorted(os.listdir(again)) == sorted(os.listdir(out))
    assert (again / "report.md").read_text() == md
    for name in ("plan.json", "plan_paper.json"):
        a, b = (json.loads((folder / name).read_text()) for folder in (out, again))
        a.pop("comparisons_wall_time"), b.pop("comparisons_wall_time")
        assert a == b, name


def test_the_default_budget_keeps_the_default_jobs_answer_off_its_edge():
    """The default job plans the same sizes on any minute of this machine: the
    step times measured at rest (10, 15, 25, 45 splines: 2.45, 4.7, 7.9, 28.9 s
    on 2026-12-23, each warm from the last), on a fast minute (1.94, 3.48,
    5.97, 20.05 s, 2026-12-23 22:35) and 1.5x slower than rest all start the
    45-spline step with 20 s of the budget to spare (the former 40 s budget
    started it on the fast minute and not at rest: the answer, 9.6122 or
    9.6864 s, went with the minute); twice as slow as rest stops at 25. The
    estimate does not understate the step, so a step it lets start fits; the
    CLI's default is the library's."""
    from types import SimpleNamespace

    from flexspace_rs.cli.plan import _BEST_BUDGET
    from flexspace_rs.planning.continuation import BEST_BUDGET, _next_cost

    assert _BEST_BUDGET == BEST_BUDGET

    def decision_at_25(times):  # elapsed after 25 splines + the 45-spline step's estimate [s]
        return sum(times[:3]) + _next_cost(SimpleNamespace(size=25, wall_time=times[2]), 45)

    rest, fast = (2.45, 4.7, 7.9), (1.94, 3.48, 5.97)
    for times in (rest, fast, tuple(1.5 * t for t in rest)):
        assert sum(times[:2]) + _next_cost(SimpleNamespace(size=15, wall_time=times[1]), 25) < BEST_BUDGET - 20.0
        assert decision_at_25(times) < BEST_BUDGET - 20.0, times
    assert decision_at_25(tuple(2.1 * t for t in rest)) > BEST_BUDGET
    assert 28.9 <= _next_cost(SimpleNamespace(size=25, wall_time=7.9), 45) <= 1.25 * 28.9  # not under, not far over
    assert 20.05 <= _next_cost(SimpleNamespace(size=25, wall_time=5.97), 45) <= 1.25 * 20.05
