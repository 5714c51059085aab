"""Causal plans (issue 14): every motion inside [0, tf].

Small families and coarse grids (the smallest causal harmonic family, 6
harmonics); the studies at 20-40 splines are in the README ("Causal plans").
"""

import json
import re

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs.cli import EXIT_BAD, EXIT_OK, main
from flexspace_rs.errors import InfeasibleError, InvalidParameterError
from flexspace_rs.planning import PlannerOptions
from flexspace_rs.planning.causal import free_coefficients, smallest_causal_size
from flexspace_rs.planning.plan import initial_guess
from flexspace_rs.planning.provider import inverse_provider, model_of
from flexspace_rs.planning.result import BOUND_TOL

#: Coarse planner options: the tests pin behaviour, not the last digit of tf*.
COARSE = PlannerOptions(spacing=0.02, tf_tol=0.02)
N_SMALL = 6  # the smallest causal harmonic family (10 free coefficients > 8 equalities)


def _causal(**kw):
    return fs.Scenario.paper(family="harmonic", n_harmonics=N_SMALL, causal=True, **kw)


def _ratios(values, eps):
    return float((np.abs(values) / eps).max())


def _whole_horizon(prov, tf, m=400):
    """Times over pre-actuation, [0, tf] and post-actuation of the non-causal inverse."""
    t_pre, t_post = model_of(prov.scenario)[1].tail_lengths()
    return np.linspace(-t_pre, 0.0, m), np.linspace(0.0, tf, m), np.linspace(tf, tf + t_post, m)


@pytest.mark.parametrize("s", [_causal(), fs.Scenario.paper(family="spline", n_harmonics=12, causal=True,
                                                             knot_grading=1.0)], ids=["harmonic", "graded-spline"])
def test_linear_causal_equalities_remove_pre_and_post_actuation(s):
    """Checked against the inverse itself, on the whole non-causal horizon: with
    the equalities met, the internal state (q, q') is at equilibrium at 0 and tf
    and the tails carry nothing (q, q', u); the family's start does not. Graded
    knots (short end spans) keep the rest-to-rest rows and the causal ones alike."""
    tf = 18.0
    prov = inverse_provider(s, tf, "linear")
    plain = inverse_provider(s.replace(causal=False), tf, "linear")
    c0 = initial_guess(s)
    c = prov.onto_constraints(c0)
    A, b = prov.family_constraints
    np.testing.assert_allclose(A @ c, b, atol=1e-12)  # still rest to rest
    eps_q, eps_u = np.asarray(s.eps_q), np.asarray(s.eps_u)
    pre, mid, post = _whole_horizon(plain, tf)
    ends = plain.inverse(c, np.array([0.0, tf]))
    assert _ratios(ends.q, eps_q) < 1e-10
    assert float(np.abs(ends.dq).max()) < 1e-9  # q' too, though only q was imposed (module doc)
    for t in (pre, post):
        inv = plain.inverse(c, t)
        assert _ratios(inv.q, eps_q) < 1e-10 and float(np.abs(inv.dq).max()) < 1e-9
        assert _ratios(inv.u, eps_u) < 1e-8  # the rest torque: zero
    inside = plain.inverse(c, mid)
    assert _ratios(inside.q, eps_q) > 0.05  # it does move inside [0, tf]
    # Without the equalities the tails are there (the family's own start).
    assert _ratios(plain.inverse(c0.ravel(), pre).q, eps_q) > 1e-3
    assert _ratios(plain.inverse(c0.ravel(), post).q, eps_q) > 1e-3


def test_the_stable_part_at_0_and_the_unstable_part_at_tf_vanish_for_any_coefficients():
    """Why n_u + n_s equalities and not 2 x 2 n_q: for any c (not causal), qbar(0)
    lies in the unstable subspace and qbar(tf) in the stable one (MODEL.md Sec. 6)."""
    s, tf = _causal(), 18.0
    plain = inverse_provider(s.replace(causal=False), tf, "linear")
    zd = model_of(s)[1]
    P = np.linalg.inv(np.hstack([zd.X_s, zd.X_u]))  # coordinates (stable, unstable)
    k = zd.n_stable
    rng = np.random.default_rng(3)
    c = initial_guess(s).ravel() + 0.05 * rng.standard_normal(2 * N_SMALL)
    c[0::2] += (1 - c[0::2].sum()) / N_SMALL
    c[1::2] += (1 - c[1::2].sum()) / N_SMALL
    inv = plain.inverse(c, np.array([0.0, tf]))
    w0 = P @ np.concatenate([inv.q[0], inv.dq[0]])
    wf = P @ np.concatenate([inv.q[1], inv.dq[1]])
    assert np.abs(w0[k:]).max() > 1e-4 and np.abs(wf[:k]).max() > 1e-4  # the parts the equalities remove
    assert np.abs(w0[:k]).max() < 1e-10 * np.abs(w0).max()
    assert np.abs(wf[k:]).max() < 1e-10 * np.abs(wf).max()


@pytest.fixture(scope="module")
def linear_plans():
    return fs.plan(_causal(), options=COARSE), fs.plan(_causal().replace(causal=False), options=COARSE)


def test_a_linear_causal_plan_holds_every_bound_on_0_tf_and_needs_more_time(linear_plans):
    causal, plain = linear_plans
    assert causal.verification.passed
    assert causal.inverse.horizon == (0.0, causal.tf)
    assert causal.inverse.t[0] == 0.0 and causal.inverse.t[-1] == causal.tf
    # Every bound on [0, tf], sampled afresh (4x the plan's grid) by the non-causal
    # inverse of the same coefficients, and nothing outside.
    prov = inverse_provider(causal.scenario.replace(causal=False), causal.tf, "linear")
    pre, _, post = _whole_horizon(prov, causal.tf)
    t = np.linspace(0.0, causal.tf, 4 * causal.verification.points)
    s = prov.signals(causal.coeffs, t)
    for g, eps in causal.scenario.bounds().items():
        assert _ratios(s.values[g], eps) <= 1 + BOUND_TOL, g
    tails = prov.signals(causal.coeffs, np.concatenate([pre, post]))
    assert _ratios(tails.values["q"], causal.scenario.bounds()["q"]) < 1e-9
    assert _ratios(tails.values["u"], causal.scenario.bounds()["u"]) < 1e-8
    # A causal plan is a feasible non-causal one: it cannot be faster.
    assert causal.tf >= plain.tf - COARSE.tf_tol
    assert causal.tf > plain.tf + 1.0  # and here the tails are worth seconds


def test_a_nonlinear_causal_plan_flown_from_rest_stays_at_rest_after_tf():
    """Flown on the simulated nonlinear robot from rest at t = 0, its torque on
    [0, tf] and zero after: every bound holds on [0, tf] and the arm is at rest
    after tf (5 s of zero torque). The non-causal plan's torque, truncated to
    [0, tf] the same way, leaves the arm vibrating at a good part of its bound."""
    # Brackets around the answers (measured: 20.31 s causal, 11.89 s not) and a
    # coarse tf tolerance keep the searches to a few fixed-tf loops.
    fast = PlannerOptions(spacing=0.02, tf_tol=0.5)
    causal = fs.plan(_causal(), options=fast, inverse="nonlinear", initial_bracket=(19.5, 21.5))
    assert causal.verification.passed and causal.inverse.method == "nonlinear"
    fl = fs.causal_flight(causal, after=5.0)
    for g, peaks in fl.peaks.items():
        assert float(peaks.max()) <= 1 + 1e-6, g  # the simulation's accuracy (rtol 1e-10)
    assert float(fl.tip_error.max()) < 1e-6  # [rad]: it follows y_d from rest
    assert fl.residual_q < 1e-5  # of the bounds (measured: ~1e-8)
    assert fl.residual_dq < 1e-5  # [m/s]
    plain = fs.plan(_causal().replace(causal=False), options=fast, inverse="nonlinear", initial_bracket=(11.5, 12.5))
    cut = fs.causal_flight(plain, after=5.0)
    assert cut.residual_q > 0.05  # (measured: ~0.6 of the bound)
    assert cut.residual_q > 1e3 * fl.residual_q


def test_a_family_too_small_is_infeasible_and_names_the_smallest_size():
    for family, n, smallest in (("harmonic", 3, 6), ("spline", 10, 11)):
        # From the family's size rule: free coefficients 2 n - rank A against n_u + n_s = 8.
        assert smallest_causal_size(family, 8) == smallest
        assert free_coefficients(family, smallest) > 8 >= free_coefficients(family, smallest - 1)
        with pytest.raises(InfeasibleError, match=f"family_size = {smallest}"):
            fs.plan(fs.Scenario.paper(family=family, n_harmonics=n, causal=True))


def test_causal_in_files_and_on_the_command_line(tmp_path, capsys):
    s = _causal()
    text = s.to_toml()
    assert "causal = true" in text
    assert fs.Scenario.from_toml(text) == s
    assert fs.Scenario.from_toml(fs.Scenario.paper().to_toml()).causal is False
    old = fs.Scenario.paper().to_toml().replace("causal = false", "")
    assert fs.Scenario.from_toml(old).causal is False  # optional: absent is the paper's non-causal inversion
    with pytest.raises(InvalidParameterError, match="planner.causal.*true or false"):
        fs.Scenario.from_toml(text.replace("causal = true", 'causal = "yes"'))
    with pytest.raises(InvalidParameterError, match="causal must be true or false"):
        fs.Scenario.paper(causal=1)
    assert main(["scenario", "--paper", "--causal"]) == EXIT_OK
    assert fs.Scenario.from_toml(capsys.readouterr().out).causal is True
    # Too small a family: a clear error, exit 2.
    assert main(["plan", "--causal", "--family", "harmonic", "--size", "3", "--out", str(tmp_path / "small"),
                 "--quiet"]) == EXIT_BAD
    assert "family_size = 6" in capsys.readouterr().err


def test_a_causal_plan_file_records_it_and_the_report_says_so(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--causal", "--inverse", "linear", "--family", "harmonic", "--size", str(N_SMALL),
                 "--spacing", "0.02", "--no-figures", "--quiet", "--out", str(out)]) == EXIT_OK
    printed = capsys.readouterr().out
    first = printed.splitlines()[0]
    assert first.startswith("Causal plan") and "[0, tf]" in first
    # Beside it (issue 14, item 4), the same scenario planned non-causally: its tf* and whole actuation window.
    twin = next(ln for ln in printed.splitlines() if ln.startswith("The same scenario non-causally"))
    tf_nc, window = (float(x) for x in re.search(r"tf\* = ([\d.]+) s, whole actuation window ([\d.]+) s", twin).groups())
    nc = fs.plan(fs.Scenario.paper(family="harmonic", n_harmonics=N_SMALL), options=fs.PlannerOptions(spacing=0.02))
    assert tf_nc == pytest.approx(nc.tf, abs=1e-4)
    assert window == pytest.approx(nc.inverse.horizon[1] - nc.inverse.horizon[0], abs=1e-3)
    assert float(re.search(r"\[0, ([\d.]+)\] s", first).group(1)) > tf_nc  # a causal plan is also a non-causal one
    assert (out / "report.md").read_text().split("```text\n")[1].startswith(first)
    doc = json.loads((out / "plan.json").read_text())
    assert doc["scenario"]["causal"] is True
    pf = fs.io.load_plan_file(out / "plan.json")
    assert pf.plan.scenario.causal and pf.plan.inverse.horizon == (0.0, pf.plan.tf)
    # An older file without the field reads as non-causal.
    del doc["scenario"]["causal"]
    from flexspace_rs.io import _Fields, _scenario

    assert _scenario(_Fields(doc, "old")).causal is False


def test_the_causal_figure_shows_both_plans_and_their_windows(linear_plans, tmp_path):
    """Issue 14, item 4: the causal plan beside the non-causal one of the same
    scenario, written into the output folder and first in report.md; the
    windows it draws are the plans' own: [0, tf] for the causal plan, pre +
    tf + post for the other."""
    from flexspace_rs import compare, report

    causal, plain = linear_plans
    win = report.actuation_windows(causal, plain)
    assert (win["causal"]["start"], win["causal"]["end"]) == (0.0, causal.tf) == causal.inverse.horizon
    assert win["causal"]["window"] == causal.tf and win["causal"]["tf"] == causal.tf
    t_pre, t_post = model_of(plain.scenario)[1].tail_lengths()
    assert win["non-causal"]["start"] == pytest.approx(-t_pre, abs=1e-12)
    assert win["non-causal"]["end"] == pytest.approx(plain.tf + t_post, abs=1e-12)
    assert win["non-causal"]["window"] == pytest.approx(t_pre + plain.tf + t_post, abs=1e-12)
    paths = report.write_report(str(tmp_path), compare.study(causal), headline="head", non_causal=plain)
    name = report.CAUSAL_FIGURE[0]
    assert str(tmp_path / name) in paths
    assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "report.md").read_text()
    assert f"]({name})" in md and md.index(name) < md.index("fig3_planned_trajectory.png")


def test_a_graded_knot_causal_plan_flown_from_rest_stays_at_rest_after_tf():
    """Graded knots (short spans at 0 and tf, where the internal state is brought
    to rest): the nonlinear causal plan of 12 splines flown on the simulated
    nonlinear robot from rest, zero torque after tf: tip error on [0, tf] and
    residual q after tf below 1e-5 of the bounds, every bound held."""
    s = fs.Scenario.paper(family="spline", n_harmonics=12, causal=True, knot_grading=1.0)
    # A bracket narrower than tf_tol around the answer (measured: 14.24 s) keeps it to two fixed-tf loops.
    p = fs.plan(s, options=PlannerOptions(spacing=0.02, tf_tol=0.5), inverse="nonlinear", initial_bracket=(13.95, 14.4))
    assert p.verification.passed and p.scenario.grading == 1.0
    assert p.trajectory.knot_grading == 1.0 and p.inverse.horizon == (0.0, p.tf)
    fl = fs.causal_flight(p, after=5.0)
    for g, peaks in fl.peaks.items():
        assert float(peaks.max()) <= 1 + 1e-6, g
    assert float(fl.tip_error.max()) < 1e-6  # [rad] (measured: 2e-9)
    assert fl.residual_q < 1e-5  # of the bounds (measured: 3e-9)
    assert fl.residual_dq < 1e-5  # [m/s]


def test_linear_causal_spline_plans_do_not_get_longer_with_the_family_size():
    """Issue 14: the causal linear-inverse tf* is non-increasing in the family
    size (11 and 17 splines are nested: 6 | 12 spans, the same graded knots, so
    every 11-spline plan is a 17-spline one). Graded knots (the causal default)
    beat uniform ones at the same size (measured at 11: 16.05 s against 18.59 s)."""
    tfs = [fs.plan(fs.Scenario.paper(family="spline", n_harmonics=n, causal=True), options=COARSE).tf for n in (11, 14, 17)]
    assert all(b <= a + COARSE.tf_tol for a, b in zip(tfs, tfs[1:])), tfs
    assert tfs[-1] < tfs[0] - 1.0  # and the gain is seconds, not the tolerance
    uniform = fs.plan(fs.Scenario.paper(family="spline", n_harmonics=11, causal=True, knot_grading=0.0), options=COARSE)
    assert uniform.tf > tfs[0] + 1.0


def test_flexspace_plan_causal_alone_plans_the_graded_spline_family_not_the_papers_3_harmonics(tmp_path):
    # The paper's 3 harmonics cannot meet the 8 causal equalities: `flexspace plan --causal` on the paper's
    # case plans the README's causal family (graded splines: the causal default grading); a family or
    # size given, or a scenario file, is kept as asked.
    from flexspace_rs.cli import _parser
    from flexspace_rs.cli.plan import _DEFAULT_CAUSAL, _family_of

    def chosen(*argv):
        return _family_of(fs.Scenario.paper(), _parser().parse_args(["plan", *argv]))

    s = chosen("--causal")
    assert (s.family, s.n_harmonics) == _DEFAULT_CAUSAL == ("spline", 30)
    assert s.replace(causal=True).grading == fs.scenario.CAUSAL_KNOT_GRADING == 1.0
    assert (chosen("--causal", "--family", "harmonic", "--size", "6").n_harmonics) == 6
    assert (chosen("--causal", "--size", "8").family, chosen("--causal", "--size", "8").n_harmonics) == ("harmonic", 8)
    assert chosen().n_harmonics == 3  # without --causal: the paper's family
    path = tmp_path / "s.toml"
    path.write_text(fs.Scenario.paper().to_toml())
    s = _family_of(fs.Scenario.paper(), _parser().parse_args(["plan", str(path), "--causal"]))
    assert (s.family, s.n_harmonics) == ("harmonic", 3)  # a file's family is the user's choice
