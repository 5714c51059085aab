"""Issue 18: the robot drawn and animated, plan files read back, `flexspace show`
and `flexspace export`."""

import dataclasses
import json
import math
import os
import re

import numpy as np
import pytest
from PIL import Image

import flexspace_rs as fs
from flexspace_rs import export, io
from flexspace_rs.report import drawing
from flexspace_rs.cli import EXIT_BAD, EXIT_OK, main
from flexspace_rs.compare import nonlinear_check
from flexspace_rs.planning.grid import dense_grid
from flexspace_rs.planning.provider import inverse_provider, model_of
from flexspace_rs.report import FIGURES, ROBOT_FIGURES


def _configs(params, n=4, seed=7):
    """A few configurations: station off the origin and turned, arm anywhere, q near its bound."""
    rng = np.random.default_rng(seed)
    nq = 2 * params.n_modes
    scale = np.concatenate([[0.3, 0.3, 0.5, 2.0, 2.0], np.full(nq, 0.08)])
    return [rng.uniform(-1, 1, params.n_dof) * scale for _ in range(n)]


# ------------------------------------------------------------------ geometry


@pytest.mark.parametrize("convention", ["chord", "tangent"])
def test_drawn_joint_and_tip_positions_are_the_models(convention):
    # The core's centre of mass is linear in the tip masses: raising m_ek by dm
    # moves M c by dm r_k(l_k), so the model's own tip positions come out of
    # two centre-of-mass calls; the station's centre from the station mass.
    base = fs.RobotParams(root_convention=convention)
    dm = 100.0

    def heavier(**kw):
        p = base.replace(**kw)
        return fs.Robot(p), p.total_mass

    r_a, m_a = fs.Robot(base), base.total_mass
    r_1, m_1 = heavier(tip_mass=(base.tip_mass[0] + dm, base.tip_mass[1]))
    r_2, m_2 = heavier(tip_mass=(base.tip_mass[0], base.tip_mass[1] + dm))
    r_0, m_0 = heavier(station_mass=base.station_mass + dm)
    for psi in _configs(base):
        g = drawing.robot_geometry(base, psi)
        ca = m_a * r_a.center_of_mass(psi)
        np.testing.assert_allclose(g.joint2, (m_1 * r_1.center_of_mass(psi) - ca) / dm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.tip, (m_2 * r_2.center_of_mass(psi) - ca) / dm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.r0, (m_0 * r_0.center_of_mass(psi) - ca) / dm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.joint1, g.r0 + [[math.cos(psi[2]), -math.sin(psi[2])], [math.sin(psi[2]), math.cos(psi[2])]]
                                   @ np.array(base.mount_offset), atol=1e-15)


@pytest.mark.parametrize("convention", ["chord", "tangent"])
def test_drawn_links_carry_the_models_mass_distribution(convention):
    # int rho r(x) dx along both drawn links (Gauss-Legendre) plus the point
    # masses is M times the core's system centre of mass.
    p = fs.RobotParams(root_convention=convention, n_modes=3)
    robot = fs.Robot(p)
    xg, wg = np.polynomial.legendre.leggauss(40)
    for psi in _configs(p):
        x1 = (xg + 1) / 2 * p.link_length[0]
        x2 = (xg + 1) / 2 * p.link_length[1]
        r1, r2, _, _ = drawing.link_points(p, psi, x1, x2)
        g = drawing.robot_geometry(p, psi)
        moment = (p.station_mass * g.r0 + p.link_density[0] * (wg * p.link_length[0] / 2) @ r1
                  + p.link_density[1] * (wg * p.link_length[1] / 2) @ r2 + p.tip_mass[0] * g.joint2 + p.tip_mass[1] * g.tip)
        np.testing.assert_allclose(moment / p.total_mass, robot.center_of_mass(psi), rtol=0, atol=1e-12)


@pytest.mark.parametrize("k", [1.0, 10.0, 37.0])
def test_drawn_tip_angles_are_the_models_output_at_any_exaggeration(k):
    # The deflections read back from the drawn points give y = D psi (3); the
    # exaggeration keeps it (theta -> T_y y - k G q).
    for convention in ("chord", "tangent"):
        p = fs.RobotParams(root_convention=convention)
        robot = fs.Robot(p)
        for psi in _configs(p, seed=3):
            g = drawing.robot_geometry(p, psi, exaggeration=k)
            np.testing.assert_allclose(g.tip_angles, robot.output(psi), rtol=0, atol=1e-12)
            np.testing.assert_allclose(g.deflection, k * np.array(
                [drawing.mode_shapes(p.link_length[i], p.n_modes, [p.link_length[i]])[0][0] @ psi[5 + 2 * i:7 + 2 * i]
                 for i in range(2)]), rtol=1e-12, atol=1e-15)


def test_mode_shapes_follow_model_md():
    np.testing.assert_allclose(drawing.beam_roots(3), [1.875104068711961, 4.694091132974175, 7.854757438237613], rtol=0, atol=1e-13)
    length, n = 5.0, 6
    xg, wg = np.polynomial.legendre.leggauss(80)
    x = (xg + 1) / 2 * length
    phi, dphi = drawing.mode_shapes(length, n, x)
    np.testing.assert_allclose((wg * length / 2) @ phi**2, np.full(n, length), rtol=1e-12)  # int phi^2 = l
    np.testing.assert_allclose(drawing.mode_shapes(length, n, [length])[0][0], 2 * (-1.0) ** np.arange(n), rtol=1e-10)
    np.testing.assert_allclose(drawing.mode_shapes(length, n, [0.0])[0][0], 0, atol=1e-12)  # clamped
    h = 1e-6
    fd = (drawing.mode_shapes(length, n, x + h)[0] - drawing.mode_shapes(length, n, x - h)[0]) / (2 * h)
    np.testing.assert_allclose(dphi, fd, rtol=0, atol=1e-6 * np.abs(dphi).max())


def test_bad_configuration_is_named():
    with pytest.raises(fs.InvalidParameterError, match="psi"):
        drawing.robot_geometry(fs.RobotParams(), np.zeros(4))
    with pytest.raises(fs.InvalidParameterError, match="exaggeration"):
        drawing.robot_geometry(fs.RobotParams(), np.zeros(9), exaggeration=0)


# ------------------------------------------------------- figures of a motion


@pytest.fixture(scope="module")
def paper_plan():
    return fs.plan(fs.Scenario.paper())


def test_snapshots_span_every_phase(paper_plan):
    m = drawing.Motion.of_inverse(paper_plan.scenario, paper_plan.inverse)
    t = drawing.snapshot_times(m, pre=2, during=5, post=3)
    assert t.size == 10 and np.all(np.diff(t) > 0)
    assert np.sum(t < 0) == 2 and np.sum(t > paper_plan.tf) == 3 and 0.0 in t and paper_plan.tf in t
    assert t[0] == m.t[0] and t[-1] == m.t[-1]


def test_the_animation_has_one_frame_per_instant(paper_plan, tmp_path):
    m = drawing.Motion.of_inverse(paper_plan.scenario, paper_plan.inverse)
    times = np.linspace(-1.0, paper_plan.tf + 1.0, 7)
    assert drawing.animate(m, str(tmp_path / "a.gif"), times=times, dpi=30) == 7
    with Image.open(tmp_path / "a.gif") as im:
        assert im.format == "GIF" and im.n_frames == 7
    assert os.listdir(tmp_path) == ["a.gif"]  # no temporary file left


def test_the_bar_shows_the_bounds_ratios(paper_plan):
    # The animation's bar is every component's |x(t)| / eps: its maximum over
    # the dense grid is the plan's peak of the active bound (peaks between
    # samples are refined by the planner, so the grid's is a hair lower).
    m = drawing.Motion.of_inverse(paper_plan.scenario, paper_plan.inverse)
    k = m.labels.index(paper_plan.active.name)
    assert m.ratios[:, k].max() == pytest.approx(paper_plan.active.ratio, rel=1e-3)
    assert m.ratios[:, k].max() <= paper_plan.active.ratio + 1e-9


def test_a_flight_is_drawn_with_its_own_bounds(paper_plan, tmp_path):
    # The flown motion's bar is the nonlinear check's: its peaks are the check's simulated peaks.
    check = nonlinear_check(paper_plan)
    m = drawing.Motion.of_flight(paper_plan.scenario, check.simulation, check.reference.y_d, paper_plan.tf)
    flat = np.concatenate([check.simulated[g] for g in ("q", "u", "v", "dv")])
    np.testing.assert_allclose(m.ratios.max(axis=0), flat, rtol=1e-12)
    assert drawing.animate(m, str(tmp_path / "f.gif"), times=np.linspace(0, paper_plan.tf, 4), dpi=30) == 4


# ----------------------------------------------------------- plan, show


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """`flexspace plan` of the paper's case: its folder and stdout."""
    out = tmp_path_factory.mktemp("plan") / "out"
    import contextlib
    import io as stdio

    buf = stdio.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["plan", "--inverse", "linear", "--family", "harmonic", "--size", "3", "--out", str(out), "--quiet"]) == EXIT_OK
    return out, buf.getvalue()


def test_plan_reports_draw_the_robot(written, paper_plan):
    out, _ = written
    names = set(os.listdir(out))
    assert {f for f, _ in ROBOT_FIGURES} <= names
    md = (out / "report.md").read_text()
    assert "](robot_snapshots.png)" in md and "](robot.gif)" in md
    with Image.open(out / "robot.gif") as im:
        assert im.n_frames == drawing.animation_times(drawing.Motion.of_inverse(paper_plan.scenario, paper_plan.inverse)).size


def test_show_rebuilds_the_same_report(written, tmp_path, capsys):
    out, stdout = written
    again = tmp_path / "again"
    assert main(["show", str(out / "plan.json"), "--out", str(again), "--quiet"]) == EXIT_OK
    assert capsys.readouterr().out == stdout  # the summary, every number
    assert sorted(os.listdir(again)) == sorted(os.listdir(out))
    assert (again / "report.md").read_text() == (out / "report.md").read_text()
    for f, _ in FIGURES + ROBOT_FIGURES:
        assert (again / f).read_bytes() == (out / f).read_bytes(), f
    a, b = (json.loads((d / "plan.json").read_text()) for d in (out, again))
    a.pop("comparisons_wall_time"), b.pop("comparisons_wall_time")
    assert a == b


def test_load_plan_gives_back_the_plan(written, paper_plan):
    doc = json.loads((written[0] / "plan.json").read_text())
    assert doc["format"] == io.PLAN_FORMAT and doc["version"] == io.PLAN_VERSION and doc["inverse"] == "linear"
    p = fs.load_plan(written[0] / "plan.json")
    assert isinstance(p, fs.Plan) and p.scenario == fs.Scenario.paper()
    assert p.tf == paper_plan.tf and np.array_equal(p.coeffs, paper_plan.coeffs)  # JSON floats round-trip exactly
    assert p.inverse.method == "linear" and p.inverse.horizon == paper_plan.inverse.horizon
    np.testing.assert_array_equal(p.inverse.t, paper_plan.inverse.t)
    np.testing.assert_allclose(p.inverse.u, paper_plan.inverse.u, rtol=0, atol=1e-12)
    assert p.active == paper_plan.active and p.wall_time == doc["plan"]["wall_time"]
    assert p.history == tuple(fs.TfEvaluation(**e) for e in doc["plan"]["history"])
    assert [(e.tf, e.r) for e in p.history] == [(e.tf, e.r) for e in paper_plan.history]  # the same search, another run
    for g in ("q", "u", "v", "dv"):
        np.testing.assert_array_equal(p.peaks[g], paper_plan.peaks[g])


def _broken(path, tmp_path, edit):
    d = json.loads(path.read_text())
    edit(d)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    return bad


def _perturbed(d):
    c = np.array(d["plan"]["coeffs"])
    c[0] += 1e-3
    c[1] -= 1e-3  # the columns still sum to 1: a valid trajectory, another plan
    d["plan"]["coeffs"] = c.tolist()


BAD_FILES = [
    ("version 2", lambda d: d.update(version=2), "'version'.*is 2"),
    ("version 0", lambda d: d.update(version=0), "'version'.*is 0"),
    ("unversioned", lambda d: d.pop("version"), "'version'.*missing"),
    ("other format", lambda d: d.update(format="something"), "'format'"),
    ("no coefficients", lambda d: d["plan"].pop("coeffs"), "'plan.coeffs' is missing"),
    ("no scenario bound", lambda d: d["scenario"].pop("eps_q"), "'scenario.eps_q' is missing"),
    ("tf a string", lambda d: d["plan"].update(tf="12.05"), "'plan.tf' must be a finite number"),
    ("coefficients of the wrong shape", lambda d: d["plan"].update(coeffs=[[1.0, 1.0]]), "'plan.coeffs' must be an array of 3 x 2"),
    ("unknown inverse", lambda d: d.update(inverse="magic"), "'inverse' must be one of"),
    ("history entry", lambda d: d["plan"]["history"][0].pop("r"), "'plan.history.0.r' is missing"),
    ("robot parameter", lambda d: d["scenario"]["robot"].update(link_EI=[-1.0, 120.0]), "'scenario.robot' is invalid: link_EI"),
    ("edited coefficients", _perturbed, "'plan.verification.peaks' differs from the peaks recomputed"),
]


@pytest.mark.parametrize("what,edit,message", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_a_bad_plan_file_names_the_field(written, tmp_path, capsys, what, edit, message):
    bad = _broken(written[0] / "plan.json", tmp_path, edit)
    with pytest.raises(fs.InvalidParameterError, match=message):
        fs.load_plan(bad)
    for argv in (["show", str(bad), "--out", str(tmp_path / "o")], ["export", str(bad), "--out", str(tmp_path / "t.csv")]):
        assert main(argv) == EXIT_BAD
        err = capsys.readouterr().err
        assert "bad input" in err and re.search(message, err) and "Traceback" not in err
    assert not (tmp_path / "o").exists() and not (tmp_path / "t.csv").exists()


def test_a_truncated_or_missing_plan_file_exits_2(written, tmp_path, capsys):
    text = (written[0] / "plan.json").read_text()
    for name, content in (("half.json", text[: len(text) // 2]), ("empty.json", ""), ("list.json", "[1, 2]")):
        (tmp_path / name).write_text(content)
        with pytest.raises(fs.InvalidParameterError, match="truncated or corrupted|JSON object"):
            fs.load_plan(tmp_path / name)
        assert main(["export", str(tmp_path / name)]) == EXIT_BAD
        assert "bad input" in capsys.readouterr().err
    assert main(["show", str(tmp_path / "nowhere.json")]) == EXIT_BAD
    assert "no such file" in capsys.readouterr().err


# ------------------------------------------------------------------- export


def _stated_errors(header):
    i = next(k for k, h in enumerate(header) if h.startswith("error of linear interpolation"))
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"(\w+) ([0-9.e+-]+) ", header[i + 1] + " ")}


def _stated_flight(header):
    i = next(k for k, h in enumerate(header) if h.startswith("flight check"))
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"(y1|y2|q) ([0-9.e+-]+) ", header[i + 1])}


def test_export_csv_holds_the_whole_window(written, tmp_path):
    csv = tmp_path / "t.csv"
    assert main(["export", str(written[0] / "plan.json"), "--rate", "50", "--out", str(csv), "--quiet"]) == EXIT_OK
    header, names, rows = export.read_csv_table(csv)
    plan = fs.load_plan(written[0] / "plan.json")
    assert names == [n for n, _, _ in export.TABLE_COLUMNS]
    assert any("the paper's case" in h for h in header) and any(f"tf = {plan.tf:.12g} s" in h for h in header)
    assert any(h.startswith("interpolation: linear between rows") for h in header)
    assert any("u1 [N m]" in h and "dtheta2 [rad/s]" in h for h in header)
    t0, t1 = plan.inverse.horizon
    np.testing.assert_allclose(np.diff(rows[:, 0]), 1 / 50, rtol=0, atol=1e-12)
    assert rows[0, 0] == t0 and rows[-1, 0] >= t1 > rows[-2, 0]
    inv = inverse_provider(plan.scenario, plan.tf, "linear").inverse(plan.coeffs.ravel(), rows[:, 0])
    np.testing.assert_allclose(rows[:, 1:3], inv.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 3:5], inv.theta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 5:7], inv.dpsi[:, 3:5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 7:9], inv.y_d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 3:5], np.column_stack([inv.y_d[:, 0], inv.y_d[:, 1] - inv.y_d[:, 0]]), atol=0.05)
    npz = tmp_path / "t.npz"
    assert main(["export", str(written[0] / "plan.json"), "--format", "npz", "--rate", "50", "--out", str(npz), "--quiet"]) == EXIT_OK
    with np.load(npz) as z:
        np.testing.assert_array_equal(z["t"], rows[:, 0])
        np.testing.assert_array_equal(z["u"], rows[:, 1:3])
        np.testing.assert_array_equal(z["y_d"], rows[:, 7:9])
        assert list(z["header"]) == header and list(z["units"])[1] == "N m"


def _replay(plan, rows):
    """The table's torque flown open loop on the nonlinear model next to the
    plan's own flight; (applied torque, exact u*, own flight, table's flight)."""
    own = nonlinear_check(plan)
    a, ref = own.simulation, own.reference
    robot, _ = model_of(plan.scenario)
    b = robot.simulate(a.t, ref.psi[0], ref.dpsi[0], controller=fs.FeedforwardTorque(rows[:, 0], rows[:, 1:3]))
    exact = inverse_provider(plan.scenario, plan.tf, plan.inverse.method).inverse(plan.coeffs.ravel(), a.t).u
    return b.u, exact, a, b


def _exported(plan_path, tmp_path, rate):
    csv = tmp_path / f"t{rate}.csv"
    assert main(["export", str(plan_path), "--rate", str(rate), "--out", str(csv), "--quiet"]) == EXIT_OK
    return export.read_csv_table(csv)


#: The header prints its errors with 3 significant digits (.3g): the printed
#: value is off the exact one by up to half a unit in the third digit, 5e-3
#: of it for a mantissa of 1.00 (1.2948e-4 prints as 1.29e-4).
PRINTED = 5e-3


def test_the_exported_table_flies_the_plan_to_its_stated_error(written, tmp_path):
    plan = fs.load_plan(written[0] / "plan.json")
    dev = {}
    for rate in (50, 100):
        header, _, rows = _exported(written[0] / "plan.json", tmp_path, rate)
        err, flight = _stated_errors(header), _stated_flight(header)
        u, exact, a, b = _replay(plan, rows)
        # The torque applied from the table is u* to the stated error, and the
        # error is not a loose bound: the flight's samples come close to it.
        for k in range(2):
            gap = np.abs(u[:, k] - exact[:, k]).max()
            assert gap <= err[f"u{k + 1}"] * (1 + PRINTED)
            assert gap >= 0.5 * err[f"u{k + 1}"]
        # The flight reproduces the plan's own flight to the stated deviation.
        dy = np.abs(b.y - a.y).max(axis=0)
        assert dy[0] <= flight["y1"] * (1 + PRINTED) and dy[1] <= flight["y2"] * (1 + PRINTED)
        assert np.abs(b.q - a.q).max() <= flight["q"] * (1 + PRINTED)
        dev[rate] = dy.max()
    assert dev[100] < dev[50] / 3  # it is the interpolation: twice the rate, several times closer
    assert dev[100] < 1e-3  # [rad], 0.06 deg


def test_a_nonlinear_plans_table_flies_on_its_desired_tips(paper_plan, tmp_path):
    # The nonlinear inverse of the planned coefficients: its own flight follows
    # y_d (nonlinear_check flies its torque), and so does the table's.
    prov = inverse_provider(paper_plan.scenario, paper_plan.tf, "nonlinear")
    c = paper_plan.coeffs.ravel()
    plan = dataclasses.replace(paper_plan, inverse=prov.inverse(c, dense_grid(prov)))
    table = export.torque_table(plan, 100)
    u, exact, a, b = _replay(plan, table.values)
    assert np.all(np.abs(u - exact).max(axis=0) <= table.interpolation_error[:2] * (1 + 1e-9))
    own_tip_error = np.abs(a.y - prov.inverse(c, a.t).y_d).max(axis=0)
    assert own_tip_error.max() < 1e-5
    np.testing.assert_allclose(np.abs(b.y - a.y).max(axis=0), table.flight_tip_deviation, rtol=1e-12)
    tip_error = np.abs(b.y - prov.inverse(c, a.t).y_d).max(axis=0)
    assert np.all(tip_error <= table.flight_tip_deviation + own_tip_error)
    assert tip_error.max() < 1e-3


@pytest.mark.parametrize("argv,words", [
    (["--format", "xls"], "--format must be one of 'csv', 'npz'"),
    (["--rate", "0"], "--rate must be > 0"),
    (["--rate", "-5"], "--rate must be > 0"),
    (["--rate", "nan"], "--rate must be > 0"),
    (["--rate", "1e7"], f"more than the cap of {export.MAX_TABLE_ROWS}"),
    (["--rate", "inf"], "rate must be finite"),
])
def test_bad_export_options_exit_2(written, tmp_path, capsys, argv, words):
    assert main(["export", str(written[0] / "plan.json"), "--out", str(tmp_path / "t.csv")] + argv) == EXIT_BAD
    err = capsys.readouterr().err
    assert "bad input" in err and words in err
    assert os.listdir(tmp_path) == []


def test_load_plan_reads_a_nonlinear_plan_back(paper_plan, tmp_path):
    # A plan on the nonlinear inverse (the paper plan's coefficients, its
    # verification on that inverse): written, read back, the same inverse.
    from flexspace_rs.planning.components import Components
    from flexspace_rs.planning.plan import _verify

    sc = paper_plan.scenario
    inv, ver = _verify(sc, Components.of(sc), paper_plan.tf, paper_plan.coeffs.ravel(), 0.01, "nonlinear")
    plan = dataclasses.replace(paper_plan, inverse=inv, verification=ver)
    io.write_plan(tmp_path / "nl.json", fs.study(plan), spacing=0.01)
    back = fs.load_plan(tmp_path / "nl.json")
    assert back.inverse.method == "nonlinear" and back.tf == plan.tf
    np.testing.assert_array_equal(back.inverse.t, inv.t)
    np.testing.assert_allclose(back.inverse.u, inv.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(back.inverse.q, inv.q, rtol=0, atol=1e-12)
