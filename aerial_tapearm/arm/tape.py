"""Tape mechanics of the back-to-back pair: section properties, joint stiffness, moment laws, buckling, cable statics.

Conventions: one tape has thickness t, transverse radius R0, subtended angle alpha and width w = R0 * alpha.
"The pair" is the two tapes back to back. Rotations are in radians, moments in N m, forces in N.
References: the seed paper (flat-strip formula, measured moments); Wuest 1954, Rimrott 1970, and
Seffen & Pellegrino 1999 (fold moments); Timoshenko & Gere (column with self-weight; a load directed
through a fixed point, the cables' pull on the tape: docs/tape.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from aerial_tapearm.arm.spec import ArmSpec, TapeProperties

GRAVITY_M_S2 = 9.81
# Timoshenko & Gere, Theory of Elastic Stability, sec. 2.10: a cantilever column under a tip load P and
# its own weight q*L buckles approximately when P + 0.3 q L = pi^2 EI / (4 L^2); under its own weight
# alone when q L^3 / EI = 7.837.
SELF_WEIGHT_FACTOR = 0.3
SELF_WEIGHT_CRITICAL = 7.837


def subtended_angle_rad(tape: TapeProperties) -> float:
    """Subtended angle alpha = w / R0 of the curved cross-section, rad."""
    return tape.width_m / tape.transverse_radius_m


def second_moment_curved_m4(thickness_m: float, radius_m: float, alpha_rad: float) -> float:
    """Second moment of area of a circular-arc section bending in its plane of symmetry, m^4.

    I = t R0^3 [beta + sin(beta) cos(beta) - 2 sin^2(beta) / beta] + w t^3 / 12, with beta = alpha / 2,
    about the section's own centroid.
    """
    beta = alpha_rad / 2.0
    shell = thickness_m * radius_m**3 * (beta + math.sin(beta) * math.cos(beta) - 2.0 * math.sin(beta) ** 2 / beta)
    return shell + radius_m * alpha_rad * thickness_m**3 / 12.0


def plate_stiffness_nm(tape: TapeProperties) -> float:
    """Plate (flexural) stiffness D = E t^3 / (12 (1 - nu^2)), N m."""
    return tape.youngs_modulus_pa * tape.thickness_m**3 / (12.0 * (1.0 - tape.poisson_ratio**2))


def flat_strip_ei_nm2(tape: TapeProperties) -> float:
    """Bending stiffness of one tape pinched flat, E R0 alpha t^3 / 12 (the paper's Eq. 1), N m^2."""
    return tape.youngs_modulus_pa * tape.width_m * tape.thickness_m**3 / 12.0


def pair_ei_nm2(tape: TapeProperties) -> float:
    """Bending stiffness EI of the unpinched back-to-back pair (two curved sections), N m^2."""
    return 2.0 * tape.youngs_modulus_pa * second_moment_curved_m4(tape.thickness_m, tape.transverse_radius_m, subtended_angle_rad(tape))


def pair_linear_density_kg_m(tape: TapeProperties) -> float:
    """Mass per metre of extended tape, both tapes, kg/m."""
    return 2.0 * tape.density_kg_m3 * tape.width_m * tape.thickness_m


def pinched_joint_stiffness_nm_rad(tape: TapeProperties) -> float:
    """Rotational stiffness of the pinched joint, N m/rad.

    Both tapes are flat over the pinch length L_p; a rotation theta spread over it is a curvature
    theta / L_p, so k = 2 * E w t^3 / 12 / L_p.
    """
    return 2.0 * flat_strip_ei_nm2(tape) / tape.pinch_length_m


def fold_moment_opposite_nm(tape: TapeProperties) -> float:
    """Steady moment of one tape folded in opposite-sense bending, (1 + nu) D alpha, N m."""
    return (1.0 + tape.poisson_ratio) * plate_stiffness_nm(tape) * subtended_angle_rad(tape)


def fold_moment_equal_nm(tape: TapeProperties) -> float:
    """Steady moment of one tape folded in equal-sense bending, -(1 - nu) D alpha, N m (negative: it opposes)."""
    return -(1.0 - tape.poisson_ratio) * plate_stiffness_nm(tape) * subtended_angle_rad(tape)


def fold_moment_pair_nm(tape: TapeProperties) -> float:
    """Steady moment of the folded back-to-back pair (one tape in each sense), 2 D alpha, N m."""
    return fold_moment_opposite_nm(tape) - fold_moment_equal_nm(tape)


def moment_pinched_nm(tape: TapeProperties, rotation_rad: ArrayLike) -> NDArray[np.float64]:
    """Moment that holds the pinched pair at a rotation, N m (linear, odd in the rotation).

    Args:
        tape: Tape properties.
        rotation_rad: Rotation(s) of the joint, rad.
    """
    return pinched_joint_stiffness_nm_rad(tape) * np.asarray(rotation_rad, dtype=float)


def moment_unpinched_nm(tape: TapeProperties, rotation_rad: ArrayLike) -> NDArray[np.float64]:
    """Moment that holds the unpinched back-to-back pair at a rotation (rotation-controlled loading), N m.

    The pair rises steeply from the beam slope EI/span (span: the free length of the moment test),
    saturates towards its peak capacity, and past the snap angle the opposite-sense tape folds and the
    moment drops to the fold moment 2 D alpha. The back-to-back layout makes the law odd in the rotation
    (the same magnitude for +- rotations). M = M_peak tanh(k0 |r| / M_peak) before the snap.

    Args:
        tape: Tape properties (with the calibrated peak moment and snap angle).
        rotation_rad: Rotation(s), rad.
    """
    r = np.asarray(rotation_rad, dtype=float)
    k0 = pair_ei_nm2(tape) / tape.moment_test_span_m
    peak = tape.unpinched_peak_moment_nm
    mag = peak * np.tanh(k0 * np.abs(r) / peak)
    folded = np.abs(r) > math.radians(tape.unpinched_snap_angle_deg)
    mag = np.where(folded, fold_moment_pair_nm(tape), mag)
    return np.sign(r) * mag


@dataclass(frozen=True)
class FoldLaw:
    """The moment law of one bend hinge of an unpinched section, with its fold and its hysteresis.

    A hinge stands for a length ``span`` of tape: elastic, M = k r with k = EI / span, while the moment
    stays below the peak capacity; past it the opposite-sense tape snaps into a fold and the hinge carries
    the steady fold moment 2 D alpha, whatever its rotation, in the sense it folded. A folded hinge stays
    folded until it is unloaded: only once it has rotated back to where the elastic line meets the fold
    moment (r = M_fold / k) is it elastic again. This is :func:`moment_unpinched_nm` under load control:
    its plateau at the peak cannot hold a load above the peak, so the section runs on to the fold.

    Attributes:
        stiffness_nm_rad: Elastic stiffness k = EI / span, N m/rad.
        peak_moment_nm: The pair's unpinched capacity, N m: beyond it the hinge folds.
        fold_moment_nm: Steady moment of the folded pair, 2 D alpha, N m.
    """

    stiffness_nm_rad: float
    peak_moment_nm: float
    fold_moment_nm: float

    @property
    def snap_rotation_rad(self) -> float:
        """Rotation at which the elastic hinge reaches the peak moment, rad."""
        return self.peak_moment_nm / self.stiffness_nm_rad

    @property
    def recovery_rotation_rad(self) -> float:
        """Rotation below which a folded hinge is elastic again (the elastic moment equals the fold moment), rad."""
        return self.fold_moment_nm / self.stiffness_nm_rad

    def moment_nm(self, rotation_rad: ArrayLike, folded: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Moment of the hinge at a rotation, and whether it is folded after it (rotation-driven, quasi-static).

        Args:
            rotation_rad: Rotation(s), rad.
            folded: Whether each was folded before, bool.

        Returns:
            (moment_nm, folded): the moment resisting the rotation (same sign), N m; the new fold state.
        """
        r = np.asarray(rotation_rad, dtype=float)
        was = np.asarray(folded, dtype=bool)
        now = np.where(was, np.abs(r) >= self.recovery_rotation_rad, np.abs(r) > self.snap_rotation_rad)
        return np.where(now, np.sign(r) * self.fold_moment_nm, self.stiffness_nm_rad * r), now


def fold_law(tape: TapeProperties, span_m: float) -> FoldLaw:
    """The :class:`FoldLaw` of a hinge standing for ``span_m`` of the unpinched pair (EI / span, the spec's
    peak moment, 2 D alpha)."""
    return FoldLaw(pair_ei_nm2(tape) / span_m, tape.unpinched_peak_moment_nm, fold_moment_pair_nm(tape))


def self_weight_standout_m(tape: TapeProperties) -> float:
    """Longest horizontal cantilever of the pair under its own weight, m: q L^2 / 2 = M_peak."""
    q = pair_linear_density_kg_m(tape) * GRAVITY_M_S2
    return math.sqrt(2.0 * tape.unpinched_peak_moment_nm / q)


def buckling_load_n(ei_nm2: float, length_m: ArrayLike, weight_per_length_n_m: float = 0.0) -> NDArray[np.float64]:
    """Axial tip load at which a cantilever column buckles, N.

    P_cr = pi^2 EI / (4 L^2) - 0.3 q L, where q is the column's own weight per length acting along it
    towards the base (q > 0 for a column standing up, q < 0 for one hanging down, in tension).
    A negative result means the column buckles under its own weight.

    Args:
        ei_nm2: Bending stiffness, N m^2.
        length_m: Free length(s), m.
        weight_per_length_n_m: Axial component of the self-weight, N/m, compressive positive.
    """
    L = np.asarray(length_m, dtype=float)
    with np.errstate(divide="ignore"):
        euler = math.pi**2 * ei_nm2 / (4.0 * L**2)
    return euler - SELF_WEIGHT_FACTOR * weight_per_length_n_m * L


def self_weight_buckling_length_m(ei_nm2: float, weight_per_length_n_m: float) -> float:
    """Length at which an upright cantilever buckles under its own weight alone, (7.837 EI / q)^(1/3), m."""
    return (SELF_WEIGHT_CRITICAL * ei_nm2 / weight_per_length_n_m) ** (1.0 / 3.0)


# Gauss-Legendre nodes and weights on [0, 1] for the self-weight term of directed_buckling_load_n.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)
_GL_X = (_GL_X + 1.0) / 2.0
_GL_W = _GL_W / 2.0
# Steps in kL on which directed_buckling_load_n looks for the first root (which lies below 4.4934, the
# c -> 0 limit, for any pointing distance c > 0 and a tensile or no dead load), rad.
_KL_STEPS = 0.05 * np.arange(1, 190)


def _pointing_determinant(kl: float, length_m: float, ei_nm2: float, dead_tip_load_n: float, inv_c: float, base_weight: float) -> float:
    """Determinant of the uniform cantilever under a directed and a dead tip load, at kL (k^2 = N / EI).

    With e = 1 - P L / (N c) (N = P + P_d the net compression, P the directed load) and a base spring k_b:
    D = w_b [sin(kL) P / (N c) + e k cos(kL)] - (1 - w_b) (L / EI) N e sin(kL), w_b = k_b / (k_b + EI / L)
    (docs/tape.md). Clamped (w_b = 1), D = 0 is tan(kL) = k (L - c N / P).
    """
    k = kl / length_m
    n = ei_nm2 * k * k
    p = n - dead_tip_load_n
    e = 1.0 - p * length_m * inv_c / n
    sn, cs = math.sin(kl), math.cos(kl)
    clamped = sn * p * inv_c / n + e * k * cs
    return base_weight * clamped - (1.0 - base_weight) * (length_m / ei_nm2) * n * e * sn


def directed_buckling_load_n(
    ei_nm2: float,
    length_m: float,
    pointing_distance_m: float = math.inf,
    dead_tip_load_n: float = 0.0,
    weight_per_length_n_m: float = 0.0,
    base_stiffness_nm_rad: float = math.inf,
) -> float:
    """Critical directed tip load of a cantilever whose tip load points at a fixed point, N.

    The load P acts at the tip along the line from the tip to a point fixed in space on the column's axis,
    ``pointing_distance_m`` = c from the tip towards the base (c = L: the base; c = inf: a dead load). With a
    dead axial tip load P_d (compressive positive) the net compression is N = P + P_d; clamped, the
    column buckles when tan(kL) = k (L - c N / P), k^2 = N / EI (Timoshenko & Gere, Theory of Elastic
    Stability, 2nd ed., ch. 2, a load through a fixed point; derivation in docs/tape.md). Closed limits:
    c = L and P_d = 0 give P = pi^2 EI / L^2; c = inf gives P = pi^2 EI / (4 L^2) - P_d. On a base spring
    k_b (the pinch), pinned in the limit k_b -> 0: for c = L the tip stays on the axis in the mode and
    P = pi^2 EI / L^2 - P_d (a pinned-pinned column under the net compression).

    The column's own weight q per length (axial, compressive positive) is added to first order by the
    Rayleigh quotient of the buckling mode without it: dP = -q int (L - x) psi^2 dx / (int psi^2 dx - delta^2 / c),
    psi = w' (for a dead load this is Timoshenko's 0.3 q L; the error is of order (q L / P)^2).

    Args:
        ei_nm2: Bending stiffness, N m^2.
        length_m: Free length L, m (> 0).
        pointing_distance_m: Distance c of the fixed point from the tip along the axis towards the base, m
            (> 0; math.inf for a dead load).
        dead_tip_load_n: Dead axial tip load, N, compressive positive (a weight hanging from the tip of a
            column that hangs down is negative).
        weight_per_length_n_m: Axial component of the column's own weight, N/m, compressive positive.
        base_stiffness_nm_rad: Rotational stiffness of the base, N m/rad (math.inf: clamped; > 0).

    Returns:
        The directed load P at which the column buckles, N. 0 when the dead loads alone buckle it.
    """
    L = float(length_m)
    if not (L > 0.0 and ei_nm2 > 0.0 and pointing_distance_m > 0.0 and base_stiffness_nm_rad > 0.0):
        raise ValueError(
            f"need length_m, ei_nm2, pointing_distance_m, base_stiffness_nm_rad > 0; got {length_m!r}, {ei_nm2!r}, {pointing_distance_m!r}, {base_stiffness_nm_rad!r}"
        )
    inv_c = 0.0 if math.isinf(pointing_distance_m) else 1.0 / pointing_distance_m
    wb = 1.0 if math.isinf(base_stiffness_nm_rad) else base_stiffness_nm_rad / (base_stiffness_nm_rad + ei_nm2 / L)
    pd = float(dead_tip_load_n)
    if pd > 0.0 and pd >= directed_buckling_load_n(ei_nm2, L, math.inf, 0.0, 0.0, base_stiffness_nm_rad):
        return 0.0  # the dead load alone buckles it
    # Only N > max(0, P_d) is a compressed column with P >= 0 (a net tension does not buckle).
    kl_prev = max(L * math.sqrt(max(pd, 0.0) / ei_nm2), 1e-6)
    args = (L, ei_nm2, pd, inv_c, wb)
    d_prev = _pointing_determinant(kl_prev, *args)
    if pd > 0.0 and d_prev <= 0.0:
        return 0.0
    # the first sign change on a grid in kL (numpy, all at once), then brentq within it
    grid = kl_prev + _KL_STEPS
    grid = grid[grid < 3.0 * math.pi]
    k = grid / L
    n_ = ei_nm2 * k * k
    e = 1.0 - (n_ - pd) * L * inv_c / n_
    sn = np.sin(grid)
    det = wb * (sn * (n_ - pd) * inv_c / n_ + e * k * np.cos(grid)) - (1.0 - wb) * (L / ei_nm2) * n_ * e * sn
    change = np.flatnonzero((det > 0.0) != (d_prev > 0.0))
    if change.size == 0:
        raise ValueError(f"no buckling root below kL = 3 pi for L = {L} m, c = {pointing_distance_m} m, P_d = {pd} N")
    i = int(change[0])
    lo = kl_prev if i == 0 else float(grid[i - 1])
    kl = brentq(_pointing_determinant, lo, float(grid[i]), args=args, xtol=1e-12, rtol=1e-12)
    n = ei_nm2 * (kl / L) ** 2
    p = n - pd
    q = float(weight_per_length_n_m)
    if q != 0.0:
        p += _self_weight_correction_n(kl, L, ei_nm2, n, p, inv_c, wb, q)
    return max(p, 0.0)


def _self_weight_correction_n(kl: float, length_m: float, ei_nm2: float, n: float, p: float, inv_c: float, wb: float, q: float) -> float:
    """First-order change of the critical directed load by an axial self-weight q (Rayleigh quotient), N.

    The mode of the uniform column for a unit tip deflection: w = A cos(kx) + B sin(kx) + 1 + (H / N)(L - x),
    H = -P / c, A = -e; B from w(L) = 1 (A cos(kL) + B sin(kL) = 0) or, where sin(kL) is small, from the
    base condition (the determinant's second row).
    """
    k = kl / length_m
    e = 1.0 - p * length_m * inv_c / n
    h = -p * inv_c
    sn, cs = math.sin(kl), math.cos(kl)
    row_b = wb * k
    row_d = wb * p * inv_c / n - (1.0 - wb) * (length_m / ei_nm2) * n * e
    b = e * cs / sn if abs(sn) >= abs(row_b) * length_m else -row_d / row_b
    x = _GL_X * length_m
    w = _GL_W * length_m
    psi = e * k * np.sin(k * x) + b * k * np.cos(k * x) - h / n
    delta = float(w @ psi)
    return -q * float(w @ ((length_m - x) * psi**2)) / (float(w @ psi**2) - delta**2 * inv_c)


def distal_cable_length_m(l2_m: ArrayLike, theta_rad: ArrayLike, offset_m: float, side: int) -> NDArray[np.float64]:
    """Length of one cable between its guide on the node and its anchor on the tip, m.

    The guide sits at the pinch point, ``offset_m`` from the midline; the anchor at the tip, the same
    offset from the distal midline. ``side`` is +1 for the right cable (the one on the +x side, which
    shortens for theta > 0) and -1 for the left one.
    c = sqrt(l2^2 + 2 d^2 (1 - cos theta) - 2 side l2 d sin theta).
    """
    l2 = np.asarray(l2_m, dtype=float)
    th = np.asarray(theta_rad, dtype=float)
    d = offset_m
    return np.sqrt(l2**2 + 2.0 * d**2 * (1.0 - np.cos(th)) - 2.0 * side * l2 * d * np.sin(th))


def cable_moment_arm_m(l2_m: ArrayLike, theta_rad: ArrayLike, offset_m: float, side: int) -> NDArray[np.float64]:
    """Moment arm of a cable's tension about the pinch hinge, m: the torque towards +theta per newton.

    From virtual work, tau = -T dc/dtheta with c from :func:`distal_cable_length_m`:
    r = side (l2 d cos theta - side d^2 sin theta) / c. About d cos(theta) for d << l2.
    """
    l2 = np.asarray(l2_m, dtype=float)
    th = np.asarray(theta_rad, dtype=float)
    d = offset_m
    c = distal_cable_length_m(l2, th, d, side)
    return (side * l2 * d * np.cos(th) - d**2 * np.sin(th)) / c


@dataclass(frozen=True)
class BendStatics:
    """The static state of a bend held by one cable.

    Each section is a cantilever whose tip the cables pull towards fixed points (docs/tape.md): the
    distal tip towards the node's guides, the node towards the spool sites at the base. Its buckling
    load is the cables' pull at which it buckles, the weights it carries taken as they are
    (:func:`directed_buckling_load_n`).

    Attributes:
        tension_n: Tension in the pulling cable, N (the other cable slack).
        side: +1 right cable (bends towards +x), -1 left.
        restoring_moment_nm: Moment the cable must balance about the hinge: joint spring plus load, N m.
        distal_compression_n: Net axial compression at the distal tape's root: the cables' pull less the
            axial pull of the tip load and of the distal tape's weight, N.
        buckling_load_n: The cables' pull along the distal section at which it buckles, N.
        proximal_compression_n: Net axial compression at the proximal tape's root: both cables' tensions
            less the pull of what hangs below the node, N (0 when l1 was not given).
        proximal_buckling_load_n: The cables' pull along the proximal section at which it buckles, N
            (inf when l1 was not given).
        distal_cable_pull_n: The cables' pull on the distal tip along its axis (both cables), N.
        proximal_cable_pull_n: The cables' pull on the node along the proximal axis (both cables), N.
    """

    tension_n: float
    side: int
    restoring_moment_nm: float
    distal_compression_n: float
    buckling_load_n: float
    proximal_compression_n: float = 0.0
    proximal_buckling_load_n: float = math.inf
    distal_cable_pull_n: float = 0.0
    proximal_cable_pull_n: float = 0.0

    @property
    def buckles(self) -> bool:
        """True when the cables' pull on either tape section exceeds its buckling load."""
        return self.distal_cable_pull_n > self.buckling_load_n or self.proximal_cable_pull_n > self.proximal_buckling_load_n


def bend_statics(
    spec: ArmSpec,
    l2_m: float,
    theta_rad: float,
    tip_mass_kg: float | None = None,
    gravity_arm_m_s2: tuple[float, float] = (0.0, GRAVITY_M_S2),
    l1_m: float | None = None,
    other_cable_tension_n: float = 0.0,
) -> BendStatics:
    """Cable tension that holds a bend against the joint spring and the loads on the distal section.

    Moment balance about the pinch hinge: T r(theta) = k theta + M_load, with r from
    :func:`cable_moment_arm_m` and M_load the moment of the distal tape's weight (at l2 / 2) and the
    tip mass (at l2) that tends to straighten the joint. For the arm hanging down
    (gravity along +y of the arm plane) M_load = (m_tip l2 + rho l2^2 / 2) g sin(theta), and the
    tension reduces to the first-order T = (W l2 sin(theta) + k theta) / (d cos(theta)).

    Args:
        spec: The arm spec.
        l2_m: Distal section length, m.
        theta_rad: Bend angle, rad (sign picks the pulling cable).
        tip_mass_kg: Mass at the tip, kg (default: the tip mount alone).
        gravity_arm_m_s2: Gravity in the arm plane (x, y), m/s^2; (0, 9.81) hangs the arm down.
        l1_m: Proximal length, m; given, the proximal section's compression and buckling load are
            computed too.
        other_cable_tension_n: Tension kept on the slack cable (pretension), N; it pulls on both tape
            sections as well (it is not in the moment balance).

    Returns:
        The statics, including each section's compression, the cables' pull on it and its buckling
        load (the pull at which it buckles, :func:`directed_buckling_load_n`).
    """
    tape = spec.tape
    d = spec.geometry.cable_offset_m
    m_tip = spec.mass.tip_mount_kg if tip_mass_kg is None else tip_mass_kg
    rho = pair_linear_density_kg_m(tape)
    gx, gy = gravity_arm_m_s2
    ux, uy = math.sin(theta_rad), math.cos(theta_rad)
    # Torque about the hinge (z out of the plane, positive towards +theta, i.e. from +y towards +x, which
    # is clockwise in (x, y): tau = r_y F_x - r_x F_y for r along u).
    lever_weight = m_tip * l2_m + rho * l2_m**2 / 2.0
    tau_gravity = lever_weight * (uy * gx - ux * gy)
    k = pinched_joint_stiffness_nm_rad(tape)
    restoring = k * theta_rad - tau_gravity  # moment the cable must supply towards +theta
    side = 1 if restoring >= 0 else -1
    arm = float(cable_moment_arm_m(l2_m, theta_rad, d, side))
    tension = abs(restoring) / abs(arm)
    # The distal tape: both cables pull its tip towards their guides on the node, at (side d, 0) in the
    # arm plane, i.e. a distance c = l2 - side d sin(theta) from the tip along the distal axis; the tip
    # load and the tape's weight are dead loads along it (positive axial gravity pulls the tip outwards).
    ei = pair_ei_nm2(tape)
    pulls, inv_c = 0.0, 0.0
    for s_, t_ in ((side, tension), (-side, other_cable_tension_n)):
        if t_ <= 0.0:
            continue
        c_len = float(distal_cable_length_m(l2_m, theta_rad, d, s_))
        axial = l2_m - s_ * d * math.sin(theta_rad)  # the guide's distance from the tip along the distal axis
        p_ = t_ * axial / c_len
        pulls += p_
        inv_c += p_ / axial
    g_axial = gx * ux + gy * uy
    compression = pulls - (m_tip + rho * l2_m) * g_axial
    pointing = pulls / inv_c if inv_c > 0.0 else l2_m
    # Its base is the pinch, a weak spring k (the cables' pull passes its guides, so their moment about the
    # pinch does not change to first order): nearly pinned, which a tensile tip load makes matter.
    p_cr = directed_buckling_load_n(ei, l2_m, pointing, -m_tip * g_axial, -rho * g_axial, base_stiffness_nm_rad=k)
    if l1_m is None:
        return BendStatics(tension, side, abs(restoring), compression, p_cr, distal_cable_pull_n=pulls)
    # The proximal tape (along +y of the arm plane): what hangs below the node (node, distal tape, tip) is
    # a dead load at its tip; both cables pull the node towards the spool sites at the base (c = l1).
    # Taking the node and the distal section as one body, the cables' pull between node and tip is internal.
    below_kg = spec.mass.node_kg + rho * l2_m + m_tip
    prox_pull = tension + other_cable_tension_n
    prox_compression = prox_pull - below_kg * gy
    p_cr_prox = directed_buckling_load_n(ei, l1_m, l1_m, -below_kg * gy, -rho * gy)
    return BendStatics(tension, side, abs(restoring), compression, p_cr, prox_compression, p_cr_prox, pulls, prox_pull)


def side_contact_force_n(
    ei_nm2: float,
    station_m: float,
    deflection_m: float,
    hanging_weight_n: tuple[float, float] = (0.0, 0.0),
    hanging_com_m: tuple[float, float] = (0.0, 0.0),
) -> float:
    """Side force that holds a clamped tape deflected at one station, with what hangs beyond it, N.

    The tape (stiffness EI) is clamped at its root, x = 0, and a smooth contact at the station x = a holds its
    centre line a lateral distance ``deflection_m`` (delta) off its straight line. What lies beyond the
    contact (the rest of the tape, the node, the distal section, the tip and what it carries) is taken as one
    rigid body B hanging from the tape at a: its weight W = (W_x, W_w) (along the tape, towards the tip, and
    lateral, along +delta) acts at its centre of mass (x_B, w_B). With N = W_x the tension between root and
    contact, the beam-column equation (Timoshenko & Gere, *Theory of Elastic Stability*, sec. 1.11)

        EI w'' - N w = G (a - x) + W_w (x_B - a) - N w_B,    G = F + W_w,    w(0) = w'(0) = 0,  w(a) = delta

    gives G = (EI delta - H f2) / f1, H = W_w (x_B - a) - N w_B, with f1 = (a cosh ka - sinh(ka) / k) / k^2
    and f2 = (cosh ka - 1) / k^2, k^2 = N / EI (the same series in k^2 for a compressed tape, N < 0). With
    nothing hanging it is the cantilever's 3 EI delta / a^3. The tape's own weight between root and contact is
    left out (it adds a tension of at most its weight, 0.05 kg/m, against what hangs below).

    Args:
        ei_nm2: Bending stiffness of the tape, N m^2.
        station_m: Distance a of the contact from the root along the tape, m (> 0).
        deflection_m: The centre line's lateral offset at the contact, m (signed, along w).
        hanging_weight_n: (W_x, W_w): the weight of what lies beyond the contact, along the tape (towards the
            tip) and along w, N.
        hanging_com_m: (x_B, w_B): its centre of mass from the root, along the tape and along w, m.

    Returns:
        The contact's force F along w, N (of the sign of the deflection when nothing hangs).

    Raises:
        ValueError: ``station_m`` or ``ei_nm2`` is not positive.
    """
    a = float(station_m)
    if not a > 0.0 or not ei_nm2 > 0.0:
        raise ValueError(f"station_m = {station_m!r} and ei_nm2 = {ei_nm2!r} must be positive")
    wx, ww = (float(v) for v in hanging_weight_n)
    xb, wb = (float(v) for v in hanging_com_m)
    u = wx / ei_nm2  # k^2, negative in compression: the series below are entire in it
    f1 = f2 = 0.0
    term = a * a / 2.0  # u^(n-1) a^(2n) / (2n)!
    for n in range(1, 40):
        if n > 1:
            term *= u * a * a / ((2 * n - 1) * (2 * n))
        t2 = term
        t1 = term * a * (1.0 - 1.0 / (2 * n + 1))  # u^(n-1) a^(2n+1) (1/(2n)! - 1/(2n+1)!)
        f1 += t1
        f2 += t2
        if abs(t1) < 1e-17 * abs(f1):
            break
    h = ww * (xb - a) - wx * wb
    return (ei_nm2 * float(deflection_m) - h * f2) / f1 - ww


def tape_summary(spec: ArmSpec) -> dict[str, float]:
    """Derived tape quantities of a spec, with units in the keys (for the CLI and the docs)."""
    tape = spec.tape
    return {
        "subtended_angle_rad": subtended_angle_rad(tape),
        "plate_stiffness_nm": plate_stiffness_nm(tape),
        "flat_strip_ei_nm2": flat_strip_ei_nm2(tape),
        "pair_ei_nm2": pair_ei_nm2(tape),
        "pair_linear_density_kg_m": pair_linear_density_kg_m(tape),
        "pinched_joint_stiffness_nm_rad": pinched_joint_stiffness_nm_rad(tape),
        "fold_moment_opposite_nm": fold_moment_opposite_nm(tape),
        "fold_moment_equal_nm": fold_moment_equal_nm(tape),
        "fold_moment_pair_nm": fold_moment_pair_nm(tape),
        "unpinched_peak_moment_nm": tape.unpinched_peak_moment_nm,
        "self_weight_standout_m": self_weight_standout_m(tape),
    }
