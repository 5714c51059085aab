"""Plan files: what ``flexspace plan`` leaves behind, read back.

- :func:`write_plan` writes the plan JSON of ``flexspace plan`` (every number
  of a :class:`~flexspace_rs.compare.Study`, with a format name and a
  version; schema in docs/plan-schema.md), atomically.
- :func:`load_plan` reads one back into a :class:`~flexspace_rs.Plan`: the
  scenario, tf, the coefficients, the inverse (linear or nonlinear) and the
  family from the file, the stable inverse recomputed from them, and checked
  against the file's own verification peaks.
- :func:`write_atomic`: any file written beside its place and renamed onto it.

Torque tables for a flight computer are in :mod:`flexspace_rs.export`.
Every problem with a file (another version, a missing or wrongly typed field,
a truncated or corrupted file) is an :class:`InvalidParameterError` that names
the field.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .errors import FlexspaceError, InvalidParameterError
from .params import RobotParams
from .planning.grid import DEFAULT_SPACING
from .planning.result import ActiveConstraint, Plan, TfEvaluation, Verification
from .scenario import GROUPS, Scenario, default_file_mode, write_text_atomic

#: The "format" field of a plan file, and the version this code reads and writes.
PLAN_FORMAT = "flexspace-plan"
PLAN_VERSION = 1

#: Two computations of the same peak ratio from the same file agree to this
#: (they are the same arithmetic; more means the file was edited by hand or
#: written by another model).
RECOMPUTE_TOL = 1e-8

# ------------------------------------------------------------- plan files


def plan_document(study: Any, spacing: float = DEFAULT_SPACING) -> dict[str, Any]:
    """The plan file's content (a dict of plain Python) of a Study planned with grid spacing [s]."""
    numbers = study.to_dict()
    return {"format": PLAN_FORMAT, "version": PLAN_VERSION, "inverse": study.plan.inverse.method, "spacing": float(spacing), **numbers}


def write_plan(path: str | os.PathLike, study: Any, spacing: float = DEFAULT_SPACING, headline: str | None = None,
               paper_plan: str | None = None) -> None:
    """Write the plan file of a Study (see docs/plan-schema.md), atomically.
    ``headline`` (the main job's first lines) and ``paper_plan`` (the file name,
    beside this one, of the paper's method planned with it) are kept so that
    ``flexspace show`` re-renders the main job's report whole."""
    doc = plan_document(study, spacing)
    if headline is not None:
        doc["headline"] = headline
    if paper_plan is not None:
        doc["paper_plan"] = paper_plan
    text = json.dumps(doc, indent=2, default=_jsonable, allow_nan=False)
    write_text_atomic(path, text + "\n")


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(f"cannot write {type(x).__name__} as JSON")


class _Fields:
    """Typed access to a parsed plan file; every error names the field's path."""

    def __init__(self, doc: Any, source: str) -> None:
        self.doc, self.source = doc, source

    def bad(self, path: str, why: str) -> InvalidParameterError:
        return InvalidParameterError(f"plan file {self.source}: field {path!r} {why}")

    def get(self, path: str) -> Any:
        node = self.doc
        done = []
        for key in path.split("."):
            if isinstance(node, list) and key.isdigit():  # a list's item, e.g. plan.robustness.corners.0
                if int(key) >= len(node):
                    raise self.bad(".".join(done + [key]), "is missing")
                node = node[int(key)]
            elif not isinstance(node, dict):
                raise self.bad(".".join(done), f"must be an object, got {_kind(node)}")
            elif key not in node:
                raise self.bad(".".join(done + [key]), "is missing")
            else:
                node = node[key]
            done.append(key)
        return node

    def number(self, path: str, node: Any = None, positive: bool = False) -> float:
        x = self.get(path) if node is None else node
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise self.bad(path, f"must be a finite number, got {_kind(x)}")
        if positive and x <= 0:
            raise self.bad(path, f"must be > 0, got {x!r}")
        return float(x)

    def integer(self, path: str, node: Any = None) -> int:
        x = self.get(path) if node is None else node
        if isinstance(x, bool) or not isinstance(x, int):
            raise self.bad(path, f"must be an integer, got {_kind(x)}")
        return x

    def string(self, path: str, node: Any = None, choices: tuple[str, ...] | None = None) -> str:
        x = self.get(path) if node is None else node
        if not isinstance(x, str):
            raise self.bad(path, f"must be a string, got {_kind(x)}")
        if choices is not None and x not in choices:
            raise self.bad(path, f"must be one of {', '.join(map(repr, choices))}, got {x[:40]!r}")
        return x

    def boolean(self, path: str, node: Any = None) -> bool:
        x = self.get(path) if node is None else node
        if not isinstance(x, bool):
            raise self.bad(path, f"must be true or false, got {_kind(x)}")
        return x

    def numbers(self, path: str, shape: tuple[int | None, ...], node: Any = None) -> np.ndarray:
        x = self.get(path) if node is None else node
        want = " x ".join("n" if s is None else str(s) for s in shape)
        try:
            a = np.array(x, dtype=float)
        except (TypeError, ValueError):
            a = None
        ok = (a is not None and a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
              and _all_numbers(x))
        if not ok:
            raise self.bad(path, f"must be an array of {want} numbers, got {_kind(x)}")
        if not np.all(np.isfinite(a)):
            raise self.bad(path, "must hold finite numbers only")
        return a

    def groups(self, path: str, sizes: dict[str, int]) -> dict[str, np.ndarray]:
        return {g: self.numbers(f"{path}.{g}", (sizes[g],)) for g in GROUPS}


def _all_numbers(x: Any) -> bool:
    if isinstance(x, list):
        return all(_all_numbers(v) for v in x)
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(x: Any) -> str:
    if x is None:
        return "null"
    if isinstance(x, dict):
        return "an object"
    if isinstance(x, list):
        return f"a list of {len(x)}"
    return f"{type(x).__name__} {str(x)[:40]!r}"


def read_plan_document(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed plan file, its format and version checked."""
    source = os.fspath(path)
    try:
        with open(source, "r", encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise InvalidParameterError(f"plan file {source}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InvalidParameterError(f"plan file {source}: cannot be read ({e})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InvalidParameterError(
            f"plan file {source}: not valid JSON at line {e.lineno}, column {e.colno} ({e.msg}): truncated or corrupted"
        ) from None
    f = _Fields(doc, source)
    if not isinstance(doc, dict):
        raise InvalidParameterError(f"plan file {source}: must hold a JSON object, got {_kind(doc)}")
    if "format" not in doc or "version" not in doc:
        missing = "format" if "format" not in doc else "version"
        raise f.bad(missing, f"is missing: not a versioned {PLAN_FORMAT} file (files written before version 1 "
                             "have none; plan again to write one)")
    f.string("format", choices=(PLAN_FORMAT,))
    version = f.integer("version")
    if version != PLAN_VERSION:
        raise f.bad("version", f"is {version}; this flexspace_rs reads version {PLAN_VERSION} only")
    return doc


@dataclass(frozen=True)
class PlanFile:
    """A plan file read back.

    Attributes:
        path: where it was read from.
        plan: the :class:`Plan` (its inverse recomputed).
        spacing: the planner's grid spacing [s].
        pd_gains: (kp, kd) of the Table 2 comparison [N m/rad], [N m s/rad], per joint.
        check_gains: (kp, kd) of the nonlinear check's light PD (0: feed-forward).
        document: the parsed JSON.
        headline: the main job's first lines ("" for a single plan).
        paper_plan: the path of the paper's method's plan file beside it ("" if none).
    """

    path: str
    plan: Plan
    spacing: float
    pd_gains: tuple[tuple[float, float], tuple[float, float]]
    check_gains: tuple[tuple[float, float], tuple[float, float]]
    document: dict[str, Any]
    headline: str = ""
    paper_plan: str = ""


def _robot(f: _Fields, at: str) -> RobotParams:
    """The RobotParams at the dotted path ``at``: every field, no other key."""
    robot_fields = {fl.name: fl for fl in dataclasses.fields(RobotParams)}
    robot = f.get(at)
    if not isinstance(robot, dict):
        raise f.bad(at, f"must be an object, got {_kind(robot)}")
    kw: dict[str, Any] = {}
    for name in robot_fields:
        path = f"{at}.{name}"
        if name in ("n_modes",):
            kw[name] = f.integer(path)
        elif name == "root_convention":
            kw[name] = f.string(path)
        elif isinstance(f.get(path), list):
            kw[name] = tuple(f.numbers(path, (2,)))
        else:
            kw[name] = f.number(path)
    extra = sorted(set(robot) - set(robot_fields))
    if extra:
        raise f.bad(f"{at}.{extra[0]}", "is not a robot parameter")
    try:
        return RobotParams(**kw)
    except InvalidParameterError as e:
        raise f.bad(at, f"is invalid: {e}") from None


def _scenario(f: _Fields) -> Scenario:
    params = _robot(f, "scenario.robot")
    nq = 2 * params.n_modes
    at = f.get("scenario.linearize_at")
    sc = {
        "robot": params,
        "y0": tuple(f.numbers("scenario.y0", (2,))), "yf": tuple(f.numbers("scenario.yf", (2,))),
        "eps_q": tuple(f.numbers("scenario.eps_q", (nq,))), "eps_u": tuple(f.numbers("scenario.eps_u", (2,))),
        "eps_v": tuple(f.numbers("scenario.eps_v", (3,))), "eps_dv": tuple(f.numbers("scenario.eps_dv", (3,))),
        "W_q": f.number("scenario.W_q"), "W_u": f.number("scenario.W_u"),
        "family": f.string("scenario.family"), "n_harmonics": f.integer("scenario.n_harmonics"),
        "linearize_at": f.string("scenario.linearize_at") if isinstance(at, str) else tuple(f.numbers("scenario.linearize_at", (2,))),
        "torque": f.string("scenario.torque"),
        # optional (older files: absent, the non-causal plan)
        "causal": f.boolean("scenario.causal") if "causal" in f.get("scenario") else False,
        "knot_grading": f.number("scenario.knot_grading") if f.get("scenario").get("knot_grading") is not None else None,
    }
    try:
        return Scenario(**sc)
    except InvalidParameterError as e:
        raise f.bad("scenario", f"is invalid: {e}") from None


def _gains(f: _Fields, path: str) -> tuple[tuple[float, float], tuple[float, float]]:
    kp = f.numbers(f"{path}.kp", (2,))
    kd = f.numbers(f"{path}.kd", (2,))
    if np.any(kp < 0) or np.any(kd < 0):
        raise f.bad(path, "gains must be >= 0")
    return (float(kp[0]), float(kp[1])), (float(kd[0]), float(kd[1]))


def _history(f: _Fields) -> tuple[TfEvaluation, ...]:
    items = f.get("plan.history")
    if not isinstance(items, list):
        raise f.bad("plan.history", f"must be a list, got {_kind(items)}")
    out = []
    for i, item in enumerate(items):
        p = f"plan.history.{i}"
        if not isinstance(item, dict):
            raise f.bad(p, f"must be an object, got {_kind(item)}")
        g = lambda k: p + "." + k  # noqa: E731
        for k in ("tf", "r", "feasible", "J_e", "objective", "active", "status", "phase", "iterations", "subproblems", "wall_time"):
            if k not in item:
                raise f.bad(g(k), "is missing")
        out.append(TfEvaluation(
            tf=f.number(g("tf"), item["tf"]), r=f.number(g("r"), item["r"]), feasible=f.boolean(g("feasible"), item["feasible"]),
            J_e=f.number(g("J_e"), item["J_e"]), objective=f.number(g("objective"), item["objective"]),
            active=f.string(g("active"), item["active"]), status=f.string(g("status"), item["status"]),
            phase=f.string(g("phase"), item["phase"]), iterations=f.integer(g("iterations"), item["iterations"]),
            subproblems=f.integer(g("subproblems"), item["subproblems"]), wall_time=f.number(g("wall_time"), item["wall_time"]),
            start=f.string(g("start"), item["start"]) if "start" in item else "",  # optional: where the loop started
        ))
    return tuple(out)


def _robustness(f: _Fields, sc: Scenario, sizes: dict[str, int]) -> Any:
    """The optional ``plan.robustness`` of a robust plan's file (issue 15) as a
    :class:`~flexspace_rs.robustness.Robustness`, or None: the uncertainty set,
    the design bounds (before tightening), the feedback, the bound factors, and
    the tuning Monte Carlo, its models drawn again from (uncertainty, samples, seed)."""
    from .flights import Flight, Flights
    from .robustness import METHODS, RobustIteration, Robustness
    from .uncertainty import Uncertainty

    plan_node = f.get("plan")
    if not isinstance(plan_node, dict) or plan_node.get("robustness") is None:
        return None
    r = "plan.robustness"
    method = f.string(f"{r}.method", choices=METHODS)
    u = f.get(f"{r}.uncertainty")
    if not isinstance(u, dict):
        raise f.bad(f"{r}.uncertainty", f"must be an object, got {_kind(u)}")
    try:
        unc = Uncertainty(**u)
    except (InvalidParameterError, TypeError) as e:
        raise f.bad(f"{r}.uncertainty", f"is invalid: {e}") from None
    design = {f"eps_{g}": tuple(f.numbers(f"{r}.design_bounds.eps_{g}", (sizes[g],))) for g in GROUPS}
    try:
        original = sc.replace(uncertainty=unc, **design)
    except InvalidParameterError as e:
        raise f.bad(f"{r}.design_bounds", f"is invalid: {e}") from None
    samples, seed = f.integer(f"{r}.samples"), f.integer(f"{r}.seed")
    if samples < 1 or seed < 0:
        raise f.bad(f"{r}.samples", f"and seed must be >= 1 and >= 0, got {samples} and {seed}")
    t = f"{r}.tuning"
    peaks = {g: f.numbers(f"{t}.peaks.{g}", (samples, sizes[g])) for g in GROUPS}
    tips = f.numbers(f"{t}.tip_errors", (samples, 2))
    robots = unc.sample(samples, seed, original.robot)
    flights = Flights(tuple(Flight(robots[i], {g: peaks[g][i] for g in GROUPS}, tips[i]) for i in range(samples)),
                      f.string(f"{t}.feedback"), original.bounds())
    iterations = []
    items = f.get(f"{r}.iterations")
    if not isinstance(items, list):
        raise f.bad(f"{r}.iterations", f"must be a list, got {_kind(items)}")
    for i, item in enumerate(items):
        p = f"{r}.iterations.{i}"
        corner = f.get(f"{p}.corner_worst") if isinstance(item, dict) and "corner_worst" in item else None
        iterations.append(RobustIteration(f.groups(f"{p}.factors", sizes), f.number(f"{p}.tf", positive=True),
                                          f.groups(f"{p}.worst_peaks", sizes), f.integer(f"{p}.violations"),
                                          None if corner is None else f.number(f"{p}.corner_worst")))
    corners = f.get(f"{r}.corners") if "corners" in plan_node["robustness"] else []
    if not isinstance(corners, list):
        raise f.bad(f"{r}.corners", f"must be a list, got {_kind(corners)}")
    return Robustness(original, f.number(f"{r}.nominal_tf", positive=True), f.groups(f"{r}.factors", sizes),
                      tuple(iterations), samples, seed, flights, f.string(f"{r}.feedback"),
                      f.boolean(f"{r}.converged"), method, tuple(_robot(f, f"{r}.corners.{i}") for i in range(len(corners))))


def load_plan_file(path: str | os.PathLike) -> PlanFile:
    """Read a plan file written by ``flexspace plan`` (or :func:`write_plan`).

    The scenario, tf, coefficients, inverse method and family come from the
    file; the stable inverse is recomputed from them on the planner's grid and
    its peaks must equal the file's verification peaks (to RECOMPUTE_TOL); the
    search's record (status, active bound, peaks, history, wall time) is the file's.

    Raises:
        InvalidParameterError: another version, a missing or wrongly typed
            field, a truncated or corrupted file, or coefficients that do not
            give the file's peaks; the message names the field.
    """
    from .planning.components import Components
    from .planning.plan import _verify
    from .planning.provider import INVERSES, family_trajectory

    doc = read_plan_document(path)
    f = _Fields(doc, os.fspath(path))
    inverse = f.string("inverse", choices=INVERSES)
    spacing = f.number("spacing", positive=True)
    sc = _scenario(f)
    sizes = {"q": 2 * sc.robot.n_modes, "u": 2, "v": 3, "dv": 3}
    tf = f.number("plan.tf", positive=True)
    c = f.numbers("plan.coeffs", (sc.n_harmonics, 2))
    try:
        trajectory = family_trajectory(sc, tf, c)
    except InvalidParameterError as e:
        raise f.bad("plan.coeffs", f"are not a trajectory of the scenario's family: {e}") from None
    a = "plan.active."
    active = ActiveConstraint(
        group=f.string(a + "group", choices=GROUPS), index=f.integer(a + "index"), name=f.string(a + "name"),
        label=f.string(a + "label"), ratio=f.number(a + "ratio"), time=f.number(a + "time"),
    )
    bracket = f.get("plan.tf_bracket")
    tf_bracket = None if bracket is None else tuple(float(x) for x in f.numbers("plan.tf_bracket", (2,)))
    v = "plan.verification."
    stored = Verification(
        points=f.integer(v + "points"), fine_points=f.integer(v + "fine_points"), peaks=f.groups(v + "peaks", sizes),
        fine_peaks=f.groups(v + "fine_peaks", sizes), passed=f.boolean(v + "passed"),
    )
    pd_gains = _gains(f, "table2.pd")
    check_gains = _gains(f, "nonlinear_check")
    plan_fields = dict(
        scenario=sc, tf=tf, coeffs=c, trajectory=trajectory, status=f.string("plan.status"), active=active,
        peaks=f.groups("plan.peaks", sizes), peak_times=f.groups("plan.peak_times", sizes), J_e=f.number("plan.J_e"),
        objective=f.number("plan.objective"), tf_bracket=tf_bracket, history=_history(f), verification=stored,
        wall_time=f.number("plan.wall_time"),
    )
    try:
        inv, ver = _verify(sc, Components.of(sc), tf, c.ravel(), spacing, inverse)
    except FlexspaceError as e:
        raise InvalidParameterError(f"plan file {f.source}: its plan cannot be recomputed: {e}") from None
    for name, mine, theirs in (("peaks", ver.peaks, stored.peaks), ("fine_peaks", ver.fine_peaks, stored.fine_peaks)):
        gap = max(float(np.max(np.abs(mine[g] - theirs[g]))) for g in GROUPS)
        if gap > RECOMPUTE_TOL or ver.points != stored.points:
            raise f.bad(f"plan.verification.{name}", f"differs from the peaks recomputed from the file's scenario, tf and "
                        f"coefficients by {gap:.3g} (on {ver.points} vs {stored.points} points): the file was edited or "
                        "written by another model")
    headline = f.string("headline") if "headline" in doc else ""
    paper_plan = ""
    if "paper_plan" in doc:
        name = f.string("paper_plan")
        if os.path.basename(name) != name or name in ("", ".", ".."):
            raise f.bad("paper_plan", f"must be a file name beside the plan file, got {name!r}")
        paper_plan = os.path.join(os.path.dirname(os.fspath(path)), name)
    robustness = _robustness(f, sc, sizes)
    if robustness is None:
        plan = Plan(inverse=inv, **plan_fields)
    else:
        from .robustness import RobustPlan

        plan = RobustPlan(inverse=inv, **plan_fields, robustness=robustness)
    return PlanFile(os.fspath(path), plan, spacing, pd_gains, check_gains, doc, headline, paper_plan)


def load_plan(path: str | os.PathLike) -> Plan:
    """The :class:`Plan` of a plan file written by ``flexspace plan`` (see :func:`load_plan_file`)."""
    return load_plan_file(path).plan


def write_atomic(path: str | os.PathLike, save: Callable[[str], None], suffix: str) -> None:
    """Call save(tmp) on a temporary file beside ``path`` (name ending in ``suffix``), then os.replace it onto ``path``."""
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=os.path.dirname(os.path.abspath(path)))
    os.close(fd)
    try:
        save(tmp)
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
