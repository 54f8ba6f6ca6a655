"""Physics wrapper of the arm model: named accessors, commands, run-time tape properties, settling.

The only module that indexes MuJoCo's qpos, qvel, ctrl and model arrays by number (dm_control style).
Quantities are in the arm plane of :mod:`aerial_tapearm.frames` unless a name says otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from aerial_tapearm.arm.kinematics import cable_lengths_exact, inputs_from_lengths
from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.arm.tape import FoldLaw, bend_statics, fold_law
from aerial_tapearm.errors import SpecError, TapeArmError
from aerial_tapearm.frames import base_to_arm_plane
from aerial_tapearm.sim.arm_mjcf import (
    NUMERIC_L1_REF,
    NUMERIC_L2_REF,
    NUMERIC_SEGMENTS,
    ArmLayout,
    arm_layout,
    hinge_names,
    slide_names,
    slide_ratios,
)

Array = NDArray[np.float64]

SYNC_LENGTH_M = 0.001  # the tape's run-time properties are refreshed when l1 + l2 has moved this much, m
BLOCK_S = 0.002  # blocks of physics steps between tape-rule checks when no flight controller sets them (its rate loop), s


class SimulationError(TapeArmError):
    """MuJoCo reported a warning (instability, bad state) or the state is no longer finite."""


def _id(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, objtype, name)
    if i < 0:
        raise SpecError("<mujoco model>", name, f"the model has no {objtype.name[6:].lower()} named {name!r}; was it built by aerial_tapearm.sim.arm_mjcf?")
    return i


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :meth:`ArmPhysics.settle`.

    Attributes:
        theta_error_rad: Commanded minus measured pinch angle at the end, rad.
        pulling_side: +1 right cable pulls, -1 left.
        tension_n: Tension of the pulling cable at the end, N.
        max_speed: Largest |qvel| at the end (m/s or rad/s).
    """

    theta_error_rad: float
    pulling_side: int
    tension_n: float
    max_speed: float


class ArmPhysics:
    """Named access to the arm in a compiled MuJoCo model.

    Args:
        model: A model that contains the arm of :func:`~aerial_tapearm.sim.arm_mjcf.arm_mjcf`.
        data: Its data.
        spec: The arm spec it was built from (tape properties for :meth:`sync_tape_properties`).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: ArmSpec) -> None:
        self.model = model
        self.data = data
        self.spec = spec
        obj = mujoco.mjtObj
        self.l1_ref_m = float(model.numeric_data[model.numeric_adr[_id(model, obj.mjOBJ_NUMERIC, NUMERIC_L1_REF)]])
        self.l2_ref_m = float(model.numeric_data[model.numeric_adr[_id(model, obj.mjOBJ_NUMERIC, NUMERIC_L2_REF)]])
        n = int(model.numeric_data[model.numeric_adr[_id(model, obj.mjOBJ_NUMERIC, NUMERIC_SEGMENTS)]])
        if n != spec.model.segments_per_section:
            raise SpecError(spec.source_path or spec.name, "model.segments_per_section", f"= {spec.model.segments_per_section} but the model was built with {n}")
        self.segments = n
        self.dt_s = float(model.opt.timestep)
        prox_slides, dist_slides = slide_names(n)
        self._ratios = np.array(slide_ratios(n))
        jq = lambda name: int(model.jnt_qposadr[_id(model, obj.mjOBJ_JOINT, name)])  # noqa: E731
        self._prox_slide_q = np.array([jq(s) for s in prox_slides])
        self._dist_slide_q = np.array([jq(s) for s in dist_slides])
        self._prox_slide_v = np.array([model.jnt_dofadr[_id(model, obj.mjOBJ_JOINT, s)] for s in prox_slides])
        self._dist_slide_v = np.array([model.jnt_dofadr[_id(model, obj.mjOBJ_JOINT, s)] for s in dist_slides])
        ph, dh = hinge_names(n)
        self._prox_hinge_j = [_id(model, obj.mjOBJ_JOINT, s) for s in ph]
        self._dist_hinge_j = [_id(model, obj.mjOBJ_JOINT, s) for s in dh]
        self._pinch_j = _id(model, obj.mjOBJ_JOINT, "pinch")
        self._pinch_q = int(model.jnt_qposadr[self._pinch_j])
        self._pinch_v = int(model.jnt_dofadr[self._pinch_j])
        self._hinge_q = np.array([model.jnt_qposadr[j] for j in self._prox_hinge_j + self._dist_hinge_j])
        self._hinge_v = np.array([model.jnt_dofadr[j] for j in self._prox_hinge_j + self._dist_hinge_j])
        self._hinge_names = ph + dh
        # The fold law of the bend hinges (see _update_fold_check): which are folded, in which sense.
        self._folded = np.zeros(2 * n, dtype=bool)
        self._fold_sign = np.zeros(2 * n)
        # The hinges' angles as one strided view of qpos (no copy per step): from the first to the last
        # hinge, every g-th entry, g the gcd of their spacing; the fold test's matrix has zero columns
        # for the entries in between that are not bend hinges (the pinch).
        first, last = int(self._hinge_q.min()), int(self._hinge_q.max())
        stride = int(np.gcd.reduce(np.diff(np.sort(self._hinge_q)))) if n > 0 else 1
        self._fold_q = data.qpos[first : last + 1 : stride]
        self._fold_cols = (self._hinge_q - first) // stride
        self._fold_a = np.zeros((2 * n, self._fold_q.size))
        self._fold_c = np.zeros(2 * n)
        self._fold_buf = np.zeros(2 * n)
        self._fold_laws: tuple[FoldLaw, FoldLaw] | None = None
        self.fold_count = 0  # folds formed since the last reset
        self._act = {a: _id(model, obj.mjOBJ_ACTUATOR, a) for a in ("tape_extension", "node_travel", "cable_left", "cable_right")}
        self._ten = {t: _id(model, obj.mjOBJ_TENDON, t) for t in ("tape_extension", "node_travel", "cable_left", "cable_right")}
        self._base_b = _id(model, obj.mjOBJ_BODY, "arm_base")
        self._tip_site = _id(model, obj.mjOBJ_SITE, "tip")
        self._node_b = _id(model, obj.mjOBJ_BODY, "node")
        self._bodies = {
            "base": self._base_b,
            "prox": [_id(model, obj.mjOBJ_BODY, f"prox_{k}") for k in range(1, n + 1)],
            "pinch_link": _id(model, obj.mjOBJ_BODY, "pinch_link"),
            "dist": [_id(model, obj.mjOBJ_BODY, f"dist_{k}") for k in range(1, n + 1)],
        }
        self._geoms = {
            "base": _id(model, obj.mjOBJ_GEOM, "arm_base_tape"),
            "prox": [_id(model, obj.mjOBJ_GEOM, f"prox_{k}_tape") for k in range(1, n + 1)],
            "pinch_link": _id(model, obj.mjOBJ_GEOM, "pinch_link_tape"),
            "dist": [_id(model, obj.mjOBJ_GEOM, f"dist_{k}_tape") for k in range(1, n + 1)],
        }
        # the bodies and geoms the tape rule rewrites, in arm_layout's order: base, pinch link, proximal, distal
        self._tape_b = np.array([self._bodies["base"], self._bodies["pinch_link"], *self._bodies["prox"], *self._bodies["dist"]])
        self._tape_g = np.array([self._geoms["base"], self._geoms["pinch_link"], *self._geoms["prox"], *self._geoms["dist"]])
        # Each tape body's collision tree (MuJoCo's mid- and broad-phase box, in the body's inertial frame) is the
        # one leaf of its tape geom: sync_tape_properties moves it with the geom (see there).
        self._tape_bvh = model.body_bvhadr[self._tape_b]
        one_leaf = (model.body_bvhnum[self._tape_b] == 1) & (model.bvh_nodeid[np.maximum(self._tape_bvh, 0)] == self._tape_g)
        upright = np.allclose(model.geom_quat[self._tape_g], (1.0, 0.0, 0.0, 0.0)) and np.allclose(model.body_iquat[self._tape_b], (1.0, 0.0, 0.0, 0.0))
        if not (one_leaf.all() and upright):
            raise SpecError("<mujoco model>", "arm", "each tape body must hold one colliding geom, its tape, unrotated in the body and its inertial "
                            "frame (the run-time resize of its collision box assumes it); was it built by aerial_tapearm.sim.arm_mjcf?")
        self._hinge_j = np.array(self._prox_hinge_j + self._dist_hinge_j)
        # the fold test's weights within a section (see _update_fold_check): row i reads hinges i and i + 1
        w = np.zeros((n, n))
        for i in range(n):
            for j, wij in ((i, 1.5), (i + 1, -0.5)) if i + 1 < n else (((i - 1, 0.5), (i, 0.5)) if n > 1 else ((i, 1.0),)):
                w[i, j] = wij
        self._fold_w = w
        self._sensor_ids = {s: _id(model, obj.mjOBJ_SENSOR, s) for s in ("mount_force", "mount_torque")}
        self._sensor_span = {s: (int(model.sensor_adr[i]), int(model.sensor_adr[i] + model.sensor_dim[i])) for s, i in self._sensor_ids.items()}
        # Every body in the arm's subtree (for the mass check).
        sub = []
        for b in range(model.nbody):
            a = b
            while a > 0 and a != self._base_b:
                a = int(model.body_parentid[a])
            if a == self._base_b:
                sub.append(b)
        self._arm_bodies = np.array(sub)
        self._warnings = np.array([w.number for w in data.warning])
        self._synced_m = (math.nan, math.nan)
        self._layout: ArmLayout | None = None
        # Mass carried beyond the tip mount (gripper, payload), kg: it sets the pinch joint's damping for
        # the loaded bend mode (see arm_layout).
        self.tip_load_kg = 0.0
        # setpoints of (tape_extension, node_travel, cable_left, cable_right): ctrl = base + rate (t - t0)
        self._sp_act = np.array([self._act[a] for a in ("tape_extension", "node_travel", "cable_left", "cable_right")])
        self._sp_base = np.array(data.ctrl[self._sp_act], dtype=float)
        self._sp_rate = np.zeros(4)
        self._sp_t0 = np.zeros(4)
        self._sp_buf = np.zeros(4)
        # the four controls as one view of ctrl when they are adjacent (as the arm's MJCF declares them), so the
        # per-step interpolation writes in place; MjData's arrays keep their buffers for the data's lifetime
        lo = int(self._sp_act[0])
        self._sp_view = data.ctrl[lo : lo + 4] if np.array_equal(self._sp_act, np.arange(lo, lo + 4)) else None

    # ----------------------------------------------------------------------------------------------
    # Construction

    @classmethod
    def from_vehicle(
        cls, vehicle: object = "test_stand", *, arm: ArmSpec | None = None, l1_ref_m: float | None = None, l2_ref_m: float | None = None
    ) -> ArmPhysics:
        """Build a vehicle's scene, compile it, and reset to its ``home`` keyframe.

        Args:
            vehicle: A :class:`~aerial_tapearm.vehicle.spec.VehicleSpec` or a vehicle name / path.
            arm: Another arm spec to use instead of the vehicle's.
            l1_ref_m, l2_ref_m: Reference lengths of the model, m (default: the arm's initial lengths).
        """
        from aerial_tapearm.sim.scene import build_scene
        from aerial_tapearm.vehicle.spec import VehicleSpec, load_vehicle_spec

        spec = vehicle if isinstance(vehicle, VehicleSpec) else load_vehicle_spec(str(vehicle))
        arm_spec = spec.arm if arm is None else arm
        model = mujoco.MjModel.from_xml_string(build_scene(spec, arm=arm_spec, l1_ref_m=l1_ref_m, l2_ref_m=l2_ref_m))
        data = mujoco.MjData(model)
        phys = cls(model, data, arm_spec)
        phys.reset()
        return phys

    def reset(self) -> None:
        """Reset to the ``home`` keyframe (reference lengths, straight, cables just taut) and sync properties."""
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        else:
            mujoco.mj_resetData(self.model, self.data)
        self._warnings = np.array(self.data.warning.number)
        self._sp_base[:] = self.data.ctrl[self._sp_act]
        self._sp_rate[:] = 0.0
        self._sp_t0[:] = self.data.time
        self._clear_folds()
        self.fold_count = 0
        self.sync_tape_properties()
        mujoco.mj_forward(self.model, self.data)

    # ----------------------------------------------------------------------------------------------
    # State

    @property
    def time_s(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def l1_m(self) -> float:
        """Measured proximal length (base to pinch point along the tape), m."""
        return self.l1_ref_m + float(self.data.qpos[self._prox_slide_q].sum())

    @property
    def l2_m(self) -> float:
        """Measured distal length (pinch point to tip along the tape), m."""
        return self.l2_ref_m + float(self.data.qpos[self._dist_slide_q].sum())

    @property
    def q1_m(self) -> float:
        """Measured tape growth q1 (length of the ``tape_extension`` tendon), m."""
        return float(self.data.ten_length[self._ten["tape_extension"]])

    @property
    def q2_m(self) -> float:
        """Measured node travel q2 (length of the ``node_travel`` tendon), m."""
        return float(self.data.ten_length[self._ten["node_travel"]])

    @property
    def theta_rad(self) -> float:
        """Measured pinch angle, rad (> 0 bends the tip towards arm-plane +x)."""
        return float(self.data.qpos[self._pinch_q])

    @property
    def theta_rate_rad_s(self) -> float:
        """Rate of the pinch angle, rad/s (as from a joint encoder's velocity)."""
        return float(self.data.qvel[self._pinch_v])

    @property
    def l1_rate_m_s(self) -> float:
        """Rate of the proximal length, m/s."""
        return float(self.data.qvel[self._prox_slide_v].sum())

    @property
    def l2_rate_m_s(self) -> float:
        """Rate of the distal length, m/s."""
        return float(self.data.qvel[self._dist_slide_v].sum())

    @property
    def bend_angles_rad(self) -> Array:
        """Angles of the bend hinges (tape flexure), proximal then distal, rad."""
        return self.data.qpos[self._hinge_q].copy()

    @property
    def folded_hinges(self) -> tuple[str, ...]:
        """Names of the bend hinges whose section has folded (carrying the fold moment), base to tip."""
        return tuple(name for name, f in zip(self._hinge_names, self._folded) if f)

    @property
    def folded(self) -> bool:
        """An unpinched section has folded somewhere (it stays so until unloaded, see :class:`~aerial_tapearm.arm.tape.FoldLaw`)."""
        return bool(self._folded.any())

    def _to_base(self, p_world: Array) -> Array:
        r = self.data.xmat[self._base_b].reshape(3, 3)
        return r.T @ (np.asarray(p_world) - self.data.xpos[self._base_b])

    @property
    def tip_arm_plane_m(self) -> Array:
        """Tip position in the arm plane, (x, y), m."""
        return base_to_arm_plane(self._to_base(self.data.site_xpos[self._tip_site]))

    @property
    def node_arm_plane_m(self) -> Array:
        """Position of the pinch point (the ``node`` body's origin) in the arm plane, (x, y), m."""
        return base_to_arm_plane(self._to_base(self.data.xpos[self._node_b]))

    @property
    def gravity_arm_plane_m_s2(self) -> tuple[float, float]:
        """Gravity in the arm plane, (x, y), m/s^2 ((0, 9.81) for the arm hanging down)."""
        r = self.data.xmat[self._base_b].reshape(3, 3)
        g = base_to_arm_plane(r.T @ self.model.opt.gravity)
        return float(g[0]), float(g[1])

    @property
    def cable_lengths_m(self) -> tuple[float, float]:
        """Lengths of the left and right cables along their routing, m."""
        return float(self.data.ten_length[self._ten["cable_left"]]), float(self.data.ten_length[self._ten["cable_right"]])

    @property
    def cable_tensions_n(self) -> tuple[float, float]:
        """Tensions of the left and right cables, N (>= 0)."""
        f = self.data.actuator_force
        return max(0.0, -float(f[self._act["cable_left"]])), max(0.0, -float(f[self._act["cable_right"]]))

    @property
    def drive_forces_n(self) -> tuple[float, float]:
        """Forces of the tape-extension and node-travel drives, N."""
        f = self.data.actuator_force
        return float(f[self._act["tape_extension"]]), float(f[self._act["node_travel"]])

    def _read_sensor(self, name: str) -> Array:
        lo, hi = self._sensor_span[name]
        return self.data.sensordata[lo:hi].copy()

    @property
    def mount_force_n(self) -> Array:
        """Force the mount applies to the arm, in the ``mount`` site frame (arm base axes), N, shape (3,)."""
        return self._read_sensor("mount_force")

    @property
    def mount_torque_nm(self) -> Array:
        """Torque the mount applies to the arm, about the ``mount`` site, in its frame, N m, shape (3,)."""
        return self._read_sensor("mount_torque")

    @property
    def arm_mass_kg(self) -> float:
        """Total mass of the bodies of the arm (arm base and its subtree, with any payload), kg."""
        return float(self.model.body_mass[self._arm_bodies].sum())

    @property
    def layout(self) -> ArmLayout:
        """The mass and joint properties last written by :meth:`sync_tape_properties`."""
        assert self._layout is not None
        return self._layout

    # ----------------------------------------------------------------------------------------------
    # Commands

    def command_inputs(self, q1_m: float, q2_m: float, q1_rate_m_s: float = 0.0, q2_rate_m_s: float = 0.0) -> None:
        """Command the tape growth q1 and the node travel q2, m (the paper's inputs), with their rates, m/s.

        The setpoint moves on at the given rates until the next command (:meth:`interpolate_commands`,
        called every physics step), as a servo drive interpolates between the controller's ticks; and
        since the drives are position servos with damping, force = kp (ctrl - q) - kv q_dot, which trail
        a moving setpoint by kv/kp times its rate, the rate also leads the setpoint by that much
        (velocity feedforward), so both drives track without lag or a jolt at every tick.
        """
        m = self.model
        for i, (name, q, rate) in enumerate((("tape_extension", q1_m, q1_rate_m_s), ("node_travel", q2_m, q2_rate_m_s))):
            a = self._act[name]
            kp, kv = -float(m.actuator_biasprm[a, 1]), -float(m.actuator_biasprm[a, 2])
            self._sp_base[i] = q + ((kv / kp) * rate if kp > 0 else 0.0)
            self._sp_rate[i] = rate
            self._sp_t0[i] = self.time_s
        self.interpolate_commands()

    def _hold_ctrl_as_setpoints(self) -> None:
        """Take the current ctrl of the drives and cables as their (still) setpoints."""
        self._sp_base[:] = self.data.ctrl[self._sp_act]
        self._sp_rate[:] = 0.0
        self._sp_t0[:] = self.data.time

    def interpolate_commands(self) -> None:
        """Move the drive and cable setpoints on along their commanded rates to the current time."""
        if self._sp_view is None:
            self.data.ctrl[self._sp_act] = self._sp_base + self._sp_rate * (self.data.time - self._sp_t0)
            return
        buf = self._sp_buf  # base + rate (t - t0), in place
        np.subtract(self.data.time, self._sp_t0, out=buf)
        np.multiply(self._sp_rate, buf, out=buf)
        np.add(self._sp_base, buf, out=self._sp_view)

    def command_lengths(self, l1_m: float, l2_m: float) -> None:
        """Command section lengths through q1, q2 (l1 = q1 + q2 + l1(0), l2 = -q2 + l2(0)), m."""
        q1, q2 = inputs_from_lengths(l1_m, l2_m, self.l1_ref_m, self.l2_ref_m)
        self.command_inputs(float(q1), float(q2))

    def command_cables(self, left_m: float, right_m: float, left_rate_m_s: float = 0.0, right_rate_m_s: float = 0.0) -> None:
        """Command the cable winches' lengths, m (a cable longer than its routing goes slack), with their rates, m/s.

        Like :meth:`command_inputs`: the setpoint moves on at the rate, led by kv/kp times it.
        """
        m = self.model
        for i, (name, length, rate) in enumerate((("cable_left", left_m, left_rate_m_s), ("cable_right", right_m, right_rate_m_s)), start=2):
            a = self._act[name]
            kp, kv = -float(m.actuator_biasprm[a, 1]), -float(m.actuator_biasprm[a, 2])
            self._sp_base[i] = length + ((kv / kp) * rate if kp > 0 else 0.0)
            self._sp_rate[i] = rate
        self._sp_t0[2:] = self.time_s
        self.interpolate_commands()

    @property
    def cable_commands_m(self) -> tuple[float, float]:
        """The commanded cable lengths, m: (left, right)."""
        return float(self.data.ctrl[self._act["cable_left"]]), float(self.data.ctrl[self._act["cable_right"]])

    # ----------------------------------------------------------------------------------------------
    # Run-time tape properties

    def sync_tape_properties(self) -> None:
        """Update the model to the measured lengths l1, l2.

        Writes the segments' masses, COM offsets and inertias (the tape each represents), the tape on
        the spool at the base (total mass conserved), the bend hinges' stiffness EI / h, armature (the
        omega * dt bound) and damping, the pinch damping and the drives' damping. Call it whenever
        the lengths have changed noticeably (every few milliseconds while the tape moves).
        """
        self._synced_m = (self.l1_m, self.l2_m)  # the tape rule of advance measures from here
        l1 = max(self.l1_m, 0.5 * self.spec.geometry.l1_min_m)
        l2 = max(self.l2_m, 0.5 * self.spec.geometry.l2_min_m)
        lay = arm_layout(self.spec, self.dt_s, l1, l2, self.tip_load_kg)
        m = self.model
        # one vectorised write per model array (each model array attribute is a new view: few accesses)
        bodies = (lay.base, lay.pinch_link, *lay.prox, *lay.dist)
        b, g = self._tape_b, self._tape_g
        m.body_mass[b] = [p.mass_kg for p in bodies]
        ipos = np.zeros((len(bodies), 3))
        ipos[:, 2] = [-p.com_m for p in bodies]
        m.body_ipos[b] = ipos
        m.body_inertia[b] = [p.inertia_kg_m2 for p in bodies]
        size = m.geom_size
        size[g, 2] = [p.geom_half_length_m for p in bodies]
        gpos = np.zeros((len(bodies), 3))
        gpos[:, 2] = [-p.geom_center_m for p in bodies]
        m.geom_pos[g] = gpos
        # The tape geoms collide: the compiler sized their bounding spheres and boxes, and each body's collision
        # tree (the box the broad phase sweeps and the mid phase tests, in the body's inertial frame), for the
        # reference lengths. They follow the boxes' new sizes and places, or a contact beyond the reference
        # box is missed in the steps where that stale box does not reach the other geom.
        half = size[g]
        m.geom_rbound[g] = np.sqrt(np.einsum("ij,ij->i", half, half))
        m.geom_aabb[g, 3:] = half
        bvh = m.bvh_aabb
        bvh[self._tape_bvh, :3] = gpos - ipos
        bvh[self._tape_bvh, 3:] = half
        hinges = lay.prox_hinges + lay.dist_hinges
        dofs = m.jnt_dofadr[self._hinge_j]
        m.jnt_stiffness[self._hinge_j] = np.where(self._folded, 0.0, [hp.stiffness_nm_rad for hp in hinges])
        m.dof_armature[dofs] = [hp.armature_kg_m2 for hp in hinges]
        m.dof_damping[dofs] = [hp.damping_nms_rad for hp in hinges]
        m.dof_damping[m.jnt_dofadr[self._pinch_j]] = lay.pinch.damping_nms_rad
        m.actuator_biasprm[self._act["tape_extension"], 2] = -lay.extension_kv_n_s_m
        m.actuator_biasprm[self._act["node_travel"], 2] = -lay.node_kv_n_s_m
        self._layout = lay
        self._fold_laws = (fold_law(self.spec.tape, lay.h1_m), fold_law(self.spec.tape, lay.h2_m))
        self._update_fold_check()

    # ----------------------------------------------------------------------------------------------
    # The fold law (arm.tape.FoldLaw) of the bend hinges, every physics step

    def _update_fold_check(self) -> None:
        """Rebuild the per-step fold test ``|A q + c| > 1`` over the bend hinges' angles q (after a sync or a fold).

        Each row below is divided by its threshold, so one maximum and one minimum test them all.

        Row of an elastic hinge: the moment at the root end of its segment, M_k = k_k q_k extrapolated
        linearly from its own hinge and the next one out (1.5 M_k - 0.5 M_k+1; the last hinge of a section
        takes the mean with the one before), against the peak moment. The hinges sit at the segments'
        midpoints, so the section's root moment, where a cantilever folds, is read there and not half a
        segment out (exact for a tip load; 4.7 % low for the self-weight moment with 4 segments). A folded
        hinge contributes its fold moment, a constant, through c. Row of a folded hinge: it is elastic again
        once its rotation in its fold's sense is below the recovery rotation, s q < r_rec, written as
        |s q - r_rec - B| > B with B far beyond any rotation, so one test serves both kinds of row.
        """
        assert self._fold_laws is not None
        n = self.segments
        if not self._folded.any():  # every hinge elastic (the common case): each section's weights times k / M_peak
            self._fold_a[:] = 0.0
            for sec, law in enumerate(self._fold_laws):
                self._fold_a[sec * n : (sec + 1) * n, self._fold_cols[sec * n : (sec + 1) * n]] = (self._fold_w * law.stiffness_nm_rad) / law.peak_moment_nm
            self._fold_c[:] = 0.0
            return
        a = np.zeros((2 * n, 2 * n))
        c = np.zeros(2 * n)
        thr = np.empty(2 * n)
        big = 1.0e3  # rad: B above
        for sec, law in enumerate(self._fold_laws):
            off = sec * n
            # moment of hinge j as (coefficient of q_j, constant)
            k = np.where(self._folded[off : off + n], 0.0, law.stiffness_nm_rad)
            m0 = np.where(self._folded[off : off + n], self._fold_sign[off : off + n] * law.fold_moment_nm, 0.0)
            for i in range(n):
                row = off + i
                if self._folded[row]:
                    a[row, row] = self._fold_sign[row]
                    c[row] = -law.recovery_rotation_rad - big
                    thr[row] = big
                    continue
                for j in np.flatnonzero(self._fold_w[i]):  # the row's weights, in hinge order
                    w = self._fold_w[i, j]
                    a[row, off + j] += w * k[j]
                    c[row] += w * m0[j]
                thr[row] = law.peak_moment_nm
        self._fold_a[:] = 0.0
        self._fold_a[:, self._fold_cols] = a / thr[:, None]
        self._fold_c[:] = c / thr

    def _clear_folds(self) -> None:
        """Every hinge elastic (the caller syncs the properties next)."""
        self._folded[:] = False
        self._fold_sign[:] = 0.0
        self.data.qfrc_applied[self._hinge_v] = 0.0

    def _apply_folds(self) -> None:
        """Some hinge crossed its fold test: fold the elastic ones past the peak, recover the folded ones unloaded."""
        assert self._fold_laws is not None
        v = self._fold_a @ self._fold_q + self._fold_c
        crossed = np.abs(v) > 1.0
        folding = crossed & ~self._folded
        n = self.segments
        self._fold_sign[folding] = np.sign(v[folding])
        self._folded[crossed] = ~self._folded[crossed]
        self._fold_sign[~self._folded] = 0.0
        self.fold_count += int(folding.sum())
        m = self.model
        lay = self.layout
        for i, (j, hp) in enumerate(zip(self._prox_hinge_j + self._dist_hinge_j, lay.prox_hinges + lay.dist_hinges)):
            law = self._fold_laws[i // n]
            m.jnt_stiffness[j] = 0.0 if self._folded[i] else hp.stiffness_nm_rad
            # the fold moment resists the rotation that formed it
            self.data.qfrc_applied[self._hinge_v[i]] = -self._fold_sign[i] * law.fold_moment_nm
        self._update_fold_check()

    # ----------------------------------------------------------------------------------------------
    # Stepping

    def check(self) -> None:
        """Raise :class:`SimulationError` on any new MuJoCo warning or a non-finite state."""
        counts = self.data.warning.number
        if (counts > self._warnings).any():
            new = np.nonzero(counts > self._warnings)[0]
            names = [mujoco.mjtWarning(int(i)).name for i in new]
            self._warnings = np.array(counts)  # a copy: the attribute may be a view of MuJoCo's live counters
            raise SimulationError(f"MuJoCo warning {', '.join(names)} at t = {self.time_s:.4f} s (arm l1 = {self.l1_m:.4g} m, l2 = {self.l2_m:.4g} m)")
        # a non-finite position or velocity makes their sum non-finite (one reduction each, no temporaries)
        if not (math.isfinite(float(self.data.qpos.sum())) and math.isfinite(float(self.data.qvel.sum()))):
            raise SimulationError(f"non-finite state at t = {self.time_s:.4f} s")

    def forward(self) -> None:
        """Recompute positions, forces and sensors without advancing time."""
        mujoco.mj_forward(self.model, self.data)

    def advance(self, steps: int, before_step: Callable[[], None] | None = None) -> None:
        """The project's one physics loop: ``steps`` MuJoCo steps, the tape's properties kept in step with its lengths.

        The tape rule: when l1 + l2 have moved more than :data:`SYNC_LENGTH_M` since the last
        :meth:`sync_tape_properties`, it runs again first (callers advance in blocks of at most a few
        milliseconds: a flight controller's rate-loop period). Before every step the drive and cable
        setpoints move on along their rates (:meth:`interpolate_commands`), or ``before_step`` sets the
        controls itself. After every step the bend hinges follow the tape's fold law
        (:class:`~aerial_tapearm.arm.tape.FoldLaw`): an elastic hinge whose segment's root moment passes
        the peak folds (its spring is replaced by the constant fold moment), and a folded one recovers
        once unloaded. Nothing here checks for warnings: see :meth:`check`.
        """
        l1, l2 = self.l1_m, self.l2_m
        if abs(l1 - self._synced_m[0]) + abs(l2 - self._synced_m[1]) > SYNC_LENGTH_M:
            self.sync_tape_properties()
        model, data = self.model, self.data
        step = mujoco.mj_step
        # the fold law's test (see _update_fold_check) in place, with the fewest calls that measured fastest
        # (for 8 values a Python list's max and min beat numpy's reductions by 4 times)
        a, q, c, v = self._fold_a, self._fold_q, self._fold_c, self._fold_buf
        dot, add, sub, mul = np.dot, np.add, np.subtract, np.multiply
        # the setpoints' interpolation (interpolate_commands) inlined when it writes a view of ctrl
        view, base, rate, t0, buf = self._sp_view, self._sp_base, self._sp_rate, self._sp_t0, self._sp_buf
        prepare = before_step if before_step is not None else (None if view is not None else self.interpolate_commands)
        for _ in range(steps):
            if prepare is None:
                sub(data.time, t0, out=buf)
                mul(rate, buf, out=buf)
                add(base, buf, out=view)
            else:
                prepare()
            step(model, data)
            dot(a, q, out=v)
            add(v, c, out=v)
            test = v.tolist()
            if max(test) > 1.0 or min(test) < -1.0:  # a hinge crossed: Python runs only then
                self._apply_folds()

    def step(self, n: int = 1) -> None:
        """Advance n physics steps (:meth:`advance`, in blocks of :data:`BLOCK_S`), then check for warnings and non-finite state."""
        block = max(1, int(round(BLOCK_S / self.dt_s)))
        done = 0
        while done < n:
            k = min(block, n - done)
            self.advance(k)
            done += k
        self.check()

    def set_configuration(self, l1_m: float, l2_m: float, theta_rad: float) -> None:
        """Put the arm at rest at a configuration: straight sections, the pinch at theta, drives and cables commanded to it.

        Writes the slides and the pinch joint directly (the bend hinges straight, velocities zero),
        syncs the tape properties, commands q1, q2 to the lengths and both cables to their exact
        routing lengths, and runs mj_forward. Gravity and the cables then settle it in
        :meth:`settle` or by stepping.
        """
        g = self.spec.geometry
        if not (g.l1_min_m <= l1_m and g.l2_min_m <= l2_m and l1_m + l2_m <= g.usable_tape_m):
            raise SpecError(self.spec.source_path or self.spec.name, "geometry", f"configuration l1 = {l1_m:g} m, l2 = {l2_m:g} m outside the tape's limits")
        n = self.segments
        qpos = self.data.qpos
        qpos[self._prox_slide_q] = self._ratios * (l1_m - self.l1_ref_m) / (2 * n)
        qpos[self._dist_slide_q] = self._ratios * (l2_m - self.l2_ref_m) / (2 * n)
        qpos[self._hinge_q] = 0.0
        self._clear_folds()  # straight sections are unfolded
        qpos[self._pinch_q] = theta_rad
        self.data.qvel[:] = 0.0
        self.data.act[:] = 0.0
        self.command_lengths(l1_m, l2_m)
        left, right = cable_lengths_exact(l1_m, l2_m, theta_rad, g.cable_offset_m)
        self.command_cables(float(left), float(right))
        self.sync_tape_properties()
        mujoco.mj_forward(self.model, self.data)

    def settle(
        self,
        l1_m: float,
        l2_m: float,
        theta_rad: float,
        *,
        duration_s: float = 3.0,
        loop_rate_rad_s: float = 4.0,
        slack_m: float = 0.01,
        tip_mass_kg: float | None = None,
        start: bool = True,
    ) -> SettleResult:
        """Hold a configuration and let it settle: q1, q2 servoed, theta held by an integral loop on the cable.

        The pulling cable (the one :func:`~aerial_tapearm.arm.tape.bend_statics` says must pull) starts
        at its routing length minus its servo stretch at the static tension; its commanded length then
        integrates the measured pinch-angle error, so the bend converges to theta despite the cable
        stretch and the joint's compliance. The other cable is commanded ``slack_m`` longer than its
        routing, so it stays slack.

        Args:
            l1_m, l2_m, theta_rad: The configuration.
            duration_s: Simulated time to run, s.
            loop_rate_rad_s: Bandwidth of the integral loop, rad/s (gain = rate * d, m per rad s).
            slack_m: How much longer than its routing the slack cable is commanded, m.
            tip_mass_kg: Tip mass for the feed-forward tension (default: the tip mount).
            start: Start from :meth:`set_configuration` (True) or from the current state.

        Returns:
            The final pinch-angle error and the pulling cable's tension.
        """
        if start:
            self.set_configuration(l1_m, l2_m, theta_rad)
        else:
            self.command_lengths(l1_m, l2_m)
        d = self.spec.geometry.cable_offset_m
        stat = bend_statics(self.spec, l2_m, theta_rad, tip_mass_kg, self.gravity_arm_plane_m_s2)
        side = stat.side
        left, right = (float(c) for c in cable_lengths_exact(l1_m, l2_m, theta_rad, d))
        stretch = stat.tension_n / self.spec.model.cable_servo_kp_n_m
        pull = (right if side > 0 else left) - stretch
        slack = (left if side > 0 else right) + slack_m
        gain = loop_rate_rad_s * d
        act_pull = self._act["cable_right" if side > 0 else "cable_left"]
        act_slack = self._act["cable_left" if side > 0 else "cable_right"]
        lo, hi = self.model.actuator_ctrlrange[act_pull]
        steps = max(1, int(round(duration_s / self.dt_s)))
        cable = [pull]

        def integrate() -> None:
            cable[0] = float(np.clip(cable[0] - side * gain * (theta_rad - self.theta_rad) * self.dt_s, lo, hi))
            self.data.ctrl[act_pull] = cable[0]
            self.data.ctrl[act_slack] = slack
            self._hold_ctrl_as_setpoints()

        block = max(1, int(round(BLOCK_S / self.dt_s)))
        for first in range(0, steps, block):
            self.advance(min(block, steps - first), before_step=integrate)
        self.check()
        mujoco.mj_forward(self.model, self.data)
        tension = self.cable_tensions_n[1 if side > 0 else 0]
        return SettleResult(theta_rad - self.theta_rad, side, tension, float(np.abs(self.data.qvel).max()))


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo's warning counters by name (non-zero ones only)."""
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}


__all__ = ["ArmPhysics", "SettleResult", "SimulationError", "warning_counts"]
