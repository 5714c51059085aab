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
    assert "flexspace_rs.report.sweeps" in g["flexspace_rs.cli"]  # a lazy import inside a function


#: Circles being removed elsewhere: planning/'s two inverse providers import each
#: other until they meet behind one Protocol (the planner's part of issue 16).
#: Nothing may join this list; empty it when that lands.
KNOWN_CIRCLES = [["flexspace_rs.planning.nonlinear_provider", "flexspace_rs.planning.provider"]]


def test_no_import_circles():
    assert [c for c in _cycles(_graph()) if c not in KNOWN_CIRCLES] == []


def test_only_report_imports_matplotlib():
    users = sorted(_module_name(p) for p in PACKAGE.rglob("*.py") if "matplotlib" in _imports(p)[1])
    assert users and all(m.startswith("flexspace_rs.report") for m in users), users
