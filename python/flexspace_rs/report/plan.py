"""The report of a planning study: a text summary, PNG figures in the spirit of
the paper's Figs. 3-5 (and more), and a report.md that embeds them.

This is the only module that imports matplotlib (lazily, Agg backend), so the
numerics and the CLI's text output never need it.
"""

from __future__ import annotations

import math
import os
from typing import Any, Callable, Sequence

from ..planning.grid import DEFAULT_SPACING

import numpy as np

from ..compare import PAPER_TABLE2, PAPER_TF, Study
from ..limits import motion_time_limit
from ..planning.components import Components
from ..planning.provider import model_of
from ..scenario import GROUPS, field_unit, write_text_atomic
from .figures import Figure, run_jobs, write_pngs
from .figures import pyplot as _plt
from .figures import save_png as _save

DEG = 180.0 / math.pi

# ------------------------------------------------------------------- text


def summary_text(st: Study) -> str:
    """The human summary of a study (what the CLI prints and report.md embeds)."""
    p, sc = st.plan, st.plan.scenario
    comps = Components.of(sc)
    pre, post = -p.inverse.horizon[0], p.inverse.horizon[1] - p.tf
    L = []
    w = "W = 0 (fastest)" if not sc.weighted else f"W_q = {sc.W_q:g}, W_u = {sc.W_u:g} (min tf + J_e)"
    if sc.causal:
        L.append(f"Causal plan: every motion inside the actuation window [0, tf] = [0, {p.tf:.4f}] s "
                 "(at rest at t = 0, at rest from tf on, zero torque outside)")
    L.append(f"Plan: n = {sc.family_size} {'harmonics' if sc.family == 'harmonic' else 'quintic B-splines'}, {w}, linearized at the {sc.linearize_at if isinstance(sc.linearize_at, str) else 'given tip angles'}; status {p.status}")
    line = f"  tf* = {p.tf:.4f} s"
    if p.tf_bracket:
        line += f"   (W = 0 bracket {p.tf_bracket[0]:.4f} .. {p.tf_bracket[1]:.4f} s)"
    if st.table2_paper_tf is not None:
        line += f"   paper: {PAPER_TF} s"
    L.append(line)
    lim = motion_time_limit(model_of(sc)[1], sc.y0, sc.yf, sc.eps_q)
    per_link = lim.per_mode.size // 2
    L.append(f"  motion-time limit of the linear zero dynamics, any output family: {lim.limit:.4f} s "
             f"(q{lim.mode // per_link + 1}{lim.mode % per_link + 1}); tf* / limit = {p.tf / lim.limit:.4f}")
    if sc.weighted:
        L.append(f"  J_e = {p.J_e:.6g} s, objective tf + J_e = {p.objective:.6g} s")
    if sc.causal:
        L.append(f"  actuation window 0 .. {p.tf:.3f} s (causal: no pre- or post-actuation)")
    else:
        L.append(f"  horizon {p.inverse.horizon[0]:.3f} .. {p.inverse.horizon[1]:.3f} s "
                 f"(pre-actuation {pre:.3f} s, post-actuation {post:.3f} s)")
    L.append("  coefficients c_ik        y1 (k=1)     y2 (k=2)")
    for i, row in enumerate(p.coeffs):
        L.append(f"    i = {i + 1:<2d}              {row[0]:+.6f}    {row[1]:+.6f}")
    a = p.active
    L.append(f"  active constraint: {a.label} at {a.ratio:.6f} of its bound (t = {a.time:.3f} s)")
    v = p.verification
    L.append(f"  verified: max peak/bound {v.max_ratio:.6f} on {v.points} samples, {v.fine_max_ratio:.6f} on "
             f"{v.fine_points} (4x finer): {'passed' if v.passed else 'FAILED'}")
    L.append(f"  planned in {p.wall_time:.3f} s ({len(p.history)} tf evaluations)")
    L.append("")
    L.append(f"{'Bounds, peak / bound (! breaks it)':<40s}{'planned':>10s}{'cycloid':>11s}{'nonlinear':>11s}")
    kpd = st.check.kp
    nl_note = "u* fed forward" if max(kpd) == 0 and max(st.check.kd) == 0 else f"u* + PD kp={kpd[0]:g} kd={st.check.kd[0]:g}"
    L.append(f"  (cycloid at the same tf; nonlinear: {nl_note}, model (1))")
    for k in range(comps.size):
        g, i = comps.groups[k], int(comps.index[k])
        vals = (p.peaks[g][i], st.cycloid.peaks[g][i], st.check.simulated[g][i])
        cells = "".join(f"{x:10.4f}{'!' if x > 1 else ' '}" for x in vals)
        unit = field_unit("eps_" + g, i, len(sc.eps_q))
        L.append(f"  {comps.names[k]:<5s} eps = {comps.eps[k]:<8.4g} {unit:<17s}{cells}")
    L.append(f"  cycloid breaks: {', '.join(st.cycloid.violated) if st.cycloid.violated else 'nothing'}")
    L.append(f"  nonlinear check: max |q - q*| = {st.check.q_deviation:.3f} eps_q, tip error "
             f"{st.check.tip_error[0] * DEG:.3f} / {st.check.tip_error[1] * DEG:.3f} deg; bounds "
             f"{'hold' if st.check.holds else 'do NOT all hold'} on the nonlinear response")
    L.append("")
    t2 = st.table2
    L.append("Table 2 (cycloid; L2 norms sqrt(int |x|^2 dt) up to t = tf + t_post)")
    L.append(f"  {'':<26s}{'tf [s]':>8s}{'||q||_2 [1e-3]':>17s}{'||u||_2':>10s}")
    row = lambda name, tf, q, u, extra="": L.append(f"  {name:<26s}{tf:8.3f}{q * 1e3:17.2f}{u:10.3f}{extra}")  # noqa: E731
    for t in [t2] + ([st.table2_paper_tf] if st.table2_paper_tf is not None else []):
        row("stable inversion", t.tf, t.si_q, t.si_u)
        row(f"PD kp={t.kp[0]:g} kd={t.kd[0]:g}", t.tf, t.pd_q, t.pd_u,
            f"   (tip error {t.pd_tip_error[0] * DEG:.2f} / {t.pd_tip_error[1] * DEG:.2f} deg)")
    si, pd = PAPER_TABLE2["stable_inversion"], PAPER_TABLE2["pd"]
    row("paper: stable inversion", PAPER_TF, si[0], si[1])
    row("paper: PD", PAPER_TF, pd[0], pd[1])
    L.append(f"  stable inversion below PD in both norms: {'yes' if t2.si_below_pd else 'NO'}")
    robustness = getattr(p, "robustness", None)  # a robust plan (flexspace_rs.robustness): its set, feedback, verdict
    if robustness is not None:
        L += ["", robustness.summary(p.tf).rstrip()]
    return "\n".join(L) + "\n"


#: A bound is "active" in a plan's headline when its peak is within this fraction of it.
ACTIVE_WITHIN = 1e-3
#: A flown peak counts as breaking its bound above 1 + FLOWN_TOL: the open-loop
#: replay of a nonlinear plan matches it to ~1e-6 of its bounds (the simulation's accuracy).
FLOWN_TOL = 1e-4


def _flat(peaks: dict[str, np.ndarray], comps: Components) -> list[tuple[str, float]]:
    """(component name, peak / bound) of every bounded component."""
    return [(comps.names[k], float(peaks[comps.groups[k]][comps.index[k]])) for k in range(comps.size)]


def _breaks(st: Study) -> str:
    """What the plan's flight on the nonlinear robot does to the bounds, in words."""
    bad = [(k, v) for k, v in _flat(st.check.simulated, Components.of(st.plan.scenario)) if v > 1.0 + FLOWN_TOL]
    if not bad:
        return "holds every bound"
    return "breaks " + ", ".join(f"{k} by {v:.2f}x" for k, v in sorted(bad, key=lambda x: -x[1]))


def _headline_facts(st: Study) -> tuple[str, list[str], float]:
    """(the family's name, the active bounds with their ratios, the largest peak/bound flown) of a headline."""
    p, sc = st.plan, st.plan.scenario
    comps = Components.of(sc)
    fam = "quintic B-splines" if sc.family == "spline" else "harmonics"
    active = [f"{k} ({v:.4f})" for k, v in _flat(p.peaks, comps) if v >= 1 - ACTIVE_WITHIN]
    return fam, active, max(v for _, v in _flat(st.check.simulated, comps))


def headline_text(best: Study, paper: Study, found: Any = None) -> str:
    """The first lines of the main job's summary and report.md: the plan
    (family, size, tf*, active bounds), its flight on the simulated nonlinear
    robot, and the paper's method (3 harmonics, linear inverse) beside it."""
    p, sc = best.plan, best.plan.scenario
    fam, active, flown = _headline_facts(best)
    pre, post = -p.inverse.horizon[0], p.inverse.horizon[1] - p.tf
    L = [f"Fastest plan that holds on the nonlinear robot: {sc.n_harmonics} {fam} per tip angle, {p.inverse.method} inverse: "
         f"tf* = {p.tf:.4f} s (whole actuation window {pre + p.tf + post:.3f} s with pre-/post-actuation "
         f"{pre:.3f} / {post:.3f} s)",
         f"  active bounds: {', '.join(active) if active else p.active.label}"]
    if found is not None:
        sizes = ", ".join(f"{s.size}: {s.tf:.4f} s" for s in found.sweep.steps)
        L.append(f"  sizes planned (nested, each from the last): {sizes}; stopped: {found.stopped} "
                 f"({found.wall_time:.1f} s)")
    L.append(f"  flown open loop on the simulated nonlinear robot (u* fed forward, model (1)): largest peak/bound "
             f"{flown:.4f}: it {_breaks(best)}")
    pp = paper.plan
    L.append(f"The paper's method ({pp.scenario.n_harmonics} harmonics, linear inverse): tf* = {pp.tf:.4f} s "
             f"(paper: {PAPER_TF} s); flown on the nonlinear robot it {_breaks(paper)}")
    t2 = paper.table2_paper_tf or paper.table2
    L.append(f"  Table 2 at tf = {t2.tf:.2f} s: stable inversion ||q||_2 = {t2.si_q * 1e3:.2f}e-3, ||u||_2 = {t2.si_u:.3f}; "
             f"PD ||q||_2 = {t2.pd_q * 1e3:.2f}e-3, ||u||_2 = {t2.pd_u:.3f} (paper: {PAPER_TABLE2['stable_inversion'][0] * 1e3:.1f}e-3, "
             f"{PAPER_TABLE2['stable_inversion'][1]:.2f}; {PAPER_TABLE2['pd'][0] * 1e3:.1f}e-3, {PAPER_TABLE2['pd'][1]:.2f})")
    return "\n".join(L) + "\n"


def causal_headline_text(st: Study, non_causal: Any) -> str:
    """The first lines of a causal plan's summary and report.md (issue 14): its
    window [0, tf] without tails, its active bounds and flight, and beside it the
    non-causal plan of the same scenario (a :class:`~flexspace_rs.Plan`): its tf*
    and its whole actuation window, pre-actuation + tf* + post-actuation."""
    p, sc = st.plan, st.plan.scenario
    fam, active, flown = _headline_facts(st)
    q = non_causal
    pre, post = -q.inverse.horizon[0], q.inverse.horizon[1] - q.tf
    window = pre + q.tf + post
    return "\n".join([
        f"Causal plan: every motion inside [0, tf] = [0, {p.tf:.4f}] s, no pre- or post-actuation "
        f"({sc.family_size} {fam} per tip angle, {p.inverse.method} inverse)",
        f"  active bounds: {', '.join(active) if active else p.active.label}",
        f"  flown open loop on the simulated nonlinear robot (u* fed forward, model (1)): largest peak/bound "
        f"{flown:.4f}: it {_breaks(st)}",
        f"The same scenario non-causally: tf* = {q.tf:.4f} s, whole actuation window {window:.3f} s "
        f"(pre-/post-actuation {pre:.3f} / {post:.3f} s); the causal plan takes {p.tf - q.tf:+.3f} s of output "
        f"time and {p.tf - window:+.3f} s of actuation against it",
    ]) + "\n"


def write_json(path: str, st: Study, spacing: float = DEFAULT_SPACING, headline: str | None = None,
               paper_plan: str | None = None) -> None:
    """Every number of the study as a versioned plan file (docs/plan-schema.md), written atomically
    (with the main job's headline and its paper's-method file name, when given)."""
    from ..io import write_plan

    write_plan(path, st, spacing, headline, paper_plan)


# ---------------------------------------------------------------- figures


def _view(tf: float, horizon: tuple[float, float]) -> tuple[float, float]:
    """The time window plotted: the whole horizon, unless a tail is longer than
    max(2 s, tf / 4) (slowly decaying tails would squash the maneuver)."""
    tail = max(2.0, tf / 4)
    return max(horizon[0], -tail), min(horizon[1], tf + tail)


def _phases(ax, tf: float, horizon: tuple[float, float], label: bool = False) -> None:
    """Shade pre-actuation [t_start, 0] and post-actuation [tf, t_end]; show the view window."""
    lo, hi = _view(tf, horizon)
    if horizon[0] < 0:
        ax.axvspan(horizon[0], 0.0, color="0.88", zorder=0, lw=0)
    ax.axvspan(tf, horizon[1], color="0.88", zorder=0, lw=0)
    ax.set_xlim(lo, hi)
    if label:
        if horizon[0] < 0:
            ax.text(lo + 0.05, 1.01, "pre-actuation", transform=ax.get_xaxis_transform(), fontsize=7, va="bottom")
        more = f" (to t = {horizon[1]:.0f} s)" if hi < horizon[1] else ""
        ax.text(tf + 0.05, 1.01, "post-actuation" + more, transform=ax.get_xaxis_transform(), fontsize=7, va="bottom")


def _bounds(ax, eps: float, scale: float = 1.0) -> None:
    for s in (1, -1):
        ax.axhline(s * eps * scale, color="crimson", ls="--", lw=1.0)


def _trajectory_figure(plt, inv, tf: float, title: str):
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
    for k, c in enumerate(("tab:blue", "tab:orange")):
        axs[0].plot(inv.t, inv.y_d[:, k] * DEG, color=c, label=f"y{k + 1}")
        axs[1].plot(inv.t, inv.ddy_d[:, k] * DEG, color=c, label=f"y{k + 1}''")
    axs[0].set_ylabel("tip angle [deg]")
    axs[1].set_ylabel("tip acceleration [deg/s^2]")
    axs[1].set_xlabel("t [s]")
    for i, ax in enumerate(axs):
        _phases(ax, tf, inv.horizon, label=i == 0)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig_modes(plt, st: Study):
    p, cyc, sc = st.plan, st.cycloid, st.plan.scenario
    comps = Components.of(sc)
    names = [comps.names[k] for k in comps.columns["q"]]
    fig, axs = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True, sharey=True)
    for ax, inv, name in ((axs[0], cyc.inverse, f"cycloid (heuristic), tf = {cyc.tf:.3f} s"),
                          (axs[1], p.inverse, f"planned, tf* = {p.tf:.3f} s")):
        for i, nm in enumerate(names):
            ax.plot(inv.t, inv.q[:, i], lw=1.4 if i % 2 == 0 else 0.9, label=nm)
        _bounds(ax, sc.eps_q[0])
        over = np.abs(inv.q).max(axis=1) > max(sc.eps_q)
        if np.any(over):
            ax.fill_between(inv.t, -0.1, 0.1, where=over, color="crimson", alpha=0.12, lw=0, label="bound broken")
        _phases(ax, inv.trajectory.tf, inv.horizon, label=ax is axs[0])
        ax.set_title(name, fontsize=10)
        ax.set_ylabel("q [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=7, ncol=5)
    lim = 1.35 * max(np.abs(cyc.inverse.q).max(), sc.eps_q[0])
    axs[0].set_ylim(-lim, lim)
    axs[1].set_xlabel("t [s]")
    fig.suptitle("Vibration modes q and their bound eps_q (paper Fig. 5)")
    fig.tight_layout()
    return fig


def _fig_torques(plt, st: Study):
    p, cyc, sc = st.plan, st.cycloid, st.plan.scenario
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
    for k, ax in enumerate(axs):
        ax.plot(cyc.inverse.t, cyc.inverse.u[:, k], color="0.5", ls="--", lw=1, label="cycloid")
        ax.plot(p.inverse.t, p.inverse.u[:, k], color="tab:blue", label="planned")
        _bounds(ax, sc.eps_u[k])
        _phases(ax, p.tf, p.inverse.horizon, label=k == 0)
        ax.set_ylabel(f"u{k + 1} [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[1].set_xlabel("t [s]")
    fig.suptitle(f"Joint torques u* against eps_u (planned tf* = {p.tf:.3f} s)")
    fig.tight_layout()
    return fig


def _fig_station(plt, st: Study):
    p, cyc, sc = st.plan, st.cycloid, st.plan.scenario
    fig, axs = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    labels = (("x0 [m]", "y0 [m]", "th0 [rad]"), ("dx0 [m/s]", "dy0 [m/s]", "dth0 [rad/s]"))
    for j, (g, eps) in enumerate((("v", sc.eps_v), ("dv", sc.eps_dv))):
        for i in range(3):
            ax = axs[i, j]
            ax.plot(cyc.inverse.t, getattr(cyc.inverse, g)[:, i], color="0.5", ls="--", lw=1, label="cycloid")
            ax.plot(p.inverse.t, getattr(p.inverse, g)[:, i], color="tab:green", label="planned")
            _bounds(ax, eps[i])
            _phases(ax, p.tf, p.inverse.horizon, label=i == 0)
            ax.set_ylabel(labels[j][i])
            ax.grid(alpha=0.3)
            if i == 0:
                ax.legend(loc="lower left", fontsize=7)
        axs[2, j].set_xlabel("t [s]")
    axs[0, 0].set_title("station position v", fontsize=10, pad=14)
    axs[0, 1].set_title("station velocity v'", fontsize=10, pad=14)
    fig.suptitle("Interference on the station against eps_v, eps_v'")
    fig.tight_layout()
    return fig


def _fig_table2(plt, st: Study):
    t2 = st.table2
    fig, axs = plt.subplots(1, 2, figsize=(9, 4))
    si, pd = PAPER_TABLE2["stable_inversion"], PAPER_TABLE2["pd"]
    sets = [(f"ours, tf = {t2.tf:.2f} s", (t2.si_q, t2.si_u), (t2.pd_q, t2.pd_u), "tab:blue")]
    if st.table2_paper_tf is not None:
        t3 = st.table2_paper_tf
        sets.append((f"ours, tf = {t3.tf:.2f} s", (t3.si_q, t3.si_u), (t3.pd_q, t3.pd_u), "tab:cyan"))
    sets.append((f"paper, tf = {PAPER_TF} s", si, pd, "0.6"))
    width = 0.8 / len(sets)
    for m, (ax, ylabel, scale) in enumerate(((axs[0], "||q||_2 [1e-3 m s^1/2]", 1e3), (axs[1], "||u||_2 [N m s^1/2]", 1.0))):
        for j, (lab, s_si, s_pd, col) in enumerate(sets):
            x = np.array([0, 1]) + (j - (len(sets) - 1) / 2) * width
            vals = [s_si[m] * scale, s_pd[m] * scale]
            bars = ax.bar(x, vals, width, label=lab, color=col)
            ax.bar_label(bars, fmt="%.1f" if m == 0 else "%.2f", fontsize=7)
        ax.set_xticks([0, 1], ["stable inversion", f"PD (kp={t2.kp[0]:g}, kd={t2.kd[0]:g})"])
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Table 2: vibration and control energy on the cycloid")
    fig.tight_layout()
    return fig


def _fig_margins(plt, st: Study):
    p, sc = st.plan, st.plan.scenario
    comps = Components.of(sc)
    K = comps.size
    series = [("planned (stable inverse)", p.peaks, "tab:blue"), (f"cycloid, tf = {st.cycloid.tf:.2f} s", st.cycloid.peaks, "0.6"),
              ("planned u* on the nonlinear model", st.check.simulated, "tab:red")]
    fig, ax = plt.subplots(figsize=(8, 6.5))
    y = np.arange(K)
    h = 0.27
    for j, (lab, peaks, col) in enumerate(series):
        vals = np.concatenate([peaks[g] for g in GROUPS])
        ax.barh(y + (j - 1) * h, vals, h, label=lab, color=col)
    ax.axvline(1.0, color="crimson", ls="--", lw=1.2)
    ax.set_yticks(y, [f"{comps.names[k]} ({comps.groups[k]})" for k in range(K)])
    ax.invert_yaxis()
    ax.set_xlabel("peak |x| / bound (1 = on the bound)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"Every bound's peak, tf* = {p.tf:.3f} s (active: {p.active.label})", fontsize=10)
    fig.tight_layout()
    return fig


def _fig_check(plt, st: Study):
    ch, sc = st.check, st.plan.scenario
    sim, ref = ch.simulation, ch.reference
    comps = Components.of(sc)
    fig, axs = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for i, k in enumerate(comps.columns["q"]):
        if i % 2:
            continue  # the second mode of each link is small
        (ln,) = axs[0].plot(ref.t, ref.q[:, i], lw=1.2, label=f"{comps.names[k]} planned")
        axs[0].plot(sim.t, sim.q[:, i], lw=1.0, ls="--", color=ln.get_color(), label=f"{comps.names[k]} nonlinear")
    _bounds(axs[0], sc.eps_q[0])
    axs[0].set_ylabel("q [m]")
    for k in range(2):
        axs[1].plot(sim.t, (sim.y[:, k] - ref.y_d[:, k]) * DEG, label=f"y{k + 1} - y{k + 1},d")
    axs[1].set_ylabel("tip error [deg]")
    for i, nm in enumerate(("dx0", "dy0", "dth0")):
        axs[2].plot(sim.t, sim.dpsi[:, i] / sc.eps_dv[i], label=f"{nm} nonlinear")
        axs[2].plot(ref.t, ref.dv[:, i] / sc.eps_dv[i], lw=0.8, ls=":", color=axs[2].lines[-1].get_color())
    axs[2].axhline(1, color="crimson", ls="--", lw=1)
    axs[2].axhline(-1, color="crimson", ls="--", lw=1)
    axs[2].set_ylabel("v' / eps_v' (dotted: planned)")
    axs[2].set_xlabel("t [s]")
    for i, ax in enumerate(axs):
        _phases(ax, st.plan.tf, ref.horizon, label=i == 0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", ncol=2)
    mode = "feed-forward u*" if max(ch.kp) == 0 and max(ch.kd) == 0 else f"u* + PD (kp={ch.kp[0]:g}, kd={ch.kd[0]:g})"
    fig.suptitle(f"The plan on the nonlinear model (1): {mode}")
    fig.tight_layout()
    return fig


FIGURES = (
    ("fig3_planned_trajectory.png", "Planned tip angles and accelerations (paper Fig. 3)"),
    ("fig4_cycloid_trajectory.png", "The heuristic cycloid at the same tf (paper Fig. 4)"),
    ("fig5_vibration_modes.png", "q of both trajectories against eps_q (paper Fig. 5)"),
    ("torques.png", "Joint torques against eps_u"),
    ("station.png", "Station position and velocity against their bounds"),
    ("margins.png", "Every bound's peak: planned, cycloid, nonlinear check"),
    ("table2.png", "Table 2 as a chart"),
    ("nonlinear_check.png", "The plan flown on the nonlinear model"),
)


def _figure_makers(plt: Any, st: Study) -> dict[str, Any]:
    """File name -> a function that draws that figure of :data:`FIGURES`."""
    p, cyc = st.plan, st.cycloid
    return {
        "fig3_planned_trajectory.png": lambda: _trajectory_figure(plt, p.inverse, p.tf, f"Planned trajectory, tf* = {p.tf:.3f} s (n = {p.scenario.family_size})"),
        "fig4_cycloid_trajectory.png": lambda: _trajectory_figure(plt, cyc.inverse, cyc.tf, f"Heuristic trajectory (cycloid), tf = {cyc.tf:.3f} s"),
        "fig5_vibration_modes.png": lambda: _fig_modes(plt, st),
        "torques.png": lambda: _fig_torques(plt, st),
        "station.png": lambda: _fig_station(plt, st),
        "margins.png": lambda: _fig_margins(plt, st),
        "table2.png": lambda: _fig_table2(plt, st),
        "nonlinear_check.png": lambda: _fig_check(plt, st),
    }


#: The robot drawn (drawing.py): a stroboscopic sheet and an animation of the planned motion.
ROBOT_FIGURES = (
    ("robot_snapshots.png", "The robot drawn: snapshots across pre-actuation, the maneuver and post-actuation"),
    ("robot.gif", "The maneuver animated, with every bound's |x(t)| / eps (red: near its limit)"),
)


def _write_robot_snapshots(out_dir: str, st: Study) -> Figure:
    from . import drawing

    plt = _plt()
    name, title = ROBOT_FIGURES[0]
    motion = drawing.Motion.of_inverse(st.plan.scenario, st.plan.inverse)
    fig = drawing.stroboscope(motion, title=f"The robot, planned ({st.plan.inverse.method} inverse), tf* = {st.plan.tf:.3f} s")
    try:
        _save(fig, os.path.join(out_dir, name))
    finally:
        plt.close(fig)
    return Figure(name, title)


def _write_robot_gif(out_dir: str, st: Study) -> Figure:
    from . import drawing

    name, title = ROBOT_FIGURES[1]
    drawing.animate(drawing.Motion.of_inverse(st.plan.scenario, st.plan.inverse), os.path.join(out_dir, name))
    return Figure(name, title)


def figure_jobs(out_dir: str, st: Study, non_causal: Any = None) -> list[Any]:
    """The report's figures in report.md's order, each a job that writes one
    into out_dir and returns its :class:`Figure`: :data:`CAUSAL_FIGURE` first
    with ``non_causal``, then :data:`FIGURES` and :data:`ROBOT_FIGURES`."""
    plt = _plt()
    makers = _figure_makers(plt, st)
    jobs = [lambda: write_causal_comparison(out_dir, st.plan, non_causal)] if non_causal is not None else []
    jobs += [lambda name=name, title=title: write_pngs(plt, out_dir, [(name, title, makers[name])])[0]
             for name, title in FIGURES]
    return jobs + [lambda: _write_robot_snapshots(out_dir, st), lambda: _write_robot_gif(out_dir, st)]


#: The causal plan beside its non-causal twin (issue 14, item 4).
CAUSAL_FIGURE = ("causal_vs_noncausal.png", "The causal plan inside [0, tf] beside the non-causal plan of the same "
                 "scenario and its pre-/post-actuation")


def actuation_windows(causal: Any, non_causal: Any) -> dict[str, dict[str, float]]:
    """What :func:`write_causal_comparison` draws as the plans' time spans [s]:
    per plan ("causal", "non-causal") its output time [0, tf] and its actuation
    window (the inverse's horizon: [0, tf] for the causal plan, [-t_pre, tf +
    t_post] for the non-causal one)."""
    return {name: {"tf": p.tf, "start": p.inverse.horizon[0], "end": p.inverse.horizon[1],
                   "window": p.inverse.horizon[1] - p.inverse.horizon[0]}
            for name, p in (("causal", causal), ("non-causal", non_causal))}


def write_causal_comparison(out_dir: str, causal: Any, non_causal: Any) -> Figure:
    """The causal plan and the non-causal one of the same scenario on one time
    axis: tip angles, joint torques against eps_u, and both actuation windows
    (the non-causal tails shaded); written as :data:`CAUSAL_FIGURE`."""
    plt = _plt()
    win = actuation_windows(causal, non_causal)
    sc = causal.scenario
    fig, axs = plt.subplots(3, 1, figsize=(8, 7.2), sharex=True, gridspec_kw={"height_ratios": [3, 3, 1.2]})
    styles = (("causal", causal, "-"), ("non-causal", non_causal, "--"))
    for name, p, ls in styles:
        inv = p.inverse
        for k, c in enumerate(("tab:blue", "tab:orange")):
            axs[0].plot(inv.t, inv.y_d[:, k] * DEG, color=c, ls=ls, label=f"y{k + 1} {name}")
            axs[1].plot(inv.t, inv.u[:, k], color=c, ls=ls, label=f"u{k + 1} {name}")
    for k, eps in enumerate(sc.eps_u):
        axs[1].axhline(eps, color=("tab:blue", "tab:orange")[k], ls=":", lw=0.9)
        axs[1].axhline(-eps, color=("tab:blue", "tab:orange")[k], ls=":", lw=0.9)
    nc = win["non-causal"]
    for ax in axs:
        ax.axvspan(nc["start"], 0.0, color="0.88", zorder=0, lw=0)
        ax.axvspan(nc["tf"], nc["end"], color="0.88", zorder=0, lw=0)
        ax.axvline(win["causal"]["end"], color="k", lw=0.8)
        ax.grid(alpha=0.3)
    for row, name in enumerate(("causal", "non-causal")):
        w = win[name]
        axs[2].barh(row, w["window"], left=w["start"], height=0.5, color="0.75" if row else "tab:green")
        axs[2].barh(row, w["tf"], left=0.0, height=0.5, color="tab:green", alpha=0.8 if row else 1.0)
        axs[2].text(w["start"] + 0.1, row + 0.3, f"tf* {w['tf']:.3f} s, actuation {w['start']:.2f} .. {w['end']:.2f} s "
                    f"({w['window']:.3f} s)", va="bottom", fontsize=7)
    axs[2].set_yticks([0, 1], ["causal", "non-causal"])
    axs[2].set_ylim(-0.4, 1.9)
    axs[2].set_xlim(nc["start"] - 0.3, max(nc["end"], win["causal"]["end"]) + 0.3)
    axs[0].set_ylabel("tip angle [deg]")
    axs[1].set_ylabel("joint torque [N m]")
    axs[2].set_xlabel("t [s] (shaded: the non-causal pre-/post-actuation; line: the causal tf*)")
    axs[0].legend(fontsize=7, loc="upper left", ncol=2)
    axs[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(f"Causal (every motion in [0, {causal.tf:.3f}] s) against non-causal ({causal.inverse.method} inverse)")
    fig.tight_layout()
    name, title = CAUSAL_FIGURE
    try:
        _save(fig, os.path.join(out_dir, name))
    finally:
        plt.close(fig)
    return Figure(name, title)


def report_markdown(st: Study, figures: list[Figure], headline: str | None = None) -> str:
    """report.md: the headline (when given: :func:`headline_text`), the summary and the figures."""
    p = st.plan
    L = [f"# Optimal motion plan, tf* = {p.tf:.4f} s", ""]
    if headline:
        L += ["```text", headline.rstrip(), "```", ""]
    which = ("exact inverse of the nonlinear zero dynamics" if p.inverse.method == "nonlinear"
             else "closed-form inverse of the linearized zero dynamics")
    L.append(f"Stable-inversion planning of the flexible space robot ({which}, MODEL.md Secs. 5-7). "
             "Every number below is also in the JSON file.")
    L += ["", "```text", summary_text(st).rstrip(), "```", ""]
    for f in figures:
        L += [f"## {f.title}", "", f"![{f.title}]({f.name})", ""]
    return "\n".join(L)


def write_report(out_dir: str, st: Study, figures: bool = True, headline: str | None = None,
                 non_causal: Any = None, extra: Sequence[Callable[[str], str]] = ()) -> list[str]:
    """Write the figures (unless ``figures`` is False) and report.md (``headline`` first) into out_dir; returns the paths.
    With ``non_causal`` (the non-causal plan of a causal study's scenario), :data:`CAUSAL_FIGURE` comes first.
    ``extra``: more figure writers (out_dir -> the path written), drawn with the report's (not in report.md).

    The figures are drawn on two cores where that is safe (:func:`.figures.run_jobs`),
    the GIF, the longest, first."""
    os.makedirs(out_dir, exist_ok=True)
    figs: list[Figure] = []
    drawn: list[str] = []
    if figures:
        ours = figure_jobs(out_dir, st, non_causal)  # report.md's order, the GIF last
        done = run_jobs([ours[-1]] + ours[:-1] + [lambda draw=draw: draw(out_dir) for draw in extra])
        figs, drawn = done[1:len(ours)] + done[:1], done[len(ours):]
    md = os.path.join(out_dir, "report.md")
    write_text_atomic(md, report_markdown(st, figs, headline))
    return [os.path.join(out_dir, f.name) for f in figs] + [md] + drawn


# ------------------------------------------------- linear vs nonlinear inverse


def inverse_comparison_text(linear: Study, nonlinear: Study) -> str:
    """The linear (paper's) and the nonlinear plan side by side: tf*, and every
    bound's peak as planned and as flown on the nonlinear model."""
    comps = Components.of(linear.plan.scenario)
    lines = [
        "",
        "Linear (paper's) vs nonlinear stable inversion, peak / bound (> 1 breaks it)",
        f"  tf* [s]                      linear {linear.plan.tf:9.4f}          nonlinear {nonlinear.plan.tf:9.4f}",
        f"  {'':18s} {'planned':>10s} {'flown':>10s}      {'planned':>10s} {'flown':>10s}",
    ]
    for g in ("q", "u", "v", "dv"):
        for i, k in enumerate(comps.columns[g]):
            row = []
            for st in (linear, nonlinear):
                pl, fl = st.check.planned[g][i], st.check.simulated[g][i]
                row.append(f"{pl:10.4f} {fl:10.4f}{'!' if fl > 1 + 1e-6 else ' '}")
            lines.append(f"  {comps.names[k]:18s} {row[0]}     {row[1]}")
    for name, st in (("linear", linear), ("nonlinear", nonlinear)):
        e = st.check.tip_error
        lines.append(f"  {name:9s} inverse flown open loop: tip error {e[0]:.2e} / {e[1]:.2e} rad, max |q - q*| = {st.check.q_deviation:.2e} eps_q")
    return "\n".join(lines) + "\n"


def write_inverse_comparison(out_dir: str, linear: Study, nonlinear: Study) -> str:
    """A figure of q against its bound for both plans, planned and flown; returns its path."""
    plt = _plt()
    sc = linear.plan.scenario
    comps = Components.of(sc)
    fig, axs = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for ax, st, name in ((axs[0], linear, "linear inverse (paper)"), (axs[1], nonlinear, "nonlinear inverse")):
        sim, ref = st.check.simulation, st.check.reference
        for i, k in enumerate(comps.columns["q"]):
            if i % 2:
                continue
            (ln,) = ax.plot(ref.t, ref.q[:, i], lw=1.2, label=f"{comps.names[k]} planned")
            ax.plot(sim.t, sim.q[:, i], lw=1.0, ls="--", color=ln.get_color(), label=f"{comps.names[k]} flown (nonlinear model)")
        _bounds(ax, sc.eps_q[0])
        _phases(ax, st.plan.tf, ref.horizon, label=ax is axs[0])
        ax.set_ylabel("q [m]")
        ax.set_title(f"{name}: tf* = {st.plan.tf:.3f} s", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", ncol=2)
    axs[1].set_xlabel("t [s]")
    fig.suptitle("What the plan promises and what the nonlinear robot does")
    fig.tight_layout()
    path = os.path.join(out_dir, "linear_vs_nonlinear.png")
    _save(fig, path)
    return path
