"""The figures and the text summary of a sweep (:mod:`flexspace_rs.sweeps`): a heat map of
tf* over two swept quantities, a curve of tf* over one, and, when a weight of
J_e (4) is swept, the trade-off between tf and the energy integral that weight
prices (the Pareto front of the points). matplotlib (Agg) is imported lazily,
through :mod:`.figures`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .figures import Figure, write_pngs
from .figures import pyplot as _plt
from ..sweeps import Finished, SweepResult, SweepSpec
from ..sweeps.table import PARETO_FIGURE, TF_FIGURE


@dataclass(frozen=True)
class Grid:
    """A sweep's results as arrays over its grid (NaN where not planned or failed).

    Attributes:
        tf, J_e, int_q, int_u, min_margin: shape ``spec.shape``.
        status, active: same shape, strings ("" where not finished).
    """

    tf: np.ndarray
    J_e: np.ndarray
    int_q: np.ndarray
    int_u: np.ndarray
    min_margin: np.ndarray
    status: np.ndarray
    active: np.ndarray
    note: np.ndarray

    @classmethod
    def of(cls, spec: SweepSpec, finished: dict[int, Finished]) -> "Grid":
        shape = spec.shape
        arrays = {k: np.full(shape, np.nan) for k in ("tf", "J_e", "int_q", "int_u", "min_margin")}
        text = {k: np.full(shape, "", dtype=object) for k in ("status", "active", "note")}
        for k, f in finished.items():
            g = np.unravel_index(k, shape)
            text["status"][g] = f.status
            if f.ok:
                for key in arrays:
                    arrays[key][g] = f.number(key)
                text["active"][g] = f.row.get("active", "")
            else:
                text["note"][g] = failure_note(f.status, f.row.get("error", ""))
        return cls(**arrays, **text)


def failure_note(status: str, error: str) -> str:
    """A few words for a failed point: "infeasible: th0" (the bound named in the message)."""
    m = re.search(r"eps_\w+\[\d\] \(((?:station )?\w+)\)", error)
    return f"{status}: {m.group(1)}" if m else status


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    v = np.log(values) if log else np.asarray(values, dtype=float)
    if v.size == 1:
        e = np.array([v[0] - 0.5, v[0] + 0.5]) if not log else np.array([v[0] - 0.1, v[0] + 0.1])
    else:
        mid = (v[1:] + v[:-1]) / 2
        e = np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
    return np.exp(e) if log else e


def _log(axis) -> bool:  # noqa: ANN001 (an Axis)
    v = np.asarray(axis.values)
    return axis.scale == "log" or (axis.scale == "values" and v.size > 2 and np.all(v > 0) and v.max() / v.min() > 50)


def _title(spec: SweepSpec, what: str) -> str:
    return f"{what}: sweep \"{spec.name}\"" if spec.name else what


def _fig_heatmap(plt, spec: SweepSpec, grid: Grid):
    ax0, ax1 = spec.axes
    x, y = np.asarray(ax0.values), np.asarray(ax1.values)
    lx, ly = _log(ax0), _log(ax1)
    fig, ax = plt.subplots(figsize=(7.6, 5.8))
    Z = grid.tf.T  # rows: y (axis 1), columns: x (axis 0)
    xe, ye = _edges(x, lx), _edges(y, ly)
    X, Y = np.meshgrid(xe, ye)
    failed = np.vectorize(lambda s: s not in ("", "optimal", "evaluation_limit"))(grid.status.T)
    from matplotlib.patches import Rectangle

    for j, i in zip(*np.nonzero(failed)):
        ax.add_patch(Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j], facecolor="0.88",
                               edgecolor="0.55", hatch="//", lw=0.0, zorder=0))
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    finite = np.isfinite(Z)
    if finite.any():
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(Z), cmap="viridis", shading="flat")
        fig.colorbar(mesh, ax=ax, label="minimum maneuver time tf* [s]")
    if lx:
        ax.set_xscale("log")
    if ly:
        ax.set_yscale("log")
    if x.size * y.size <= 100:
        lo, hi = (np.nanmin(Z), np.nanmax(Z)) if finite.any() else (0.0, 1.0)
        for j in range(y.size):
            for i in range(x.size):
                if finite[j, i]:
                    dark = (Z[j, i] - lo) / (hi - lo + 1e-300) < 0.6
                    ax.text(x[i], y[j], f"{Z[j, i]:.2f} s\n{grid.active[i, j]}", ha="center", va="center",
                            fontsize=8, color="white" if dark else "black")
                elif grid.status[i, j]:
                    ax.text(x[i], y[j], grid.note[i, j].replace(": ", "\n"), ha="center", va="center", fontsize=8, color="0.25")
    ax.set_xticks(x) if x.size <= 12 else None
    ax.set_yticks(y) if y.size <= 12 else None
    ax.set_xlabel(ax0.quantity.label)
    ax.set_ylabel(ax1.quantity.label)
    n_fail = int(failed.sum())
    sub = f" (grey: {n_fail} point{'s' if n_fail != 1 else ''} with no feasible tf)" if n_fail else ""
    ax.set_title(_title(spec, "tf* and its active constraint") + sub, fontsize=10)
    fig.tight_layout()
    return fig


def _fig_curve(plt, spec: SweepSpec, grid: Grid):
    axis = spec.axes[0]
    x = np.asarray(axis.values)
    weighted = spec.base.weighted or axis.quantity.is_weight
    fig, axs = plt.subplots(2 if weighted else 1, 1, figsize=(7.6, 6.0 if weighted else 4.4), sharex=True, squeeze=False)
    ax = axs[0, 0]
    ok = np.isfinite(grid.tf)
    ax.plot(x[ok], grid.tf[ok], "-", color="0.6", lw=1.0, zorder=1)
    actives = [a for a in dict.fromkeys(grid.active[ok])]
    for k, a in enumerate(actives):
        sel = ok & (grid.active == a)
        ax.plot(x[sel], grid.tf[sel], "o", color=f"C{k}", label=f"active: {a}", zorder=2)
    bad = np.array([s not in ("", "optimal", "evaluation_limit") for s in grid.status])
    xe = _edges(x, _log(axis))
    for i in np.flatnonzero(bad):
        ax.axvspan(xe[i], xe[i + 1], color="crimson", alpha=0.12, lw=0)
        ax.text(x[i], 0.5, grid.note[i].replace(": ", "\n"), transform=ax.get_xaxis_transform(), ha="center",
                va="center", fontsize=8, color="crimson")
    if bad.any():
        ax.plot([], [], color="crimson", lw=6, alpha=0.3, label="no feasible tf")
        ax.set_xlim(min(xe[0], x[0]), max(xe[-1], x[-1]))
    ax.ticklabel_format(axis="y", useOffset=False)
    if ok.any():
        lo, hi = float(np.min(grid.tf[ok])), float(np.max(grid.tf[ok]))
        if hi - lo < 0.02 * hi:  # nearly flat: do not magnify the planner's tolerance
            mid = (hi + lo) / 2
            ax.set_ylim(mid - 0.01 * mid, mid + 0.01 * mid)
    ax.set_ylabel("tf [s]" if weighted else "tf* [s]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    ax.set_title(_title(spec, "minimum maneuver time tf*" if not weighted else "tf and J_e at the optimum of tf + J_e"), fontsize=10)
    if weighted:
        ax2 = axs[1, 0]
        ax2.plot(x[ok], grid.J_e[ok], "o-", color="tab:purple", label="J_e [s]")
        ax2.plot(x[ok], grid.tf[ok] + grid.J_e[ok], "s--", color="0.3", ms=4, label="tf + J_e [s]")
        ax2.set_ylabel("[s]")
        ax2.legend(fontsize=8)
        ax2.grid(alpha=0.3)
    last = axs[-1, 0]
    if _log(axis):
        last.set_xscale("log")
    if axis.quantity.integer:
        last.set_xticks(x)
    last.set_xlabel(axis.quantity.label)
    fig.tight_layout()
    return fig


def pareto_front(tf: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both tf and e, by increasing tf."""
    idx = [i for i in np.argsort(tf, kind="stable") if np.isfinite(tf[i]) and np.isfinite(e[i])]
    front, best = [], math.inf
    for i in idx:
        if e[i] < best:
            front.append(i)
            best = e[i]
    return np.array(front, dtype=int)


def _fig_pareto(plt, spec: SweepSpec, grid: Grid):
    weights = [a for a in spec.axes if a.quantity.is_weight]
    panels = [("int_u", r"$\int |u|_2\,dt$ [N m s]  (= J_e / W_u)") if a.quantity.field == "W_u"
              else ("int_q", r"$\int |q|_2\,dt$ [m s]  (= J_e / W_q)") for a in weights]
    fig, axs = plt.subplots(1, len(panels), figsize=(7.2 * len(panels), 5.0), squeeze=False)
    points = spec.points()
    for ax, (key, label), wa in zip(axs[0], panels, weights):
        ww = np.array([getattr(p.scenario, wa.quantity.field) for p in points])
        tf, e = grid.tf.ravel(), getattr(grid, key).ravel()
        ok = np.isfinite(tf) & np.isfinite(e)
        positive = ok & (ww > 0)
        sc = ax.scatter(tf[ok], e[ok], c=np.where(ww[ok] > 0, ww[ok], np.nan), cmap="plasma", s=36, zorder=3,
                        norm=_lognorm(ww[positive]) if positive.any() else None)
        zero = ok & (ww == 0)
        if zero.any():
            ax.scatter(tf[zero], e[zero], marker="*", s=140, color="k", zorder=4, label=f"{wa.quantity.field} = 0 (fastest)")
        f = pareto_front(tf, e)
        if f.size:
            ax.step(tf[f], e[f], where="post", color="0.4", lw=1.2, zorder=2, label="Pareto front")
        if len(spec.axes) == 1:
            for i in np.flatnonzero(ok):
                ax.annotate(f"{ww[i]:.3g}", (tf[i], e[i]), textcoords="offset points", xytext=(5, 4), fontsize=7)
        if positive.any():
            fig.colorbar(sc, ax=ax, label=wa.quantity.label)
        ax.set_xlabel("maneuver time tf [s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(_title(spec, "trade-off: time against energy"), fontsize=10)
    fig.tight_layout()
    return fig


def _lognorm(w: np.ndarray):
    from matplotlib.colors import LogNorm, Normalize

    lo, hi = float(w.min()), float(w.max())
    return LogNorm(lo, hi) if hi > 10 * lo else Normalize(lo, hi if hi > lo else lo * 1.01 + 1e-12)


def write_figures(out_dir: str, result: SweepResult) -> list[Figure]:
    """Write the sweep's figures (PNG) into out_dir: sweep_tf.png (heat map for
    two axes, curve for one) and, when a weight is swept, sweep_pareto.png."""
    plt = _plt()
    spec = result.spec
    grid = Grid.of(spec, result.finished)
    makers = [(TF_FIGURE, "tf* over " + " and ".join(a.quantity.name for a in spec.axes),
               (lambda: _fig_heatmap(plt, spec, grid)) if len(spec.axes) == 2 else (lambda: _fig_curve(plt, spec, grid)))]
    if any(a.quantity.is_weight for a in spec.axes):
        makers.append((PARETO_FIGURE, "time against energy (Pareto front)", lambda: _fig_pareto(plt, spec, grid)))
    return write_pngs(plt, out_dir, makers)


def summary_text(result: SweepResult) -> str:
    """What ``flexspace sweep`` prints: counts, the range of tf*, where it is reached."""
    spec = result.spec
    n = int(np.prod(spec.shape))
    fin = result.finished
    ok = [f for f in fin.values() if f.ok]
    shape = " x ".join(str(s) for s in spec.shape)
    L = [f"Sweep \"{spec.name}\": {n} points ({shape}) over " + ", ".join(a.quantity.name for a in spec.axes)]
    L.append(f"  finished {len(fin)} of {n} ({result.planned} in this run, {result.reused} kept from before): "
             f"{len(ok)} with a plan, {len(fin) - len(ok)} without")
    counts: dict[str, int] = {}
    for f in fin.values():
        counts[f.status] = counts.get(f.status, 0) + 1
    L.append("  status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    pts = spec.points()
    if ok:
        def at(f: Finished) -> str:
            return ", ".join(f"{a.quantity.name} = {v:g}" for a, v in zip(spec.axes, pts[f.point].values))

        lo, hi = min(ok, key=lambda f: f.tf), max(ok, key=lambda f: f.tf)
        L.append(f"  tf* from {lo.tf:.4f} s ({at(lo)}) to {hi.tf:.4f} s ({at(hi)})")
        act: dict[str, int] = {}
        for f in ok:
            act[f.row["active"]] = act.get(f.row["active"], 0) + 1
        L.append("  active constraint: " + ", ".join(f"{k} at {v}" for k, v in sorted(act.items(), key=lambda kv: -kv[1])))
        rt = [f.number("runtime_s") for f in fin.values()]
        L.append(f"  planning time per point {np.nanmean(rt):.2f} s on average; this run {result.wall_time:.1f} s")
    if not result.complete:
        L.append(f"  {n - len(fin)} points left: run the same command again to plan them (finished points are kept)")
    return "\n".join(L) + "\n"
