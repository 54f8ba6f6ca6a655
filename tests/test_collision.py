"""Contact of the tape and of the vehicle with the world, in real MuJoCo.

The tape segments collide with the world (ground, shelf, payload, any prop) with the pair's true section
and never with each other, the node, the gripper or the vehicle (the contact bits of
:mod:`aerial_tapearm.sim.mjcf_text`). The statics check presses a frictionless stop against the side
of the proximal section with gravity off: a cantilever of stiffness EI loaded at distance a from its
root by a stop that holds it a deflection delta from straight carries F = 3 EI delta / a^3.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from aerial_tapearm.arm.kinematics import cable_lengths_exact
from aerial_tapearm.arm.tape import pair_ei_nm2
from aerial_tapearm.sim.arm_mjcf import tape_section_depth_m
from aerial_tapearm.sim.cosim import CoSimulation
from aerial_tapearm.sim.ground_truth import GroundTruthProbe
from aerial_tapearm.sim.physics import ArmPhysics
from aerial_tapearm.sim.scene import build_scene
from aerial_tapearm.vehicle.spec import load_vehicle_spec

STOP_RADIUS_M = 0.01


def _stop_body() -> ET.Element:
    """A frictionless capsule across the tape's width (world y), moved as a mocap body."""
    body = ET.Element("body", {"name": "stop", "mocap": "true", "pos": "1 0 1"})
    ET.SubElement(
        body,
        "geom",
        {"name": "stop", "type": "capsule", "fromto": "0 -0.03 0 0 0.03 0", "size": repr(STOP_RADIUS_M), "condim": "1", "priority": "1", "rgba": "0.8 0.2 0.2 1"},
    )
    return body


def _arm_with_stop() -> ArmPhysics:
    spec = load_vehicle_spec("test_stand")
    model = mujoco.MjModel.from_xml_string(build_scene(spec, props=[_stop_body()]))
    phys = ArmPhysics(model, mujoco.MjData(model), spec.arm)
    phys.reset()
    return phys


def test_tape_geoms_collide_with_the_world_only() -> None:
    """Every tape segment touches what the world's geoms touch and nothing of the flying system: checked on
    the compiled flying world's contype / conaffinity by MuJoCo's rule (either direction shares a bit)."""
    sim = CoSimulation("x500_tapearm")
    m = sim.model
    names = [m.geom(g).name for g in range(m.ngeom)]
    tape = [g for g, n in enumerate(names) if n.endswith("_tape")]
    assert len(tape) == 2 * sim.arm_spec.model.segments_per_section + 2

    def touch(a: int, b: int) -> bool:
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    ground = names.index("ground")
    others = [g for g, n in enumerate(names) if (n.startswith(("vehicle_", "gripper_")) or n == "node_body") and (m.geom_contype[g] or m.geom_conaffinity[g])]
    assert any(n.startswith("vehicle_") for n in (names[g] for g in others)) and any(n.startswith("gripper_") for n in (names[g] for g in others))
    for g in tape:
        w = m.geom_size[g, :2] * 2
        assert w[1] == pytest.approx(0.0254) and w[0] == pytest.approx(tape_section_depth_m(sim.arm_spec))
        assert touch(g, ground)
        assert not any(touch(g, h) for h in tape)
        assert not any(touch(g, h) for h in others), [names[h] for h in others if touch(g, h)]


def test_a_lengthened_segment_keeps_colliding() -> None:
    """The broad phase uses each geom's bounding sphere and box: when the tape grows at run time they follow
    the segment's new length (else a 2 m section would collide only over its reference length)."""
    phys = ArmPhysics.from_vehicle("test_stand")
    phys.set_configuration(0.076, 2.0, 0.0)
    m = phys.model
    g = m.geom("dist_2_tape").id
    half = m.geom_size[g]
    assert half[2] == pytest.approx(2.0 / 4 / 2)
    assert m.geom_rbound[g] == pytest.approx(float(np.linalg.norm(half)))
    np.testing.assert_allclose(m.geom_aabb[g, 3:], half)


def test_a_lengthened_tape_body_keeps_the_collision_tree_mujoco_compiles_for_its_length() -> None:
    """The broad and mid phases test each body's collision tree (``bvh_aabb``, in its inertial frame), which the
    compiler builds once: grown at run time to l1 = 0.7 m, l2 = 0.3 m, every tape body's tree is the one MuJoCo
    compiles for a model built at those lengths (1e-9 m). A stale tree of the reference lengths (a 19 mm box for
    a 175 mm segment) dropped a side contact beyond it in one control tick out of 18."""
    spec = load_vehicle_spec("test_stand")
    grown = ArmPhysics(*_compiled(build_scene(spec)), spec.arm)
    grown.set_configuration(0.7, 0.3, 0.0)
    built = ArmPhysics(*_compiled(build_scene(spec, l1_ref_m=0.7, l2_ref_m=0.3)), spec.arm)
    built.set_configuration(0.7, 0.3, 0.0)
    names = ["arm_base", "pinch_link", *(f"{s}_{k}" for s in ("prox", "dist") for k in range(1, spec.arm.model.segments_per_section + 1))]
    for name in names:
        a, b = grown.model.body(name).id, built.model.body(name).id
        assert grown.model.body_bvhnum[a] == built.model.body_bvhnum[b] == 1, name
        np.testing.assert_allclose(grown.model.bvh_aabb[grown.model.body_bvhadr[a]], built.model.bvh_aabb[built.model.body_bvhadr[b]], atol=1e-9, err_msg=name)
    assert built.model.bvh_aabb[built.model.body_bvhadr[built.model.body("prox_2").id], 5] == pytest.approx(0.7 / 4 / 2)


def _compiled(xml: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def test_a_stop_pressed_against_the_proximal_tape_carries_3_ei_delta_over_a_cubed() -> None:
    """Gravity off, cables slack, l1 = 0.6 m (4 segments of h = 0.15 m): a frictionless stop at a = 3 h = 0.45 m
    from the base moves in until it holds the tape delta = 15 mm off its straight line (the root moment,
    F a = 0.53 N m, stays below the tape's 0.70 N m capacity: at 20 mm the section folds).

    Closed form (Euler-Bernoulli cantilever, point load at a; what lies beyond a carries no load):
    F = 3 EI delta / a^3 = 1.178 N. The chain of midpoint hinges (stiffness EI / h at (k - 1/2) h) has the
    compliance sum (a - s_k)^2 h / EI = 8.75 h^3 / EI against a^3 / (3 EI) = 9 h^3 / EI there, so it is
    2.9 % stiffer (1.211 N at delta); the soft contact's penetration p (bounded at 0.5 mm) takes p / delta
    off the deflection. Tolerance 5 % on the closed form: the chain's 2.9 % plus the penetration's 3.3 %
    at its bound, less what they cancel. And 1 % on the chain's own figure at the measured deflection
    (settling of the damped bend modes, the contact point moving along the stop's round face), which a
    wrong contact force, a stop in the wrong place or a stiffness error would break.
    """
    phys = _arm_with_stop()
    m, d = phys.model, phys.data
    m.opt.gravity[:] = 0.0
    l1, l2 = 0.6, 0.1
    phys.set_configuration(l1, l2, 0.0)
    left, right = phys.cable_commands_m
    phys.command_cables(left + 0.05, right + 0.05)  # slack: the cables would resist the node's rotation
    h = l1 / phys.segments
    a, delta = 3 * h, 0.015
    base = d.xpos[m.body("arm_base").id].copy()
    r_base = d.xmat[m.body("arm_base").id].reshape(3, 3).copy()
    along, across = -r_base[:, 2], r_base[:, 0]  # the arm runs along base -z; it bends in the base x-z plane
    face = tape_section_depth_m(phys.spec) / 2.0
    mocap = m.body("stop").mocapid[0]

    def place(offset_m: float) -> None:  # offset of the tape's face the stop's surface sits at, towards -x
        d.mocap_pos[mocap] = base + a * along + (face + STOP_RADIUS_M - offset_m) * across

    steps_in, steps_hold = 1000, 4000
    for i in range(steps_in):  # from 10 mm clear to delta in 1 s
        place(-0.01 + (delta + 0.01) * (i + 1) / steps_in)
        phys.advance(1)
    forces, deflections = [], []
    probe = GroundTruthProbe(m, d)
    stop_geom = m.geom("stop").id
    for i in range(steps_hold):
        phys.advance(1)
        if i >= steps_hold - 500:
            forces.append(probe.tape_contact_force_n())
            # the tape's centre line at a: prox_3 body origin (hinge 3 at 2.5 h) plus its axis times 0.5 h
            b = m.body("prox_3").id
            p = d.xpos[b] - d.xmat[b].reshape(3, 3)[:, 2] * (a - 2.5 * h)
            deflections.append(-float((p - base) @ across))
    phys.check()
    pen = [-float(d.contact.dist[k]) for k in range(d.ncon) if stop_geom in d.contact.geom[k]]
    ei = pair_ei_nm2(phys.spec.tape)
    closed = 3.0 * ei * delta / a**3
    chain = delta / (h**3 / ei * sum((3 - (k - 0.5)) ** 2 for k in (1, 2, 3)))  # the chain's own figure
    force = float(np.mean(forces))
    print(f"contact force {force:.4f} N, closed form {closed:.4f} N ({force / closed - 1:+.2%}), chain {chain:.4f} N; "
          f"deflection {np.mean(deflections) * 1e3:.2f} mm, penetration {max(pen) * 1e3:.3f} mm")
    assert pen and max(pen) < 0.5e-3
    assert not phys.folded
    assert np.mean(deflections) == pytest.approx(delta, abs=0.5e-3)
    assert np.ptp(forces) < 0.01 * force  # settled
    assert force == pytest.approx(closed, rel=0.05)
    assert force == pytest.approx(chain * np.mean(deflections) / delta, rel=0.01)


def test_a_vehicle_on_its_back_rests_on_its_body_not_below_the_ground() -> None:
    """Upside down 0.25 m above the ground and let fall for 1.5 s: it comes to rest on its hull, rotor arms and
    rotors with its centre of mass at least the hull's half height above the ground, less 3 mm of contact
    penetration (with the legs alone colliding it sank 0.3 m below the ground)."""
    sim = CoSimulation("x500_tapearm")
    j = sim.model.joint("vehicle_root").qposadr[0]
    sim.data.qpos[j : j + 3] = (0.0, 0.0, 0.25)
    sim.data.qpos[j + 3 : j + 7] = (0.0, 1.0, 0.0, 0.0)  # half a turn about x
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    lowest = np.inf
    for _ in range(1500):
        mujoco.mj_step(sim.model, sim.data)
        lowest = min(lowest, float(sim.data.qpos[j + 2]))
    half_height = sim.vehicle_spec.body.frame.body_half_height_m
    print(f"lowest COM height {lowest:.4f} m, hull half height {half_height:.4f} m, at rest {sim.data.qpos[j + 2]:.4f} m")
    assert lowest > half_height - 0.003
    assert sim.ground_truth().vehicle_body_ground_contacts > 0
    assert np.abs(sim.data.qvel[:6]).max() < 0.05  # at rest


def test_the_tape_rule_resizes_the_segments_as_the_tape_runs_out() -> None:
    """Extended by the physics loop alone (no explicit sync), the segments' properties and collision boxes follow
    the length: within the tape rule's 1 mm of the measured lengths at every step, and the box of each
    distal segment spans l2 / N. Without it a deployed tape would collide as its stowed 1 cm segments."""
    from aerial_tapearm.sim.physics import SYNC_LENGTH_M

    phys = ArmPhysics.from_vehicle("test_stand")
    l1a, l2a, l1b, l2b = phys.l1_m, phys.l2_m, 0.5, 0.6
    n = 5000
    g = phys.model.geom("dist_2_tape").id
    for i in range(n):
        s = 0.5 - 0.5 * np.cos(np.pi * (i + 1) / n)
        l1, l2 = l1a + (l1b - l1a) * s, l2a + (l2b - l2a) * s
        phys.command_lengths(l1, l2)
        cl, cr = cable_lengths_exact(l1, l2, 0.0, phys.spec.geometry.cable_offset_m)
        phys.command_cables(float(cl) + 0.005, float(cr) + 0.005)  # the cables pay out with the tape
        phys.advance(1)
        lay = phys.layout
        assert abs(lay.l1_m - phys.l1_m) + abs(lay.l2_m - phys.l2_m) <= SYNC_LENGTH_M + 1e-3 * 0.5  # a step moves under 0.5 mm
    phys.check()
    assert phys.l1_m == pytest.approx(l1b, abs=2e-3) and phys.l2_m == pytest.approx(l2b, abs=2e-3)
    assert 2 * phys.model.geom_size[g, 2] == pytest.approx(phys.layout.l2_m / phys.segments)
    assert phys.layout.l2_m == pytest.approx(phys.l2_m, abs=SYNC_LENGTH_M)


def test_the_contact_checks_measure_their_window_and_refuse_what_is_not_a_side_contact() -> None:
    """tape_contact_statics: |mean F / mean F_statics - 1| over the step (0.05 for a 5 % stronger contact), failed with
    the reason when under 90 % of the step is a side contact or the mean force is below min_force_n; tape_folded_s:
    the time the driver's fold fault was on (0.3 s of 10 ms ticks)."""
    from aerial_tapearm.scenario.checks import CHECKS, RunRecord
    from aerial_tapearm.scenario.spec import CheckSpec

    t = np.arange(0.0, 3.0, 0.01)
    hold = (1.0, 2.0)
    statics = np.where((t >= 0.8) & (t <= 2.2), 1.0, np.nan)
    force = np.where(np.isfinite(statics), 1.05, 0.0)
    folded = (t >= 2.5) & (t < 2.8)
    channels = {"t_s": t, "tape_contact_force_n": force, "tape_contact_statics_n": statics, "tape_folded": folded,
                "tape_contact_station_m": np.full_like(t, 0.48), "tape_contact_deflection_m": np.full_like(t, -0.012)}
    rec = RunRecord(channels, {"hold": hold}, (0.0, 3.0))

    def check(kind: str, limit: float, **params: object) -> object:
        return CHECKS[kind](CheckSpec(0, kind, limit, params, kind)).evaluate(rec)

    ok = check("tape_contact_statics", 0.08, during="hold", min_force_n=0.5)
    assert ok.passed and ok.measured == pytest.approx(0.05) and "12.0 mm at 0.480 m" in ok.detail
    assert not check("tape_contact_statics", 0.04, during="hold", min_force_n=0.5).passed
    weak = check("tape_contact_statics", 0.08, during="hold", min_force_n=2.0)
    assert not weak.passed and "below the 2 N" in weak.detail
    channels["tape_contact_statics_n"] = np.where(t < 1.5, statics, np.nan)  # the contact lost half-way through the hold
    lost = check("tape_contact_statics", 0.08, during="hold", min_force_n=0.5)
    assert not lost.passed and "at least 90 %" in lost.detail
    folds = check("tape_folded_s", 0.0, phase="all", during=None)
    assert not folds.passed and folds.measured == pytest.approx(0.3) and "t = 2.50 s" in folds.detail
    assert check("tape_folded_s", 0.0, phase="all", during="hold").passed
