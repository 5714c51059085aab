"""The robot's nonlinear model (MODEL.md Secs. 1-4, the paper's (1)) written
again, independently of the Rust core, in CasADi symbolics: the input of the
direct collocation of ``benches/collocation.py``.

The route is the Lagrangian one: the kinetic energy T(psi, psi') of MODEL.md
Sec. 4 in closed form in the modal integrals (computed here by Gauss-Legendre
quadrature of the clamped-free modes of Sec. 3), then

    M = d^2 T / d psi'^2,   H = (d(M psi') / d psi) psi' - dT / d psi,

by automatic differentiation, so that Lagrange's equations read
M psi'' + H + C psi' + K psi = B u (1). Only the numbers of a
``flexspace_rs.RobotParams`` are read; nothing of the core is called.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Roots b l of 1 + cos(b l) cosh(b l) = 0 (MODEL.md Sec. 3).
CLAMPED_FREE_ROOTS = (1.875104068711961, 4.694091132974175, 7.854757438237613,
                      10.995540734875467, 14.137168391046470, 17.278759532088236)
#: Gauss-Legendre points per link for the modal integrals (exact to 1e-15 for these smooth modes).
QUADRATURE_POINTS = 60


@dataclass(frozen=True)
class LinkIntegrals:
    """The modal integrals of one link (MODEL.md Sec. 3), per unit density.

    Attributes:
        length: l [m]; beta: (n,) b_j [1/m].
        phi_int: int phi_j dx; x_phi_int: int x phi_j dx; gram: (n, n) int phi_i phi_j dx.
        phi_tip: phi_j(l); slope_tip: phi_j'(l) [1/m].
    """

    length: float
    beta: np.ndarray
    phi_int: np.ndarray
    x_phi_int: np.ndarray
    gram: np.ndarray
    phi_tip: np.ndarray
    slope_tip: np.ndarray


def mode_shapes(beta: np.ndarray, length: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi_j(x) and phi_j'(x) of the clamped-free modes (MODEL.md Sec. 3), each (len(x), n)."""
    bx = np.outer(x, beta)
    bl = beta * length
    s = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    phi = np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx))
    dphi = beta * (np.sinh(bx) + np.sin(bx) - s * (np.cosh(bx) - np.cos(bx)))
    return phi, dphi


def link_integrals(length: float, n_modes: int) -> LinkIntegrals:
    """The modal integrals of a clamped-free link of this length, by Gauss-Legendre quadrature."""
    beta = np.array(CLAMPED_FREE_ROOTS[:n_modes]) / length
    nodes, weights = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)
    x = 0.5 * length * (nodes + 1.0)
    w = 0.5 * length * weights
    phi, _ = mode_shapes(beta, length, x)
    phi_l, dphi_l = mode_shapes(beta, length, np.array([length]))
    return LinkIntegrals(length, beta, w @ phi, (w * x) @ phi, phi.T @ (w[:, None] * phi), phi_l[0], dphi_l[0])


def _e(a):
    """A link's axis e(a) = R(a) (0, 1) (MODEL.md Sec. 2)."""
    return ca.vertcat(-ca.sin(a), ca.cos(a))


def _n(a):
    """A link's deflection direction n(a) = R(a) (-1, 0)."""
    return ca.vertcat(-ca.cos(a), -ca.sin(a))


def _rot(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a)), ca.horzcat(ca.sin(a), ca.cos(a)))


class CasadiRobot:
    """M(psi), H(psi, psi'), C, K, B and D of (1), (3) as CasADi functions.

    Args:
        params: a ``flexspace_rs.RobotParams`` (only its numbers are read).

    Attributes (CasADi Functions of SX):
        mass_matrix(psi), bias_forces(psi, dpsi), kinetic_energy(psi, dpsi),
        force(psi, dpsi) = H + C psi' + K psi (all of (1) but M psi'' and B u),
        residual(psi, dpsi, ddpsi, u) = M psi'' + H + C psi' + K psi - B u,
        accelerations(psi, dpsi, u) (a symbolic solve, for checks and replays);
        damping, stiffness, input_matrix, output_matrix: numpy arrays.
    """

    def __init__(self, params) -> None:
        self.params = params
        n = params.n_modes
        self.n_modes = n
        self.n_dof = 5 + 2 * n
        self.links = [link_integrals(params.link_length[k], n) for k in range(2)]
        psi = ca.SX.sym("psi", self.n_dof)
        dpsi = ca.SX.sym("dpsi", self.n_dof)
        ddpsi = ca.SX.sym("ddpsi", self.n_dof)
        u = ca.SX.sym("u", 2)
        T = self._kinetic_energy(psi, dpsi)
        M = ca.hessian(T, dpsi)[0]
        M = ca.substitute(M, dpsi, ca.DM.zeros(self.n_dof))  # T is quadratic in dpsi: M depends on psi only
        H = ca.jtimes(ca.mtimes(M, dpsi), psi, dpsi) - ca.gradient(T, psi)
        self.damping, self.stiffness = self._damping_stiffness()
        self.input_matrix = np.zeros((self.n_dof, 2))
        self.input_matrix[3:5, :] = np.eye(2)
        C, K, B = (ca.DM(a) for a in (self.damping, self.stiffness, self.input_matrix))
        force = H + ca.mtimes(C, dpsi) + ca.mtimes(K, psi)  # everything of (1) but M psi'' and B u
        self.kinetic_energy = ca.Function("kinetic_energy", [psi, dpsi], [T])
        self.mass_matrix = ca.Function("mass_matrix", [psi], [M])
        self.bias_forces = ca.Function("bias_forces", [psi, dpsi], [H])
        self.force = ca.Function("force", [psi, dpsi], [force])
        self.residual = ca.Function("residual", [psi, dpsi, ddpsi, u], [ca.mtimes(M, ddpsi) + force - ca.mtimes(B, u)])
        self.accelerations = ca.Function("accelerations", [psi, dpsi, u], [ca.solve(M, ca.mtimes(B, u) - force)])
        self.output_matrix = self._output_matrix()

    def _kinetic_energy(self, psi, dpsi):
        """T of MODEL.md Sec. 4, in closed form in the modal integrals."""
        p, n = self.params, self.n_modes
        r0, th0, th1, th2 = psi[0:2], psi[2], psi[3], psi[4]
        dr0, dth0, dth1, dth2 = dpsi[0:2], dpsi[2], dpsi[3], dpsi[4]
        q = [psi[5:5 + n], psi[5 + n:5 + 2 * n]]
        dq = [dpsi[5:5 + n], dpsi[5 + n:5 + 2 * n]]
        offset = ca.DM(p.mount_offset)
        # Joint 1: rJ1 = r0 + R(th0) p, its velocity by the chain rule.
        r_joint = r0 + ca.mtimes(_rot(th0), offset)
        v_joint = dr0 + dth0 * ca.mtimes(ca.vertcat(ca.horzcat(-ca.sin(th0), -ca.cos(th0)),
                                                    ca.horzcat(ca.cos(th0), -ca.sin(th0))), offset)
        a = th0 + th1
        da = dth0 + dth1
        T = 0.5 * p.station_mass * ca.sumsqr(dr0) + 0.5 * p.station_inertia * dth0 ** 2
        for k, L in enumerate(self.links):
            rho, l, m_tip = p.link_density[k], L.length, p.tip_mass[k]
            e, nn = _e(a), _n(a)
            # r_k(x)' = V + (x a' + w') n - w a' e, since de/da = n and dn/da = -e.
            Ve, Vn = ca.dot(v_joint, e), ca.dot(v_joint, nn)
            Phi = ca.DM(L.gram)
            int_w, int_dw = ca.dot(ca.DM(L.phi_int), q[k]), ca.dot(ca.DM(L.phi_int), dq[k])
            int_x_dw = ca.dot(ca.DM(L.x_phi_int), dq[k])
            int_w2 = ca.mtimes([q[k].T, Phi, q[k]])
            int_dw2 = ca.mtimes([dq[k].T, Phi, dq[k]])
            int_along2 = da ** 2 * l ** 3 / 3 + 2 * da * int_x_dw + int_dw2  # int (x a' + w')^2
            int_along = da * l ** 2 / 2 + int_dw  # int (x a' + w')
            T += 0.5 * rho * (l * ca.sumsqr(v_joint) + int_along2 + da ** 2 * int_w2 + 2 * Vn * int_along - 2 * Ve * da * int_w)
            w_tip, dw_tip = ca.dot(ca.DM(L.phi_tip), q[k]), ca.dot(ca.DM(L.phi_tip), dq[k])
            v_tip = v_joint + (l * da + dw_tip) * nn - w_tip * da * e
            T += 0.5 * m_tip * ca.sumsqr(v_tip) + 0.5 * p.hub_inertia[k] * da ** 2
            if k == 0:
                # Joint 2 at link 1's tip; link 2's root angle (chord or tangent convention).
                r_joint = r_joint + l * e + w_tip * nn
                v_joint = v_tip
                a = th0 + th1 + th2
                da = dth0 + dth1 + dth2
                if p.root_convention == "tangent":
                    a = a + ca.dot(ca.DM(L.slope_tip), q[0])
                    da = da + ca.dot(ca.DM(L.slope_tip), dq[0])
        return T

    def _damping_stiffness(self) -> tuple[np.ndarray, np.ndarray]:
        """C (c_kj = 2 zeta w_kj m_kj) and K (EI b^4 l) on the q block (MODEL.md Sec. 4)."""
        p, n = self.params, self.n_modes
        C = np.zeros((self.n_dof, self.n_dof))
        K = np.zeros((self.n_dof, self.n_dof))
        for k, L in enumerate(self.links):
            m = p.link_density[k] * L.length
            kq = p.link_EI[k] * L.beta ** 4 * L.length
            idx = 5 + k * n + np.arange(n)
            K[idx, idx] = kq
            C[idx, idx] = 2 * p.zeta * np.sqrt(kq / m) * m
        return C, K

    def _output_matrix(self) -> np.ndarray:
        """D of (3): y1 = th1 + w1(l1)/l1, y2 = th1 + th2 + w2(l2)/l2."""
        n = self.n_modes
        D = np.zeros((2, self.n_dof))
        D[0, 3] = D[1, 3] = D[1, 4] = 1.0
        D[0, 5:5 + n] = self.links[0].phi_tip / self.links[0].length
        D[1, 5 + n:5 + 2 * n] = self.links[1].phi_tip / self.links[1].length
        return D
