"""Scenario: the paper's case, validation naming the offending field or TOML key,
and TOML round trips (degrees in the file, radians in Python)."""

import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexspace_rs as fs
from flexspace_rs.scenario import KEYS, Scenario

DEG = math.pi / 180


def test_paper_case_is_model_md_section_7():
    s = Scenario.paper()
    assert s.robot == fs.RobotParams()
    np.testing.assert_allclose(np.array(s.y0) / DEG, [-45, 45])
    np.testing.assert_allclose(np.array(s.yf) / DEG, [40, 140])
    assert s.eps_q == (0.06,) * 4
    assert s.eps_v == (0.042, 0.015, 0.046)
    assert s.eps_dv == (0.01, 0.003, 0.008)
    assert s.eps_u == (10.0, 6.0)
    assert (s.W_q, s.W_u, s.n_harmonics, s.linearize_at, s.torque) == (0.0, 0.0, 3, "midpoint", "nonlinear")
    assert not s.weighted
    np.testing.assert_allclose(s.reference_output(), (np.array(s.y0) + s.yf) / 2)


def test_scenario_is_frozen_and_hashable():
    s = Scenario.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.tf = 3.0  # type: ignore[attr-defined]
    assert hash(s) == hash(Scenario.paper())
    assert s.replace(n_harmonics=5).n_harmonics == 5


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(eps_q=(0.06,) * 3), r"eps_q must have 4 entries"),
        (dict(eps_q=(0.06, 0.06, -0.1, 0.06)), r"eps_q\[2\] must be > 0"),
        (dict(eps_u=(10.0, 0.0)), r"eps_u\[1\] must be > 0"),
        (dict(eps_v=(0.04, 0.01)), r"eps_v must have 3 entries"),
        (dict(eps_dv=(0.01, 0.003, float("nan"))), r"eps_dv must be finite"),
        (dict(W_q=-1.0), r"W_q must be >= 0"),
        (dict(W_u="a"), r"W_u must be a real number"),
        (dict(n_harmonics=0), r"n_harmonics must be an integer in 1..12"),
        (dict(n_harmonics=2.0), r"n_harmonics must be an integer"),
        (dict(linearize_at="middle"), r"linearize_at must be one of"),
        (dict(linearize_at=(0.1,)), r"linearize_at must have shape"),
        (dict(torque="quadratic"), r"torque must be one of"),
        (dict(y0=(0.0, 1.0, 2.0)), r"y0 must have shape \(2,\)"),
        (dict(yf=(-45 * DEG, 45 * DEG)), r"yf must differ from y0"),
        (dict(robot="paper"), r"robot must be a RobotParams"),
    ],
)
def test_bad_fields_raise_invalid_parameter(change, match):
    with pytest.raises(fs.InvalidParameterError, match=match):
        Scenario.paper(**change)


def test_eps_q_follows_the_number_of_modes():
    s = Scenario.paper(robot=fs.RobotParams(n_modes=3), eps_q=(0.06,) * 6)
    assert len(s.eps_q) == 6
    with pytest.raises(fs.InvalidParameterError, match="2 \\* n_modes = 6"):
        Scenario.paper(robot=fs.RobotParams(n_modes=3))


def test_toml_round_trip_is_exact_for_the_paper_case(tmp_path):
    s = Scenario.paper()
    text = s.to_toml()
    assert "y0_deg = [-45.0, 45.0]" in text and "eps_th0_deg" in text
    assert Scenario.from_toml(text) == s
    path = tmp_path / "paper.toml"
    s.save(path)
    assert Scenario.load(path) == s
    assert sorted(os.listdir(tmp_path)) == ["paper.toml"]  # no temporary file left


def test_toml_round_trip_keeps_a_pair_linearization_point_and_weights():
    s = Scenario.paper(linearize_at=(0.1, 1.2), W_q=2.5, W_u=0.01, n_harmonics=5, torque="linear")
    back = Scenario.from_toml(s.to_toml())
    np.testing.assert_allclose(back.linearize_at, s.linearize_at, rtol=1e-15)
    assert (back.W_q, back.W_u, back.n_harmonics, back.torque) == (2.5, 0.01, 5, "linear")


_PAPER = Scenario.paper().to_toml()


def _set_key(text: str, key: str, value) -> str:
    """The TOML text with the line of ``key`` set to ``value`` (a number or a list)."""
    lines = text.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith(f"{key} = "))
    lines[i] = f"{key} = {value!r}"
    return "\n".join(lines) + "\n"


def _assert_the_error_names(text: str, key: str) -> None:
    with pytest.raises(fs.InvalidParameterError) as e:
        Scenario.from_toml(text, "case.toml")
    assert key in str(e.value) and "case.toml" in str(e.value)


@pytest.mark.parametrize(
    "file_key, value, key",
    [
        ("eps_u_Nm", [10.0, -6.0], "bounds.eps_u_Nm[1]"),
        ("eps_q", [0.06, 0.06], "bounds.eps_q"),
        ("eps_th0_deg", -1.0, "bounds.eps_th0_deg"),
        ("eps_dv_m_s", ["a", 0.003], "bounds.eps_dv_m_s[0]"),
        ("link_EI", [120.0, 0.0], "robot.link_EI"),
        ("W_q", -2.0, "weights.W_q"),
        ("family_size", 40, "planner.family_size"),
        ("torque", "cubic", "planner.torque"),
        ("linearize_at", [1.0], "planner.linearize_at"),
        ("y0_deg", [-45.0], "maneuver.y0_deg"),
        ("yf_deg", [-45.0, 45.0], "maneuver.yf_deg"),
    ],
)
def test_a_bad_value_in_a_file_is_named_by_its_key(file_key, value, key):
    _assert_the_error_names(_set_key(_PAPER, file_key, value), key)


@pytest.mark.parametrize(
    "edit, key",
    [
        (("zeta = 0.01", "zetta = 0.01"), "robot.zetta"),
        (("[weights]", "[weight]"), "[weight]"),
        (("family_size = 3", "n_harmonics = 40"), "planner.n_harmonics"),  # the old name still reads, and errors name it
        (("eps_v_m = [0.042, 0.015]", "# eps_v_m = [0.042, 0.015]"), "missing key bounds.eps_v_m"),
        (("[planner]", "[planner\n"), "not valid TOML"),
    ],
)
def test_toml_errors_name_the_key(edit, key):
    old, new = edit
    assert old in _PAPER
    _assert_the_error_names(_PAPER.replace(old, new, 1), key)


def test_only_the_required_keys_are_needed():
    text = """
[maneuver]
y0_deg = [-45, 45]
yf_deg = [40, 140]
[bounds]
eps_q = [0.06, 0.06, 0.06, 0.06]
eps_u_Nm = [10, 6]
eps_v_m = [0.042, 0.015]
eps_th0_deg = 2.635605857601787
eps_dv_m_s = [0.01, 0.003]
eps_dth0_deg_s = 0.4583662361046586
"""
    s = Scenario.from_toml(text)
    assert s.robot == fs.RobotParams() and s.n_harmonics == 3
    np.testing.assert_allclose(s.eps_v, Scenario.paper().eps_v, rtol=1e-15)


def test_load_reports_a_missing_file(tmp_path):
    with pytest.raises(fs.InvalidParameterError, match="cannot read scenario file"):
        Scenario.load(tmp_path / "nope.toml")


_angle = st.floats(-3.0, 3.0, allow_nan=False)
_pos = st.floats(1e-4, 1e3, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(y=st.tuples(_angle, _angle, _angle, _angle), eps=st.lists(_pos, min_size=12, max_size=12),
       w=st.tuples(st.floats(0, 100), st.floats(0, 100)), n=st.integers(1, 12))
def test_toml_round_trip_property(y, eps, w, n):
    if (y[0], y[1]) == (y[2], y[3]):
        return
    s = Scenario(fs.RobotParams(), y[:2], y[2:], eps[:4], eps[4:6], eps[6:9], eps[9:12], w[0], w[1], n)
    b = Scenario.from_toml(s.to_toml())
    for f in ("y0", "yf", "eps_q", "eps_u", "eps_v", "eps_dv"):
        np.testing.assert_allclose(getattr(b, f), getattr(s, f), rtol=1e-14, atol=1e-15)
    assert (b.W_q, b.W_u, b.n_harmonics, b.robot) == (s.W_q, s.W_u, s.n_harmonics, s.robot)


# ------------------------------------------------- family_size, one key table


def test_family_size_and_its_old_name_n_harmonics():
    s = Scenario.paper(family_size=5)
    assert s == Scenario.paper(n_harmonics=5) == Scenario.paper().replace(n_harmonics=5)
    assert (s.family_size, s.n_harmonics, s.size) == (5, 5, 5)
    with pytest.raises(AttributeError):
        s.n_harmonics = 4  # read-only: the value lives in family_size
    with pytest.raises(fs.InvalidParameterError, match="n_harmonics is the old name of family_size"):
        Scenario.paper().replace(n_harmonics=4, family_size=5)
    with pytest.raises(fs.InvalidParameterError, match=r"n_harmonics must be an integer in 1\.\.12, got 13"):
        Scenario.paper(n_harmonics=13)  # errors speak of the name the caller used
    text = Scenario.paper(family_size=4).to_toml()
    assert "family_size = 4" in text and "n_harmonics" not in text
    assert Scenario.from_toml(text.replace("family_size = 4", "n_harmonics = 4")).family_size == 4  # older files
    with pytest.raises(fs.InvalidParameterError, match="give one of them"):
        Scenario.from_toml(text.replace("family_size = 4", "family_size = 4\nn_harmonics = 4"))


@pytest.mark.parametrize("key", [k for k in KEYS if k.kind == "number"], ids=lambda k: k.name)
def test_each_file_key_sets_the_entries_it_names_in_its_unit(key):
    """The key table (scenario.KEYS) is what the file reader, the writer and a
    sweep's quantity all use: scaling a key's value in the file scales exactly
    its entries of its field, by its unit factor, and a sweep of that quantity
    makes the same scenario."""
    from flexspace_rs.sweeps import quantity

    base = Scenario.paper(W_q=0.5, W_u=0.25, family="spline", family_size=12, knot_grading=0.5)  # every key in the file
    text = base.to_toml()
    old = getattr(base, key.field)
    n = len(base.eps_q) if key.entries < 0 else key.entries
    picked = list(range(key.first, key.first + n)) if n else [key.first]
    file_value = [old[j] / key.factor * 1.25 for j in picked] if isinstance(old, tuple) else old / key.factor * 1.25
    if n == 0 and isinstance(old, tuple):
        file_value = file_value[0]
    changed = Scenario.from_toml(_set_key(text, key.key, file_value))
    new = getattr(changed, key.field)
    if isinstance(old, tuple):
        for j in range(len(old)):
            assert new[j] == pytest.approx(old[j] * (1.25 if j in picked else 1.0), rel=1e-14)
    else:
        assert new == pytest.approx(old * 1.25, rel=1e-14)
    # A sweep of the same quantity, in the file's unit, lands on the same value.
    name = key.name + ("[0]" if n else "")
    swept = quantity(name, base).apply(base, file_value[0] if isinstance(file_value, list) else file_value)
    got, want = getattr(swept, key.field), new
    if isinstance(old, tuple):
        got, want = got[key.first], new[key.first]
    assert got == pytest.approx(want, rel=1e-14) and got != pytest.approx(old[key.first] if isinstance(old, tuple) else old)


def test_units_and_sweep_names_of_every_field_entry_come_from_the_key_table():
    from flexspace_rs.scenario import field_unit
    from flexspace_rs.sweeps import quantity

    units = {g: [field_unit(f"eps_{g}", i, 4) for i in range(n)] for g, n in (("q", 4), ("u", 2), ("v", 3), ("dv", 3))}
    assert units == {"q": ["m"] * 4, "u": ["N m"] * 2, "v": ["m", "m", "rad"], "dv": ["m/s", "m/s", "rad/s"]}
    base = Scenario.paper()
    # The entry a file holds in its own key (eps_th0_deg) is the same entry as the SI field's eps_v[2].
    by_field, by_key = quantity("eps_v[2]", base), quantity("bounds.eps_th0_deg", base)
    assert by_field.label == "bound on station th0, eps_v[2] [rad]" and by_key.label == "bound on station th0, eps_th0_deg [deg]"
    assert by_field.apply(base, 0.05).eps_v == pytest.approx(by_key.apply(base, 0.05 / DEG).eps_v, rel=1e-15)
    assert by_field.apply(base, 0.05).eps_v[2] == 0.05 and by_field.apply(base, 0.05).eps_v[:2] == base.eps_v[:2]
    assert quantity("eps_dv[2]", base).label == "bound on station dth0, eps_dv[2] [rad/s]"
    assert quantity("planner.n_harmonics", base).name == "planner.family_size"  # the old name of the key
