"""The robot drawn: the station, both flexible links and the tips, as a
stroboscopic sheet of snapshots and as a GIF animation.

Two layers, kept apart:

- :func:`robot_geometry` is plain numerics: the kinematics of MODEL.md Sec. 2
  (station centre of mass ``r0``, joint 1 at ``r0 + R(th0) p``, link k's
  material points ``r_k(x) = rJk + x e(a_k) + w_k(x) n(a_k)`` with the
  clamped-free mode shapes of Sec. 3), evaluated at one configuration psi.
  The tests check it against the core's own kinematics (the system centre of
  mass, tip masses, the output y = D psi).
- :func:`stroboscope` and :func:`animate` draw a :class:`Motion` (any time
  series of psi: a planned inverse, linear or nonlinear, or a flight) with
  matplotlib; nothing here is used by the numerics.

Deflections are drawn exaggerated by a stated factor k: the drawn
configuration has q -> k q and theta -> T_y y - k G q (the joint angles'
elastic compensation scaled with it), so that the drawn tip angles are the
true ones, y = D psi, whatever k (MODEL.md Sec. 5: theta = T_y y - G q).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .._validate import as_array, as_float, as_int
from ..errors import InvalidParameterError
from ..params import RobotParams

#: Default factor by which link deflections are drawn (written on every figure).
EXAGGERATION = 10.0

#: Above this fraction of its bound a component counts as "near its limit" in the animation's bar.
NEAR_LIMIT = 0.9


# ------------------------------------------------------------ mode shapes


def beam_roots(n: int) -> np.ndarray:
    """(n,) the roots b_j l of 1 + cos(b l) cosh(b l) = 0 (MODEL.md Sec. 3), by
    Newton on cos z + 1 / cosh z (the same roots, well scaled for large z)."""
    z = (2 * np.arange(1, n + 1) - 1) * math.pi / 2
    z[0] = 1.875
    for _ in range(50):
        sech = 1.0 / np.cosh(z)
        step = (np.cos(z) + sech) / (-np.sin(z) - sech * np.tanh(z))
        z = z - step
        if np.max(np.abs(step)) < 1e-15 * np.max(z):
            break
    return z


def mode_shapes(length: float, n: int, x: Any) -> tuple[np.ndarray, np.ndarray]:
    """The clamped-free modes of MODEL.md Sec. 3 and their slopes at x.

    phi_j(x) = cosh(b_j x) - cos(b_j x) - s_j (sinh(b_j x) - sin(b_j x)),
    evaluated as ((1 - s) e^{bx} + (1 + s) e^{-bx}) / 2 - cos + s sin, with
    1 - s_j in a form free of cancellation (s_j -> 1 as j grows).

    Args:
        length: l [m]; n: modes; x: (m,) arc coordinates [m].

    Returns:
        phi (m, n) [1] and phi' (m, n) [1/m].
    """
    x = np.asarray(x, dtype=float)[:, None]
    L = beam_roots(n)[None, :]
    b = L / length
    den = np.sinh(L) + np.sin(L)
    s = (np.cosh(L) + np.cos(L)) / den
    one_minus_s = (np.sin(L) - np.cos(L) - np.exp(-L)) / den  # sinh - cosh = -e^{-L}
    ep, em = np.exp(b * x), np.exp(-b * x)
    c, sn = np.cos(b * x), np.sin(b * x)
    phi = 0.5 * (one_minus_s * ep + (1 + s) * em) - c + s * sn
    dphi = b * (0.5 * (one_minus_s * ep - (1 + s) * em) + sn + s * c)
    return phi, dphi


# -------------------------------------------------------------- geometry


def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _axis(a: float) -> np.ndarray:
    """e(a) = R(a) (0, 1): a link's axis (MODEL.md Sec. 2)."""
    return np.array([-math.sin(a), math.cos(a)])


def _normal(a: float) -> np.ndarray:
    """n(a) = R(a) (-1, 0): a link's deflection direction."""
    return np.array([-math.cos(a), -math.sin(a)])


@dataclass(frozen=True)
class Geometry:
    """The robot at one configuration, in the inertial frame [m].

    Attributes:
        r0: (2,) station centre of mass; th0: station angle [rad].
        station: (5, 2) the station's outline, closed: a rectangle about r0
            with joint 1 on a corner (schematic: the body's shape is not a
            model parameter, only its mass and inertia are).
        joint1, joint2: (2,) the joints (joint 2 is link 1's tip).
        link1, link2: (points, 2) material points r_k(x) at x = linspace(0, l_k).
        tip: (2,) link 2's tip, the payload.
        a1, a2: the links' root angles [rad].
        deflection: (2,) w_k(l_k) [m], the tip deflections drawn.
        tip_angles: (2,) y = (th1 + w1(l1)/l1, th1 + th2 + w2(l2)/l2) [rad],
            the output (3) with the deflections w_k(l_k) read back from the
            drawn points (projected on n(a_k)).
    """

    r0: np.ndarray
    th0: float
    station: np.ndarray
    joint1: np.ndarray
    joint2: np.ndarray
    link1: np.ndarray
    link2: np.ndarray
    tip: np.ndarray
    a1: float
    a2: float
    deflection: np.ndarray
    tip_angles: np.ndarray


def link_points(params: RobotParams, psi: Any, x1: Any, x2: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Material points of both links (MODEL.md Sec. 2) at arc coordinates x1, x2 [m].

    Returns:
        (m1, 2), (m2, 2) points [m], and the root angles a1, a2 [rad].
    """
    psi = _psi(params, psi)
    n = params.n_modes
    l1, l2 = params.link_length
    th0, th1, th2 = psi[2], psi[3], psi[4]
    q1, q2 = psi[5:5 + n], psi[5 + n:]
    r_j1 = psi[:2] + _rot(th0) @ np.asarray(params.mount_offset)  # rJ1 = r0 + R(th0) p
    a1 = th0 + th1
    x1 = np.asarray(x1, dtype=float)
    x2 = np.asarray(x2, dtype=float)
    phi1, _ = mode_shapes(l1, n, x1)
    p1 = r_j1 + x1[:, None] * _axis(a1) + (phi1 @ q1)[:, None] * _normal(a1)  # r1(x) = rJ1 + x e(a1) + w1(x) n(a1)
    tip1, slope1 = mode_shapes(l1, n, [l1])
    r_j2 = r_j1 + l1 * _axis(a1) + float(tip1[0] @ q1) * _normal(a1)  # rJ2 = r1(l1)
    a2 = a1 + th2 + (float(slope1[0] @ q1) if params.root_convention == "tangent" else 0.0)
    phi2, _ = mode_shapes(l2, n, x2)
    p2 = r_j2 + x2[:, None] * _axis(a2) + (phi2 @ q2)[:, None] * _normal(a2)  # r2(x)
    return p1, p2, float(a1), float(a2)


def exaggerated(params: RobotParams, psi: Any, factor: float) -> np.ndarray:
    """psi with q -> k q and theta -> T_y y - k G q (y = D psi kept): the configuration drawn."""
    psi = _psi(params, psi).copy()
    n = params.n_modes
    g = [mode_shapes(l, n, [l])[0][0] / l for l in params.link_length]  # g_k = phi_kj(l_k) / l_k (MODEL.md Sec. 5)
    q1, q2 = psi[5:5 + n], psi[5 + n:]
    e1, e2 = float(g[0] @ q1), float(g[1] @ q2)
    y1, y2 = psi[3] + e1, psi[3] + psi[4] + e2  # output (3)
    psi[3] = y1 - factor * e1
    psi[4] = (y2 - factor * e2) - psi[3]
    psi[5:] *= factor
    return psi


def robot_geometry(params: RobotParams, psi: Any, points: int = 41, exaggeration: float = 1.0) -> Geometry:
    """The drawn robot at psi (9,) [m, rad] (see :class:`Geometry`).

    Args:
        params: the robot's :class:`RobotParams`.
        psi: (5 + 2 n_modes,) generalized coordinates.
        points: material points per link, >= 2.
        exaggeration: factor k on the deflections (1: the model itself).
    """
    if not isinstance(params, RobotParams):
        raise InvalidParameterError(f"params must be a RobotParams, got {type(params).__name__}")
    points = as_int("points", points, 2, 100_000)
    k = as_float("exaggeration", exaggeration, positive=True)
    psi = exaggerated(params, psi, k) if k != 1.0 else _psi(params, psi)
    l1, l2 = params.link_length
    p1, p2, a1, a2 = link_points(params, psi, np.linspace(0.0, l1, points), np.linspace(0.0, l2, points))
    th0 = float(psi[2])
    # The deflections read back from the drawn points, and the output (3) from them:
    # y1 = th1 + w1(l1)/l1, y2 = th1 + th2 + w2(l2)/l2 (th1 + th2 = the chord-convention a2 - th0).
    w1 = float((p1[-1] - p1[0] - l1 * _axis(a1)) @ _normal(a1))
    w2 = float((p2[-1] - p2[0] - l2 * _axis(a2)) @ _normal(a2))
    tip_angles = np.array([a1 - th0 + w1 / l1, psi[3] + psi[4] + w2 / l2])
    # A rectangle about r0 with joint 1 on a corner (at least 0.25 m a side from the centre).
    half = np.maximum(np.abs(params.mount_offset), 0.25)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float) * half
    station = psi[:2] + corners @ _rot(th0).T
    return Geometry(
        r0=psi[:2].copy(), th0=th0, station=station, joint1=p1[0], joint2=p2[0], link1=p1, link2=p2, tip=p2[-1],
        a1=float(a1), a2=float(a2), deflection=np.array([w1, w2]), tip_angles=tip_angles,
    )


def desired_tips(params: RobotParams, g: Geometry, y_d: Sequence[float]) -> np.ndarray:
    """(2, 2) where the tips would be on the desired tip directions y_d [rad]:
    joint k + l_k e(th0 + y_d,k) (the tip angles are measured in the station's frame)."""
    l1, l2 = params.link_length
    return np.array([g.joint1 + l1 * _axis(g.th0 + y_d[0]), g.joint2 + l2 * _axis(g.th0 + y_d[1])])


def _psi(params: RobotParams, psi: Any) -> np.ndarray:
    return as_array("psi", psi, (params.n_dof,))


# ---------------------------------------------------------------- motion


@dataclass(frozen=True)
class Motion:
    """A time series of the robot to draw.

    Attributes:
        params: the robot.
        t: (m,) [s]; psi: (m, n_dof) [m, rad]; y_d: (m, 2) desired tip angles [rad].
        tf: end of the maneuver [s] (t < 0 pre-actuation, t > tf post-actuation).
        ratios: (m, K) |x(t)| / eps of every bounded component, or None.
        labels: (K,) their names.
        title: what the motion is ("planned, linear inverse", "flown", ...).
    """

    params: RobotParams
    t: np.ndarray
    psi: np.ndarray
    y_d: np.ndarray
    tf: float
    ratios: np.ndarray | None = None
    labels: tuple[str, ...] = ()
    title: str = ""

    @classmethod
    def of_inverse(cls, scenario: Any, inverse: Any, title: str = "") -> "Motion":
        """A planned motion: a :class:`StableInverse` of ``scenario`` (linear or nonlinear)."""
        signals = {"q": inverse.q, "u": inverse.u, "v": inverse.v, "dv": inverse.dv}
        ratios, labels = _ratios(scenario, signals)
        return cls(scenario.robot, inverse.t, inverse.psi, inverse.y_d, inverse.trajectory.tf, ratios, labels,
                   title or f"planned ({inverse.method} inverse)")

    @classmethod
    def of_flight(cls, scenario: Any, simulation: Any, y_d: Any, tf: float, title: str = "flown (nonlinear model)") -> "Motion":
        """A flown motion: a :class:`Simulation` of ``scenario``'s robot, with the
        desired tip angles y_d (m, 2) [rad] at its times and the maneuver's tf [s]."""
        y_d = as_array("y_d", y_d, (simulation.t.size, 2))
        signals = {"q": simulation.q, "u": simulation.u, "v": simulation.v, "dv": simulation.dpsi[:, :3]}
        ratios, labels = _ratios(scenario, signals)
        return cls(scenario.robot, simulation.t, simulation.psi, y_d, as_float("tf", tf, positive=True), ratios, labels, title)

    def at(self, times: Any) -> "Motion":
        """The motion linearly interpolated to the given times [s] (inside [t0, t_end])."""
        times = as_array("times", np.atleast_1d(times), (None,))
        if times.size == 0 or times.min() < self.t[0] - 1e-12 or times.max() > self.t[-1] + 1e-12:
            raise InvalidParameterError(f"times must lie in the motion's window [{self.t[0]:.6g}, {self.t[-1]:.6g}] s")

        def interp(a: np.ndarray) -> np.ndarray:
            return np.column_stack([np.interp(times, self.t, a[:, j]) for j in range(a.shape[1])])

        return Motion(self.params, times, interp(self.psi), interp(self.y_d), self.tf,
                      None if self.ratios is None else interp(self.ratios), self.labels, self.title)


def _ratios(scenario: Any, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, tuple[str, ...]]:
    """(m, K) |x(t)| / eps of every bounded component, and their names."""
    from ..planning.components import Components

    comps = Components.of(scenario)
    eps = scenario.bounds()
    ratios = np.column_stack([np.abs(signals[g][:, i]) / eps[g][i] for g, i in zip(comps.groups, comps.index)])
    return ratios, tuple(comps.names)


def snapshot_times(motion: Motion, pre: int = 3, during: int = 7, post: int = 3,
                   window: tuple[float, float] | None = None) -> np.ndarray:
    """Instants across pre-actuation, the maneuver and post-actuation: ``pre``
    in [t0, 0), ``during`` in [0, tf] (both ends), ``post`` in (tf, t_end].

    Args:
        window: (t0, t_end) [s] to spread them over (default the motion's whole window).
    """
    t0, t1 = window if window is not None else (float(motion.t[0]), float(motion.t[-1]))
    parts = [np.linspace(0.0, motion.tf, during)]
    if pre and t0 < 0:
        parts.insert(0, np.linspace(t0, 0.0, pre + 1)[:-1])
    if post and t1 > motion.tf:
        parts.append(np.linspace(motion.tf, t1, post + 1)[1:])
    return np.concatenate(parts)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _phase(t: float, tf: float) -> str:
    return "pre-actuation" if t < 0 else ("maneuver" if t <= tf else "post-actuation")


def _extent(motion: Motion, k: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits that hold every drawn configuration of the motion."""
    idx = np.unique(np.linspace(0, motion.t.size - 1, min(motion.t.size, 60)).round().astype(int))
    pts = []
    for i in idx:
        g = robot_geometry(motion.params, motion.psi[i], points=9, exaggeration=k)
        pts += [g.station, g.link1, g.link2, desired_tips(motion.params, g, motion.y_d[i])]
    p = np.vstack(pts)
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo))
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def _draw_robot(ax, motion: Motion, i: int, k: float, color, lw: float = 2.0, fill: float = 0.25) -> list:
    """The robot of row i on ax (``fill``: opacity of the station's body); returns the artists."""
    g = robot_geometry(motion.params, motion.psi[i], exaggeration=k)
    want = desired_tips(motion.params, g, motion.y_d[i])
    art = [
        ax.fill(g.station[:, 0], g.station[:, 1], facecolor=color, alpha=fill, lw=0)[0],
        ax.plot(*g.station.T, color=color, lw=0.8)[0],
        ax.plot(*g.link1.T, color=color, lw=lw, solid_capstyle="round")[0],
        ax.plot(*g.link2.T, color=color, lw=lw, solid_capstyle="round")[0],
        ax.plot(*np.array([g.joint1, g.joint2]).T, ls="none", marker="o", ms=3, color="k")[0],
        ax.plot(*g.tip, ls="none", marker="o", ms=5, color=color, mec="k", mew=0.5)[0],
        ax.plot(*want.T, ls="none", marker="x", ms=6, mew=1.2, color="crimson")[0],
    ]
    for j, start in enumerate((g.joint1, g.joint2)):
        art.append(ax.plot(*np.array([start, want[j]]).T, ls=":", lw=0.8, color="crimson", alpha=0.7)[0])
    return art


def stroboscope(motion: Motion, times: Any = None, exaggeration: float = EXAGGERATION, title: str = ""):
    """A figure with the robot at several instants, colour-coded by time,
    with the station's centre-of-mass path and attitude beside it.

    Args:
        times: instants [s] (default :func:`snapshot_times`).
    """
    plt = _plt()
    import matplotlib as mpl

    k = as_float("exaggeration", exaggeration, positive=True)
    times = snapshot_times(motion) if times is None else times
    snaps = motion.at(times)
    norm = mpl.colors.Normalize(vmin=float(snaps.t.min()), vmax=float(snaps.t.max()))
    cmap = mpl.colormaps["viridis"]
    fig, (ax, axs) = plt.subplots(1, 2, figsize=(10.5, 5.6), gridspec_kw={"width_ratios": [2.2, 1]})
    for i, t in enumerate(snaps.t):
        _draw_robot(ax, snaps, i, k, cmap(norm(t)), lw=1.6, fill=0.04)
    xl, yl = _extent(snaps, k)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.text(0.01, 0.99, f"deflections x{k:g} (q and the joints' elastic compensation)\n"
            "x: desired tip directions y_d; dots: the tips", transform=ax.transAxes, va="top", fontsize=7)
    ax.set_title(f"{len(snaps.t)} snapshots, {_counts(snaps)}", fontsize=9)
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, shrink=0.8, label=f"t [s] (maneuver 0 .. {motion.tf:.2f} s)")
    # The station's motion is centimetres and degrees: its own panel, to scale.
    axs.plot(motion.psi[:, 0] * 100, motion.psi[:, 1] * 100, color="0.6", lw=1, label="centre of mass path")
    axs.scatter(snaps.psi[:, 0] * 100, snaps.psi[:, 1] * 100, c=snaps.t, cmap=cmap, norm=norm, s=18, zorder=3)
    for i in range(snaps.t.size):
        x, y, th = snaps.psi[i, 0] * 100, snaps.psi[i, 1] * 100, snaps.psi[i, 2]
        axs.annotate("", xy=(x - 0.4 * math.sin(th), y + 0.4 * math.cos(th)), xytext=(x, y),
                     arrowprops={"arrowstyle": "-", "color": cmap(norm(snaps.t[i])), "lw": 1.2})
    axs.set_aspect("equal", adjustable="datalim")
    axs.set_xlabel("x0 [cm]")
    axs.set_ylabel("y0 [cm]")
    axs.grid(alpha=0.3)
    axs.set_title(f"station (ticks: body y axis, th0 to scale)\nfinal th0 = {motion.psi[-1, 2] * 180 / math.pi:.2f} deg",
                  fontsize=8)
    fig.suptitle(title or f"The robot, {motion.title}")
    fig.tight_layout()
    return fig


def _counts(m: Motion) -> str:
    pre = int(np.sum(m.t < 0))
    post = int(np.sum(m.t > m.tf))
    return f"{pre} pre-actuation, {m.t.size - pre - post} maneuver, {post} post-actuation"


def animation_times(motion: Motion, frames: int = 48) -> np.ndarray:
    """``frames`` instants evenly over the motion's whole window, 0 and tf nearest frames moved onto them."""
    frames = as_int("frames", frames, 2, 2000)
    t = np.linspace(float(motion.t[0]), float(motion.t[-1]), frames)
    for mark in (0.0, motion.tf):
        if t[0] <= mark <= t[-1]:
            t[int(np.argmin(np.abs(t - mark)))] = mark
    return np.unique(t)


def _canvas_writer():
    from matplotlib.animation import PillowWriter
    from PIL import Image

    class CanvasPillowWriter(PillowWriter):
        """matplotlib's Pillow GIF writer, grabbing the canvas as it stands
        (blitted by the caller) instead of redrawing the whole figure per frame."""

        def grab_frame(self, **savefig_kwargs) -> None:
            rgba = Image.frombuffer("RGBA", self.fig.canvas.get_width_height(), self.fig.canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
            self._frames.append(rgba.convert("RGB"))

    return CanvasPillowWriter


def animate(motion: Motion, path: str, times: Any = None, exaggeration: float = EXAGGERATION,
            fps: float = 8.0, dpi: int = 60) -> int:
    """Write a GIF of the motion, one frame per instant of ``times`` (default
    :func:`animation_times`), with a time stamp and a bar of every bound's
    |x(t)| / eps (red at or above NEAR_LIMIT). Written atomically. Returns the
    number of frames.
    """
    plt = _plt()
    _CanvasPillowWriter = _canvas_writer()
    k = as_float("exaggeration", exaggeration, positive=True)
    fps = as_float("fps", fps, positive=True)
    dpi = as_int("dpi", dpi, 20, 300)
    times = animation_times(motion) if times is None else np.asarray(times, dtype=float)
    frames = motion.at(times)
    has_bar = frames.ratios is not None
    fig, axes = plt.subplots(1, 2 if has_bar else 1, figsize=(9.0, 4.6), squeeze=False,
                             gridspec_kw={"width_ratios": [1.6, 1] if has_bar else [1]})
    ax = axes[0, 0]
    xl, yl = _extent(frames, k)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{motion.title}; deflections x{k:g}, x: desired tip directions", fontsize=8)
    stamp = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", family="monospace", fontsize=9)
    bars = None
    if has_bar:
        bx = axes[0, 1]
        n = len(frames.labels)
        bars = bx.barh(np.arange(n), np.zeros(n), color="tab:blue")
        bx.axvline(1.0, color="crimson", ls="--", lw=1)
        bx.axvline(NEAR_LIMIT, color="orange", ls=":", lw=1)
        bx.set_yticks(np.arange(n), frames.labels, fontsize=7)
        bx.invert_yaxis()
        bx.set_xlim(0, max(1.1, float(np.nanmax(frames.ratios)) * 1.05))
        bx.set_xlabel(f"|x(t)| / bound (red: >= {NEAR_LIMIT:g})", fontsize=8)
        bx.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.set_dpi(dpi)
    # Blitting: the axes, ticks and labels are drawn once; each frame redraws
    # only the robot, the stamp and the bars onto a copy of that background.
    moving = [stamp] + (list(bars) if bars is not None else [])
    for a in moving:
        a.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    def frame(i: int) -> None:
        canvas.restore_region(background)
        t = float(frames.t[i])
        stamp.set_text(f"t = {t:7.2f} s  {_phase(t, frames.tf)}")
        if bars is not None:
            for b, r in zip(bars, frames.ratios[i]):
                b.set_width(r)
                b.set_color("crimson" if r >= NEAR_LIMIT else "tab:blue")
        robot = _draw_robot(ax, frames, i, k, "tab:blue")
        for a in robot + moving:
            a.axes.draw_artist(a)
        for a in robot:
            a.remove()

    def save(tmp: str) -> None:
        writer = _CanvasPillowWriter(fps=fps)
        with writer.saving(fig, tmp, dpi):
            for i in range(frames.t.size):
                frame(i)
                writer.grab_frame()

    from ..io import write_atomic

    try:
        write_atomic(path, save, ".gif")
    finally:
        plt.close(fig)
    return int(frames.t.size)
