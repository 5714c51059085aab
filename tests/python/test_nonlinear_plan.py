"""Plans that hold on the nonlinear robot: the planner on the nonlinear stable
inverse, against the paper's (linear) plan flown on the same robot."""

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import compare
from flexspace_rs.planning import PlannerOptions, plan


@pytest.fixture(scope="module")
def plans():
    sc = fs.Scenario.paper()
    linear = plan(sc)
    nonlinear = plan(sc, inverse="nonlinear", options=PlannerOptions(tf_guess=linear.tf), initial_coeffs=linear.coeffs)
    return linear, nonlinear


def test_the_nonlinear_plan_holds_every_bound_on_the_nonlinear_robot(plans):
    _, nl = plans
    assert nl.status == "optimal" and nl.verification.passed
    assert nl.inverse.method == "nonlinear"
    assert nl.active.ratio == pytest.approx(1.0, abs=1e-3)
    check = compare.nonlinear_check(nl)
    # Flown open loop, the robot does what the plan promises: the replay error is
    # ~1e-6 of eps_q, so every simulated peak equals the planned one to 1e-4.
    assert check.q_deviation < 1e-4
    assert np.abs(check.tip_error).max() < 1e-5
    for g in ("q", "u", "v", "dv"):
        np.testing.assert_allclose(check.simulated[g], check.planned[g], atol=1e-4)
        assert check.simulated[g].max() <= 1.0 + 1e-4, g


def test_the_paper_plan_breaks_its_bounds_on_the_nonlinear_robot(plans):
    lin, nl = plans
    check = compare.nonlinear_check(lin)
    # Not marginal: the q11 peak flown is more than 1.5 times its bound.
    assert check.simulated["q"][0] > 1.5
    assert check.q_deviation > 1.0
    # On the nonlinear inverse, the linear plan's coefficients break q11 too.
    from flexspace_rs.planning.nonlinear_provider import NonlinearInverse

    prov = NonlinearInverse(lin.scenario, lin.tf)
    t = np.linspace(*prov.horizon, 3001)
    q = prov.signals(lin.coeffs, t, groups=("q",)).values["q"]
    assert np.abs(q[:, 0]).max() / 0.06 > 1.5
    # What the linearization hides: the true minimum time of the family is longer.
    assert nl.tf > lin.tf + 0.3


def test_cli_offers_the_inverse_switch(capsys):
    from flexspace_rs.cli import main

    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    assert "--inverse {linear,nonlinear,both}" in capsys.readouterr().out
