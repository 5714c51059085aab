"""The figure of a Monte Carlo flight (:func:`flexspace_rs.fly`): the
distribution of each model's worst peak / bound, and the worst model's
signals against their bounds."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..flights import Flights, measured_signals, worst_flight
from ..planning.components import Components
from ..scenario import GROUPS
from .figures import pyplot, save_png


def flights_figure(plan: Any, flights: Flights, controller: Any, path: str | os.PathLike) -> None:
    """Write the PNG: left the histogram of the models' worst peak / bound (the
    bound at 1), right the worst model's bounded signals / bound over time."""
    plt = pyplot()
    flight, sim, _ = worst_flight(plan, flights, controller)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5))
    w = flights.worst
    ax0.hist(w, bins=min(40, max(5, len(w) // 4)), color="tab:blue", alpha=0.8)
    ax0.axvline(1.0, color="k", ls="--", lw=1, label="bound")
    ax0.set_xlabel("worst peak / bound of each model")
    ax0.set_ylabel("models")
    ax0.set_title(f"{len(w)} models, {flights.violations} violating; feedback: {flights.feedback}")
    ax0.legend()
    values = measured_signals(sim, plan.scenario.robot)
    labels = Components.of(plan.scenario)
    k = 0
    for g in GROUPS:
        ratio = values[g] / flights.bounds[g]
        for j in range(ratio.shape[1]):
            peak = np.abs(ratio[:, j]).max()
            if peak > 0.5:  # the signals near their bounds
                ax1.plot(sim.t, ratio[:, j], lw=1, label=f"{labels.names[k]}: {peak:.3f}")
            k += 1
    for y in (-1.0, 1.0):
        ax1.axhline(y, color="k", ls="--", lw=1)
    for t in (0.0, plan.tf):
        ax1.axvline(t, color="0.6", lw=0.8)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("signal / bound")
    ax1.set_title(f"worst model: peak / bound {flight.worst:.3f}")
    ax1.legend(fontsize=7, ncol=2, loc="lower left")
    fig.tight_layout()
    try:
        save_png(fig, os.fspath(path))
    finally:
        plt.close(fig)


def price_figure(rows: list[dict[str, Any]], path: str | os.PathLike) -> None:
    """tf* of the robust plans against the uncertainty size, one line per
    method (rows of scripts/price_of_robustness.py, each with its "method")."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    names = {"tightened": "(a) tightened bounds", "corners": "(b) corner models"}
    for method, style in (("tightened", "o-"), ("corners", "s-")):
        mine = [r for r in rows if r.get("method", "tightened") == method]
        if not mine:
            continue
        size = [100 * r["size"] for r in mine]
        line, = ax.plot(size, [r["tf"] for r in mine], style, label=f"robust plan {names[method]}, tracking LQR")
        for s, r in zip(size, mine):
            ax.annotate(f"{r['held_out']['violations']}/{r['held_out']['samples']}", (s, r["tf"]),
                        textcoords="offset points", xytext=(0, 6 if method == "tightened" else -12), ha="center",
                        fontsize=8, color=line.get_color())
    ax.axhline(rows[0]["nominal_tf"], color="0.5", ls="--", label="nominal plan")
    ax.axhline(1.05 * rows[0]["nominal_tf"], color="tab:red", ls=":", label="nominal + 5%")
    ax.set_xlabel("uncertainty size r: EI and tip masses +-r [%]")
    ax.set_ylabel("tf* [s]")
    ax.set_title("price of robustness (labels: held-out violations)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        save_png(fig, os.fspath(path))
    finally:
        plt.close(fig)
