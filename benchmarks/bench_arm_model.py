"""Benchmark of the arm's MuJoCo model for several segment counts: speed, accuracy, stability margin.

Prints one JSON object. For N = 4, 8, 16 segments per section: physics steps per second of the
hanging arm on the test stand (dt from vehicles/test_stand), the settled tip error against forward
kinematics with gravity on (the paper's 16.7 deg configuration and a 2 m bent one), and the largest
undamped omega * dt of the model's linearised modes (stiffness of joints and position servos over
the joint-space inertia, slides tied by their equalities; semi-implicit Euler needs < 2).

Run: ``python benchmarks/bench_arm_model.py [--segments 4 8 16] [--steps 20000]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from typing import Any

import mujoco
import numpy as np
import scipy.linalg

from aerial_tapearm.arm.kinematics import forward
from aerial_tapearm.arm.spec import load_arm_spec
from aerial_tapearm.sim.physics import ArmPhysics
from aerial_tapearm.vehicle.spec import load_vehicle_spec

CONFIGS = {
    "paper_16.7deg": (0.432, 0.265, 16.7, 3.0),  # l1 m, l2 m, theta deg, settle s
    "long_2m_20deg": (1.4, 0.6, 20.0, 20.0),
}


def max_omega_dt(phys: ArmPhysics) -> tuple[float, str]:
    """Largest omega * dt of the linearised, undamped model with the equality constraints held rigid.

    Returns:
        (omega * dt, name of the joint that dominates that mode).
    """
    m, d = phys.model, phys.data
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    K = np.diag(m.jnt_stiffness[m.dof_jntid])
    moments = np.zeros((m.nu, m.nv))
    mujoco.mju_sparse2dense(moments, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
    for a in range(m.nu):
        K += m.actuator_gainprm[a, 0] * np.outer(moments[a], moments[a])
    jac = np.zeros((d.nefc, m.nv))
    mujoco.mju_sparse2dense(jac, d.efc_J, d.efc_J_rownnz, d.efc_J_rowadr, d.efc_J_colind) if mujoco.mj_isSparse(m) else jac.__setitem__(slice(None), d.efc_J.reshape(d.nefc, m.nv))
    eq = jac[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
    basis = scipy.linalg.null_space(eq) if eq.size else np.eye(m.nv)
    w, v = scipy.linalg.eigh(basis.T @ K @ basis, basis.T @ M @ basis)
    mode = basis @ v[:, -1]
    dof = int(np.argmax(np.abs(mode)))
    return math.sqrt(max(w[-1], 0.0)) * m.opt.timestep, mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.dof_jntid[dof]))


def bench(n: int, steps: int) -> dict[str, Any]:
    vehicle = load_vehicle_spec("test_stand")
    arm = load_arm_spec().replace("model", segments_per_section=n)
    phys = ArmPhysics.from_vehicle(vehicle, arm=arm)
    out: dict[str, Any] = {"segments_per_section": n, "nv": phys.model.nv}
    # Speed: the hanging arm at a paper configuration, cables holding it, plain mj_step loop.
    phys.settle(0.254, 0.438, math.radians(10.0), duration_s=0.5)
    m, d = phys.model, phys.data
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    wall = time.perf_counter() - t0
    phys.check()
    out["steps_per_s"] = round(steps / wall)
    out["us_per_step"] = round(1e6 * wall / steps, 2)
    # Stability margin at the stowed lengths (stiffest segments) and at a long configuration.
    phys.set_configuration(vehicle.arm.geometry.l1_initial_m, vehicle.arm.geometry.l2_initial_m, 0.0)
    w_stowed, j_stowed = max_omega_dt(phys)
    phys.set_configuration(1.4, 0.6, 0.0)
    w_long, j_long = max_omega_dt(phys)
    out["max_omega_dt_stowed"] = round(w_stowed, 3)
    out["max_omega_dt_stowed_joint"] = j_stowed
    out["max_omega_dt_2m"] = round(w_long, 3)
    # Accuracy against forward kinematics, gravity on.
    for name, (l1, l2, deg, settle_s) in CONFIGS.items():
        th = math.radians(deg)
        res = phys.settle(l1, l2, th, duration_s=settle_s)
        tip = phys.tip_arm_plane_m
        cmd = np.array(forward(l1, l2, th))
        meas = np.array(forward(phys.l1_m, phys.l2_m, phys.theta_rad))
        out[name] = {
            "tip_error_vs_commanded_mm": round(1e3 * float(np.linalg.norm(tip - cmd)), 3),
            "tip_error_vs_measured_joints_mm": round(1e3 * float(np.linalg.norm(tip - meas)), 3),
            "theta_error_deg": round(math.degrees(res.theta_error_rad), 5),
            "cable_tension_n": round(res.tension_n, 4),
            "residual_speed": float(f"{res.max_speed:.2e}"),
        }
    return out


def main(segments: list[int] | None = None, steps: int = 20000) -> dict[str, Any]:
    """Run the benchmark, print and return the JSON object."""
    vehicle = load_vehicle_spec("test_stand")
    result = {
        "benchmark": "arm_model",
        "vehicle": vehicle.name,
        "timestep_s": vehicle.physics.timestep_s,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version(), "mujoco": mujoco.__version__},
        "results": [bench(n, steps) for n in (segments or [4, 8, 16])],
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[4, 8, 16])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    main(args.segments, args.steps)
