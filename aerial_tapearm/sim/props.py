"""Things placed in the world: the payload the gripper grasps, a shelf with a crevice around it, a roller bar.

The payload is a free body: a box base resting on the ground (or a shelf) with a knob on top, a
square stem under a wider cap. The gripper's pads close on the stem; lifted, the cap rests on the
pads' top faces, so the knob is held by geometry as well as by friction. The default knob fits the
default gripper (``vehicles/pinched_tape_arm/arm.toml`` ``[gripper]``): stem 24 mm, cap 40 mm (the
open gap is 60 mm, the fully closed gap 8 mm), stem 50 mm tall for 20 mm pads (15 mm of height
tolerance either way).

Everything is independent of the vehicle kind: it needs only world positions, m (MuJoCo world, z up).
Colliding geoms are in group 0.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from aerial_tapearm.arm.spec import GripperSpec
from aerial_tapearm.errors import SpecError
from aerial_tapearm.sim.gripper import FINGER_THICKNESS_M, GripperPhysics, contacting_geoms
from aerial_tapearm.sim.mjcf_text import CONTACT_WORLD
from aerial_tapearm.sim.mjcf_text import mjcf_number as _f
from aerial_tapearm.sim.mjcf_text import mjcf_vector as _v

Array = NDArray[np.float64]

PAYLOAD_RGBA = "0.8 0.35 0.15 1"
KNOB_RGBA = "0.95 0.8 0.2 1"
SHELF_RGBA = "0.55 0.45 0.35 1"
BAR_RGBA = "0.75 0.75 0.78 1"
BAR_LENGTH_M = 1.0  # the roller bar's length between its posts, m: clear of an X500's rotors (0.35 m off its centre line)
BAR_POST_SIZE_M = 0.03  # the posts' square section, m




@dataclass(frozen=True)
class PayloadGeometry:
    """Sizes of the payload (full sizes, m) and how its mass is split.

    Attributes:
        base_size_m: Base box (x, y, z).
        stem_width_m: Square stem's side (what the pads close on).
        stem_height_m: Stem height (between the base's top and the cap).
        cap_width_m: Square cap's side (wider than the stem: it rests on the pads when lifted).
        cap_height_m: Cap thickness.
        knob_mass_fraction: Fraction of the mass in the stem and cap (split by volume); the base has the rest.
    """

    base_size_m: tuple[float, float, float] = (0.10, 0.10, 0.06)
    stem_width_m: float = 0.024
    stem_height_m: float = 0.05
    cap_width_m: float = 0.04
    cap_height_m: float = 0.012
    knob_mass_fraction: float = 0.1

    @property
    def grasp_height_m(self) -> float:
        """Height of the knob centre (the stem's middle) above the payload's bottom, m."""
        return self.base_size_m[2] + self.stem_height_m / 2.0

    @property
    def height_m(self) -> float:
        """Total height, bottom to cap top, m."""
        return self.base_size_m[2] + self.stem_height_m + self.cap_height_m

    def check_fits(self, gripper: GripperSpec) -> None:
        """Raise :class:`SpecError` unless the gripper can take this knob.

        The cap must pass between the open pads, the stem must stop the fingers before their stop, the
        cap's overhang must be less than the pads' depth (the finger plates above the pads clear the cap
        when the pads are on the stem), the stem must be taller than the pads, and the palm must clear
        the cap with the pads on the stem's middle.
        """
        where = "payload"
        if self.cap_width_m >= gripper.open_gap_m:
            raise SpecError(where, "cap_width_m", f"= {self.cap_width_m:g} m must be below the gripper's open gap {gripper.open_gap_m:g} m")
        if self.stem_width_m <= gripper.closed_gap_m + 0.002:
            raise SpecError(where, "stem_width_m", f"= {self.stem_width_m:g} m must exceed the gripper's closed gap {gripper.closed_gap_m:g} m by 2 mm")
        if self.stem_width_m >= self.cap_width_m:
            raise SpecError(where, "cap_width_m", f"= {self.cap_width_m:g} m must exceed the stem width {self.stem_width_m:g} m")
        if (self.cap_width_m - self.stem_width_m) / 2.0 >= gripper.pad_depth_m - 0.002:
            raise SpecError(where, "cap_width_m", f"the cap overhangs the stem by {(self.cap_width_m - self.stem_width_m) / 2.0 * 1e3:.1f} mm: "
                            f"the fingers would jam on it (pad depth {gripper.pad_depth_m * 1e3:g} mm, 2 mm margin)")
        if self.stem_height_m <= gripper.pad_height_m:
            raise SpecError(where, "stem_height_m", f"= {self.stem_height_m:g} m must exceed the pad height {gripper.pad_height_m:g} m")
        clearance = gripper.finger_length_m - gripper.pad_height_m / 2.0 - self.stem_height_m / 2.0 - self.cap_height_m
        if clearance <= 0.0:
            raise SpecError(where, "cap_height_m", f"the palm would sit on the cap ({clearance * 1e3:.1f} mm of clearance with the pads on the stem's middle)")
        if not 0.0 < self.knob_mass_fraction < 1.0:
            raise SpecError(where, "knob_mass_fraction", f"= {self.knob_mass_fraction:g} must be in (0, 1)")


def _xyz(position_world_m: Sequence[float]) -> tuple[float, float, float]:
    p = [float(x) for x in position_world_m]
    if len(p) == 2:
        p.append(0.0)
    if len(p) != 3 or not np.all(np.isfinite(p)):
        raise SpecError("payload", "position_world_m", f"must be (x, y) or (x, y, z) finite, m; got {tuple(position_world_m)!r}")
    return p[0], p[1], p[2]


def payload_mjcf(mass_kg: float, position_world_m: Sequence[float], geometry: PayloadGeometry | None = None, name: str = "payload") -> ET.Element:
    """The payload body, to append to the ``<worldbody>``.

    Args:
        mass_kg: Total mass, kg (base plus knob, exactly).
        position_world_m: Centre of the base's bottom face, (x, y) on the ground or (x, y, z), m.
        geometry: Sizes (default :class:`PayloadGeometry`).
        name: Body name; geoms, site and joint are named ``{name}_base``, ``{name}_stem``, ``{name}_cap``,
            ``{name}_grasp``, ``{name}_free``.

    Returns:
        The body element (a free joint; origin at the base's bottom centre).
    """
    geo = geometry or PayloadGeometry()
    if not mass_kg > 0.0 or not np.isfinite(mass_kg):
        raise SpecError("payload", "mass_kg", f"must be positive, got {mass_kg!r}")
    x, y, z = _xyz(position_world_m)
    bx, by, bz = geo.base_size_m
    stem_vol = geo.stem_width_m**2 * geo.stem_height_m
    cap_vol = geo.cap_width_m**2 * geo.cap_height_m
    knob = geo.knob_mass_fraction * mass_kg
    stem_mass = knob * stem_vol / (stem_vol + cap_vol)
    cap_mass = knob - stem_mass
    base_mass = mass_kg - knob
    body = ET.Element("body", {"name": name, "pos": _v(x, y, z)})
    ET.SubElement(body, "freejoint", {"name": f"{name}_free"})
    common = {"type": "box", "group": "0", "contype": str(CONTACT_WORLD), "conaffinity": str(CONTACT_WORLD)}
    ET.SubElement(body, "geom", {"name": f"{name}_base", **common, "pos": _v(0, 0, bz / 2.0), "size": _v(bx / 2.0, by / 2.0, bz / 2.0), "mass": _f(base_mass), "rgba": PAYLOAD_RGBA})
    ET.SubElement(
        body,
        "geom",
        {"name": f"{name}_stem", **common, "pos": _v(0, 0, bz + geo.stem_height_m / 2.0), "size": _v(geo.stem_width_m / 2.0, geo.stem_width_m / 2.0, geo.stem_height_m / 2.0),
         "mass": _f(stem_mass), "rgba": KNOB_RGBA},
    )
    ET.SubElement(
        body,
        "geom",
        {
            "name": f"{name}_cap",
            **common,
            "pos": _v(0, 0, bz + geo.stem_height_m + geo.cap_height_m / 2.0),
            "size": _v(geo.cap_width_m / 2.0, geo.cap_width_m / 2.0, geo.cap_height_m / 2.0),
            "mass": _f(cap_mass),
            "rgba": KNOB_RGBA,
        },
    )
    ET.SubElement(body, "site", {"name": f"{name}_grasp", "pos": _v(0, 0, geo.grasp_height_m), "size": "0.004", "group": "4", "rgba": "0.1 0.9 0.2 1"})
    return body


def payload_grasp_point_world_m(model: mujoco.MjModel, data: mujoco.MjData, name: str = "payload") -> Array:
    """The knob centre (site ``{name}_grasp``) in the world, m, shape (3,)."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{name}_grasp")
    if site < 0:
        raise SpecError("<mujoco model>", f"{name}_grasp", "the model has no such site; was the payload added (aerial_tapearm.sim.props)?")
    return data.site_xpos[site].copy()


@dataclass(frozen=True)
class Crevice:
    """A shelf board with a walled recess (open on top) around a payload.

    Attributes:
        center_world_m: Centre of the recess floor (x, y), m.
        floor_height_m: Height of the board's top face (where the payload rests), m.
        inner_size_m: Inner size of the recess (x, y), m.
        wall_height_m: Height of the walls above the board, m.
        wall_thickness_m: Thickness of the walls, m.
        board_size_m: Size of the board (x, y, thickness), m; the board's legs are not modelled (it is static).
    """

    center_world_m: tuple[float, float] = (0.0, 0.0)
    floor_height_m: float = 0.3
    inner_size_m: tuple[float, float] = (0.16, 0.16)
    wall_height_m: float = 0.15
    wall_thickness_m: float = 0.02
    board_size_m: tuple[float, float, float] = (0.6, 0.4, 0.02)

    def check_fits(self, payload: PayloadGeometry, gripper: GripperSpec | None = None) -> None:
        """Raise :class:`SpecError` unless the payload (and the open gripper across y) fit inside the recess."""
        ix, iy = self.inner_size_m
        if payload.base_size_m[0] >= ix or payload.base_size_m[1] >= iy:
            raise SpecError("crevice", "inner_size_m", f"= {self.inner_size_m} m must exceed the payload base {payload.base_size_m[:2]} m")
        if gripper is not None:
            reach = gripper.open_gap_m + 2.0 * (gripper.pad_depth_m + FINGER_THICKNESS_M)
            if reach >= iy:
                raise SpecError("crevice", "inner_size_m", f"y = {iy:g} m must exceed the open gripper's width {reach:g} m")


def shelf_mjcf(crevice: Crevice | None = None, name: str = "shelf") -> ET.Element:
    """A static shelf: a board with four walls forming a recess, to append to the ``<worldbody>``.

    Put a payload in it with ``payload_mjcf(m, (*crevice.center_world_m, crevice.floor_height_m))``.

    Args:
        crevice: The shelf's sizes (default :class:`Crevice`).
        name: Body name; geoms are ``{name}_board`` and ``{name}_wall_{xneg,xpos,yneg,ypos}``.

    Returns:
        The body element (no joint: fixed to the world).
    """
    c = crevice or Crevice()
    cx, cy = (float(v) for v in c.center_world_m)
    ix, iy = c.inner_size_m
    t, h = c.wall_thickness_m, c.wall_height_m
    bx, by, bt = c.board_size_m
    if bx < ix + 2 * t or by < iy + 2 * t:
        raise SpecError("crevice", "board_size_m", f"= {c.board_size_m} m must hold the recess and its walls ({ix + 2 * t:g} x {iy + 2 * t:g} m)")
    body = ET.Element("body", {"name": name, "pos": _v(cx, cy, c.floor_height_m)})
    common = {"type": "box", "group": "0", "contype": str(CONTACT_WORLD), "conaffinity": str(CONTACT_WORLD), "rgba": SHELF_RGBA}
    ET.SubElement(body, "geom", {"name": f"{name}_board", **common, "pos": _v(0, 0, -bt / 2.0), "size": _v(bx / 2.0, by / 2.0, bt / 2.0)})
    zc = h / 2.0
    ET.SubElement(body, "geom", {"name": f"{name}_wall_xneg", **common, "pos": _v(-(ix + t) / 2.0, 0, zc), "size": _v(t / 2.0, iy / 2.0 + t, h / 2.0)})
    ET.SubElement(body, "geom", {"name": f"{name}_wall_xpos", **common, "pos": _v((ix + t) / 2.0, 0, zc), "size": _v(t / 2.0, iy / 2.0 + t, h / 2.0)})
    ET.SubElement(body, "geom", {"name": f"{name}_wall_yneg", **common, "pos": _v(0, -(iy + t) / 2.0, zc), "size": _v(ix / 2.0, t / 2.0, h / 2.0)})
    ET.SubElement(body, "geom", {"name": f"{name}_wall_ypos", **common, "pos": _v(0, (iy + t) / 2.0, zc), "size": _v(ix / 2.0, t / 2.0, h / 2.0)})
    return body


def bar_mjcf(position_m: Sequence[float], radius_m: float, name: str = "bar") -> ET.Element:
    """A fixed horizontal roller bar along the world's y, on two posts standing on the ground, to append to the ``<worldbody>``.

    The bar turns freely, so it presses on what touches it along its normal only: its contacts are
    frictionless (condim 1, imposed on the other geom by priority), which is what makes a tape pressed
    against it a clean statics problem (:func:`aerial_tapearm.arm.tape.side_contact_force_n`).

    Args:
        position_m: The bar's centre, world (x, y, z), m; z above the ground.
        radius_m: The bar's radius, m.
        name: Body name; geoms are ``{name}`` (the roller) and ``{name}_post_{yneg,ypos}``.

    Raises:
        SpecError: The bar would not stand clear of the ground.
    """
    x, y, z = (float(v) for v in position_m)
    if z - radius_m <= 0.0:
        raise SpecError("world", "bar_position_m", f"z = {z:g} m must hold the bar (radius {radius_m:g} m) above the ground")
    body = ET.Element("body", {"name": name, "pos": _v(x, y, z)})
    half = BAR_LENGTH_M / 2.0
    world = {"contype": str(CONTACT_WORLD), "conaffinity": str(CONTACT_WORLD), "group": "0"}
    ET.SubElement(body, "geom", {"name": name, "type": "capsule", "fromto": _v(0, -half, 0, 0, half, 0), "size": _f(radius_m),
                                 "condim": "1", "priority": "1", "rgba": BAR_RGBA, **world})
    p = BAR_POST_SIZE_M / 2.0
    for side, sy in (("yneg", -1.0), ("ypos", 1.0)):
        ET.SubElement(body, "geom", {"name": f"{name}_post_{side}", "type": "box", "pos": _v(0, sy * (half + p), -z / 2.0),
                                     "size": _v(p, p, z / 2.0), "rgba": SHELF_RGBA, **world})
    return body


class PayloadPhysics:
    """Named access to a payload in a compiled model.

    Args:
        model: A model with a payload of :func:`payload_mjcf`.
        data: Its data.
        name: The payload body's name.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, name: str = "payload") -> None:
        self.model = model
        self.data = data
        self.name = name
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b < 0:
            raise SpecError("<mujoco model>", name, "the model has no such body; was the payload added (aerial_tapearm.sim.props)?")
        self._body = b
        self._geoms = frozenset(int(i) for i in np.nonzero(model.geom_bodyid == b)[0])
        self._site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{name}_grasp")

    @property
    def mass_kg(self) -> float:
        """Total mass, kg."""
        return float(self.model.body_mass[self._body])

    @property
    def position_world_m(self) -> Array:
        """Origin (the base's bottom centre) in the world, m, shape (3,)."""
        return self.data.xpos[self._body].copy()

    @property
    def grasp_point_world_m(self) -> Array:
        """The knob centre in the world, m, shape (3,)."""
        return self.data.site_xpos[self._site].copy()

    @property
    def tilt_rad(self) -> float:
        """Angle between the payload's up axis and the world's z, rad."""
        zz = float(self.data.xmat[self._body].reshape(3, 3)[2, 2])
        return float(np.arccos(np.clip(zz, -1.0, 1.0)))

    def touching(self) -> set[int]:
        """Geoms (not the payload's own) touching the payload."""
        out: set[int] = set()
        for g in self._geoms:
            out |= contacting_geoms(self.data, g)
        return out - self._geoms

    def supported(self, gripper: GripperPhysics | None = None) -> bool:
        """The payload touches something other than the gripper (the ground, a shelf, ...)."""
        others = self.touching()
        if gripper is not None:
            others -= gripper.geom_ids
        return bool(others)

    def held_by(self, gripper: GripperPhysics) -> bool:
        """Held up by the gripper alone: both pads on it, fingers not closed, and nothing else touching it."""
        return gripper.holding and not self.supported(gripper)


__all__ = ["Crevice", "bar_mjcf", "PayloadGeometry", "PayloadPhysics", "payload_grasp_point_world_m", "payload_mjcf", "shelf_mjcf"]
