"""The planner on the paper's case and its variants, the comparisons of the
paper's Sec. 4, and the pieces underneath (grids, peaks, the inverse provider)."""

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs.planning import PlannerOptions, energy_cost, inverse_provider, station_floor
from flexspace_rs.planning.grid import constraint_grid, local_peaks, refine_peaks, subdivide
from flexspace_rs.scenario import GROUPS, Scenario


@pytest.fixture(scope="module")
def paper():
    return Scenario.paper()


@pytest.fixture(scope="module")
def paper_plan(paper):
    return fs.plan(paper)


def _independent_peaks(plan, spacing):
    """Peak / bound of every component, from fs.stable_inverse on a uniform grid of ``spacing``."""
    t0, t1 = plan.inverse.horizon
    t = np.linspace(t0, t1, int(np.ceil((t1 - t0) / spacing)) + 1)
    t = np.union1d(t, [0.0, plan.tf])
    inv = fs.stable_inverse(fs.Robot(plan.scenario.robot), plan.trajectory, t=t, linearize_at=plan.scenario.linearize_at)
    eps = plan.scenario.bounds()
    return {g: np.abs(getattr(inv, g)).max(axis=0) / eps[g] for g in GROUPS}


# ------------------------------------------------------------------ the paper


def test_paper_tf_star_and_bracket(paper_plan):
    p = paper_plan
    assert 11.9 <= p.tf <= 12.5, p.tf  # an independent implementation: about 12.05 s; the paper: 12.24 s
    assert p.status == "optimal"
    lo, hi = p.tf_bracket
    assert hi == p.tf and 0 < hi - lo <= 1e-3
    ev = {e.tf: e for e in p.history}
    assert ev[lo].r > 1.0 >= ev[hi].r
    assert p.coeffs.shape == (3, 2)
    np.testing.assert_allclose(p.coeffs.sum(axis=0), 1.0, atol=1e-12)


def test_paper_active_constraint_sits_on_its_bound(paper_plan):
    a = paper_plan.active
    assert abs(a.ratio - 1.0) <= 1e-3 and a.ratio <= 1.0
    assert a.ratio == pytest.approx(paper_plan.max_ratio)
    assert a.group in GROUPS and a.label.startswith(f"eps_{a.group}[{a.index}]")
    for g in GROUPS:
        assert paper_plan.peaks[g].shape == (len(getattr(paper_plan.scenario, f"eps_{g}")),)
        np.testing.assert_allclose(paper_plan.margins[g], 1 - paper_plan.peaks[g])


def test_paper_plan_holds_on_a_four_times_finer_grid(paper_plan):
    assert paper_plan.verification.passed
    fine = _independent_peaks(paper_plan, 0.01 / 4)
    for g in GROUPS:
        assert fine[g].max() <= 1 + 1e-6, (g, fine[g])
        # The planner's peaks are the continuous maxima: no sample exceeds them.
        assert np.all(fine[g] <= paper_plan.peaks[g] + 1e-6)


def test_paper_plan_cost_snapshot(paper_plan):
    # A silent slowdown of the search or the convex loop fails here.
    assert len(paper_plan.history) <= 8
    assert all(e.iterations <= 4 and e.status == "converged" for e in paper_plan.history)


def test_bisection_agrees_with_brent(paper, paper_plan):
    p = fs.plan(paper, options=PlannerOptions(search="bisection"))
    assert abs(p.tf - paper_plan.tf) <= 1e-3
    assert p.verification.passed


def test_the_cycloid_breaks_the_q_bound_at_tf_star(paper, paper_plan):
    cyc = fs.cycloid_comparison(paper, paper_plan.tf)
    assert cyc.peaks["q"].max() > 1.0
    assert any(v.startswith("eps_q") for v in cyc.violated)
    np.testing.assert_allclose(cyc.trajectory.coeffs[0], 1.0)


def test_table2_stable_inversion_below_pd(paper, paper_plan):
    t2 = fs.energy_comparison(paper, paper_plan.tf)
    assert t2.si_q < t2.pd_q and t2.si_u < t2.pd_u and t2.si_below_pd
    assert np.all(np.degrees(t2.pd_tip_error) < 5.0)  # the PD follows within a few degrees
    at_paper_tf = fs.energy_comparison(paper, 12.24)
    # Independently confirmed stable-inversion figures at the paper's tf* = 12.24 s.
    assert at_paper_tf.si_q == pytest.approx(0.18358, rel=1e-3)
    assert at_paper_tf.si_u == pytest.approx(13.93, rel=1e-3)


def test_nonlinear_check_reports_both_margins(paper_plan):
    ch = fs.nonlinear_check(paper_plan)
    for g in GROUPS:
        np.testing.assert_array_equal(ch.planned[g], paper_plan.peaks[g])
        assert ch.simulated[g].shape == paper_plan.peaks[g].shape and np.all(np.isfinite(ch.simulated[g]))
    # The torque fed forward is the planned one: its peaks agree.
    np.testing.assert_allclose(ch.simulated["u"], paper_plan.peaks["u"], rtol=1e-3)
    assert ch.simulation.t[0] == pytest.approx(paper_plan.inverse.horizon[0])
    assert np.all(np.degrees(ch.tip_error) < 5.0)
    d = ch.to_dict()
    assert set(d["simulated_margins"]) == set(GROUPS)


# ----------------------------------------------------------------- variants


def test_more_harmonics_never_slower(paper, paper_plan):
    tf = {n: fs.plan(paper.replace(n_harmonics=n)).tf for n in (1, 5)}
    assert tf[1] >= paper_plan.tf >= tf[5]


def test_weights_trade_tf_for_energy(paper, paper_plan):
    weighted = paper.replace(W_q=20.0, W_u=0.3)
    p = fs.plan(weighted, options=PlannerOptions(weighted_tol=0.25))
    J_fastest = energy_cost(weighted, paper_plan.tf, paper_plan.coeffs)
    assert p.J_e < J_fastest
    assert p.tf > paper_plan.tf
    assert p.objective < paper_plan.tf + J_fastest
    assert p.max_ratio <= 1.0 and p.verification.passed
    assert any(e.phase == "weighted" for e in p.history)


def test_station_angle_below_what_momentum_forces_is_infeasible(paper):
    th0_end = station_floor(paper)[2]
    assert abs(th0_end) == pytest.approx(0.0437, abs=1e-4)
    with pytest.raises(fs.InfeasibleError, match=r"eps_v\[2\] \(station th0\).*0\.0437") as e:
        fs.plan(paper.replace(eps_v=(0.042, 0.015, 0.040)))
    assert "every trajectory" in str(e.value)


def test_no_feasible_tf_below_tf_max_names_the_bound(paper):
    with pytest.raises(fs.InfeasibleError, match=r"tf_max = 15 s.*eps_q\[0\] \(q11\)"):
        fs.plan(paper.replace(eps_q=(0.01, 0.06, 0.06, 0.06)), options=PlannerOptions(tf_max=15.0))


def test_bad_arguments(paper):
    with pytest.raises(fs.InvalidParameterError, match="scenario must be a flexspace_rs.Scenario"):
        fs.plan("paper")
    with pytest.raises(fs.InvalidParameterError, match="inverse must be one of 'linear'"):
        fs.plan(paper, inverse="quadratic")
    with pytest.raises(fs.InvalidParameterError, match="options must be a PlannerOptions"):
        fs.plan(paper, options={"tf_tol": 1e-3})
    with pytest.raises(fs.InvalidParameterError, match="tf_min must be < tf_max"):
        PlannerOptions(tf_min=5.0, tf_max=1.0)
    with pytest.raises(fs.InvalidParameterError, match="search must be one of"):
        PlannerOptions(search="golden")
    with pytest.raises(fs.InvalidParameterError, match="spacing must be > 0"):
        PlannerOptions(spacing=0.0)
    with pytest.raises(fs.InvalidParameterError, match=r"kp\[0\] must be >= 0"):
        fs.energy_comparison(paper, 12.0, kp=-1.0)
    with pytest.raises(fs.InvalidParameterError, match="plan must be a flexspace_rs.Plan"):
        fs.nonlinear_check(paper)


# ------------------------------------------------------------ the machinery


def test_provider_signals_are_affine_except_u(paper):
    prov = inverse_provider(paper, 12.0)
    t = np.linspace(*prov.horizon, 41)
    c1 = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    c2 = np.array([[0.8, 1.4], [0.3, -0.2], [-0.1, -0.2]])
    a = prov.signals(c1, t, derivatives=True)
    b = prov.signals(c2, t)
    dc = (c2 - c1).ravel()
    for g in ("q", "v", "dv"):
        np.testing.assert_allclose(b.values[g], a.values[g] + a.jacobians[g] @ dc, atol=1e-12)
    # u is not affine in c: its first-order prediction misses by a visible amount.
    assert np.abs(b.values["u"] - (a.values["u"] + a.jacobians["u"] @ dc)).max() > 1e-3
    assert prov.affine_groups == {"q", "v", "dv"}
    only = prov.signals(c1, t, groups=("q",))
    assert set(only.values) == {"q"}


def test_constraint_grid_and_its_refinement():
    g = constraint_grid((-1.5, 13.6), 12.0, 0.01)
    assert g[0] == -1.5 and g[-1] == 13.6
    assert np.all(np.diff(g) > 0) and np.diff(g).max() <= 0.01 + 1e-12
    assert 0.0 in g and 12.0 in g
    f = subdivide(g, 4)
    assert f.size == 4 * (g.size - 1) + 1
    np.testing.assert_array_equal(f[::4], g)


def test_long_slow_tails_are_sampled_by_their_modes():
    from flexspace_rs.planning.grid import tail_offsets

    # A fast mode (dies after ~70 s) and a slow one (alive for the whole 5000 s tail).
    modes = np.array([-0.2 + 14j, -0.2 - 14j, -0.0025 + 1.0j, -0.0025 - 1.0j])
    tau = tail_offsets(5000.0, 0.01, modes)
    h = np.diff(tau)
    assert tau[0] == 0.0 and tau[-1] == pytest.approx(5000.0)
    assert h[tau[:-1] < 60].max() <= 2 * np.pi / (20 * 14) + 1e-12  # 20 samples per fast period
    assert h[tau[:-1] > 100].max() <= 2 * np.pi / 20 + 1e-12  # 20 per slow period
    assert tau.size < 30_000  # not 500,000 at the finest spacing
    # A short fast tail (the paper's) stays at the finest spacing near its start.
    assert np.diff(tail_offsets(1.5, 0.01, np.array([-33.6, -12.2 + 7.4j, -12.2 - 7.4j])))[:40].max() <= 0.01 + 1e-12


def test_peaks_are_refined_between_samples():
    t = np.linspace(0, 10, 101)
    w, t_true = 1.3, np.array([2.0, 2.0 + np.pi / 1.3])  # |cos| maxima near samples, not on them
    x = np.cos(w * (t - 2.0 - 0.037))
    idx = local_peaks(x, 0.5)
    inner = idx[(idx > 0) & (idx < t.size - 1)]
    sg = np.sign(x[inner])
    f3 = np.stack([sg * x[inner - 1], sg * x[inner], sg * x[inner + 1]], axis=1)
    own = lambda tt, which: sg[which] * np.cos(w * (tt - 2.037))  # noqa: E731
    tp, fp = refine_peaks(t, inner, f3, own)
    np.testing.assert_allclose(fp, 1.0, atol=1e-10)
    np.testing.assert_allclose(tp[:2], t_true + 0.037, atol=1e-5)


def test_the_loop_needs_no_affine_groups(paper):
    """The planner knows the inverse only through the provider: one that declares
    nothing affine (as a nonlinear inverse would) reaches the same peak ratio."""
    from flexspace_rs.planning.components import Components
    from flexspace_rs.planning.fixed_tf import FixedTf
    from flexspace_rs.planning.provider import LinearizedInverse
    from flexspace_rs.planning.scp import minimize_peak

    class Opaque(LinearizedInverse):
        affine_groups = frozenset()

    comps = Components.of(paper)
    c0 = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    r = [minimize_peak(FixedTf(P(paper, 12.1), comps, 0.01, c0), c0) for P in (LinearizedInverse, Opaque)]
    assert r[1].status in ("converged", "stalled")  # a measured stop (not a cap), at the same r
    assert r[1].r == pytest.approx(r[0].r, abs=1e-6)
