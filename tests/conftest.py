"""Shared fixtures: the default arm spec and its kinematic limits."""

from __future__ import annotations

import os

# Offscreen rendering (the video test) needs a headless GL chosen before MuJoCo is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from aerial_tapearm.arm.kinematics import KinematicLimits
from aerial_tapearm.arm.spec import ArmSpec, load_arm_spec


@pytest.fixture(scope="session")
def arm_spec() -> ArmSpec:
    return load_arm_spec()


@pytest.fixture(scope="session")
def limits(arm_spec: ArmSpec) -> KinematicLimits:
    return KinematicLimits.from_spec(arm_spec)
