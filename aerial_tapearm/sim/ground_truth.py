"""The simulator's ground truth (:class:`~aerial_tapearm.truth.GroundTruth`) read off the MuJoCo world: on its own, apart from stepping.

What a scenario's steps and checks know that a real vehicle would not: whether the vehicle stands on its
legs, where the payload is and whether the gripper holds it, how close the arm comes to the ground, how
hard the tape presses on the world.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from aerial_tapearm.arm.tape import side_contact_force_n
from aerial_tapearm.truth import NAN3, GroundTruth


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    out = []
    for b in range(model.nbody):
        a = b
        while a > 0 and a != root:
            a = int(model.body_parentid[a])
        if a == root:
            out.append(b)
    return out


class GroundTruthProbe:
    """Reads :class:`GroundTruth` from a compiled world.

    Args:
        model, data: The world.
        vehicle: Its :class:`~aerial_tapearm.sim.vehicle_physics.QuadrotorPhysics` (None on a test stand).
        gripper: Its gripper (None without one).
        payload: Its payload (None without one).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, vehicle: Any = None, gripper: Any = None, payload: Any = None,
                 tape_ei_nm2: float | None = None) -> None:
        self.model, self.data = model, data
        self.tape_ei_nm2 = tape_ei_nm2
        self.vehicle, self.gripper, self.payload = vehicle, gripper, payload
        self._base_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "arm_base")
        self._ground_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        payload_body = payload._body if payload is not None else -1
        bodies = {b for b in _subtree(model, self._base_body) if b != payload_body}
        self._arm_bodies = np.array(sorted(bodies))
        self._arm_geoms = np.array([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies])
        from aerial_tapearm.sim.quadrotor_mjcf import BODY_COLLISION_PREFIXES

        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
        self._vehicle_body_geoms = np.array([g for g, n in enumerate(names) if n.startswith(BODY_COLLISION_PREFIXES) and n.endswith("_collision")], dtype=int)
        # the tape segments' geoms (arm_mjcf names them <body>_tape)
        self._tape_geoms = np.array([g for g in self._arm_geoms if names[g].endswith("_tape")], dtype=int)
        # membership of each geom set, over the geom ids plus one False entry last (for -1): a lookup per contact
        self._arm_mask, self._vehicle_body_mask, self._tape_mask = (self._member_mask(g) for g in (self._arm_geoms, self._vehicle_body_geoms, self._tape_geoms))
        # a proximal segment's geom -> (its body, the bodies beyond it): what hangs below a side contact on it
        self._beyond = {int(g): (int(model.geom_bodyid[g]), np.array([b for b in _subtree(model, int(model.geom_bodyid[g])) if b != int(model.geom_bodyid[g])
                                                                      and b != payload_body], dtype=int))
                        for g in self._tape_geoms if names[g].startswith("prox_")}
        self._wrench = np.zeros(6)
        self._tip_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")

    def read(self) -> GroundTruth:
        """The ground truth now."""
        has_payload = self.payload is not None
        xq = self.data.xquat[self._base_body]
        xp = self.data.xpos[self._base_body]
        return GroundTruth(
            vehicle_on_ground=self.on_ground(),
            has_payload=has_payload,
            payload_position_world_m=tuple(float(v) for v in self.payload.position_world_m) if has_payload else NAN3,  # type: ignore[arg-type]
            payload_grasp_point_world_m=tuple(float(v) for v in self.payload.grasp_point_world_m) if has_payload else NAN3,  # type: ignore[arg-type]
            payload_held=self.payload_held(),
            arm_lowest_z_m=self.arm_lowest_z_m(),
            arm_ground_contacts=self.arm_ground_contacts(),
            arm_base_position_world_m=(float(xp[0]), float(xp[1]), float(xp[2])),
            arm_base_quat_wxyz=(float(xq[0]), float(xq[1]), float(xq[2]), float(xq[3])),
            vehicle_body_ground_contacts=self._ground_contacts(self._vehicle_body_mask),
            **self._tape_contact(),
            arm_swing_deg=self.arm_swing_deg(),
            **self._vehicle_pose(),
        )

    def _vehicle_pose(self) -> dict[str, tuple[float, ...]]:
        """The vehicle's true pose, from the same MuJoCo sensors its sample reads (none on a test stand)."""
        if self.vehicle is None:
            return {}
        p, q = self.vehicle.position_world_m(), self.vehicle.quat_wxyz()
        return {"vehicle_position_world_m": (float(p[0]), float(p[1]), float(p[2])),
                "vehicle_quat_wxyz": (float(q[0]), float(q[1]), float(q[2]), float(q[3]))}

    def on_ground(self) -> bool:
        """The vehicle rests on the ground (its landing gear touches it and it barely moves); always on a stand."""
        return bool(self.vehicle.on_ground()) if self.vehicle is not None else True

    def payload_held(self) -> bool:
        """The gripper holds the payload."""
        return bool(self.payload is not None and self.gripper is not None and self.gripper.holding)

    def arm_lowest_z_m(self) -> float:
        """Lowest height above the ground of the arm and its gripper (payload excluded), m: over the geoms'
        bounding spheres, so a lower bound of the true clearance."""
        if self._arm_geoms.size == 0:
            return float(self.data.xpos[self._arm_bodies, 2].min())
        z = self.data.geom_xpos[self._arm_geoms, 2] - self.model.geom_rbound[self._arm_geoms]
        return float(z.min())

    def arm_ground_contacts(self) -> int:
        """Number of contacts between the arm (with its gripper) and the ground."""
        return self._ground_contacts(self._arm_mask)

    def arm_swing_deg(self) -> float:
        """Angle between the downward vertical and the line from the arm base's origin to the tip site, deg."""
        down = self.data.xpos[self._base_body, 2] - self.data.site_xpos[self._tip_site, 2]
        horizontal = math.hypot(*(self.data.site_xpos[self._tip_site, :2] - self.data.xpos[self._base_body, :2]))
        return math.degrees(math.atan2(horizontal, down))

    def tape_contact_force_n(self) -> float:
        """Largest normal force the world puts on one tape segment now, N (0 without contact).

        The normal forces of a segment's contacts are summed (a stop across the tape's face touches it
        at two points); the largest sum over the segments is returned. Read at each call (once per
        control tick in a scenario): a peak between two reads is not seen.
        """
        return self._tape_contact()["tape_contact_force_n"]

    def _tape_contact(self) -> dict[str, float]:
        """The tape's contact with the world: the largest force on one segment (:meth:`tape_contact_force_n`) and,
        when the world touches one proximal segment alone, where and how far it holds the tape off its line, and
        the force the statics gives for that (:func:`~aerial_tapearm.arm.tape.side_contact_force_n`).

        The station is the contact's distance from the arm base along the base's axis; the deflection is the
        tape's centre line there, off the base's axis across the tape's face, signed along the base's x (the arm
        plane's x). What hangs beyond the contact is the rest of the arm as it stands (tape, node, distal section,
        tip, gripper; not a payload), with its weight in the base frame, so the vehicle's tilt is in it.
        """
        out = {"tape_contact_force_n": 0.0, "tape_contact_station_m": math.nan, "tape_contact_deflection_m": math.nan, "tape_contact_statics_n": math.nan}
        n = int(self.data.ncon)
        if n == 0 or self._tape_geoms.size == 0:
            return out
        geoms = self.data.contact.geom[:n]
        on_tape = self._tape_mask[geoms]
        rows = np.flatnonzero(on_tape.any(axis=1))
        if rows.size == 0:
            return out
        per_geom: dict[int, float] = {}
        point = np.zeros(3)
        normal = np.zeros(3)
        for i in rows:
            mujoco.mj_contactForce(self.model, self.data, int(i), self._wrench)
            first = bool(on_tape[i, 0])
            g = int(geoms[i, 0] if first else geoms[i, 1])  # tape never touches tape: one side is the tape
            f = float(self._wrench[0])  # the first component is the normal force
            per_geom[g] = per_geom.get(g, 0.0) + f
            point += f * self.data.contact.pos[i]
            normal += (f if first else -f) * self.data.contact.frame[i, :3]  # the frame's normal points from geom 0 to geom 1
        out["tape_contact_force_n"] = force = max(per_geom.values())
        if self.tape_ei_nm2 is not None and len(per_geom) == 1 and g in self._beyond and force > 0.0:
            out.update(self._side_contact(g, point / force, normal))
        return out

    def _side_contact(self, g: int, point_world_m: np.ndarray, normal_world: np.ndarray) -> dict[str, float]:
        """Station, deflection and the statics' force of a side contact on the proximal segment geom ``g`` alone, at the
        force-weighted contact point, with ``normal_world`` pointing from the tape to the world (any length)."""
        m, d = self.model, self.data
        base = d.xpos[self._base_body]
        r = d.xmat[self._base_body].reshape(3, 3)
        along, across = -r[:, 2], r[:, 0]  # the arm runs along the base's -z and bends in its x-z plane
        station = float((point_world_m - base) @ along)
        side = 1.0 if float(normal_world @ across) > 0.0 else -1.0  # the world lies on this side of the tape
        face = float(m.geom_size[g, 0])  # the segment's half depth, across its face
        deflection = float((point_world_m - base) @ across) - side * face
        # what hangs beyond the contact: the bodies beyond the segment, and the segment's part past the station
        body, beyond = self._beyond[g]
        masses = m.body_mass[beyond]
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        ends = d.geom_xpos[g] + np.outer((1.0, -1.0), axis * m.geom_size[g, 2])
        far = ends[int(np.argmax((ends - base) @ along))]
        length = 2.0 * float(m.geom_size[g, 2])
        part = float(np.clip(float((far - base) @ along) - station, 0.0, length)) / length * float(m.body_mass[body])
        mass = float(masses.sum()) + part
        if mass <= 0.0:
            return {}
        moment = masses @ d.xipos[beyond] + part * (base + station * along + deflection * across + far) / 2.0
        com = moment / mass - base
        gravity = m.opt.gravity
        statics = side_contact_force_n(self.tape_ei_nm2, station, deflection, (mass * float(gravity @ along), mass * float(gravity @ across)),
                                       (float(com @ along), float(com @ across)))
        return {"tape_contact_station_m": station, "tape_contact_deflection_m": deflection, "tape_contact_statics_n": abs(statics)}

    def _ground_contacts(self, mask: np.ndarray) -> int:
        """Number of contacts between the ground and the geoms ``mask`` marks (the vehicle's hull, rotor arms and rotors; the arm)."""
        n = int(self.data.ncon)
        if n == 0 or not mask.any():
            return 0
        g = self.data.contact.geom[:n]
        ground = g == self._ground_geom
        other = np.where(ground[:, 0], g[:, 1], np.where(ground[:, 1], g[:, 0], -1))
        return int(mask[other].sum())  # -1 (no ground in the contact) reads the extra, always False, entry

    def _member_mask(self, geoms: np.ndarray) -> np.ndarray:
        """A boolean over the geom ids (plus one False entry last, for -1) marking ``geoms``."""
        mask = np.zeros(self.model.ngeom + 1, dtype=bool)
        mask[np.asarray(geoms, dtype=int)] = True
        return mask
