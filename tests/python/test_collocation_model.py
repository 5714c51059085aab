"""The CasADi model of benches/collocation_model.py (written from MODEL.md
Secs. 1-4, independently of the Rust core) against the core's: M, H, the
damping, stiffness, input and output matrices and the accelerations of (1) at
random states, both root conventions. Skipped without casadi (the `bench` extra)."""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import flexspace_rs as fs  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _model_module():
    spec = importlib.util.spec_from_file_location("flexspace_collocation_model", ROOT / "benches" / "collocation_model.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


model = _model_module()


def _states(rng, n_dof, count=4):
    """Random states: large station and joint angles, deflections of the order of the bounds (0.06 m) and beyond."""
    scale = np.r_[1.0, 1.0, np.pi, np.pi, np.pi, np.full(n_dof - 5, 0.1)]
    for _ in range(count):
        yield rng.normal(size=n_dof) * scale, rng.normal(size=n_dof) * 0.5, rng.normal(size=2) * 5.0


@pytest.mark.parametrize("params", [fs.RobotParams(), fs.RobotParams(root_convention="tangent", zeta=0.0),
                                    fs.RobotParams(n_modes=3, tip_mass=(0.3, 0.05), mount_offset=(-0.5, 2.0))],
                         ids=["paper", "tangent", "three-modes"])
def test_casadi_model_matches_the_core(params):
    ours, core = model.CasadiRobot(params), fs.Robot(params)
    rng = np.random.default_rng(14)
    for psi, dpsi, u in _states(rng, core.n_dof):
        M = core.mass_matrix(psi)
        assert np.allclose(np.array(ours.mass_matrix(psi)), M, rtol=0, atol=1e-10 * np.abs(M).max())
        H = core.bias_forces(psi, dpsi)
        assert np.allclose(np.array(ours.bias_forces(psi, dpsi)).ravel(), H, rtol=0, atol=1e-10 * max(1.0, np.abs(H).max()))
        a = core.accelerations(psi, dpsi, u)
        assert np.allclose(np.array(ours.accelerations(psi, dpsi, u)).ravel(), a, rtol=0, atol=1e-10 * max(1.0, np.abs(a).max()))
        # The implicit form the collocation imposes vanishes at the core's accelerations.
        res = np.array(ours.residual(psi, dpsi, a, u)).ravel()
        assert np.abs(res).max() < 1e-10 * max(1.0, np.abs(M @ a).max())
        assert ours.kinetic_energy(psi, dpsi) == pytest.approx(core.kinetic_energy(psi, dpsi), rel=1e-12)
    for mine, theirs in ((ours.damping, core.damping_matrix()), (ours.stiffness, core.stiffness_matrix()),
                         (ours.input_matrix, core.input_matrix()), (ours.output_matrix, core.output_matrix())):
        assert np.allclose(mine, theirs, rtol=1e-12, atol=1e-13)


def test_modal_integrals_closed_forms():
    """int phi_j^2 = l, phi_j(l) = 2 (-1)^(j+1) (MODEL.md Sec. 3), and int phi_j = 2 s_j / b_j in closed form."""
    L = model.link_integrals(5.0, 3)
    assert np.allclose(L.gram, 5.0 * np.eye(3), atol=1e-11)
    assert np.allclose(L.phi_tip, [2.0, -2.0, 2.0], atol=1e-11)
    bl = L.beta * L.length
    s = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    assert np.allclose(L.phi_int, 2 * s / L.beta, rtol=1e-12)


def test_legendre_collocation_matrices_are_exact_on_polynomials():
    """The bench's collocation matrices: C differentiates, D extrapolates to
    tau = 1, exactly for polynomials of the collocation's degree."""
    spec = importlib.util.spec_from_file_location("flexspace_collocation", ROOT / "benches" / "collocation.py")
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    spec.loader.exec_module(bench)
    for degree in (1, 3, 5):
        tau, C, D = bench.legendre_collocation(degree)
        assert np.allclose(np.polynomial.legendre.legval(2 * tau[1:] - 1, [0] * degree + [1]), 0, atol=1e-12)  # Legendre roots
        for p in range(degree + 1):
            values = tau ** p
            assert values @ D == pytest.approx(1.0, abs=1e-12)
            assert np.allclose(values @ C, p * tau[1:] ** max(p - 1, 0) if p else 0.0, atol=1e-11)
