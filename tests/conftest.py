"""Shared fixtures: the default arm spec and its kinematic limits."""

from __future__ import annotations

import pytest

from aerial_tapearm.arm.kinematics import KinematicLimits
from aerial_tapearm.arm.spec import ArmSpec, load_arm_spec


@pytest.fixture(scope="session")
def arm_spec() -> ArmSpec:
    return load_arm_spec()


@pytest.fixture(scope="session")
def limits(arm_spec: ArmSpec) -> KinematicLimits:
    return KinematicLimits.from_spec(arm_spec)
