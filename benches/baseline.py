"""Independent pure NumPy/SciPy reference model of the two-link flexible space robot.

Written from ``shared/design/MODEL.md`` only (no code shared with the Rust crate or
its Python package). It serves as a test oracle and as the "competent Python user"
speed baseline. Units are SI, angles radians, arrays float64.

Coordinates ``psi = (x0, y0, th0, th1, th2, q11..q1n, q21..q2n)``, ``n = 5 + 2 n_modes``.

Routes chosen deliberately different from an analytic Jacobian expansion:

* every mass element (station point, link Gauss-Legendre nodes, tip masses) is
  placed by :func:`position`-style kinematics and its Jacobian ``dr/dpsi`` is
  written out analytically, vectorized over the points (checked against
  complex-step differentiation of the positions, :func:`_jacobians_complex_step`);
* ``M = sum m_p J_p^T J_p + I0 + hub terms`` is summed over those points;
* ``H`` is ``sum m_p J_p^T a_p`` with ``a_p`` the velocity-quadratic acceleration of
  each point written out by hand (:func:`bias_forces`), checked against the
  Christoffel formula with 4th-order central differences of ``M``
  (:func:`bias_forces_christoffel`, ~1e-10 relative);
* the stable inverse is evaluated by adaptive quadrature of the convolution
  integrals (11)-(12) (:func:`inverse_modes_quadrature`) and, separately, by the
  paper's closed form (:func:`inverse_modes_closed_form`).

It is one file (~750 lines) on purpose: a reference a reader can check against
MODEL.md top to bottom, importing nothing of the package it checks.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
from scipy import integrate, linalg, optimize

DEG = np.pi / 180.0
Y0 = np.array([-45.0, 45.0]) * DEG      # paper's initial output y_d(t0)
YF = np.array([40.0, 140.0]) * DEG      # paper's final output y_d(tf)
TY = np.array([[1.0, 0.0], [-1.0, 1.0]])  # theta = TY y  (rigid part)


@dataclasses.dataclass(frozen=True)
class Params:
    """Physical parameters, defaults = paper's Table 1 (SI units).

    Typed again from MODEL.md's table rather than imported from the package:
    the oracle shares nothing with what it checks, and a drift in either
    table fails tests/python/test_baseline.py."""
    link_length: tuple = (5.0, 5.0)
    link_density: tuple = (0.2, 0.2)
    link_EI: tuple = (120.0, 120.0)
    tip_mass: tuple = (0.1, 0.1)
    hub_inertia: tuple = (20.0, 20.0)
    station_mass: float = 330.0
    station_inertia: float = 3125.0
    mount_offset: tuple = (1.0, 1.0)      # (d, h): joint 1 in the station body frame
    n_modes: int = 2
    zeta: float = 0.01
    root_convention: str = "chord"        # "chord" (default) or "tangent"

    @property
    def n(self) -> int:
        """Number of generalized coordinates, 5 + 2 n_modes."""
        return 5 + 2 * self.n_modes

    @property
    def total_mass(self) -> float:
        """Total system mass [kg]."""
        return self.station_mass + sum(r * l for r, l in zip(self.link_density, self.link_length)) \
            + sum(self.tip_mass)


def theta_of_y(y):
    """Rigid joint angles for output y (..., 2): theta = (y1, y2 - y1), shape (..., 2)."""
    y = np.asarray(y, float)
    return np.stack([y[..., 0], y[..., 1] - y[..., 0]], axis=-1)


def rigid_psi(p: Params, y, r0=(0.0, 0.0), th0=0.0):
    """psi (n,) with station (r0, th0), theta = theta(y) and q = 0."""
    psi = np.zeros(p.n)
    psi[0:2], psi[2], psi[3:5] = r0, th0, theta_of_y(y)
    return psi


# ----------------------------------------------------------------------------- modes
@functools.lru_cache(maxsize=None)
def clamped_free_roots(n_modes: int) -> np.ndarray:
    """First n_modes roots z_j of 1 + cos z cosh z = 0, shape (n_modes,) (brentq)."""
    def f(z):
        return np.cos(z) + 1.0 / np.cosh(z)       # same roots, bounded for large z
    return np.array([optimize.brentq(f, (j - 1) * np.pi, j * np.pi, xtol=1e-15, rtol=8.9e-16)
                     for j in range(1, n_modes + 1)])


def mode_shapes(length: float, n_modes: int, x, deriv: int = 0) -> np.ndarray:
    """Clamped-free modes phi_j^(deriv)(x), shape (n_modes, len(x)); deriv in 0..2.

    phi_j = cosh(bx) - cos(bx) - s_j (sinh(bx) - sin(bx)), b_j = z_j / l, evaluated
    without cancellation: cosh z - s sinh z = ((1-s) e^z + (1+s) e^-z)/2 with 1-s
    written in terms of e^-L (L = b l), so higher modes keep full accuracy.
    """
    x = np.atleast_1d(np.asarray(x, float))
    L = clamped_free_roots(n_modes)[:, None]
    b = L / length
    z = b * x[None, :]
    E, sL, cL = np.exp(-L), np.sin(L), np.cos(L)
    den = 1.0 - E * E + 2.0 * E * sL                 # 2 e^-L (sinh L + sin L)
    s = (1.0 + E * E + 2.0 * E * cL) / den           # (cosh L + cos L)/(sinh L + sin L)
    up = np.exp(z - L) * (sL - cL - E) / den         # (1-s) e^z / 2
    dn = np.exp(-z) * (1.0 + E * (sL + cL)) / den    # (1+s) e^-z / 2
    if deriv == 0:
        return up + dn - np.cos(z) + s * np.sin(z)
    if deriv == 1:
        return b * (up - dn + np.sin(z) + s * np.cos(z))
    if deriv == 2:
        return b ** 2 * (up + dn + np.cos(z) - s * np.sin(z))
    raise ValueError("deriv must be 0, 1 or 2")


def modal_integrals(p: Params, link: int, n_gauss: int = 100) -> dict:
    """Modal integrals of link k (1 or 2) by n_gauss-point Gauss-Legendre quadrature.

    Keys: 'phi' (nm,) int phi; 'xphi' (nm,) int x phi; 'phiphi' (nm,nm) int phi_i phi_j;
    'ddphi2' (nm,nm) int phi_i'' phi_j''; 'tip' (nm,) phi(l); 'tip_slope' (nm,) phi'(l).
    """
    l, nm = p.link_length[link - 1], p.n_modes
    u, w = np.polynomial.legendre.leggauss(n_gauss)
    x, w = 0.5 * l * (u + 1.0), 0.5 * l * w
    ph, dd = mode_shapes(l, nm, x), mode_shapes(l, nm, x, 2)
    return dict(phi=ph @ w, xphi=ph @ (w * x), phiphi=(ph * w) @ ph.T, ddphi2=(dd * w) @ dd.T,
                tip=mode_shapes(l, nm, [l])[:, 0], tip_slope=mode_shapes(l, nm, [l], 1)[:, 0])


# ------------------------------------------------------------------------ kinematics
@functools.lru_cache(maxsize=None)
def _mesh(p: Params):
    """Mass points: station, link-1 GL nodes + tip 1, link-2 GL nodes + tip 2."""
    ng = 16 + 4 * p.n_modes                           # converged to < 1e-14 (see checks)
    u, w = np.polynomial.legendre.leggauss(ng)
    out = {}
    for k in (1, 2):
        l = p.link_length[k - 1]
        xs = np.append(0.5 * l * (u + 1.0), l)
        ms = np.append(0.5 * l * w * p.link_density[k - 1], p.tip_mass[k - 1])
        out[k] = (xs, ms, mode_shapes(l, p.n_modes, xs))
    slope1 = mode_shapes(p.link_length[0], p.n_modes, [p.link_length[0]], 1)[:, 0]
    mass = np.concatenate([[p.station_mass], out[1][1], out[2][1]])
    return out, slope1, mass


def _e(a):
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


def _nrm(a):
    return np.stack([-np.cos(a), -np.sin(a)], axis=-1)


def hub_angles(p: Params, psi):
    """Hub/root angles (a1, a2) of links 1, 2 for psi (..., n); returns two (...) arrays."""
    nm = p.n_modes
    a1 = psi[..., 2] + psi[..., 3]
    a2 = a1 + psi[..., 4]
    if p.root_convention == "tangent":
        a2 = a2 + psi[..., 5:5 + nm] @ _mesh(p)[1]
    elif p.root_convention != "chord":
        raise ValueError(f"unknown root_convention {p.root_convention!r}")
    return a1, a2


def _mount(p: Params, th0):
    """R(th0) (d, h): joint 1 relative to the station centre of mass, (..., 2)."""
    d, h = p.mount_offset
    return np.stack([np.cos(th0) * d - np.sin(th0) * h, np.sin(th0) * d + np.cos(th0) * h], -1)


def _link_points(p, psi, k, xs, phis, root, a):
    q = psi[..., 5 + (k - 1) * p.n_modes: 5 + k * p.n_modes]
    w = q @ phis                                                  # (..., nx)
    return root[..., None, :] + xs[:, None] * _e(a)[..., None, :] + w[..., None] * _nrm(a)[..., None, :]


def _all_points(p: Params, psi):
    """Positions of all mass points, (..., P, 2); works for complex psi."""
    mesh, _, _ = _mesh(p)
    r0 = psi[..., 0:2]
    rj1 = r0 + _mount(p, psi[..., 2])
    a1, a2 = hub_angles(p, psi)
    r1 = _link_points(p, psi, 1, mesh[1][0], mesh[1][2], rj1, a1)
    r2 = _link_points(p, psi, 2, mesh[2][0], mesh[2][2], r1[..., -1, :], a2)
    return np.concatenate([r0[..., None, :], r1, r2], axis=-2)


def position(p: Params, psi, link: int, x):
    """Material point r_k(x) of link k (1, 2) at arc coordinates x (nx,), shape (..., nx, 2).

    link = 0 returns the station centre of mass r0, shape (..., 1, 2). Joint 1 is at
    r0 + R(th0)(d, h), link k's axis e(a_k) = (-sin a_k, cos a_k), deflection n(a_k).
    """
    psi = np.asarray(psi)
    if link == 0:
        return psi[..., None, 0:2]
    x = np.atleast_1d(np.asarray(x, float))
    if link == 1:
        root = psi[..., 0:2] + _mount(p, psi[..., 2])
    else:
        root = position(p, psi, 1, [p.link_length[0]])[..., 0, :]
    phis = mode_shapes(p.link_length[link - 1], p.n_modes, x)
    return _link_points(p, psi, link, x, phis, root, hub_angles(p, psi)[link - 1])


_CS_H = 1e-30


def _state(p: Params, psi, dpsi=None):
    """Every mass point (station, link nodes, tip masses) at psi (..., n), in one pass.

    Returns positions (..., P, 2), Jacobians J (..., n, P, 2) = d r_p / d psi_i and,
    when dpsi is given, the velocity-quadratic accelerations (..., P, 2) (r_p'' at
    psi'' = 0). A point at arc coordinate x of link k sits at r = root + x e + w n
    (e = e(a_k), n = n(a_k), w = phi(x) . q_k) and, with de/da = n, dn/da = -e,

        dr/dpsi = d root/dpsi + (x n - w e) (da_k/dpsi)^T + n phi(x)^T S_k,
        r''|_{psi''=0} = root''|_{psi''=0} - a_k'^2 (x e + w n) - 2 a_k' w' e,

    where the root is joint 1 (r0 + R(th0) (d, h)) for link 1 and link 1's tip for
    link 2. Hubs rotate with the roots: a_k = g_k . psi with constant g_k.
    """
    mesh, _, _ = _mesh(p)
    nm, n = p.n_modes, p.n
    g = _hub_gradients(p)
    batch = psi.shape[:-1]
    d, h = p.mount_offset
    c0, s0 = np.cos(psi[..., 2]), np.sin(psi[..., 2])
    rel0 = np.stack([c0 * d - s0 * h, s0 * d + c0 * h], -1)      # R(th0) (d, h)
    root = psi[..., 0:2] + rel0
    Jroot = np.zeros(batch + (n, 2))
    Jroot[..., 0, 0] = Jroot[..., 1, 1] = 1.0
    Jroot[..., 2, 0], Jroot[..., 2, 1] = -rel0[..., 1], rel0[..., 0]
    a = psi @ g.T                                                # (..., 2)
    pts = [psi[..., None, 0:2]]
    Js = [np.broadcast_to(np.eye(n)[:, None, :2], batch + (n, 1, 2))]
    if dpsi is not None:
        da = dpsi @ g.T
        acc_root = -(dpsi[..., 2] ** 2)[..., None] * rel0
        accs = [np.zeros(batch + (1, 2))]
    for k in range(2):
        xs, _, phis = mesh[k + 1]
        qs = slice(5 + k * nm, 5 + (k + 1) * nm)
        ca, sa = np.cos(a[..., k]), np.sin(a[..., k])
        e = np.stack([-sa, ca], -1)
        nr = np.stack([-ca, -sa], -1)
        w = psi[..., qs] @ phis                                  # (..., P_k)
        rel = xs[:, None] * e[..., None, :] + w[..., :, None] * nr[..., None, :]
        u = xs[:, None] * nr[..., None, :] - w[..., :, None] * e[..., None, :]
        J = Jroot[..., :, None, :] + g[k][:, None, None] * u[..., None, :, :]
        J[..., qs, :, :] += phis[:, :, None] * nr[..., None, None, :]
        r = root[..., None, :] + rel
        pts.append(r)
        Js.append(J)
        root, Jroot = r[..., -1, :], J[..., :, -1, :]
        if dpsi is not None:
            dk = da[..., k]
            dw = dpsi[..., qs] @ phis
            acc = (acc_root[..., None, :] - (dk ** 2)[..., None, None] * rel
                   - 2.0 * (dk[..., None] * dw)[..., None] * e[..., None, :])
            accs.append(acc)
            acc_root = acc[..., -1, :]
    out = (np.concatenate(pts, axis=-2), np.concatenate(Js, axis=-2))
    return out + (np.concatenate(accs, axis=-2),) if dpsi is not None else out


def _jacobians(p: Params, psi):
    """(positions (...,P,2), J (...,n,P,2) = d r_p / d psi_i, hub gradients (2, n)),
    analytic (:func:`_state`)."""
    pts, J = _state(p, np.asarray(psi, float))
    return pts, J, _hub_gradients(p)


def _jacobians_complex_step(p: Params, psi):
    """The same as :func:`_jacobians` by complex-step differentiation of the
    positions (exact to rounding; n times the kinematics). A self-check."""
    psi = np.asarray(psi, float)
    pts = _all_points(p, psi[..., None, :] + 1j * _CS_H * np.eye(p.n))
    return pts[..., 0, :, :].real, pts.imag / _CS_H, _hub_gradients(p)


@functools.lru_cache(maxsize=None)
def _hub_gradients(p: Params):
    """da_k/dpsi (2, n) by complex step (constant: the hub angles are linear in psi)."""
    a1, a2 = hub_angles(p, 1j * _CS_H * np.eye(p.n))
    return np.stack([a1.imag, a2.imag]) / _CS_H


@functools.lru_cache(maxsize=None)
def _rot_block(p: Params):
    """Rotational inertia part of M: I0 on th0 plus I_bk g_k g_k^T, (n, n)."""
    e2 = np.eye(p.n)[2]
    return p.station_inertia * np.outer(e2, e2) + sum(
        Ib * np.outer(g, g) for Ib, g in zip(p.hub_inertia, _hub_gradients(p)))


def _assemble(p: Params, J, acc=None):
    """M = sum_p m_p J_p^T J_p + rotational block, and optionally H = sum_p m_p J_p^T acc_p."""
    m = _mesh(p)[2]
    Jf = J.reshape(J.shape[:-2] + (-1,))                           # (..., n, 2P)
    Jm = (J * m[:, None]).reshape(Jf.shape)
    M = Jf @ np.swapaxes(Jm, -1, -2)
    M = 0.5 * (M + np.swapaxes(M, -1, -2)) + _rot_block(p)
    if acc is None:
        return M
    return M, (Jm @ acc.reshape(acc.shape[:-2] + (-1, 1)))[..., 0]


def mass_matrix(p: Params, psi) -> np.ndarray:
    """Mass matrix M(psi), psi (..., n) -> (..., n, n), SPD.

    M = sum_p m_p J_p^T J_p (station point, rho w_g at GL nodes, tip masses)
        + I0 e_th0 e_th0^T + sum_k I_bk (da_k/dpsi)(da_k/dpsi)^T, J analytic.
    """
    return _assemble(p, _jacobians(p, psi)[1])


def bias_forces(p: Params, psi, dpsi) -> np.ndarray:
    """Centrifugal/Coriolis vector H(psi, dpsi), (..., n) -> (..., n).

    Exact route: H = sum_p m_p J_p^T a_p with a_p = r_p'' at psi'' = 0 written by hand
    (:func:`_state`; hubs contribute nothing: their rates are linear in psi' with
    constant coefficients).
    Agrees with :func:`bias_forces_christoffel` to ~1e-11 relative.
    """
    return mass_and_bias(p, psi, dpsi)[1]


def mass_and_bias(p: Params, psi, dpsi):
    """(M (...,n,n), H (...,n)) sharing one Jacobian evaluation."""
    _, J, acc = _state(p, np.asarray(psi, float), np.asarray(dpsi, float))
    return _assemble(p, J, acc)


def bias_forces_christoffel(p: Params, psi, dpsi, h: float = 1e-3) -> np.ndarray:
    """H_i = sum_jk (dM_ij/dpsi_k - 1/2 dM_jk/dpsi_i) dpsi_j dpsi_k for one psi (n,).

    dM/dpsi by 4th-order central differences of mass_matrix (step h): truncation
    ~h^4, rounding ~eps |M| / h, i.e. ~1e-10 relative to |H|.
    """
    psi, dpsi = np.asarray(psi, float), np.asarray(dpsi, float)
    n, I = p.n, np.eye(p.n)
    stencil = np.concatenate([psi + s * h * I for s in (2, 1, -1, -2)])
    Ms = mass_matrix(p, stencil).reshape(4, n, n, n)
    dM = (-Ms[0] + 8 * Ms[1] - 8 * Ms[2] + Ms[3]) / (12 * h)     # dM[k, i, j] = dM_ij/dpsi_k
    return np.einsum("kij,j,k->i", dM, dpsi, dpsi) - 0.5 * np.einsum("ijk,j,k->i", dM, dpsi, dpsi)


def stiffness_matrix(p: Params) -> np.ndarray:
    """K (n, n): zero except q block diag(EI_k b_kj^4 l_k)."""
    z = clamped_free_roots(p.n_modes)
    k = np.concatenate([EI * (z / l) ** 4 * l for EI, l in zip(p.link_EI, p.link_length)])
    return np.diag(np.concatenate([np.zeros(5), k]))


def damping_matrix(p: Params) -> np.ndarray:
    """C (n, n): q block diag(2 zeta w_kj m_kj), m_kj = rho l, w_kj^2 = EI b^4 l / m_kj."""
    z = clamped_free_roots(p.n_modes)
    c = []
    for EI, l, rho in zip(p.link_EI, p.link_length, p.link_density):
        m = rho * l
        c.append(2 * p.zeta * np.sqrt(EI * (z / l) ** 4 * l / m) * m)
    return np.diag(np.concatenate([np.zeros(5)] + c))


def input_matrix(p: Params) -> np.ndarray:
    """B (n, 2): u1 on th1, u2 on th2."""
    B = np.zeros((p.n, 2))
    B[3, 0] = B[4, 1] = 1.0
    return B


def output_matrix(p: Params) -> np.ndarray:
    """D (2, n): y1 = th1 + w1(l1)/l1, y2 = th1 + th2 + w2(l2)/l2."""
    nm, D = p.n_modes, np.zeros((2, p.n))
    D[0, 3] = D[1, 3] = D[1, 4] = 1.0
    for k in (1, 2):
        l = p.link_length[k - 1]
        D[k - 1, 5 + (k - 1) * nm: 5 + k * nm] = mode_shapes(l, nm, [l])[:, 0] / l
    return D


def accelerations(p: Params, psi, dpsi, u=(0.0, 0.0)) -> np.ndarray:
    """ddpsi (n,) solving M ddpsi = B u - H - C dpsi - K psi."""
    psi, dpsi = np.asarray(psi, float), np.asarray(dpsi, float)
    M, H = mass_and_bias(p, psi, dpsi)
    rhs = input_matrix(p) @ np.asarray(u, float) - H - damping_matrix(p) @ dpsi - stiffness_matrix(p) @ psi
    return np.linalg.solve(M, rhs)


def kinetic_energy(p: Params, psi, dpsi) -> float:
    """T = 1/2 dpsi^T M(psi) dpsi."""
    dpsi = np.asarray(dpsi, float)
    return 0.5 * dpsi @ mass_matrix(p, psi) @ dpsi


def potential_energy(p: Params, psi) -> float:
    """V = 1/2 psi^T K psi (elastic energy)."""
    psi = np.asarray(psi, float)
    return 0.5 * psi @ stiffness_matrix(p) @ psi


def center_of_mass(p: Params, psi) -> np.ndarray:
    """System centre of mass (2,)."""
    pts = _all_points(p, np.asarray(psi, float))
    return _mesh(p)[2] @ pts / p.total_mass


def linear_momentum(p: Params, psi, dpsi) -> np.ndarray:
    """Total linear momentum (2,)."""
    dpsi = np.asarray(dpsi, float)
    _, J, _ = _jacobians(p, psi)
    return np.einsum("p,ipa,i->a", _mesh(p)[2], J, dpsi)


def angular_momentum(p: Params, psi, dpsi) -> float:
    """Angular momentum about the system CoM: sum m (r-rc) x r' + I0 th0' + sum I_bk a_k'."""
    dpsi = np.asarray(dpsi, float)
    pts, J, g = _jacobians(p, psi)
    m = _mesh(p)[2]
    rel = pts - m @ pts / p.total_mass
    vel = np.einsum("ipa,i->pa", J, dpsi)
    return float(m @ (rel[:, 0] * vel[:, 1] - rel[:, 1] * vel[:, 0])
                 + p.station_inertia * dpsi[2] + sum(Ib * (gk @ dpsi) for Ib, gk in zip(p.hub_inertia, g)))


# ------------------------------------------------------------------------ simulation
def simulate(p: Params, t_eval, psi0, dpsi0, torque=None, rtol=1e-8, atol=1e-10) -> dict:
    """Integrate (1) with solve_ivp RK45; torque(t, psi, dpsi) -> (2,) or None (u = 0).

    Returns dict t (nt,), psi (nt, n), dpsi (nt, n).
    """
    n, Bm, C, K = p.n, input_matrix(p), damping_matrix(p), stiffness_matrix(p)

    def rhs(t, s):
        psi, dpsi = s[:n], s[n:]
        M, H = mass_and_bias(p, psi, dpsi)
        f = -H - C @ dpsi - K @ psi
        if torque is not None:
            f = f + Bm @ np.asarray(torque(t, psi, dpsi), float)
        return np.concatenate([dpsi, np.linalg.solve(M, f)])

    t_eval = np.asarray(t_eval, float)
    sol = integrate.solve_ivp(rhs, (t_eval[0], t_eval[-1]), np.concatenate([psi0, dpsi0]),
                              method="RK45", t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(sol.message)
    return dict(t=sol.t, psi=sol.y[:n].T, dpsi=sol.y[n:].T)


# ------------------------------------------------------------- linear zero dynamics
def zero_dynamics(p: Params, y_ref=None, y0=Y0, yf=YF) -> dict:
    """Linearized zero dynamics (6)-(8) at psi_ref = (0,0,0, theta(y_ref), 0).

    y_ref defaults to (y0 + yf)/2. Returns M_ref (n,n), G (2,2nm), blocks M_v1 (3,3),
    M_q1 (3,2nm), M_y1 (3,2), M_v2 (2nm,3), M_q2, M_q3, M_q4 (2nm,2nm), M_y2 (2nm,2),
    N, E, A (4nm,4nm), B_z (4nm,2), eig (4nm,), X_s, X_u (4nm, ns/nu), J_s, J_u, B_s, B_u.
    """
    y_ref = (np.asarray(y0) + np.asarray(yf)) / 2 if y_ref is None else np.asarray(y_ref, float)
    nq = 2 * p.n_modes
    Mr = mass_matrix(p, rigid_psi(p, y_ref))
    C, K = damping_matrix(p)[5:, 5:], stiffness_matrix(p)[5:, 5:]
    g = output_matrix(p)[:, 5:]                      # rows (g1, 0), (0, g2)
    G = np.vstack([g[0], g[1] - g[0]])
    v, th, q = slice(0, 3), slice(3, 5), slice(5, None)
    d = dict(M_ref=Mr, G=G, M_v1=Mr[v, v], M_q1=Mr[v, q] - Mr[v, th] @ G, M_y1=Mr[v, th] @ TY,
             M_v2=Mr[q, v], M_q2=Mr[q, q] - Mr[q, th] @ G, M_q3=C, M_q4=K, M_y2=Mr[q, th] @ TY)
    S = np.linalg.solve(d["M_v1"], np.hstack([d["M_q1"], d["M_y1"]]))
    N = d["M_q2"] - d["M_v2"] @ S[:, :nq]
    E = d["M_y2"] - d["M_v2"] @ S[:, nq:]
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-np.linalg.solve(N, K), -np.linalg.solve(N, C)]])
    Bz = np.vstack([np.zeros((nq, 2)), -np.linalg.solve(N, E)])
    lam = np.linalg.eigvals(A)
    bad = lam[np.abs(lam.real) < 1e-9 * np.abs(lam).max()]
    if bad.size:
        raise ValueError(f"zero dynamics not hyperbolic: eigenvalue {bad[0]} on the imaginary axis")
    _, Zs, ns = linalg.schur(A, output="real", sort="lhp")
    _, Zu, nu = linalg.schur(A, output="real", sort="rhp")
    Xs, Xu = Zs[:, :ns], Zu[:, :nu]
    Js, Ju = np.linalg.pinv(Xs) @ A @ Xs, np.linalg.pinv(Xu) @ A @ Xu
    Bsu = np.linalg.solve(np.hstack([Xs, Xu]), Bz)
    d.update(N=N, E=E, A=A, B_z=Bz, eig=lam[np.argsort(lam.real)], X_s=Xs, X_u=Xu, J_s=Js, J_u=Ju,
             B_s=Bsu[:ns], B_u=Bsu[ns:], y_ref=y_ref, y0=np.asarray(y0, float), yf=np.asarray(yf, float))
    return d


# ------------------------------------------------------------------------ trajectory
def trajectory(t, tf: float, c, y0=Y0, yf=YF):
    """Trajectory (5) and derivatives: (y, dy, ddy), each (nt, 2); t0 = 0.

    c (nh, 2), column sums 1; y is held at y0 for t <= 0 and at yf for t >= tf.
    """
    t = np.atleast_1d(np.asarray(t, float))
    c = np.asarray(c, float).reshape(-1, 2)
    i = np.arange(1, c.shape[0] + 1)[:, None]
    dY = np.asarray(yf) - np.asarray(y0)
    s = np.clip(t / tf, 0.0, 1.0)[:, None, None]          # (nt, 1, 1)
    inside = ((t > 0) & (t < tf))[:, None]
    w = 2 * np.pi * i                                      # (nh, 1)
    y = y0 + dY * (s[:, 0] - np.sum(c / w * np.sin(w * s), axis=1))
    dy = inside * dY / tf * (1.0 - np.sum(c * np.cos(w * s), axis=1))
    ddy = inside * dY / tf ** 2 * np.sum(c * w * np.sin(w * s), axis=1)
    return y, dy, ddy


def _forcing(c, dY):
    """C_i (nh, 2) of Sec. 6 and w_i (nh,)."""
    c = np.asarray(c, float).reshape(-1, 2)
    w = 2 * np.pi * np.arange(1, c.shape[0] + 1)
    return dY * c * w[:, None], w


def inverse_modes_quadrature(zd: dict, t, tf: float, c, epsabs=1e-14):
    """q*, dq*, ddq* (each (nt, 2nm)) by adaptive quadrature (quad_vec) of (11)-(12).

    In scaled time s = t/tf, with f(tau) = sum_i C_i sin(w_i tau) on [0, 1] (zero
    outside), for every s:  q~1(s) =  int_0^{clip(s)} e^{J_sf (s-tau)} B_sf f dtau,
    q~2(s) = -int_{clip(s)}^1 e^{J_uf (s-tau)} B_uf f dtau; this one formula covers the
    pre- and post-actuation phases too. Exponentials via eigendecomposition of J.
    """
    t = np.atleast_1d(np.asarray(t, float))
    s = t / tf
    sc = np.clip(s, 0.0, 1.0)
    Ci, w = _forcing(c, zd["yf"] - zd["y0"])
    nq = zd["A"].shape[0] // 2

    def part(J, Bm, a, b, sign):
        if J.shape[0] == 0:
            return np.zeros((len(s), 0))
        lam, V = np.linalg.eig(tf * J)
        W = np.linalg.solve(V, Bm / tf) @ Ci.T                 # (m, nh)

        def integrand(u):
            tau = a + (b - a) * u                              # (nt,)
            fz = W @ np.sin(np.outer(w, tau))                  # (m, nt)
            val = V @ (np.exp(lam[:, None] * (s - tau)[None, :]) * fz)
            return (sign * (b - a) * val.real).T               # (nt, m)

        return integrate.quad_vec(integrand, 0.0, 1.0, epsabs=epsabs, epsrel=1e-13, norm="max")[0]

    qt1 = part(zd["J_s"], zd["B_s"], np.zeros_like(sc), sc, 1.0)
    qt2 = part(zd["J_u"], zd["B_u"], sc, np.ones_like(sc), -1.0)
    qbar = qt1 @ zd["X_s"].T + qt2 @ zd["X_u"].T
    ddy = trajectory(t, tf, c, zd["y0"], zd["yf"])[2]
    dqbar = qbar @ zd["A"].T + ddy @ zd["B_z"].T
    return qbar[:, :nq], qbar[:, nq:], dqbar[:, nq:]


def inverse_modes_closed_form(zd: dict, t, tf: float, c):
    """q*, dq*, ddq* (each (nt, 2nm)) from the paper's closed form for q~1, q~2 (Sec. 3).

    Piecewise: pre-actuation X_u e^{J_uf s} q~2(0), actuation X_s q~1 + X_u q~2,
    post-actuation X_s e^{J_sf (s-1)} q~1(1); the exponentials of all samples at
    once through the eigendecomposition of J (:func:`_expm_many`).
    """
    q, dq, ddq = inverse_modes_closed_form_batch(zd, t, tf, np.asarray(c, float).reshape(1, -1, 2))
    return q[0], dq[0], ddq[0]


def _expm_many(J, s):
    """e^{J s_i} for every s_i (nt,), (nt, m, m), by one eigendecomposition of J
    (scipy.linalg.expm on a stack of small matrices costs ~1 ms per matrix)."""
    lam, V = np.linalg.eig(J)
    return ((V * np.exp(np.multiply.outer(s, lam))[:, None, :]) @ np.linalg.inv(V)).real


def inverse_modes_closed_form_batch(zd: dict, t, tf: float, cs):
    """:func:`inverse_modes_closed_form` for a batch of coefficient sets cs (B, nh, 2)
    sharing the matrix exponentials: q*, dq*, ddq* each (B, nt, 2nm)."""
    t = np.atleast_1d(np.asarray(t, float))
    cs = np.asarray(cs, float)
    nb, nh = cs.shape[0], cs.shape[1]
    s = t / tf
    dY = zd["yf"] - zd["y0"]
    w = 2 * np.pi * np.arange(1, nh + 1)
    Ci = dY * cs * w[:, None]                                   # (B, nh, 2)
    nq = zd["A"].shape[0] // 2

    def qtilde(J, Bm, ss, stable):
        Jf, Bf = tf * J, Bm / tf
        m = Jf.shape[0]
        if m == 0:
            return np.zeros((len(ss), 0, nb))
        E = _expm_many(Jf, ss if stable else ss - 1.0)                      # (nt, m, m)
        out = np.zeros((len(ss), m, nb))
        for i, wi in enumerate(w):
            P = np.linalg.inv(np.eye(m) + Jf @ Jf / wi ** 2)
            BC = Bf @ Ci[:, i, :].T                                 # (m, B)
            a = (E @ BC) / wi - np.cos(wi * ss)[:, None, None] * BC / wi \
                - np.sin(wi * ss)[:, None, None] * (Jf @ BC) / wi ** 2
            out += P @ a
        return out

    sc = np.clip(s, 0.0, 1.0)
    q1 = qtilde(zd["J_s"], zd["B_s"], sc, True)       # q~1 on [0,1]; q~1(1) for s >= 1
    q2 = qtilde(zd["J_u"], zd["B_u"], sc, False)      # q~2 on [0,1]; q~2(0) for s <= 0
    pre, post = s < 0, s > 1
    q1[pre] = 0.0
    q2[post] = 0.0
    if q2.shape[1] and pre.any():
        q2[pre] = _expm_many(tf * zd["J_u"], s[pre]) @ q2[pre]
    if q1.shape[1] and post.any():
        q1[post] = _expm_many(tf * zd["J_s"], s[post] - 1) @ q1[post]
    qbar = np.einsum("ij,tjb->bti", zd["X_s"], q1) + np.einsum("ij,tjb->bti", zd["X_u"], q2)
    ddy = np.stack([trajectory(t, tf, c, zd["y0"], zd["yf"])[2] for c in cs])     # (B, nt, 2)
    dqbar = qbar @ zd["A"].T + ddy @ zd["B_z"].T
    return qbar[..., :nq], qbar[..., nq:], dqbar[..., nq:]


def _psi_star(zd: dict, t, tf: float, c, q, dq, ddq) -> dict:
    """Station from momentum and joints from theta = TY y - G q (Sec. 5-6), given q*."""
    y, dy, ddy = trajectory(t, tf, c, zd["y0"], zd["yf"])
    Mv1i = np.linalg.inv(zd["M_v1"])
    v = -(q @ zd["M_q1"].T + (y - zd["y0"]) @ zd["M_y1"].T) @ Mv1i.T
    dv = -(dq @ zd["M_q1"].T + dy @ zd["M_y1"].T) @ Mv1i.T
    ddv = -(ddq @ zd["M_q1"].T + ddy @ zd["M_y1"].T) @ Mv1i.T
    G = zd["G"]
    th, dth, ddth = y @ TY.T - q @ G.T, dy @ TY.T - dq @ G.T, ddy @ TY.T - ddq @ G.T
    psi, dpsi, ddpsi = (np.hstack(z) for z in ((v, th, q), (dv, dth, dq), (ddv, ddth, ddq)))
    return dict(t=t, y=y, dy=dy, ddy=ddy, q=q, dq=dq, ddq=ddq, v=v, dv=dv, ddv=ddv, theta=th,
                dtheta=dth, ddtheta=ddth, psi=psi, dpsi=dpsi, ddpsi=ddpsi)


def _torque(p: Params, zd: dict, psi, dpsi, ddpsi, torque: str, chunk: int = 256):
    """u* (15): theta rows of M(psi) psi'' + H(psi, psi') (or of M_ref psi''), (nt, 2)."""
    if torque == "linear":
        return ddpsi @ zd["M_ref"][3:5].T
    u = np.empty((len(psi), 2))
    for i in range(0, len(psi), chunk):
        M, H = mass_and_bias(p, psi[i:i + chunk], dpsi[i:i + chunk])
        u[i:i + chunk] = (np.einsum("tij,tj->ti", M, ddpsi[i:i + chunk]) + H)[:, 3:5]
    return u


def stable_inverse(p: Params, t, tf: float, c, zd: dict | None = None, method="quadrature",
                   torque="nonlinear", chunk=256) -> dict:
    """Stable inverse along trajectory (5) at times t (nt,), any t (pre/post included).

    zd from zero_dynamics (default: midpoint linearization, paper endpoints).
    method 'quadrature' | 'closed'; torque 'nonlinear' (theta rows of M(psi*) psi*'' + H)
    or 'linear' (theta rows of M_ref psi*''). Returns dict of (nt, .) arrays:
    t, y, dy, ddy, q, dq, ddq, v, dv, ddv, theta, dtheta, ddtheta, psi, dpsi, ddpsi, u.
    """
    zd = zero_dynamics(p) if zd is None else zd
    t = np.atleast_1d(np.asarray(t, float))
    f = inverse_modes_quadrature if method == "quadrature" else inverse_modes_closed_form
    r = _psi_star(zd, t, tf, c, *f(zd, t, tf, c))
    r["u"] = _torque(p, zd, r["psi"], r["dpsi"], r["ddpsi"], torque, chunk)
    return r


def stable_inverse_derivatives(p: Params, t, tf: float, c, zd: dict | None = None,
                               torque="nonlinear", h=1e-6, chunk=256) -> dict:
    """The closed-form stable inverse and its derivatives with respect to c.ravel()
    (index 2 i + k for c[i, k]), as a planner needs them.

    q*, v*, v*' are affine in c at fixed tf, so their derivatives are the responses
    to unit coefficient vectors: one batched closed-form pass computes them with the
    values, sharing the matrix exponentials. u* (15) is not affine and is differenced
    centrally in c (step h), moving psi* along those exact directions, all perturbed
    states in one batched torque evaluation. Adds dq_dc, dv_dc, ddv_dc (derivative of
    v'), du_dc, each (nt, k, 2 nh), to the dict of :func:`stable_inverse`.
    """
    zd = zero_dynamics(p) if zd is None else zd
    t = np.atleast_1d(np.asarray(t, float))
    c = np.asarray(c, float).reshape(-1, 2)
    nc = c.size
    basis = np.eye(nc).reshape(nc, -1, 2)
    Q, dQ, ddQ = inverse_modes_closed_form_batch(zd, t, tf, np.concatenate([c[None], basis]))
    r = _psi_star(zd, t, tf, c, Q[0], dQ[0], ddQ[0])
    z0 = np.zeros_like(c)
    off = _psi_star(zd, t, tf, z0, 0 * Q[0], 0 * Q[0], 0 * Q[0])   # the part not proportional to c
    cols = [_psi_star(zd, t, tf, basis[j], Q[j + 1], dQ[j + 1], ddQ[j + 1]) for j in range(nc)]
    d = {k: np.stack([cj[k] - off[k] for cj in cols], axis=-1) for k in ("q", "v", "dv", "psi", "dpsi", "ddpsi")}
    r["u"] = _torque(p, zd, r["psi"], r["dpsi"], r["ddpsi"], torque, chunk)
    sh = np.concatenate([h * np.eye(nc), -h * np.eye(nc)])          # (2 nc, nc)
    pert = [(r[k][None] + np.einsum("jc,tic->jti", sh, d[k])).reshape(-1, p.n) for k in ("psi", "dpsi", "ddpsi")]
    u = _torque(p, zd, *pert, torque, chunk).reshape(2 * nc, len(t), 2)
    r["du_dc"] = np.moveaxis((u[:nc] - u[nc:]) / (2 * h), 0, -1)
    r["dq_dc"], r["dv_dc"], r["ddv_dc"] = d["q"], d["v"], d["dv"]
    return r


def horizon(zd: dict, tf: float, tol: float = 1e-6):
    """(t_start, t_end): pre/post tails cut where the slowest tail mode decays to tol."""
    lam, k = zd["eig"], np.log(1 / tol)
    un, st = lam.real[lam.real > 0], -lam.real[lam.real < 0]
    return (-k / un.min() if un.size else 0.0), tf + (k / st.min() if st.size else 0.0)


def l2_norms(p: Params, tf: float, c, zd=None, torque="nonlinear", method="closed",
             tol=1e-6, panel=0.05, order=8):
    """(||q*||_2, ||u*||_2) = sqrt(int |.|^2 dt) over the horizon, composite Gauss-Legendre.

    Panels of ~`panel` s with `order` nodes on [t_start,0], [0,tf], [tf,t_end].
    """
    zd = zero_dynamics(p) if zd is None else zd
    a, b = horizon(zd, tf, tol)
    x, w = np.polynomial.legendre.leggauss(order)
    ts, ws = [], []
    for lo, hi in ((a, 0.0), (0.0, tf), (tf, b)):
        edges = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / panel)) + 1))
        mid, half = (edges[1:] + edges[:-1]) / 2, (edges[1:] - edges[:-1]) / 2
        ts.append((mid[:, None] + half[:, None] * x).ravel())
        ws.append((half[:, None] * w).ravel())
    t, wt = np.concatenate(ts), np.concatenate(ws)
    r = stable_inverse(p, t, tf, c, zd, method=method, torque=torque)
    return np.sqrt(wt @ np.sum(r["q"] ** 2, 1)), np.sqrt(wt @ np.sum(r["u"] ** 2, 1))


def station_final_position(p: Params, y0=Y0, yf=YF):
    """Station (x0, y0) at the end from CoM conservation with th0 = 0 and q = 0, (2,)."""
    return center_of_mass(p, rigid_psi(p, y0)) - center_of_mass(p, rigid_psi(p, yf))


def station_final_pose_momentum(p: Params, y0=Y0, yf=YF):
    """(x0, y0, th0) at the end of a slow rigid move along a straight line in y, with
    zero linear and angular momentum (v' = -M_vv^-1 M_vth theta', q = 0), (3,)."""
    dth = theta_of_y(yf) - theta_of_y(y0)

    def rhs(lam, v):
        psi = np.concatenate([v, theta_of_y(y0) + lam * dth, np.zeros(2 * p.n_modes)])
        M = mass_matrix(p, psi)
        return -np.linalg.solve(M[:3, :3], M[:3, 3:5] @ dth)

    return integrate.solve_ivp(rhs, (0, 1), np.zeros(3), rtol=1e-11, atol=1e-13).y[:, -1]


CYCLOID = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
TF_PAPER = 12.24

if __name__ == "__main__":
    np.set_printoptions(precision=6, suppress=False, linewidth=150)
    p = Params()
    M0 = mass_matrix(p, rigid_psi(p, Y0))
    print("M at psi = (0,0,0, -45deg, 90deg, 0):\n", M0)
    print("total mass M[0,0] =", M0[0, 0], "(expect 332.2)")
    zd = zero_dynamics(p)
    print("eig(A) at midpoint:", zd["eig"])
    print("stable/unstable:", zd["X_s"].shape[1], zd["X_u"].shape[1])
    print("station final (x0, y0), CoM fixed, th0 = 0:", station_final_position(p))
    print("station final (x0, y0, th0), momentum, straight line in y:", station_final_pose_momentum(p))
    print("station final v = (x0, y0, th0), linearized at midpoint:",
          -np.linalg.solve(zd["M_v1"], zd["M_y1"] @ (YF - Y0)))
    a, b = horizon(zd, TF_PAPER)
    tt = np.linspace(a, b, 20001)
    r = stable_inverse(p, tt, TF_PAPER, CYCLOID, zd, method="closed", torque="nonlinear")
    print(f"horizon [{a:.3f}, {b:.3f}] s")
    print("max|q*| per mode, cycloid, tf = 12.24:", np.abs(r["q"]).max(0))
    print("max|v*|:", np.abs(r["v"]).max(0), " max|v*'|:", np.abs(r["dv"]).max(0))
    print("max|u*| nonlinear:", np.abs(r["u"]).max(0))
    for tq in ("nonlinear", "linear"):
        nq, nu = l2_norms(p, TF_PAPER, CYCLOID, zd, torque=tq)
        print(f"L2 ({tq} u*): ||q*||_2 = {nq:.6e} (paper 184.9e-3), ||u*||_2 = {nu:.6f} (paper 14.73)")
