"""Kinematics against the paper's equations and numbers, the exact cable routing, the Jacobian and the coordination laws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aerial_tapearm.arm import kinematics as K

INCH_M = 0.0254


def test_forward_matches_paper_equation_on_random_configs() -> None:
    rng = np.random.default_rng(0)
    l1 = rng.uniform(0.076, 2.0, 1000)
    l2 = rng.uniform(0.02, 2.0, 1000)
    th = rng.uniform(-math.radians(55), math.radians(55), 1000)
    x, y = K.forward(l1, l2, th)
    # Eq. 2 as a matrix product, independent of the implementation's algebra.
    expect = np.einsum("nij,nj->ni", np.array([[[0.0, math.sin(t)], [1.0, math.cos(t)]] for t in th]), np.stack([l1, l2], -1))
    np.testing.assert_allclose(np.stack([x, y], -1), expect, atol=1e-12)


def test_inputs_round_trip_and_paper_equation_5() -> None:
    """Eq. 4 inverts exactly; composing it with Eq. 2 gives the paper's Eq. 5 to machine precision."""
    l10, l20 = 0.076, 0.04
    rng = np.random.default_rng(1)
    q1 = rng.uniform(0, 2, 200)
    q2 = rng.uniform(-1, 0, 200)
    th = rng.uniform(-0.9, 0.9, 200)
    l1, l2 = K.lengths_from_inputs(q1, q2, l10, l20)
    q1b, q2b = K.inputs_from_lengths(l1, l2, l10, l20)
    np.testing.assert_allclose(q1b, q1, atol=1e-12)
    np.testing.assert_allclose(q2b, q2, atol=1e-12)
    x, y = K.forward(l1, l2, th)
    x5 = -np.sin(th) * q2 + np.sin(th) * l20
    y5 = q1 + (1 - np.cos(th)) * q2 + l10 + np.cos(th) * l20
    np.testing.assert_allclose(x, x5, atol=1e-12)
    np.testing.assert_allclose(y, y5, atol=1e-12)


def test_growth_adds_to_l1_only_and_node_travel_keeps_total() -> None:
    l1, l2 = K.lengths_from_inputs(0.5, 0.0, 0.076, 0.04)
    assert l1 == pytest.approx(0.576) and l2 == pytest.approx(0.04)
    l1, l2 = K.lengths_from_inputs(0.5, -0.2, 0.076, 0.04)
    assert l1 + l2 == pytest.approx(0.576 + 0.04)


def test_exact_cable_lengths_within_1mm_of_first_order_and_symmetric() -> None:
    """REFERENCE §1: the exact routing differs from the first-order law by under about 1 mm over the workspace."""
    d = 0.02
    l1 = np.linspace(0.076, 2.0, 50)[:, None]
    l2 = np.linspace(0.1, 2.0, 50)[None, :]
    for th in np.radians([-55, -30, -5, 0, 5, 30, 55]):
        cl, cr = K.cable_lengths_exact(l1, l2, th, d)
        fl, fr = K.cable_lengths_first_order(l1, l2, th, d)
        assert np.max(np.abs(cl - fl)) < 1.0e-3
        assert np.max(np.abs(cr - fr)) < 1.0e-3
        cl2, cr2 = K.cable_lengths_exact(l1, l2, -th, d)
        np.testing.assert_allclose(cl2, cr, atol=1e-12)  # mirror symmetry of the routing
    cl, cr = K.cable_lengths_exact(0.3, 0.5, 0.0, d)
    assert cl == pytest.approx(0.8) and cr == pytest.approx(0.8)


def test_exact_cable_length_against_site_geometry() -> None:
    """The closed form equals the polyline through explicit guide and anchor points."""
    d, l1, l2, th = 0.02, 0.4, 0.3, math.radians(35)
    u = np.array([math.sin(th), math.cos(th)])
    n = np.array([math.cos(th), -math.sin(th)])  # right normal of the distal axis
    hinge = np.array([0.0, l1])
    for side, idx in ((+1, 1), (-1, 0)):
        base = np.array([side * d, 0.0])
        node = hinge + np.array([side * d, 0.0])
        tip = hinge + l2 * u + side * d * n
        poly = np.linalg.norm(node - base) + np.linalg.norm(tip - node)
        assert K.cable_lengths_exact(l1, l2, th, d)[idx] == pytest.approx(poly, abs=1e-12)


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        l1, l2, th = rng.uniform(0.1, 1.5), rng.uniform(0.1, 1.5), rng.uniform(-0.9, 0.9)
        J = K.jacobian_lengths(l1, l2, th)
        h = 1e-6
        for j, (a, b, c) in enumerate([(h, 0, 0), (0, h, 0), (0, 0, h)]):
            xp, yp = K.forward(l1 + a, l2 + b, th + c)
            xm, ym = K.forward(l1 - a, l2 - b, th - c)
            np.testing.assert_allclose(J[:, j], [(xp - xm) / (2 * h), (yp - ym) / (2 * h)], atol=1e-7)
        Jq = K.jacobian_inputs(l1, l2, th)
        np.testing.assert_allclose(Jq[:, 1], [-math.sin(th), 1 - math.cos(th)], atol=1e-12)  # Eq. 5


def _integrate_actuators(rates_fn, state0, t_end):
    """Integrate actuator rates (q1, q2, cL, cR) and return the trajectory of (l1, l2, cL, cR)."""

    def f(_t, s):
        l1, l2, cl, cr = s
        theta = _theta_from_cables_exact(l1, l2, cl, cr)
        r = rates_fn(l1, l2, theta)
        return [float(r.extension_rate_m_s + r.node_rate_m_s), float(-r.node_rate_m_s), float(r.cable_left_rate_m_s), float(r.cable_right_rate_m_s)]

    return solve_ivp(f, (0.0, t_end), state0, rtol=1e-10, atol=1e-12, dense_output=True, max_step=0.05)


D_M = 0.02


def _theta_from_cables_exact(l1, l2, cl, cr):
    """Invert the exact routing for theta by bisection on cL - cR (monotone in theta)."""
    target = cl - cr
    lo, hi = -1.2, 1.2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        a, b = K.cable_lengths_exact(l1, l2, mid, D_M)
        if a - b < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("exact", [True, False])
def test_constant_theta_retraction_holds_theta(exact: bool) -> None:
    """Retract at 5 cm/s with theta = 22 deg (the paper's Fig. 6a): integrating the law's actuator
    rates keeps theta within 1e-6 rad (exact) / 1e-3 rad (first-order cable law, an O(d^2/l2) error)."""
    th0 = math.radians(22.0)
    l1, l2 = 0.6, 0.3
    cl, cr = K.cable_lengths_exact(l1, l2, th0, D_M)
    sol = _integrate_actuators(lambda a, b, t: K.constant_theta_rates(a, b, t, -0.05, D_M, exact=exact), [l1, l2, float(cl), float(cr)], 10.0)
    tol = 1e-6 if exact else 1e-3
    for t in np.linspace(0, 10, 21):
        s = sol.sol(t)
        assert abs(_theta_from_cables_exact(*s) - th0) < tol
    end = sol.sol(10.0)
    assert end[0] == pytest.approx(0.1, abs=1e-9)  # l1 shrank by 0.5 m
    assert end[1] == pytest.approx(0.3, abs=1e-9)  # the node kept its place on the tape


def test_stationary_bend_keeps_l1_and_theta() -> None:
    """Shorten l2 at 4 cm/s with a 15 deg bend: l1 constant to 1e-9 m and theta to 1e-6 rad, and
    q1 dot = -q2 dot as in the paper."""
    th0 = math.radians(15.0)
    l1, l2 = 0.4, 0.6
    cl, cr = K.cable_lengths_exact(l1, l2, th0, D_M)
    r = K.stationary_bend_rates(l1, l2, th0, -0.04, D_M)
    assert float(r.extension_rate_m_s) == pytest.approx(-float(r.node_rate_m_s))
    sol = _integrate_actuators(lambda a, b, t: K.stationary_bend_rates(a, b, t, -0.04, D_M), [l1, l2, float(cl), float(cr)], 10.0)
    for t in np.linspace(0, 10, 11):
        s = sol.sol(t)
        assert s[0] == pytest.approx(0.4, abs=1e-9)
        assert abs(_theta_from_cables_exact(*s) - th0) < 1e-6
    assert sol.sol(10.0)[1] == pytest.approx(0.2, abs=1e-9)


def test_node_travel_alone_moves_l1_as_paper_fig_6b() -> None:
    """Driving only the node towards the tip shortens l2 and lengthens l1 (the paper's Fig. 6b)."""
    r = K.actuator_rates(0.3, 0.5, 0.0, 0.05, -0.05, 0.0, D_M)
    assert float(r.extension_rate_m_s) == pytest.approx(0.0)
    assert float(r.node_rate_m_s) == pytest.approx(0.05)


def test_scalar_cable_path_equals_the_vectorised_one() -> None:
    """The driver's plain-float cable lengths and rates equal the numpy ones (1e-12)."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        l1, l2, th = rng.uniform(0.076, 2), rng.uniform(0.02, 2), rng.uniform(-0.96, 0.96)
        r1, r2, rt = rng.uniform(-0.3, 0.3, 3)
        cl, cr, clr, crr = K.cables_exact_scalar(l1, l2, th, 0.02, r1, r2, rt)
        vl, vr = K.cable_lengths_exact(l1, l2, th, 0.02)
        rates = K.actuator_rates(l1, l2, th, r1, r2, rt, 0.02)
        np.testing.assert_allclose([cl, cr, clr, crr], [vl, vr, rates.cable_left_rate_m_s, rates.cable_right_rate_m_s], atol=1e-12)
