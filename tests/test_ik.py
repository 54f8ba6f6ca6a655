"""Inverse kinematics: the paper's targets and configurations, the four modes, limits and their errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerial_tapearm.arm import ik
from aerial_tapearm.arm.kinematics import KinematicLimits, forward
from aerial_tapearm.errors import UnreachableError

INCH_M = 0.0254
# The paper's Fig. 5b: target (3 in, 27 in) held in three configurations (theta deg, l1 in, l2 printed cm).
PAPER_CONFIGS = [(7.1, 3, 61.5), (10.0, 10, 43.8), (16.7, 17, 26.5)]
PAPER_TARGETS_M = [(0.229, 0.838), (0.076, 0.838)]


@pytest.mark.parametrize("theta_deg,l1_in,l2_cm", PAPER_CONFIGS)
def test_paper_same_target_configurations(limits: KinematicLimits, theta_deg: float, l1_in: float, l2_cm: float) -> None:
    """The paper prints its numbers rounded (targets are whole inches): theta to 0.1 deg, lengths to 1 mm.
    Tolerances: theta 0.06 deg (rounding of the print), l2 1 mm."""
    c = ik.solve_given_l1(3 * INCH_M, 27 * INCH_M, l1_in * INCH_M, limits)
    assert math.degrees(float(c.theta_rad)) == pytest.approx(theta_deg, abs=0.06)
    assert float(c.l2_m) == pytest.approx(l2_cm / 100.0, abs=1.0e-3)
    # and back through theta: the same configuration
    c2 = ik.solve_given_theta(3 * INCH_M, 27 * INCH_M, float(c.theta_rad), limits)
    assert float(c2.l1_m) == pytest.approx(l1_in * INCH_M, abs=1e-9)


@pytest.mark.parametrize("target", PAPER_TARGETS_M)
def test_paper_reach_targets_every_mode_reaches(limits: KinematicLimits, target: tuple[float, float]) -> None:
    x, y = target
    configs = [ik.solve_min_angle(x, y, limits), ik.solve_given_l1(x, y, 0.3, limits)]
    configs.append(ik.solve_given_theta(x, y, float(configs[1].theta_rad), limits))
    configs += ik.solve_family(x, y, limits, 7)
    for c in configs:
        xt, yt = forward(c.l1_m, c.l2_m, c.theta_rad)
        assert float(xt) == pytest.approx(x, abs=1e-12) and float(yt) == pytest.approx(y, abs=1e-12)
        assert float(c.l1_m) >= limits.l1_min_m - 1e-12
        assert abs(float(c.theta_rad)) <= limits.theta_max_rad + 1e-12


def test_min_angle_is_minimal_over_the_family(limits: KinematicLimits) -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, y = rng.uniform(-0.6, 0.6), rng.uniform(0.5, 1.8)
        try:
            fam = ik.solve_family(x, y, limits, 25)
        except UnreachableError:
            continue
        best = ik.solve_min_angle(x, y, limits)
        assert abs(float(best.theta_rad)) <= min(abs(float(c.theta_rad)) for c in fam) + 1e-12
        # the family's far end sits on a limit (hinge, tape or l2_min)
        far = fam[-1]
        on_limit = (
            abs(abs(float(far.theta_rad)) - limits.theta_max_rad) < 1e-9
            or abs(float(far.l1_m + far.l2_m) - limits.length_max_m) < 1e-9
            or abs(float(far.l2_m) - limits.l2_min_m) < 1e-9
        )
        assert on_limit


def test_family_endpoint_hinge_limit_for_paper_target(limits: KinematicLimits) -> None:
    fam = ik.solve_family(0.229, 0.838, limits, 5)
    assert math.degrees(abs(float(fam[-1].theta_rad))) == pytest.approx(55.0, abs=1e-9)


def test_near_axis_only_theta_zero(limits: KinematicLimits) -> None:
    c = ik.solve_min_angle(0.0, 1.0, limits)
    assert float(c.theta_rad) == 0.0
    with pytest.raises(UnreachableError, match="theta = 0 reaches only x = 0"):
        ik.solve_given_theta(0.1, 1.0, 0.0, limits)


@pytest.mark.parametrize(
    "call,limit,excess",
    [
        (lambda L: ik.solve_min_angle(1.5, 0.2, L), "hinge_angle", math.degrees(math.atan2(1.5, 0.2 - 0.076)) - 55.0),
        (lambda L: ik.solve_min_angle(0.0, 9.0, L), "tape_length", 9.0 - 7.5),
        (lambda L: ik.solve_given_l1(0.1, 1.0, 0.05, L), "l1_min", 0.076 - 0.05),
        (lambda L: ik.solve_given_l1(0.0, 0.09, 0.076, L), "l2_min", 0.02 - 0.014),
        (lambda L: ik.solve_given_theta(0.3, 1.0, math.radians(60), L), "hinge_angle", 5.0),
        (lambda L: ik.solve_given_theta(-0.3, 1.0, math.radians(20), L), "theta_given", 0.3),
    ],
)
def test_unreachable_names_limit_and_amount(limits: KinematicLimits, call, limit: str, excess: float) -> None:
    with pytest.raises(UnreachableError) as info:
        call(limits)
    assert info.value.limit == limit
    assert info.value.excess == pytest.approx(excess, abs=0.01)
    assert limit in str(info.value) and "unreachable" in str(info.value)


def test_vectorised_matches_scalar(limits: KinematicLimits) -> None:
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, 500)
    y = rng.uniform(0, 2, 500)
    l1, l2, th, ok = ik.min_angle_arrays(x, y, limits)
    for i in range(500):
        try:
            c = ik.solve_min_angle(float(x[i]), float(y[i]), limits)
        except UnreachableError:
            assert not ok[i]
            continue
        assert ok[i]
        assert float(c.theta_rad) == pytest.approx(th[i], abs=1e-12)
        assert float(c.l2_m) == pytest.approx(l2[i], abs=1e-12)
