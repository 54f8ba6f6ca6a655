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
