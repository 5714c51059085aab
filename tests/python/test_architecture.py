"""The package's module graph flows one way (docs/ARCHITECTURE.md): no import
circles, counting the imports inside functions too (a lazy import is a
dependency all the same), and only report/ imports matplotlib."""

import ast
import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parents[2] / "python" / "flexspace_rs"


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    """A module or package of flexspace_rs (the compiled _core counts)."""
    rel = pathlib.Path(*name.split(".")[1:])
    return any((PACKAGE / rel).with_suffix(s).exists() for s in (".py", ".pyi")) or (PACKAGE / rel / "__init__.py").exists()


def _imports(path: pathlib.Path) -> tuple[set[str], set[str]]:
    """(the flexspace_rs modules that path imports, the top-level names of other packages it imports)."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    ours, theirs = set(), set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                (ours if a.name.split(".")[0] == "flexspace_rs" else theirs).add(a.name if a.name.startswith("flexspace_rs") else a.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if node.module.split(".")[0] != "flexspace_rs":
                    theirs.add(node.module.split(".")[0])
                    continue
                base = node.module
            else:
                up = package.split(".")
                up = up[: len(up) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                ours.add(sub if _is_module(sub) else base)
    return ours - {me}, theirs


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p)[0] for p in sorted(PACKAGE.rglob("*.py"))}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_relative_and_lazy_imports():
    g = _graph()
    assert "flexspace_rs._core" in g["flexspace_rs.zero_dynamics"]
    assert "flexspace_rs.zero_dynamics" in g["flexspace_rs.inversion"]
    assert "flexspace_rs.planning" in g["flexspace_rs.sweeps.spec"]  # from ..planning import PlannerOptions
    assert "flexspace_rs.report.sweeps" in g["flexspace_rs.cli.sweep"]  # a lazy import inside a function


#: Circles being removed elsewhere: planning/'s two inverse providers import each
#: other until they meet behind one Protocol (the planner's part of issue 16).
#: Nothing may join this list; empty it when that lands.
KNOWN_CIRCLES: list[list[str]] = []


def test_no_import_circles():
    assert [c for c in _cycles(_graph()) if c not in KNOWN_CIRCLES] == []


def test_only_report_imports_matplotlib():
    users = sorted(_module_name(p) for p in PACKAGE.rglob("*.py") if "matplotlib" in _imports(p)[1])
    assert users and all(m.startswith("flexspace_rs.report") for m in users), users


# ------------------------------------------ facts kept once agree with the core


def test_rigid_joint_angles_is_the_cores_T_y():
    import numpy as np

    import flexspace_rs as fs
    from flexspace_rs.robot import T_Y, rigid_joint_angles

    zd = fs.Robot().zero_dynamics((0.3, 1.2))
    np.testing.assert_array_equal(T_Y, zd.T_y)
    y = np.array([[0.3, 1.2], [-0.5, 0.25]])
    np.testing.assert_allclose(rigid_joint_angles(y), y @ zd.T_y.T, rtol=0, atol=0)
    psi = fs.Robot().rest_state((0.3, 1.2))
    np.testing.assert_allclose(fs.Robot().output(psi), (0.3, 1.2), rtol=0, atol=1e-15)  # y = D psi at q = 0


def test_the_inverse_sample_fields_are_what_the_core_returns():
    import dataclasses

    import numpy as np

    import flexspace_rs as fs
    from flexspace_rs.inversion import DERIVATIVES, SIGNALS

    robot = fs.Robot()
    traj = fs.Trajectory.cycloidal((-0.5, 0.5), (0.5, 2.0), 12.0, 2)
    zd = robot.zero_dynamics((0.0, 1.25))
    raw = robot._core.stable_inverse(zd._core, list(traj.y0), list(traj.yf), traj.tf, traj.coeffs, np.linspace(-1, 13, 7),
                                     "nonlinear", True, traj.family)
    assert set(raw) == set(SIGNALS) | set(DERIVATIVES) | {"horizon"}
    batch = fs.stable_inverse_many(robot, [traj, traj.with_tf(13.0)], np.linspace(-1, 13, 7), derivatives=True)
    one = fs.stable_inverse(robot, traj.with_tf(13.0), np.linspace(-1, 13, 7), derivatives=True)
    for f in dataclasses.fields(fs.inversion.InverseSamples):
        np.testing.assert_allclose(getattr(batch[1], f.name), getattr(one, f.name), rtol=1e-12, atol=1e-15)


def test_trapezoid_weights_integrate_exactly_what_the_rule_should():
    import numpy as np

    from flexspace_rs.quadrature import trapezoid_weights

    t = np.sort(np.random.default_rng(1).uniform(-2.0, 5.0, 40))
    w = trapezoid_weights(t)
    np.testing.assert_allclose(w @ (3 * t - 1), 1.5 * (t[-1] ** 2 - t[0] ** 2) - (t[-1] - t[0]), rtol=1e-13)  # linear: exact
    np.testing.assert_allclose(w @ np.sin(t), np.trapezoid(np.sin(t), t), rtol=1e-13)


#: The order of docs/ARCHITECTURE.md's Python table: a module imports only
#: modules of groups above its own (or of its own package: planning/, sweeps/, report/).
#: "io" (plan files, exports) has its place before the report that may use it.
ORDER = ["_startup", "_memory", "_core", "errors", "_validate", "params", "uncertainty", "quadrature", "trajectory", "zero_dynamics",
         "control", "robot", "inversion", "scenario", "limits", "planning", "compare", "tracking", "flights", "robustness",
         "_forked_team", "studies", "output_folder", "sweeps", "io", "export", "report", "cli", "__main__", ""]
#: Upward reaches being removed elsewhere: planning/continuation's lazy import of
#: compare.nonlinear_check (the planner's part of issue 16). Nothing may join.
KNOWN_UPWARD: set[tuple[str, str]] = set()


def _group(module: str) -> str:
    return module.split(".")[1] if "." in module else ""


def test_imports_point_up_the_architecture_table():
    graph = _graph()
    assert {_group(m) for m in graph} <= set(ORDER), {_group(m) for m in graph} - set(ORDER)
    upward = sorted((a, b) for a, deps in graph.items() for b in deps
                    if _group(a) != _group(b) and ORDER.index(_group(b)) > ORDER.index(_group(a)))
    assert [e for e in upward if e not in KNOWN_UPWARD] == []
