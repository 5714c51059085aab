"""The planning problem at one fixed final time tf: its dense grid, the affine
maps of q, v, v' on it (computed once), the peaks of every bounded component,
and the working set of constraint rows handed to the convex subproblems.

At fixed tf, q, v and v' are affine in the coefficients (13)-(14), so their
values at any c follow from one evaluation with derivatives; only u (15) is
re-evaluated, on the dense grid, for every trial point of the sequential loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..scenario import GROUPS
from .components import Components
from .grid import dense_grid, local_peaks, refine_peaks
from .signals import InverseProvider


@dataclass
class Survey:
    """The peaks of some components at one coefficient set c_s.

    Attributes:
        cols: (k,) the surveyed components.
        ratios: (k,) each component's peak |x| / eps (grid and refined peaks).
        times: (k,) where each component peaks [s].
        peak_t, peak_col, peak_ratio: (P,) the candidate peaks (refined).
        rows: (peak_h (P,), peak_G (P, p)): each peak's signed x / eps and its
            gradient at c_s, or None when the survey was made without derivatives.
    """

    cols: np.ndarray
    ratios: np.ndarray
    times: np.ndarray
    peak_t: np.ndarray
    peak_col: np.ndarray
    peak_ratio: np.ndarray
    rows: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def peak_h(self) -> np.ndarray | None:
        return None if self.rows is None else self.rows[0]

    @property
    def peak_G(self) -> np.ndarray | None:
        return None if self.rows is None else self.rows[1]

    @property
    def r(self) -> float:
        """The largest ratio."""
        return float(self.ratios.max()) if self.ratios.size else 0.0

    def above(self, level: float) -> np.ndarray:
        """Mask of the candidate peaks whose ratio exceeds ``level``."""
        return self.peak_ratio > level


@dataclass
class Rows:
    """The working set: constraint rows ``|h_i + G_i (c - c_lin)| <= level``.

    Attributes (R rows): t (R,) [s], col (R,) component index, h (R,) value
    divided by the bound at c_lin, G (R, p) gradient divided by the bound.
    """

    p: int
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    col: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    h: np.ndarray = field(default_factory=lambda: np.zeros(0))
    G: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        if self.G.shape != (self.t.size, self.p):
            self.G = np.zeros((self.t.size, self.p))

    @property
    def size(self) -> int:
        return int(self.t.size)

    def add(self, t: np.ndarray, col: np.ndarray, h: np.ndarray, G: np.ndarray) -> int:
        """Add rows, replacing any row of the same component within 1e-9 s. Returns the number added."""
        same = (self.col[:, None] == col[None, :]) & (np.abs(self.t[:, None] - t[None, :]) < 1e-9)
        keep = ~same.any(axis=1)
        self.t = np.concatenate([self.t[keep], t])
        self.col = np.concatenate([self.col[keep], col]).astype(int)
        self.h = np.concatenate([self.h[keep], h])
        self.G = np.vstack([self.G[keep], G])
        return int(t.size - (~keep).sum())

    def select(self, mask: np.ndarray) -> None:
        self.t, self.col, self.h, self.G = self.t[mask], self.col[mask], self.h[mask], self.G[mask]


def stacked_signals(provider: InverseProvider, comps: Components, c: np.ndarray, t: np.ndarray, derivatives: bool,
                    groups: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(columns (k,), values (m, k), jacobian (m, k, p) or None) of ``groups``
    at times t: from the core in one call when the provider stacks them itself
    (the linear inverse's ``stacked``), else :meth:`Components.stack` of its ``signals``."""
    stacked = getattr(provider, "stacked", None)
    if stacked is not None:
        X, J = stacked(c, t, derivatives, groups)
        return comps.columns_of(groups), X, J
    return comps.stack(provider.signals(c, t, derivatives=derivatives, groups=groups))


class FixedTf:
    """The bounded signals of one scenario at one tf, and the tools of the convex loop.

    Args:
        provider: the inverse at this tf (:func:`inverse_provider`).
        components: the bounded components of the scenario.
        spacing: dense-grid spacing [s].
        c_ref: (2 n,) where the affine maps are evaluated (any valid coefficients).
    """

    def __init__(self, provider: InverseProvider, components: Components, spacing: float, c_ref: np.ndarray) -> None:
        self.provider = provider
        self.comps = components
        self.tf = provider.tf
        self.grid = dense_grid(provider, spacing)
        self.p = 2 * provider.n_harmonics
        #: (A, b): the family's rest-to-rest equalities A c = b on c (p,).
        self.eq = provider.constraints
        self.affine_groups = tuple(g for g in GROUPS if g in provider.affine_groups)
        self.other_groups = tuple(g for g in GROUPS if g not in provider.affine_groups)
        self.affine_cols = components.columns_of(self.affine_groups)
        self.other_cols = components.columns_of(self.other_groups)
        self.affine = np.zeros(components.size, dtype=bool)
        self.affine[self.affine_cols] = True
        self.evaluations = 0  # calls of the inverse
        self.samples = 0  # time samples evaluated
        self.c_ref = np.asarray(c_ref, dtype=float).ravel()
        if self.affine_groups:
            cols, X, J = self._call(self.c_ref, self.grid, True, self.affine_groups)
        else:  # an inverse with nothing affine: every group is re-evaluated
            X, J = np.zeros((self.grid.size, 0)), np.zeros((self.grid.size, 0, self.p))
        self._X_ref, self._J_ref = X, J  # (m, k_aff), (m, k_aff, p)
        self._last_affine: tuple[np.ndarray, np.ndarray] | None = None  # (c, affine_dense(c))
        self._survey_args: dict[bytes, tuple] = {}  # cols -> _survey_components(cols)
        #: (c, values (m, k_other), Jacobian (m, k_other, p)): the other groups
        #: linearized on the dense grid at c (:meth:`set_model`), or None.
        self._model: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ---------------------------------------------------------------- signals

    def _call(self, c: np.ndarray, t: np.ndarray, derivatives: bool, groups: tuple[str, ...]):
        self.evaluations += 1
        self.samples += int(np.size(t))
        return stacked_signals(self.provider, self.comps, c, t, derivatives, groups)

    def affine_dense(self, c: np.ndarray) -> np.ndarray:
        """q, v, v' (m, k_aff) on the dense grid at c, from the affine maps (no inverse call)."""
        # One pass of the core in the calling thread (src/survey.rs): numpy's
        # threaded BLAS product on the (m k, p) view took 7 ms instead of
        # 0.2-0.4 ms for (1264, 10, 50) on a loaded 2-core machine (its threads
        # wait for a core), einsum's own loop 0.1-0.2 ms for the paper's
        # (1383, 10, 6); this runs several times per trial point.
        # The loop asks again for the point it just asked for (about half of
        # its calls): the last answer is kept, read-only so that no caller can
        # change it for the next.
        c = np.asarray(c, dtype=float).ravel()
        if self._last_affine is not None and np.array_equal(self._last_affine[0], c):
            return self._last_affine[1]
        X = _core.affine_values(self._X_ref, self._J_ref, c - self.c_ref)
        X.flags.writeable = False
        self._last_affine = (c.copy(), X)
        return X

    def other_dense(self, c: np.ndarray) -> np.ndarray:
        """The non-affine groups (u) (m, k_other) on the dense grid at c (one inverse call)."""
        if not self.other_groups:
            return np.zeros((self.grid.size, 0))
        return self._call(c, self.grid, False, self.other_groups)[1]

    @property
    def trial_derivatives(self) -> bool:
        """Whether trial points are surveyed with derivatives: not when nothing
        is affine (a nonlinear inverse, where a derivative solve costs one
        linear solve per direction; a rejected trial's would be wasted, and an
        accepted one's rows are evaluated at it afterwards)."""
        return bool(self.affine_groups)

    def set_model(self, c: np.ndarray, X_other: np.ndarray | None = None) -> None:
        """Linearize the non-affine groups on the whole dense grid at c (one
        evaluation with derivatives): the exchange then finds every grid sample
        a subproblem's solution violates on this model, as it does for the
        affine groups, before the true signals are evaluated."""
        c = np.asarray(c, dtype=float).ravel().copy()
        _, X, J = self._call(c, self.grid, True, self.other_groups)
        self._model = (c, X if X_other is None else X_other, J)

    def model_dense(self, c: np.ndarray) -> np.ndarray | None:
        """The non-affine groups (m, k_other) on the dense grid at c by the model of :meth:`set_model` (None without one)."""
        if self._model is None:
            return None
        c_m, X, J = self._model
        return X + J @ (np.asarray(c).ravel() - c_m)

    def group_values(self, g: str, X_aff: np.ndarray, X_other: np.ndarray) -> np.ndarray:
        """Group g's columns (m, k) out of dense affine and other values."""
        cols = self.comps.columns[g]
        if g in self.affine_groups:
            return X_aff[:, np.searchsorted(self.affine_cols, cols)]
        return X_other[:, np.searchsorted(self.other_cols, cols)]

    def evaluate(self, c: np.ndarray, t: np.ndarray, groups: tuple[str, ...], derivatives: bool = False):
        """(cols, values (L, k), jacobian (L, k, p) or None) of ``groups`` at times t."""
        return self._call(c, np.asarray(t, dtype=float), derivatives, groups)

    # ------------------------------------------------------------------ peaks

    def survey(
        self, c: np.ndarray, X: np.ndarray, cols: np.ndarray, floor: float | None = None, derivatives: bool = False,
        rounds: int = 3,
    ) -> Survey:
        """Peaks of components ``cols`` at c, from their dense values X (m, k).

        Every local peak of |x| / eps with a ratio >= ``floor`` is refined to the
        continuous local maximum; with ``floor`` None, each component's peaks
        within 5% of its own maximum are. With ``derivatives``, the survey also
        returns each peak's value and gradient (the rows of the working set).
        A provider with a core survey (the linear inverse: ``src/survey.rs``)
        does all of it in one call; any other is refined through its
        ``signals`` (:func:`survey_by_signals`).
        """
        core = getattr(self.provider, "survey", None)
        if core is None:
            return survey_by_signals(self, c, X, cols, floor, derivatives, rounds)
        self.evaluations += 1
        groups, comp_groups, index, eps = self._survey_components(cols)
        d = core(c, self.grid, X, groups, comp_groups, index, eps, floor, rounds, derivatives)
        return Survey(cols, d["ratios"], d["times"], d["peak_t"], cols[d["peak_component"]], d["peak_ratio"],
                      (d["peak_h"], d["peak_G"]) if derivatives else None)

    def exchange_round(self, c: np.ndarray, level: float, floor: float, rounds: int = 3):
        """One round of the exchange at a subproblem's solution c, for the
        affine components, in one core call when the provider has it (the
        linear inverse: ``src/survey.rs``) and no model of other groups is set:
        (idx, col, None), the grid samples at or above ``level``, or (empty,
        empty, survey) with derivatives above ``floor`` when there are none.
        None when the provider has no such call (the caller then asks
        :func:`scp._dense_violations` and :meth:`survey` in turn)."""
        core = getattr(self.provider, "round", None)
        if core is None or self._model is not None or not self.affine_cols.size:
            return None
        c = np.asarray(c, dtype=float).ravel()
        _, comp_groups, index, eps = self._survey_components(self.affine_cols)
        d = core(c, self.grid, self._X_ref, self._J_ref, c - self.c_ref, level, comp_groups, index, eps, floor, rounds)
        X = d["values"]
        X.flags.writeable = False
        self._last_affine = (c.copy(), X)  # what affine_dense(c) would compute: the same core pass
        cols = self.affine_cols
        if "grid_idx" in d:
            return d["grid_idx"], cols[d["grid_component"]], None
        self.evaluations += 1
        z = np.zeros(0, dtype=int)
        return z, z, Survey(cols, d["ratios"], d["times"], d["peak_t"], cols[d["peak_component"]], d["peak_ratio"],
                            (d["peak_h"], d["peak_G"]))

    def _survey_components(self, cols: np.ndarray) -> tuple[tuple[str, ...], list[str], list[int], list[float]]:
        """(groups present, each component's group, index and bound) of
        ``cols`` as the core survey takes them, kept per set of columns (the
        loop surveys the same two sets over and over)."""
        key = np.asarray(cols).tobytes()
        if key not in self._survey_args:
            present = {self.comps.groups[k] for k in cols}
            self._survey_args[key] = (tuple(g for g in GROUPS if g in present), [self.comps.groups[k] for k in cols],
                                      [int(i) for i in self.comps.index[cols]], [float(e) for e in self.comps.eps[cols]])
        return self._survey_args[key]

    def dense_rows(self, c_lin: np.ndarray, idx: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, h, G) of components ``col`` at grid samples ``idx``, linearized at
        c_lin: affine ones exactly, the others by the model of :meth:`set_model`
        (made at c_lin)."""
        h, G = np.zeros(idx.size), np.zeros((idx.size, self.p))
        for affine in (True, False):
            sel = self.affine[col] == affine
            if not np.any(sel):
                continue
            cols, (X0, J0, c0) = (self.affine_cols, (self._X_ref, self._J_ref, self.c_ref)) if affine else \
                (self.other_cols, (self._model[1], self._model[2], self._model[0]))
            k = np.searchsorted(cols, col[sel])
            eps = self.comps.eps[col[sel]]
            J = J0[idx[sel], k, :]
            x = X0[idx[sel], k] + J @ (np.asarray(c_lin).ravel() - c0)
            h[sel], G[sel] = x / eps, J / eps[:, None]
        return self.grid[idx], h, G

    # ------------------------------------------------------------------- rows

    def rows_at(self, c_lin: np.ndarray, t: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h (L,), G (L, p)): rows for components ``col`` at times t, linearized at c_lin."""
        h = np.zeros(t.size)
        G = np.zeros((t.size, self.p))
        for affine in (True, False):
            sel = self.affine[col] == affine
            if not np.any(sel):
                continue
            groups = self.affine_groups if affine else self.other_groups
            ts, inv = np.unique(t[sel], return_inverse=True)
            cs, V, J = self.evaluate(c_lin, ts, groups, derivatives=True)
            pos = {cc: i for i, cc in enumerate(cs)}
            ci = np.array([pos[cc] for cc in col[sel]])
            eps = self.comps.eps[col[sel]]
            h[sel] = V[inv, ci] / eps
            G[sel] = J[inv, ci, :] / eps[:, None]
        return h, G

    def add_rows(self, rows: Rows, c_lin: np.ndarray, t: np.ndarray, col: np.ndarray) -> int:
        if t.size == 0:
            return 0
        h, G = self.rows_at(c_lin, t, col)
        return rows.add(t, col, h, G)

    def add_survey_rows(self, rows: Rows, c_lin: np.ndarray, s: Survey, mask: np.ndarray, c_s: np.ndarray) -> int:
        """Add the survey's peaks ``mask`` as rows linearized at c_lin (the survey
        was made at c_s; without derivatives, every row is evaluated at c_lin)."""
        if not np.any(mask):
            return 0
        t, col = s.peak_t[mask], s.peak_col[mask]
        if s.peak_G is None:
            h, G = self.rows_at(c_lin, t, col)
            return rows.add(t, col, h, G)
        G = s.peak_G[mask].copy()
        h = s.peak_h[mask] + G @ (np.asarray(c_lin) - np.asarray(c_s))  # exact for affine rows
        other = ~self.affine[col]
        if np.any(other) and not np.array_equal(c_lin, c_s):
            h[other], G[other] = self.rows_at(c_lin, t[other], col[other])
        return rows.add(t, col, h, G)

    def relinearize(self, rows: Rows, c_old: np.ndarray, c_new: np.ndarray) -> None:
        """Move the rows' linearization point: affine rows exactly, others by a new evaluation."""
        aff = self.affine[rows.col]
        rows.h[aff] += rows.G[aff] @ (c_new - c_old)
        if np.any(~aff):
            h, G = self.rows_at(c_new, rows.t[~aff], rows.col[~aff])
            rows.h[~aff], rows.G[~aff] = h, G


def survey_by_signals(
    prob: FixedTf, c: np.ndarray, X: np.ndarray, cols: np.ndarray, floor: float | None = None, derivatives: bool = False,
    rounds: int = 3,
) -> Survey:
    """:meth:`FixedTf.survey` through the provider's ``signals``: one call of
    the inverse per refinement step (the nonlinear inverse's survey, and the
    reference the core survey of the linear one is tested against)."""
    eps = prob.comps.eps[cols]
    R = X / eps
    m = prob.grid.size
    ratios = np.abs(R).max(axis=0) if m else np.zeros(cols.size)
    times = prob.grid[np.abs(R).argmax(axis=0)]
    P_k, P_j = [], []
    for k in range(cols.size):
        fl = 0.95 * ratios[k] if floor is None else floor
        idx = local_peaks(R[:, k], max(fl, 1e-12))
        P_j.append(idx)
        P_k.append(np.full(idx.size, k))
    j = np.concatenate(P_j).astype(int) if P_j else np.zeros(0, dtype=int)
    kk = np.concatenate(P_k).astype(int) if P_k else np.zeros(0, dtype=int)
    if j.size == 0:
        z = np.zeros(0)
        return Survey(cols, ratios, times, z, z.astype(int), z, (z, np.zeros((0, prob.p))) if derivatives else None)
    sg = np.sign(R[j, kk])
    jm, jp = np.clip(j - 1, 0, m - 1), np.clip(j + 1, 0, m - 1)
    f3 = np.stack([sg * R[jm, kk], sg * R[j, kk], sg * R[jp, kk]], axis=1)
    groups = tuple(g for g in GROUPS if np.intersect1d(prob.comps.columns[g], cols).size)
    seen: dict[int, tuple[float, float, np.ndarray | None]] = {}

    def own(times_: np.ndarray, which: np.ndarray) -> np.ndarray:
        cs, V, J = prob.evaluate(c, times_, groups, derivatives)
        pos = {cc: i for i, cc in enumerate(cs)}
        ci = np.array([pos[cols[kk[w]]] for w in which])
        e = eps[kk[which]]
        vals = V[np.arange(which.size), ci] / e
        for n, w in enumerate(which):
            g = J[n, ci[n], :] / e[n] if derivatives else None
            prev = seen.get(int(w))
            if prev is None or sg[w] * vals[n] > sg[w] * prev[1]:
                seen[int(w)] = (float(times_[n]), float(vals[n]), g)
        return sg[which] * vals

    t_pk, f_pk = refine_peaks(prob.grid, j, f3, own, rounds=rounds)
    for k in np.unique(kk):
        sel = kk == k
        best = np.argmax(f_pk[sel])
        if f_pk[sel][best] > ratios[k]:
            ratios[k] = f_pk[sel][best]
            times[k] = t_pk[sel][best]
    h = G = None
    if derivatives:
        h = sg * f_pk
        G = np.zeros((j.size, prob.p))
        missing = []
        for w in range(j.size):
            got = seen.get(w)
            if got is not None and got[0] == t_pk[w]:
                G[w] = got[2]
            else:
                missing.append(w)
        if missing:
            miss = np.array(missing)
            hh, GG = prob.rows_at(c, t_pk[miss], cols[kk[miss]])
            h[miss], G[miss] = hh, GG
    return Survey(cols, ratios, times, t_pk, cols[kk], f_pk, None if h is None else (h, G))
