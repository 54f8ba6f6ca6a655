"""Tape mechanics against the paper's numbers, closed-form mechanics and the reference's fitted geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from aerial_tapearm.arm import tape as T
from aerial_tapearm.arm.spec import ArmSpec


def test_curved_second_moment_matches_numerical_integration(arm_spec: ArmSpec) -> None:
    """The closed form of I for a circular arc equals direct integration of y^2 dA about the centroid (1e-9 relative)."""
    tp = arm_spec.tape
    R, t, a = tp.transverse_radius_m, tp.thickness_m, T.subtended_angle_rad(tp)
    beta = a / 2
    # thin arc: y(phi) = R cos(phi), dA = t R dphi, centroid at R sin(beta) / beta
    yc = R * math.sin(beta) / beta
    shell, _ = quad(lambda p: (R * math.cos(p) - yc) ** 2 * t * R, -beta, beta)
    assert T.second_moment_curved_m4(t, R, a) == pytest.approx(shell + R * a * t**3 / 12, rel=1e-9)


def test_reference_geometry_numbers(arm_spec: ArmSpec) -> None:
    """REFERENCE §2's fitted geometry: pair EI about 2.4 N m^2 (5%), 0.0506 kg/m (0.5%, from the paper's
    76 g per 3 m of one tape), pinched k about 0.0525 N m/rad (1%), fold moment 2 D alpha about 0.11 N m (5%)."""
    tp = arm_spec.tape
    assert T.pair_ei_nm2(tp) == pytest.approx(2.4, rel=0.05)
    assert T.pair_linear_density_kg_m(tp) == pytest.approx(2 * 0.076 / 3.0, rel=0.005)
    assert T.pinched_joint_stiffness_nm_rad(tp) == pytest.approx(0.0525, rel=0.01)
    assert T.fold_moment_pair_nm(tp) == pytest.approx(0.11, rel=0.05)
    assert T.plate_stiffness_nm(tp) == pytest.approx(tp.youngs_modulus_pa * tp.thickness_m**3 / (12 * 0.91), rel=1e-12)


def test_paper_moments_at_60_degrees_within_15_percent(arm_spec: ArmSpec) -> None:
    """The issue's acceptance: 0.654 N m unpinched and 0.055 N m pinched at 60 deg, within 15%.
    The pinched value tests the flat-strip formula with the calibrated pinch length; the unpinched
    value tests the saturating law with its calibrated peak."""
    r = math.radians(60)
    assert float(T.moment_unpinched_nm(arm_spec.tape, r)) == pytest.approx(0.654, rel=0.15)
    assert float(T.moment_pinched_nm(arm_spec.tape, r)) == pytest.approx(0.055, rel=0.15)


def test_pinching_reduces_stiffness_by_an_order_of_magnitude(arm_spec: ArmSpec) -> None:
    """The paper's key result: pinching drops the moment at 60 deg about twelvefold (0.654 / 0.055)."""
    r = math.radians(60)
    ratio = float(T.moment_unpinched_nm(arm_spec.tape, r) / T.moment_pinched_nm(arm_spec.tape, r))
    assert 8.0 < ratio < 16.0


def test_moment_laws_odd_and_monotone_before_snap(arm_spec: ArmSpec) -> None:
    tp = arm_spec.tape
    r = np.radians(np.linspace(0.1, tp.unpinched_snap_angle_deg - 0.1, 200))
    for law in (T.moment_unpinched_nm, T.moment_pinched_nm):
        np.testing.assert_allclose(law(tp, -r), -law(tp, r), atol=1e-15)
        assert np.all(np.diff(law(tp, r)) >= 0)
    # initial slope is the beam stiffness EI / span
    slope = float(T.moment_unpinched_nm(tp, 1e-6)) / 1e-6
    assert slope == pytest.approx(T.pair_ei_nm2(tp) / tp.moment_test_span_m, rel=1e-6)


def test_snap_drops_to_fold_moment(arm_spec: ArmSpec) -> None:
    tp = arm_spec.tape
    past = math.radians(tp.unpinched_snap_angle_deg + 1)
    assert float(T.moment_unpinched_nm(tp, past)) == pytest.approx(T.fold_moment_pair_nm(tp))
    assert float(T.moment_unpinched_nm(tp, -past)) == pytest.approx(-T.fold_moment_pair_nm(tp))


def test_fold_moments_follow_seffen_pellegrino(arm_spec: ArmSpec) -> None:
    tp = arm_spec.tape
    D, a, nu = T.plate_stiffness_nm(tp), T.subtended_angle_rad(tp), tp.poisson_ratio
    assert T.fold_moment_opposite_nm(tp) == pytest.approx((1 + nu) * D * a)
    assert T.fold_moment_equal_nm(tp) == pytest.approx(-(1 - nu) * D * a)
    assert T.fold_moment_pair_nm(tp) == pytest.approx(2 * D * a)


def test_buckling_euler_and_self_weight() -> None:
    ei, L = 2.4, 1.5
    assert float(T.buckling_load_n(ei, L)) == pytest.approx(math.pi**2 * ei / (4 * L**2))
    q = 0.5
    # self-weight alone: Timoshenko's 0.3 q L reduction crosses zero within 3% of the exact 7.837 EI / q L^3
    L_sw = T.self_weight_buckling_length_m(ei, q)
    L_zero = (math.pi**2 * ei / (4 * 0.3 * q)) ** (1 / 3)
    assert L_zero == pytest.approx(L_sw, rel=0.03)
    # hanging (tension) raises the critical load
    assert float(T.buckling_load_n(ei, L, -q)) > float(T.buckling_load_n(ei, L, 0.0))


def test_cable_moment_arm_is_minus_derivative_of_length() -> None:
    """Virtual work: the torque per newton is -dc/dtheta (central difference, 1e-8 m)."""
    for side in (-1, 1):
        for th in np.radians([-40, -10, 0, 10, 40]):
            h = 1e-6
            dc = (T.distal_cable_length_m(0.4, th + h, 0.02, side) - T.distal_cable_length_m(0.4, th - h, 0.02, side)) / (2 * h)
            assert float(T.cable_moment_arm_m(0.4, th, 0.02, side)) == pytest.approx(-float(dc), abs=1e-8)


def test_bend_statics_reduces_to_reference_formula(arm_spec: ArmSpec) -> None:
    """For d << l2 the exact statics approach T = (W l2 sin(theta) + k theta) / (d cos(theta)) (REFERENCE §2);
    with d / l2 = 0.02 the two agree within 3%."""
    spec = arm_spec
    l2, th, m = 1.0, math.radians(22), 0.2
    s = T.bend_statics(spec, l2, th, tip_mass_kg=m)
    k = T.pinched_joint_stiffness_nm_rad(spec.tape)
    rho = T.pair_linear_density_kg_m(spec.tape)
    W_l2 = (m * l2 + rho * l2**2 / 2) * 9.81
    ref = (W_l2 * math.sin(th) + k * th) / (spec.geometry.cable_offset_m * math.cos(th))
    assert s.tension_n == pytest.approx(ref, rel=0.03)
    assert s.side == 1
    assert T.bend_statics(spec, l2, -th, tip_mass_kg=m).side == -1


def test_bent_loaded_long_configuration_buckles(arm_spec: ArmSpec) -> None:
    """REFERENCE §2: bent, loaded, long configurations buckle; short ones hold. Horizontal mount,
    0.2 kg at the tip: a 0.3 m distal section holds, a 2 m one exceeds its buckling load."""
    horizontal = (9.81, 0.0)  # gravity across the arm
    short = T.bend_statics(arm_spec, 0.3, math.radians(30), tip_mass_kg=0.2, gravity_arm_m_s2=horizontal)
    long = T.bend_statics(arm_spec, 2.0, math.radians(30), tip_mass_kg=0.2, gravity_arm_m_s2=horizontal)
    assert not short.buckles
    assert long.buckles


# ---------------------------------------------------------------- buckling under the cables' directed pull


def _shooting_critical_load_n(ei: float, L: float, c: float, dead_n: float, q: float, kb: float = math.inf) -> float:
    """Reference: the cantilever's critical directed load from the ODE EI psi'' + N(x) psi = -H, psi = w',
    N(x) = P + P_d + q (L - x), H = -P delta / c, integrated with solve_ivp (rtol 1e-10) and the
    determinant of its boundary conditions (at the base k_b psi(0) = EI psi'(0), clamped psi(0) = 0; no tip
    moment psi'(L) = 0) found by brentq."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    inv_c = 0.0 if math.isinf(c) else 1.0 / c

    def det(p: float) -> float:
        def rhs(x: float, y: np.ndarray, h: float) -> list[float]:
            return [y[1], (-h - (p + dead_n + q * (L - x)) * y[0]) / ei, y[0]]

        a = solve_ivp(rhs, (0.0, L), [0.0 if math.isinf(kb) else ei / kb, 1.0, 0.0], args=(0.0,), rtol=1e-10, atol=1e-12).y[:, -1]
        b = solve_ivp(rhs, (0.0, L), [0.0, 0.0, 0.0], args=(1.0,), rtol=1e-10, atol=1e-12).y[:, -1]
        return a[1] * (1.0 + p * inv_c * b[2]) - b[1] * p * inv_c * a[2]

    grid = np.linspace(max(0.0, -dead_n) + 1e-3, 4.0 * math.pi**2 * ei / L**2 + abs(dead_n) * 4.0 + 5.0, 40)
    vals = [det(p) for p in grid]
    i = next(k for k in range(len(vals) - 1) if np.sign(vals[k]) != np.sign(vals[k + 1]))
    return float(brentq(det, grid[i], grid[i + 1], xtol=1e-10))


def test_directed_buckling_closed_form_limits() -> None:
    """A load that points at the base (c = L) buckles at pi^2 EI / L^2, four times the dead load; c -> inf is
    the dead load pi^2 EI / (4 L^2); c = 2 L and c = L / 2 solve tan(kL) = k (L - c) (Timoshenko & Gere
    ch. 2). Tolerance 1e-9 relative: the root finder's (xtol 1e-12 on kL)."""
    ei = 2.4
    for L in (0.3, 0.7, 1.5):
        assert T.directed_buckling_load_n(ei, L, L) == pytest.approx(math.pi**2 * ei / L**2, rel=1e-9)
        assert T.directed_buckling_load_n(ei, L, math.inf) == pytest.approx(math.pi**2 * ei / (4 * L**2), rel=1e-9)
        assert T.directed_buckling_load_n(ei, L, 1e9 * L) == pytest.approx(math.pi**2 * ei / (4 * L**2), rel=1e-6)
        for c in (2 * L, L / 2):
            p = T.directed_buckling_load_n(ei, L, c)
            k = math.sqrt(p / ei)
            assert math.tan(k * L) == pytest.approx(k * (L - c), rel=1e-7)
            # the first root: pi/2 < kL < pi for c > L, pi < kL < 4.4934 (tan x = x) for c < L
            assert (math.pi / 2 < k * L < math.pi) if c > L else (math.pi < k * L < 4.4935)
        # a dead compressive tip load on top: the directed load that remains is smaller; a dead one alone is pi^2 EI / (4 L^2)
        dead = 0.5 * math.pi**2 * ei / (4 * L**2)
        assert T.directed_buckling_load_n(ei, L, math.inf, dead) == pytest.approx(math.pi**2 * ei / (4 * L**2) - dead, rel=1e-9)
        assert T.directed_buckling_load_n(ei, L, math.inf, 2 * dead) == 0.0


@pytest.mark.parametrize(
    "L, c, dead_n, q, kb",
    [
        (0.7, 0.7, -2.0, 0.0, math.inf),
        (0.7, 0.68, -2.0, -0.5, math.inf),
        (1.2, 1.2, -3.0, -0.5, math.inf),
        (1.0, 1.0, 3.0, 0.0, math.inf),
        (1.5, math.inf, 0.0, 0.5, math.inf),
        (1.5, 1.5, 0.0, 0.5, math.inf),
        (1.0, 1.0, -5.1, 0.0, 0.0525),
        (1.0, 1.0, -5.1, -0.5, 0.0525),
        (0.7, 0.68, -2.0, -0.5, 0.5),
    ],
)
def test_directed_buckling_with_dead_loads_matches_the_ode(L: float, c: float, dead_n: float, q: float, kb: float) -> None:
    """Mixed dead + directed loads, self-weight and a base spring (the pinch's 0.0525 N m/rad) against the ODE
    solved by shooting. Tolerance: 1e-6 without self-weight (both exact); 0.5 % with it (the first-order
    Rayleigh term, error of order (q L / P)^2: 0.2 % at q L / P = 0.075, the largest case here)."""
    ei = 2.4
    ref = _shooting_critical_load_n(ei, L, c, dead_n, q, kb)
    got = T.directed_buckling_load_n(ei, L, c, dead_n, q, kb)
    assert got == pytest.approx(ref, rel=1e-6 if q == 0.0 else 5e-3)


def test_self_weight_in_the_directed_formula_is_timoshenkos_for_a_dead_load() -> None:
    """c = inf with self-weight: the first-order term is 0.297 q L, Timoshenko's 0.3 q L (within 1 %)."""
    ei, L, q = 2.4, 1.0, 0.2
    drop = math.pi**2 * ei / (4 * L**2) - T.directed_buckling_load_n(ei, L, math.inf, 0.0, q)
    assert drop == pytest.approx(T.SELF_WEIGHT_FACTOR * q * L, rel=0.01)


def test_a_tensile_dead_load_raises_the_directed_critical_load() -> None:
    """A weight hanging from the tip (tension, dead) on top of the pull towards the base: tan(kL) = k L W / P
    with N = P - W; the critical pull exceeds pi^2 EI / L^2 + W (the weight also makes the pull's lateral
    restoring force P delta / L larger than the net compression's)."""
    ei, L, w = 2.4, 0.7, 2.0
    p = T.directed_buckling_load_n(ei, L, L, -w)
    k = math.sqrt((p - w) / ei)
    assert math.tan(k * L) == pytest.approx(k * L * w / p, rel=1e-7)
    assert p > math.pi**2 * ei / L**2 + w


def test_bend_statics_buckling_loads_are_the_directed_ones(arm_spec: ArmSpec) -> None:
    """The statics' buckling loads are the directed ones at c = l2 - d sin(theta) (distal, on the pinch's spring)
    and c = l1 (proximal, clamped), with the tip's and what hangs below the node's weights as dead loads: the
    same numbers (1e-9)."""
    spec = arm_spec
    l1, l2, th, m = 0.4, 0.6, math.radians(20), 0.22
    s = T.bend_statics(spec, l2, th, tip_mass_kg=m, l1_m=l1)
    ei, rho, d = T.pair_ei_nm2(spec.tape), T.pair_linear_density_kg_m(spec.tape), spec.geometry.cable_offset_m
    g_ax = 9.81 * math.cos(th)
    k = T.pinched_joint_stiffness_nm_rad(spec.tape)
    assert s.buckling_load_n == pytest.approx(T.directed_buckling_load_n(ei, l2, l2 - d * math.sin(th), -m * g_ax, -rho * g_ax, k), rel=1e-9)
    below = spec.mass.node_kg + rho * l2 + m
    assert s.proximal_buckling_load_n == pytest.approx(T.directed_buckling_load_n(ei, l1, l1, -below * 9.81, -rho * 9.81), rel=1e-9)
    assert s.proximal_cable_pull_n == pytest.approx(s.tension_n)
    # the pull along the distal axis is the tension times the cosine of the cable's angle to it (within 1e-3 of T)
    assert s.distal_cable_pull_n == pytest.approx(s.tension_n, rel=1e-3)
    # four times the old dead-load estimate, or more (the weights hang in tension)
    assert s.buckling_load_n > 4 * float(T.buckling_load_n(ei, l2))
    assert s.proximal_buckling_load_n > 4 * float(T.buckling_load_n(ei, l1))


def test_base_spring_between_pinned_and_clamped() -> None:
    """Pointing at the base with a weight W hanging from the tip: clamped, tan(kL) = k L W / P; pinned
    (k_b -> 0), pi^2 EI / L^2 + W (net compression at the pinned-pinned Euler load); a spring in between.
    Without the weight the base does not matter (the mode has no base moment). Tolerance 1e-6 (root finder)."""
    ei, L, w = 2.4, 1.0, 5.0
    clamped = T.directed_buckling_load_n(ei, L, L, -w)
    pinned = T.directed_buckling_load_n(ei, L, L, -w, base_stiffness_nm_rad=1e-9)
    assert pinned == pytest.approx(math.pi**2 * ei / L**2 + w, rel=1e-6)
    assert pinned < T.directed_buckling_load_n(ei, L, L, -w, base_stiffness_nm_rad=0.5) < clamped
    assert T.directed_buckling_load_n(ei, L, L, 0.0, base_stiffness_nm_rad=1e-3) == pytest.approx(math.pi**2 * ei / L**2, rel=1e-6)
    # a compressive dead load beyond what the column on its spring takes alone leaves nothing for the pull
    dead_alone = T.directed_buckling_load_n(ei, L, math.inf, 0.0, base_stiffness_nm_rad=0.05)
    assert dead_alone < math.pi**2 * ei / (4 * L**2)
    assert T.directed_buckling_load_n(ei, L, L, 1.01 * dead_alone, base_stiffness_nm_rad=0.05) == 0.0
    assert T.directed_buckling_load_n(ei, L, L, 0.99 * dead_alone, base_stiffness_nm_rad=0.05) > 0.0


def test_side_contact_force_is_the_cantilevers_and_the_beam_columns_closed_forms() -> None:
    """side_contact_force_n against three closed forms (1e-9 relative: the series is summed to 1e-17):
    - nothing hanging: the cantilever's F = 3 EI delta / a^3;
    - a weight N hanging at the contact, along the tape: the tension beam-column F = N delta / (a - tanh(ka) / k),
      k^2 = N / EI (Timoshenko & Gere sec. 1.11); the same pushed, N < 0: F = N delta / (a - tan(ka) / k);
    - a lateral weight W_w at the contact: it adds to the contact's force one for one (F + W_w holds the tape).
    And a lateral weight hanging c beyond the contact loads the tape with its force and its moment W_w c:
    delta = (F + W_w) a^3 / (3 EI) + W_w c a^2 / (2 EI), the cantilever's superposition."""
    ei, a, delta = 2.3845, 0.48, 0.012
    assert T.side_contact_force_n(ei, a, delta) == pytest.approx(3 * ei * delta / a**3, rel=1e-12)
    for n in (0.5, 1.92, 8.0):
        k = math.sqrt(n / ei)
        assert T.side_contact_force_n(ei, a, delta, (n, 0.0), (a, delta)) == pytest.approx(n * delta / (a - math.tanh(k * a) / k), rel=1e-9)
        push = -n / 4  # below the tape's buckling load, pi^2 EI / (4 a^2) = 25.5 N
        kc = math.sqrt(-push / ei)
        assert T.side_contact_force_n(ei, a, delta, (push, 0.0), (a, delta)) == pytest.approx(push * delta / (a - math.tan(kc * a) / kc), rel=1e-9)
    w = 0.3
    assert T.side_contact_force_n(ei, a, delta, (0.0, w), (a, delta)) == pytest.approx(3 * ei * delta / a**3 - w, rel=1e-12)
    # a lateral weight hanging c beyond the contact (nothing along the tape): a force W_w and a moment W_w c at a
    c = 0.2
    f = T.side_contact_force_n(ei, a, delta, (0.0, w), (a + c, 0.0))
    assert delta == pytest.approx((f + w) * a**3 / (3 * ei) + w * c * a**2 / (2 * ei), rel=1e-12)
    assert f == pytest.approx(3 * ei * delta / a**3 - w - 1.5 * w * c / a, rel=1e-12)
    with pytest.raises(ValueError, match="station_m"):
        T.side_contact_force_n(ei, 0.0, delta)
