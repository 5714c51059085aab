"""Many plans at once: :func:`plan_many` plans a list of scenarios on local
processes (all cores by default: on Linux this process and children forked
from it, :mod:`flexspace_rs._forked_team`) or on any :class:`concurrent.futures.Executor`,
Dask distributed's ``Client.get_executor()`` included (the extra
``flexspace_rs[distributed]``), and returns one :class:`Outcome` per scenario,
in order. A scenario that fails is that item's failure; the batch goes on.

What crosses the process boundary is plain data: the frozen :class:`Scenario`
out and a compact :class:`PlanSummary` back (a :class:`Plan` holds the Rust
core's objects, which do not pickle; plan one scenario again with
:func:`flexspace_rs.plan` and ``initial_bracket=summary.tf_bracket`` to get the
full Plan in two or three tf evaluations).

Warm starts: with ``warm_start=True`` each item starts from another's
coefficients and tf bracket (``plan(..., initial_coeffs=,
initial_bracket=)``): by default the list is cut into ``chains`` contiguous
runs planned in parallel, each item starting from its predecessor's plan
(neighbouring scenarios should then be neighbours in the list); with
``parents``, item i starts from item ``parents[i]``'s plan, and is planned as
soon as that one is done, as many at once as the executor runs (a tree of
warm starts: the sweeps of :mod:`flexspace_rs.sweeps` start each point of a
2-D grid from its neighbour, so that the cores never wait on one long chain).
Which plan starts which is fixed by the list and ``parents`` (or ``chains``)
alone, never by which worker finished first.
"""

from __future__ import annotations

import concurrent.futures as cf
import inspect
import math
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TextIO, Union

import numpy as np

from ._forked_team import children_of, fork_is_safe, run_together
from ._validate import _short, as_choice
from .errors import InvalidParameterError
from .planning import ActiveConstraint, Plan, PlannerOptions, plan
from .quadrature import trapezoid_weights
from .scenario import GROUPS, Scenario


@dataclass(frozen=True)
class PlanSummary:
    """The numbers of a :class:`Plan`, without its signals (picklable, small).

    Attributes:
        tf: maneuver time [s]; coeffs: (n, 2) coefficients of (5).
        status: "optimal" or "evaluation_limit" (see :class:`Plan`).
        active: the :class:`ActiveConstraint` the plan touches.
        peaks: group -> (k,) each component's peak |x| / eps.
        J_e: the energy term (4) [s]; objective: tf + J_e [s].
        int_q, int_u: the unweighted integrals int |q|_2 dt [m s] and
            int |u|_2 dt [N m s] on the plan's grid (J_e = W_q int_q + W_u int_u
            up to the quadrature), the axes of a weights trade-off.
        tf_bracket: (infeasible, feasible) tf [s] of the W = 0 search, or None.
        verified: the bounds hold on the dense and the 4x finer grid.
        evaluations: tf values tried; iterations: SCP iterations in all.
        wall_time: [s] of the planning.
    """

    tf: float
    coeffs: np.ndarray
    status: str
    active: ActiveConstraint
    peaks: dict[str, np.ndarray]
    J_e: float
    objective: float
    int_q: float
    int_u: float
    tf_bracket: tuple[float, float] | None
    verified: bool
    evaluations: int
    iterations: int
    wall_time: float

    @classmethod
    def of(cls, p: Plan) -> "PlanSummary":
        inv = p.inverse
        w = trapezoid_weights(np.asarray(inv.t))
        return cls(
            tf=float(p.tf),
            coeffs=np.array(p.coeffs, dtype=float),
            status=p.status,
            active=p.active,
            peaks={g: np.array(p.peaks[g], dtype=float) for g in GROUPS},
            J_e=float(p.J_e),
            objective=float(p.objective),
            int_q=float(w @ np.linalg.norm(inv.q, axis=1)),
            int_u=float(w @ np.linalg.norm(inv.u, axis=1)),
            tf_bracket=None if p.tf_bracket is None else (float(p.tf_bracket[0]), float(p.tf_bracket[1])),
            verified=bool(p.verification.passed),
            evaluations=len(p.history),
            iterations=sum(e.iterations for e in p.history),
            wall_time=float(p.wall_time),
        )

    #: Plan's own margins and max_ratio: the same rule on the same peaks.
    margins = Plan.margins
    max_ratio = Plan.max_ratio

    def to_dict(self) -> dict[str, Any]:
        """Every number as plain Python (for JSON)."""
        return {
            "tf": self.tf, "coeffs": self.coeffs.tolist(), "status": self.status, "active": self.active.to_dict(),
            "peaks": {g: v.tolist() for g, v in self.peaks.items()}, "J_e": self.J_e, "objective": self.objective,
            "int_q": self.int_q, "int_u": self.int_u,
            "tf_bracket": list(self.tf_bracket) if self.tf_bracket else None, "verified": self.verified,
            "evaluations": self.evaluations, "iterations": self.iterations, "wall_time": self.wall_time,
        }


@dataclass(frozen=True)
class PlanFailure:
    """Why one scenario of a batch has no plan: the exception's type name and message."""

    type: str
    message: str

    @property
    def deterministic(self) -> bool:
        """True for the library's own errors (infeasible, bad input, ...), which
        planning again would repeat; False for the others (a worker lost, ...)."""
        return self.type in _LIBRARY_ERRORS

    def __str__(self) -> str:
        return f"{self.type}: {self.message}"


@dataclass(frozen=True)
class Outcome:
    """One item of :func:`plan_many`: its scenario and either a plan or an error.

    Attributes:
        index: position in the list given to :func:`plan_many`.
        scenario: the :class:`Scenario`.
        plan: a :class:`PlanSummary`, or None if the planning failed.
        error: a :class:`PlanFailure`, or None if it succeeded.
        warm: True if it started from a neighbour's plan.
        wall_time: [s] spent on it where it ran; cpu_time: [s] of CPU there
            (what the plan cost, whatever else the machine was doing).
    """

    index: int
    scenario: Scenario
    plan: PlanSummary | None
    error: PlanFailure | None
    warm: bool = False
    wall_time: float = 0.0
    cpu_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


def _library_errors() -> frozenset[str]:
    from . import errors

    return frozenset(n for n in errors.__all__ if isinstance(getattr(errors, n), type))


_LIBRARY_ERRORS = _library_errors()

#: What ``progress`` may be: True (a bar on stderr), False/None, or a callable
#: ``(done, total, outcome)``.
ProgressArg = Union[bool, None, Callable[[int, int, Outcome], None]]


# ------------------------------------------------------------------ worker


def warm_kwargs(scenario: Scenario, seed: PlanSummary | Plan | None) -> dict[str, Any]:
    """The :func:`plan` keyword arguments that start ``scenario`` from a
    neighbour's plan: its tf bracket, and its coefficients when the family
    size agrees (harmonics of a smaller size padded with zero rows: the same
    trajectory). Empty without a seed."""
    if seed is None:
        return {}
    kw: dict[str, Any] = {"initial_bracket": seed.tf_bracket if seed.tf_bracket else (seed.tf, seed.tf)}
    c, n = np.asarray(seed.coeffs, dtype=float), scenario.family_size
    if c.shape == (n, 2):
        kw["initial_coeffs"] = c
    elif getattr(scenario, "family", "harmonic") == "harmonic" and c.ndim == 2 and c.shape[1] == 2 and c.shape[0] < n:
        kw["initial_coeffs"] = np.vstack([c, np.zeros((n - c.shape[0], 2))])
    return kw


def plan_one(scenario: Scenario, plan_kwargs: dict[str, Any], seed: PlanSummary | None = None):
    """Plan one scenario where it runs (a worker process, a Dask worker or here).

    Returns (PlanSummary or None, PlanFailure or None, wall time [s], CPU time
    [s] of this thread); never raises for a failed plan.
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        warm = warm_kwargs(scenario, seed) if seed is not None and isinstance(scenario, Scenario) else {}
        try:
            p = plan(scenario, **plan_kwargs, **warm)
        except InvalidParameterError as e:
            if not (warm and str(e).startswith("initial_")):
                raise
            p = plan(scenario, **plan_kwargs)  # the neighbour's plan does not fit this scenario's family: cold
        summary = PlanSummary.of(p)
        return summary, None, time.perf_counter() - t0, time.thread_time() - c0
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # noqa: BLE001 (a pyo3 PanicException is a BaseException)
        return None, PlanFailure(type(e).__name__, str(e)), time.perf_counter() - t0, time.thread_time() - c0


# --------------------------------------------------------------- executors


def local_executor(workers: int | None = None) -> cf.ProcessPoolExecutor:
    """A pool of ``workers`` local processes (default: every core), to keep
    across many :func:`plan_many` calls (``executor=``). plan_many's own
    local processes are this pool only where it cannot fork its team (see
    its ``workers``).

    On Linux, from a caller that runs no other thread, the workers are forked
    from the caller itself: they start in milliseconds with everything it has
    imported (the core keeps its thread pool per process, so a forked worker
    builds its own). Otherwise (other threads, e.g. a Dask client's, which a
    fork would copy mid-work; or no ``fork`` on this platform) they come from
    a fork server that has imported flexspace_rs once.
    """
    n = (os.cpu_count() or 1) if workers is None else workers
    methods = multiprocessing.get_all_start_methods()
    if fork_is_safe():
        return cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork"))
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if "forkserver" in methods:
        ctx.set_forkserver_preload(["flexspace_rs.studies", "scipy.optimize"])  # what a first plan imports
    return cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx)


def executor_width(executor: cf.Executor | None, workers: int | None = None) -> int:
    """How many plans ``executor`` runs at once (its workers; Dask: its threads)."""
    if executor is None:
        return workers or os.cpu_count() or 1
    n = getattr(executor, "_max_workers", None)
    if isinstance(n, int) and n > 0:
        return n
    client = getattr(executor, "_client", None)  # distributed.cfexecutor.ClientExecutor
    if client is not None:
        try:
            return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
        except Exception:  # noqa: BLE001
            pass
    return os.cpu_count() or 1


class _Serial:
    """Runs each task at once, here (workers=1: no processes, no pickling)."""

    def submit(self, fn: Callable, *args: Any) -> cf.Future:
        f: cf.Future = cf.Future()
        try:
            f.set_result(fn(*args))
        except BaseException as e:  # noqa: BLE001
            f.set_exception(e)
        return f


# ------------------------------------------------------------------- batch


def plan_many(
    scenarios: Sequence[Scenario],
    executor: cf.Executor | None = None,
    progress: ProgressArg = True,
    *,
    workers: int | None = None,
    warm_start: bool = False,
    chains: int | None = None,
    parents: Sequence[int | None] | None = None,
    seeds: Sequence[PlanSummary | None] | None = None,
    on_outcome: Callable[[Outcome], None] | None = None,
    **plan_kwargs: Any,
) -> list[Outcome]:
    """Plan every scenario; one :class:`Outcome` per scenario, in order.

    Args:
        scenarios: the :class:`Scenario` list (any iterable of them; one
            Scenario alone is refused: pass ``[scenario]``, or use
            :func:`flexspace_rs.plan`).
        executor: where to plan: None (default) for ``workers`` local
            processes, or any :class:`concurrent.futures.Executor`, e.g. a
            ``ThreadPoolExecutor`` or Dask's ``Client(...).get_executor()``
            (left running for the caller to close).
        progress: True for a bar with the time left on stderr, False for
            none, or a callable ``(done, total, outcome)``.
        workers: local processes when ``executor`` is None (default: every
            core); 1 plans in this process, one after the other. On Linux,
            from a caller that runs no other thread, this process plans too,
            beside ``workers - 1`` children forked from it
            (:mod:`flexspace_rs._forked_team`; outcomes the children finish
            reach ``on_outcome`` and ``progress`` between this process's
            own plans); elsewhere they are :func:`local_executor`'s pool.
        warm_start: start each scenario from another's plan (see the module
            doc): its predecessor's, the list planned as ``chains`` parallel
            runs (default: as many as the executor has workers), or its
            ``parents`` entry's.
        seeds: optional, one per scenario: a plan to warm-start it from when
            its predecessor gives none (a resumed sweep's finished neighbours).
        on_outcome: called here with each outcome as it completes (any
            order); an exception it raises stops the batch and propagates.
        chains: the number of warm-start runs (a positive integer).
        parents: with ``warm_start``, instead of ``chains``: one entry per
            scenario, the index of an earlier item (``0 <= parents[i] < i``)
            whose plan starts item i, or None (item i starts cold, or from
            ``seeds[i]``); item i is planned as soon as its parent is done.
        **plan_kwargs: passed to :func:`flexspace_rs.plan` (``options``,
            ``inverse``; not ``progress``).

    Returns:
        list of :class:`Outcome`, ``outcomes[i]`` for ``scenarios[i]``; a
        failure (infeasible scenario, bad input, lost worker) is that item's
        ``error`` and never stops the batch.

    Raises:
        InvalidParameterError: bad arguments of plan_many itself (a single
            Scenario, an item that is not one, options of the wrong type) or
            unknown plan keyword arguments, all before anything is planned
            (rather than one failure per item).
    """
    scenarios = _scenario_list(scenarios)
    n = len(scenarios)
    if not isinstance(warm_start, (bool, np.bool_)):
        raise InvalidParameterError(f"warm_start must be True or False, got {_short(warm_start)}")
    _check_plan_kwargs(plan_kwargs, warm_start)
    for name, v in (("workers", workers), ("chains", chains)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
            raise InvalidParameterError(f"{name} must be a positive integer (or None), got {_short(v)}")
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise InvalidParameterError(f"executor must be a concurrent.futures.Executor, got {type(executor).__name__}")
    if on_outcome is not None and not callable(on_outcome):
        raise InvalidParameterError(f"on_outcome must be None or a callable taking an Outcome, got {_short(on_outcome)}")
    if seeds is not None:
        try:
            if isinstance(seeds, (str, bytes, dict)):
                raise TypeError
            seeds = list(seeds)
        except TypeError:  # not a sequence (a number, a 0-d array, ...)
            raise InvalidParameterError(f"seeds must be None or a list of one PlanSummary (or None) per scenario, got {_short(seeds)}") from None
        if len(seeds) != n:
            raise InvalidParameterError(f"seeds must have one entry per scenario ({n}), got {len(seeds)}")
        bad = next((i for i, x in enumerate(seeds)
                    if x is not None and not all(hasattr(x, a) for a in ("tf", "tf_bracket", "coeffs"))), None)
        if bad is not None:
            raise InvalidParameterError(f"seeds[{bad}] must be a PlanSummary, a Plan or None, got {_short(seeds[bad])}")
    if parents is not None:
        parents = _parent_list(parents, n, warm_start, chains)
    report = _progress_function(progress, n)
    n_local = min(n, workers or os.cpu_count() or 1)
    own = executor is None and n_local > 1
    together = own and fork_is_safe()  # this process and n_local - 1 forked children (_forked_team)
    ex: Any = None if together else (local_executor(n_local) if own else (_Serial() if executor is None else executor))
    width = n_local if together else (1 if isinstance(ex, _Serial) else executor_width(ex, n_local if own else None))
    if parents is None:
        parents = [None] * n
        if warm_start:  # contiguous chains: each item from its predecessor, but the first of each
            k = max(1, min(n, chains if chains is not None else width))
            starts = set(np.linspace(0, n, k + 1).round().astype(int)[:-1].tolist())
            parents = [None if i in starts else i - 1 for i in range(n)]
    out: list[Outcome | None] = [None] * n
    deliver = _deliverer(scenarios, out, report, on_outcome)
    if together:
        run_together(n_local, parents, seeds, _seed_width(scenarios, seeds),
                      lambda i, seed: plan_one(scenarios[i], plan_kwargs, seed), deliver)
        return [o for o in out if o is not None]
    try:
        _schedule(ex, scenarios, parents, seeds, plan_kwargs, deliver)
    except BaseException:
        if own:
            ex.shutdown(wait=False, cancel_futures=True)
            own = False
        raise
    finally:
        if own:
            ex.shutdown(wait=True)
    return [o for o in out if o is not None]


def _seed_width(scenarios: Sequence[Scenario], seeds: Sequence[Any] | None) -> int:
    """The most coefficients a warm start of this batch can carry (its plans', its seeds')."""
    given = [np.asarray(x.coeffs).size for x in seeds or () if x is not None]
    return max([2 * s.family_size for s in scenarios] + given)


def _scenario_list(scenarios: Any) -> list[Scenario]:
    """The scenarios as a list, each checked: one Scenario alone is refused
    (plan_many returns one outcome per item of a list: give [scenario], or use
    plan() for one)."""
    if isinstance(scenarios, Scenario):
        raise InvalidParameterError(
            "scenarios must be a list of Scenario, got one Scenario: pass [scenario] (or plan it with plan())")
    if isinstance(scenarios, (str, bytes, dict)) or not hasattr(scenarios, "__iter__"):
        raise InvalidParameterError(f"scenarios must be a list of Scenario, got {_short(scenarios)}")
    try:
        out = list(scenarios)
    except TypeError:  # e.g. a 0-d array
        raise InvalidParameterError(f"scenarios must be a list of Scenario, got {_short(scenarios)}") from None
    bad = next((i for i, s in enumerate(out) if not isinstance(s, Scenario)), None)
    if bad is not None:
        raise InvalidParameterError(f"scenarios[{bad}] must be a flexspace_rs.Scenario, got {_short(out[bad])}")
    return out


def _check_plan_kwargs(kw: dict[str, Any], warm_start: bool) -> None:
    try:
        inspect.signature(plan).bind(None, **kw)
    except TypeError as e:
        raise InvalidParameterError(f"plan_many: bad keyword argument for plan(): {e}") from None
    if "options" in kw and kw["options"] is not None and not isinstance(kw["options"], PlannerOptions):
        raise InvalidParameterError(f"options must be a PlannerOptions, got {type(kw['options']).__name__}")
    if "inverse" in kw:
        as_choice("inverse", kw["inverse"], ("linear", "nonlinear"))
    if warm_start and ({"initial_coeffs", "initial_bracket"} & kw.keys()):
        raise InvalidParameterError("warm_start=True sets initial_coeffs and initial_bracket itself; do not pass them")


def _parent_list(parents: Any, n: int, warm_start: bool, chains: int | None) -> list[int | None]:
    """``parents`` checked: one entry per scenario, None or an earlier index."""
    if not warm_start:
        raise InvalidParameterError("parents is for warm_start=True (which plan starts which)")
    if chains is not None:
        raise InvalidParameterError("give chains or parents, not both")
    try:
        if isinstance(parents, (str, bytes, dict)):
            raise TypeError
        parents = list(parents)
    except TypeError:
        raise InvalidParameterError(f"parents must be a list of one index (or None) per scenario, got {_short(parents)}") from None
    if len(parents) != n:
        raise InvalidParameterError(f"parents must have one entry per scenario ({n}), got {len(parents)}")
    out: list[int | None] = []
    for i, p in enumerate(parents):
        if p is not None and (isinstance(p, (bool, np.bool_)) or not isinstance(p, (int, np.integer)) or not 0 <= p < i):
            raise InvalidParameterError(
                f"parents[{i}] must be None or the index of an earlier scenario (0 <= parents[{i}] < {i}), got {_short(p)}")
        out.append(None if p is None else int(p))
    return out


def _deliverer(scenarios, out, report, on_outcome) -> Callable[[int, bool, Any], PlanSummary | None]:
    """``deliver(i, warm, result)``: item i's Outcome recorded, then given to
    ``on_outcome`` and the progress report. ``result`` is plan_one's tuple, or
    the exception that stands for it (a lost task); returns its plan's summary."""
    done = 0

    def deliver(i: int, warm: bool, result: Any) -> PlanSummary | None:
        nonlocal done
        if isinstance(result, BaseException):  # the executor lost the task: a failure of this item
            summary, failure, wall, cpu = None, PlanFailure(type(result).__name__, str(result) or repr(result)), 0.0, 0.0
        else:
            summary, failure, wall, cpu = result
        o = Outcome(i, scenarios[i], summary, failure, warm, wall, cpu)
        out[i] = o
        done += 1
        if on_outcome is not None:
            on_outcome(o)
        if report is not None:
            report(done, len(out), o)
        return summary

    return deliver


def _schedule(ex, scenarios, parents, seeds, plan_kwargs, deliver) -> None:
    """Submit every item whose parent is done (at once: those without one);
    a finished item submits its children, each starting from its plan (a
    failed one passes on the seed it was given)."""
    children = children_of(parents)
    pending: dict[cf.Future, tuple[int, Any]] = {}  # future -> (item, seed used)

    def submit(i: int, seed: PlanSummary | None) -> None:
        if seed is None and seeds is not None:
            seed = seeds[i]
        try:
            f = ex.submit(plan_one, scenarios[i], plan_kwargs, seed)
        except Exception as e:  # noqa: BLE001 (e.g. a broken pool: this item's failure, like a lost task)
            f = cf.Future()
            f.set_exception(e)
        pending[f] = (i, seed)

    for i, p in enumerate(parents):
        if p is None:
            submit(i, None)
    while pending:
        finished, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
        for f in sorted(finished, key=lambda f: pending[f][0]):
            i, seed = pending.pop(f)
            try:
                result = f.result()
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as e:  # noqa: BLE001 (the executor lost the task: a failure of this item)
                result = e
            summary = deliver(i, seed is not None, result)
            for c in children.get(i, ()):
                submit(c, summary if summary is not None else seed)  # a failure passes its seed on


def dask_executor(address: str | None = None):
    """(executor, client) on a Dask distributed cluster: the scheduler at
    ``address`` ("tcp://host:8786"), or a new local cluster when None. Close
    the client when done. Needs the extra ``flexspace_rs[distributed]``."""
    try:
        from distributed import Client
    except ImportError:
        raise InvalidParameterError(
            "Dask distributed is not installed: pip install \"flexspace_rs[distributed]\" (or \"dask[distributed]\")"
        ) from None
    try:
        client = Client(address) if address else Client(processes=True)
    except (OSError, TimeoutError, ValueError) as e:
        raise InvalidParameterError(f"cannot reach the Dask scheduler at {address!r}: {e}") from None
    return client.get_executor(), client


# ---------------------------------------------------------------- progress


def _progress_function(progress: ProgressArg, total: int):
    if progress is True:
        return ProgressBar()
    if progress is False or progress is None:
        return None
    if callable(progress):
        return progress
    raise InvalidParameterError(f"progress must be True, False or a callable (done, total, outcome), got {progress!r}")


class ProgressBar:
    """A one-line bar with plans per second and the time left, on stderr.

    On a terminal the line is redrawn in place; otherwise a line is printed
    every 5% of the points (and for the last).
    """

    def __init__(self, file: TextIO | None = None, label: str = "planned", start: float | None = None):
        self.label = label
        self.file = sys.stderr if file is None else file
        self.t0 = time.perf_counter() if start is None else start
        self.failed = 0
        self.tty = bool(getattr(self.file, "isatty", lambda: False)())

    def __call__(self, done: int, total: int, outcome: Outcome | None = None) -> None:
        if outcome is not None and not outcome.ok:
            self.failed += 1
        if not self.tty and done % max(1, math.ceil(total / 20)) and done != total:
            return
        line = self.line(done, total)
        if self.tty:
            self.file.write("\r" + line + ("\n" if done == total else ""))
        else:
            self.file.write(line + "\n")
        self.file.flush()

    def line(self, done: int, total: int) -> str:
        dt = time.perf_counter() - self.t0
        width = 24
        fill = int(round(width * done / total)) if total else width
        rate = done / dt if dt > 0 else 0.0
        left = (total - done) / rate if rate > 0 else math.nan
        fail = f", {self.failed} failed" if self.failed else ""
        eta = "done" if done == total else (f"{_fmt_time(left)} left" if math.isfinite(left) else "")
        return (f"  [{'#' * fill}{'.' * (width - fill)}] {done}/{total} {self.label}{fail}  "
                f"{rate:.2f} plans/s  {_fmt_time(dt)} elapsed  {eta}")


def _fmt_time(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


__all__ = ["Outcome", "PlanFailure", "PlanSummary", "ProgressBar", "dask_executor", "local_executor", "plan_many",
           "plan_one", "warm_kwargs"]
