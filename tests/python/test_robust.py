"""Issue 15: uncertainty in the scenario, Monte Carlo flights and the
tracking controller (the robust plans' 200-model verdict is in scripts/)."""

import json
import math
import re

import numpy as np
import pytest
import scipy.linalg

import flexspace_rs as fs
from flexspace_rs.compare import flight_reference, nonlinear_check
from flexspace_rs.flights import fly
from flexspace_rs.tracking import TrackingController, linearization, measured_index, riccati_sweep, tracking_controller
from flexspace_rs.uncertainty import Uncertainty

TARGET = Uncertainty(EI=0.1, tip_mass=0.1, zeta=(0.0, 0.02), truth_modes=3)


@pytest.fixture(scope="module")
def linear_plan():
    return fs.plan(fs.Scenario.paper())


@pytest.fixture(scope="module")
def controller(linear_plan):
    return tracking_controller(linear_plan)


# ------------------------------------------------------------ uncertainty


def test_samples_are_reproducible_and_inside_the_set():
    a, b = TARGET.sample(16, seed=3), TARGET.sample(16, seed=3)
    assert a == b
    assert TARGET.sample(4, seed=3) == a[:4]  # model i does not depend on n
    assert TARGET.sample(16, seed=4) != a
    nominal = fs.RobotParams()
    for p in a:
        assert p.n_modes == 3
        assert 0.0 <= p.zeta <= 0.02
        for k in range(2):
            assert abs(p.link_EI[k] / nominal.link_EI[k] - 1) <= 0.1
            assert abs(p.tip_mass[k] / nominal.tip_mass[k] - 1) <= 0.1
            assert p.link_density[k] == nominal.link_density[k]
    ratios = np.array([p.link_EI[0] / 120.0 for p in TARGET.sample(400, seed=0)])
    assert ratios.min() < 0.92 and ratios.max() > 1.08  # the whole range is drawn


def test_uncertainty_in_the_scenario_and_its_toml():
    s = fs.Scenario.paper(uncertainty=TARGET)
    text = s.to_toml()
    assert "[uncertainty]" in text and "truth_modes = 3" in text
    assert fs.Scenario.from_toml(text) == s
    assert "[uncertainty]" not in fs.Scenario.paper().to_toml()
    assert fs.Scenario.from_toml(fs.Scenario.paper().to_toml()).uncertainty is None
    from flexspace_rs.scenario import KEYS

    assert {k.key for k in KEYS if k.table == "uncertainty"} == set(TARGET.to_dict())


@pytest.mark.parametrize("kw, name", [
    (dict(EI=-0.1), "EI"), (dict(tip_mass=math.nan), "tip_mass"), (dict(density=1.0), "density"),
    (dict(zeta=(0.02, 0.0)), "zeta"), (dict(zeta=(-0.01, 0.02)), "zeta[0]"), (dict(truth_modes=0), "truth_modes"),
    (dict(torque_margin=-0.5), "torque_margin"),
])
def test_bad_ranges_are_refused_by_name(kw, name):
    with pytest.raises(fs.InvalidParameterError, match="^" + re.escape(name) + " "):
        Uncertainty(**kw)


def test_truth_with_fewer_modes_and_zero_samples_are_refused():
    with pytest.raises(fs.InvalidParameterError, match="truth_modes"):
        fs.Scenario.paper(robot=fs.RobotParams(n_modes=3), eps_q=(0.06,) * 6, uncertainty=Uncertainty(truth_modes=2))
    with pytest.raises(fs.InvalidParameterError, match="^n must"):
        TARGET.sample(0, seed=1)
    with pytest.raises(fs.InvalidParameterError, match="^seed"):
        TARGET.sample(3, seed=-1)
    bad = fs.Scenario.paper(uncertainty=TARGET).to_toml().replace("EI = 0.1", "EI = -0.1")
    with pytest.raises(fs.InvalidParameterError, match="uncertainty.EI"):
        fs.Scenario.from_toml(bad)


# ------------------------------------------------------------- LQR gains


def test_riccati_sweep_tends_to_the_algebraic_riccati_solution():
    # A time-invariant case (constant linearization) over a long horizon: the
    # gain at the start is the infinite-horizon LQR gain of the CARE.
    rng = np.random.default_rng(7)
    n = 6
    A = rng.normal(size=(n, n)) - 0.5 * np.eye(n)
    B = rng.normal(size=(n, 2))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag([0.3, 2.0])
    t = np.linspace(0.0, 30.0, 3001)
    K = riccati_sweep(t, np.repeat(A[None], t.size, 0), np.repeat(B[None], t.size, 0), Q, R, np.zeros((n, n)))
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K_are = np.linalg.solve(R, B.T @ P)
    assert np.abs(K[0] - K_are).max() < 1e-8 * np.abs(K_are).max()
    assert np.abs(K[-1]).max() == 0.0  # P(t_end) = Qf = 0
    assert np.all(np.linalg.eigvals(A - B @ K[0]).real < 0)


def test_linearization_input_matrix_is_exact(linear_plan):
    robot = fs.Robot(linear_plan.scenario.robot)
    ref = flight_reference(linear_plan)
    i = ref.t.size // 3
    A, B = linearization(robot, ref.psi[i], ref.dpsi[i], ref.u[i])
    nd = robot.n_dof
    for k in range(2):  # psi'' is affine in u: a unit torque step is exact
        e = np.eye(2)[k]
        step = robot.accelerations(ref.psi[i], ref.dpsi[i], ref.u[i] + e) - robot.accelerations(ref.psi[i], ref.dpsi[i], ref.u[i])
        assert np.allclose(B[nd:, k], step, rtol=1e-9, atol=1e-12)
    # A against a wider central difference (second-order: the two agree to h^2).
    j = 5  # q11
    h = 1e-4
    e = np.zeros(nd)
    e[j] = h
    wide = (robot.accelerations(ref.psi[i] + e, ref.dpsi[i], ref.u[i]) - robot.accelerations(ref.psi[i] - e, ref.dpsi[i], ref.u[i])) / (2 * h)
    assert np.allclose(A[nd:, j], wide, rtol=1e-5, atol=1e-6)


# ------------------------------------------------------ the closed loop


def test_feedback_is_zero_on_its_reference(linear_plan, controller):
    # Track the open-loop flight itself: the feedback is zero on it, so the
    # closed loop reproduces the open loop to the integrator's accuracy.
    robot = fs.Robot(linear_plan.scenario.robot)
    c = controller
    open_loop = robot.simulate(c.t, c.x_ref[0, :robot.n_dof], c.x_ref[0, robot.n_dof:], controller=c.feedforward, rtol=1e-10, atol=1e-12)
    on_flight = TrackingController(c.t, c.u_ref, np.hstack([open_loop.psi, open_loop.dpsi]), c.gains, c.planned, c.truth_modes,
                                   c.breaks)
    closed = robot.simulate(c.t, open_loop.psi[0], open_loop.dpsi[0], controller=on_flight, rtol=1e-10, atol=1e-12)
    scale = np.abs(open_loop.psi).max(axis=0) + 1e-3
    assert (np.abs(closed.psi - open_loop.psi).max(axis=0) / scale).max() < 1e-6
    assert np.abs(closed.u - open_loop.u).max() < 1e-4 * np.abs(open_loop.u).max()


def test_feedback_pulls_a_wrong_model_back_to_the_plan(linear_plan, controller):
    truth = linear_plan.scenario.robot.replace(link_EI=(108.0, 108.0), n_modes=3)
    robot = fs.Robot(truth)
    index = measured_index(linear_plan.scenario.robot, 3).astype(int)
    y0 = np.zeros(2 * robot.n_dof)
    y0[index] = controller.x_ref[0]
    runs = {}
    for name, law in (("open", controller.feedforward), ("closed", controller.on(truth))):
        sim = robot.simulate(controller.t, y0[:robot.n_dof], y0[robot.n_dof:], controller=law)
        runs[name] = np.abs(np.hstack([sim.psi, sim.dpsi])[:, index] - controller.x_ref)[:, 5:9].max()  # q of the planning model
    assert runs["closed"] < 0.5 * runs["open"], runs
    with pytest.raises(fs.InvalidParameterError, match="at least"):
        controller.on(truth.replace(n_modes=1))


# ------------------------------------------------------------ flights


def test_flights_are_reproducible_and_match_the_single_check(linear_plan, controller):
    robots = TARGET.sample(4, seed=11)
    a = fly(linear_plan, robots, controller)
    b = fly(linear_plan, TARGET.sample(4, seed=11), controller)
    assert np.array_equal(a.worst, b.worst)
    assert a.violations == int(np.sum(a.worst > 1))
    # The nominal model open loop is nonlinear_check's flight (rk45 at its rtol).
    nominal = fly(linear_plan, [linear_plan.scenario.robot], rtol=1e-8).flights[0]
    check = nonlinear_check(linear_plan)
    for g, v in check.simulated.items():
        assert np.allclose(nominal.peaks[g], v, rtol=1e-9), g
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        c = fly(linear_plan, robots, controller, executor=pool)
    assert np.array_equal(a.worst, c.worst)


def test_fly_refuses_bad_input(linear_plan):
    with pytest.raises(fs.InvalidParameterError, match="robots"):
        fly(linear_plan, [])
    with pytest.raises(fs.InvalidParameterError, match=r"robots\[0\]"):
        fly(linear_plan, [1.0])
    with pytest.raises(fs.InvalidParameterError, match="at least"):
        fly(linear_plan, [fs.RobotParams(n_modes=1)])
    with pytest.raises(fs.InvalidParameterError, match="plan"):
        fly("plan.json", [fs.RobotParams()])
    with pytest.raises(fs.InvalidParameterError, match="controller"):
        fly(linear_plan, [fs.RobotParams()], controller="lqr")


# ---------------------------------------------------------------- the CLI


def test_fly_command_is_reproducible_and_refuses_zero_samples(tmp_path, capsys):
    import json

    from flexspace_rs.cli import EXIT_BAD, EXIT_OK, main

    assert main(["plan", "--out", str(tmp_path / "p"), "--no-figures", "--quiet"]) == EXIT_OK
    plan_file = str(tmp_path / "p" / "plan.json")
    docs = []
    for k, extra in enumerate(([], ["--no-figures"], ["--no-figures", "--feedback", "lqr"])):
        out = tmp_path / f"fly{k}"
        assert main(["fly", plan_file, "--samples", "3", "--seed", "5", "--out", str(out), "--quiet", *extra]) == EXIT_OK
        docs.append(json.loads((out / "flights.json").read_text()))
    assert (tmp_path / "fly0" / "flights.png").stat().st_size > 0
    assert docs[0]["samples"] == 3 and docs[0]["worst"] == docs[1]["worst"]  # the same seed, the same flights
    assert docs[2]["feedback"] == "TrackingController" and docs[2]["worst"] != docs[0]["worst"]
    capsys.readouterr()
    assert main(["fly", plan_file, "--samples", "0", "--out", str(tmp_path / "x"), "--quiet"]) == EXIT_BAD
    assert "--samples" in capsys.readouterr().err
    assert main(["fly", plan_file, "--EI", "-0.1", "--out", str(tmp_path / "y"), "--quiet"]) == EXIT_BAD
    assert "EI" in capsys.readouterr().err


# ------------------------------------------------------------ robust plans


def test_a_robust_plan_holds_on_a_held_out_sample():
    # Kept small: link EI +-5% with 3 modes per link in the truth, 8 tuning
    # models, a coarse tf tolerance; the 200-model verdict of issue 15's set is
    # scripts/robust_verdict.py. (With the linear inverse the loop does not
    # converge: its open-loop flight is too far off the plan.)
    from flexspace_rs.robustness import robust_plan

    unc = Uncertainty(EI=0.05, truth_modes=3)
    sc = fs.Scenario.paper(uncertainty=unc)
    p = robust_plan(sc, samples=8, seed=1, max_iterations=3, inverse="nonlinear", options=fs.PlannerOptions(tf_tol=0.02))
    assert isinstance(p, fs.RobustPlan) and p.robustness.scenario == sc and p.scenario.uncertainty is None
    assert p.robustness.converged and p.tf >= p.robustness.nominal_tf
    held_out = unc.sample(8, seed=2)
    flights = fly(p, held_out, tracking_controller(p))
    assert flights.bounds["q"].tolist() == list(sc.eps_q)  # measured against the original bounds
    assert flights.violations == 0, (flights.verdict(), p.robustness.summary(p.tf))
    text = p.robustness.summary(p.tf)
    assert "EI +-5%" in text and "LQR" in text and "8 models, 0 violating" in text


def test_plan_dispatches_a_scenario_with_an_uncertainty(monkeypatch):
    from flexspace_rs.planning import plan_module

    seen = []
    monkeypatch.setattr(plan_module, "ROBUST_PLANNER", lambda sc, **kw: seen.append((sc, kw)) or "robust")
    sc = fs.Scenario.paper(uncertainty=TARGET)
    assert fs.plan(sc, inverse="nonlinear") == "robust"
    assert seen[0][0] is sc and seen[0][1]["inverse"] == "nonlinear"


# ----------------------------------------- step (b): corner models as constraints


@pytest.fixture(scope="module")
def nonlinear_plan():
    return fs.plan(fs.Scenario.paper(), inverse="nonlinear", options=fs.PlannerOptions(tf_tol=0.01))


def test_corner_models_are_the_vertices_of_the_box():
    from flexspace_rs.robustness import corner_models

    nominal = fs.RobotParams()
    corners = corner_models(TARGET, nominal)
    assert len(corners) == 2 ** 4 * 2  # EI and tip mass of each link at both ends, both zetas
    assert len(set(corners)) == len(corners)
    for p in corners:
        assert p.n_modes == 3 and p.zeta in (0.0, 0.02)
        for k in range(2):
            assert math.isclose(abs(p.link_EI[k] / nominal.link_EI[k] - 1), 0.1)
            assert math.isclose(abs(p.tip_mass[k] / nominal.tip_mass[k] - 1), 0.1)
    tied = corner_models(Uncertainty(EI=0.1, tip_mass=0.1, density=0.1, hub_inertia=0.1), nominal)
    assert len(tied) == 2 ** 4 and all(p.link_EI[0] == p.link_EI[1] for p in tied)  # past MAX_VERTICES: links together


def test_corner_constraints_enter_the_subproblems(nonlinear_plan):
    # Two corner models flown closed loop on the nominal plan break its bounds;
    # planned again with their peaks as constraints (offsets held, nominal
    # tangent), the planner's model of their peaks respects the bounds, and the
    # corners flown on the new plan agree with that model to the linearization's
    # accuracy, so they hold (almost) every bound.
    from flexspace_rs.planning.components import Components
    from flexspace_rs.planning.fixed_tf import FixedTf
    from flexspace_rs.planning.grid import DEFAULT_SPACING
    from flexspace_rs.planning.provider import inverse_provider
    from flexspace_rs.planning.scp import LoopOptions
    from flexspace_rs.robustness import CornerOffsets

    p = nonlinear_plan
    sc = p.scenario
    corners = [sc.robot.replace(link_EI=(108.0, 108.0), n_modes=3), sc.robot.replace(tip_mass=(0.11, 0.11), n_modes=3, zeta=0.0)]
    offsets, before = CornerOffsets.measure(p, corners, tracking_controller(p), sc.bounds(), 1.0)
    assert before.max() > 1.01  # the nominal plan breaks a bound on a corner
    opt = fs.PlannerOptions(tf_tol=0.01, tf_guess=p.tf, loop=LoopOptions(extra_rows=offsets.rows_for))
    q = fs.plan(sc, inverse="nonlinear", options=opt, initial_coeffs=p.coeffs)
    assert q.tf > p.tf
    prob = FixedTf(inverse_provider(sc, q.tf, "nonlinear"), Components.of(sc), DEFAULT_SPACING, q.coeffs)
    c = q.coeffs.ravel()
    predicted = offsets.rows_for(prob).ratio(c, prob.affine_dense(c), prob.other_dense(c))
    assert predicted <= 1.0 + 2e-3, predicted  # the planner held the corner rows
    _, after = CornerOffsets.measure(q, corners, tracking_controller(q), sc.bounds(), 1.0)
    assert abs(after.max() - predicted) < 0.03, (after, predicted)  # the nominal tangent's accuracy
    assert after.max() < before.max()


@pytest.fixture(scope="module")
def corner_plan():
    # Kept small: link EI +-5% with 3 modes per link in the truth, 8 tuning
    # models, a coarse tf tolerance (the 200-model verdict is scripts/robust_verdict.py).
    from flexspace_rs.robustness import robust_plan

    sc = fs.Scenario.paper(uncertainty=Uncertainty(EI=0.05, truth_modes=3))
    return robust_plan(sc, samples=8, seed=1, max_iterations=3, method="corners", inverse="nonlinear",
                       options=fs.PlannerOptions(tf_tol=0.02))


def test_a_corner_plan_holds_on_a_held_out_sample(corner_plan):
    p = corner_plan
    rob = p.robustness
    assert rob.method == "corners" and rob.converged and p.tf >= rob.nominal_tf
    assert len(rob.corners) == 2 ** 2 + 4  # EI of each link at both ends, and the tuning's 4 worst
    assert rob.iterations[-1].corner_worst <= 1.0
    flights = fly(p, rob.scenario.uncertainty.sample(8, seed=2), tracking_controller(p))
    assert flights.violations == 0, (flights.verdict(), rob.summary(p.tf))
    assert "corner models" in rob.summary(p.tf) and "8 models, 0 violating" in rob.summary(p.tf)


def test_a_robust_plan_file_carries_its_uncertainty(corner_plan, tmp_path, capsys):
    from flexspace_rs import compare, io

    path = tmp_path / "plan.json"
    io.write_plan(path, compare.study(corner_plan))
    loaded = fs.load_plan(path)
    a, b = corner_plan.robustness, loaded.robustness
    assert isinstance(loaded, fs.RobustPlan) and b.scenario == a.scenario  # the set and the design bounds
    assert b.method == a.method and b.feedback == a.feedback and b.converged == a.converged
    assert b.summary(loaded.tf) == a.summary(corner_plan.tf)  # the verdict, the factors, the rounds
    assert np.array_equal(b.flights.worst, a.flights.worst) and b.flights.bounds["q"].tolist() == list(a.scenario.eps_q)
    assert b.corners == a.corners and [it.to_dict() for it in b.iterations] == [it.to_dict() for it in a.iterations]
    # A plan file without the field (every file before it) loads as a plain Plan.
    doc = json.loads(path.read_text())
    del doc["plan"]["robustness"]
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps(doc))
    assert type(fs.load_plan(plain)) is fs.Plan
    # A broken field is named.
    doc = json.loads(path.read_text())
    doc["plan"]["robustness"]["uncertainty"]["EI"] = -0.1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(fs.InvalidParameterError, match=r"plan\.robustness\.uncertainty"):
        fs.load_plan(bad)

    # `flexspace show` prints the verdict the file carries.
    from flexspace_rs.cli import EXIT_OK, main

    capsys.readouterr()
    assert main(["show", str(path), "--out", str(tmp_path / "s"), "--no-figures", "--quiet"]) == EXIT_OK
    shown = capsys.readouterr().out
    assert a.summary(corner_plan.tf).rstrip() in shown and "corner models" in shown and "8 models, 0 violating" in shown

    # `flexspace fly` without the set's options flies the plan's own set, with its feedback, and says so.

    assert main(["fly", str(path), "--samples", "3", "--seed", "5", "--out", str(tmp_path / "f"), "--no-figures"]) == EXIT_OK
    err = capsys.readouterr().err
    assert "carries its uncertainty set: flying on it" in err and "own feedback" in err
    got = json.loads((tmp_path / "f" / "flights.json").read_text())
    assert got["uncertainty_from"] == "plan" and got["uncertainty"] == a.scenario.uncertainty.to_dict()
    assert got["feedback"] == "TrackingController"
    own = fly(corner_plan, a.scenario.uncertainty.sample(3, 5), tracking_controller(corner_plan))
    assert got["worst"] == own.worst.tolist()  # the same flights: the set, the seed, the design bounds
    assert main(["fly", str(path), "--samples", "3", "--EI", "0.1", "--out", str(tmp_path / "g"), "--no-figures",
                 "--quiet"]) == EXIT_OK
    got = json.loads((tmp_path / "g" / "flights.json").read_text())
    assert got["uncertainty_from"] == "options" and got["uncertainty"]["EI"] == 0.1 and got["feedback"] == "none"


def test_robust_plans_refuse_the_linear_inverse_and_bad_methods():
    from flexspace_rs.robustness import robust_plan

    sc = fs.Scenario.paper(uncertainty=TARGET)
    with pytest.raises(fs.InvalidParameterError, match="inverse must be 'nonlinear'.*inverse='nonlinear'"):
        fs.plan(sc)  # the default, linear inverse
    with pytest.raises(fs.InvalidParameterError, match="^method must be"):
        robust_plan(sc, method="vertices", inverse="nonlinear")
    with pytest.raises(fs.InvalidParameterError, match="minimum-time"):
        robust_plan(sc.replace(W_q=1.0), method="corners", inverse="nonlinear")
