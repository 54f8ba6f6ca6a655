"""Cascaded quadrotor flight controller (PX4-like), pure numpy, with feedforward of the arm's mount wrench.

Loops, each at its own rate from ``[control]`` of the vehicle spec (periods are whole multiples of the
physics step, checked when the spec is loaded)::

    position P -> velocity PID -> acceleration setpoint             (position_rate_hz)
    -> thrust vector (+ mount force feedforward) + yaw -> attitude setpoint, collective
    -> attitude P on the quaternion error (roll/pitch first) -> body rate setpoint   (attitude_rate_hz)
    -> body rate PID -> angular acceleration -> torque (+ mount torque feedforward)
    -> mixer with saturation handling -> thrust per rotor             (rate_rate_hz)

Frames: world ENU-like, z up; body FLU; quaternions (w, x, y, z) map body to world. All vectors carry
their frame and unit in their names.

Feedforward (``feedforward=True``): the measured wrench the arm puts ON the vehicle at the mount
(:class:`MountWrench`, body frame) is low-passed and

- its torque about the vehicle's centre of mass, ``tau_mount + r_mount x F``, is cancelled in the rate
  loop's torque;
- its force is subtracted from the thrust-vector setpoint (in the world frame): the vertical part goes
  into the collective thrust, the horizontal part into the tilt.

With feedforward off, the controller instead uses ``nominal_carried_mass_kg`` (the arm's known static
weight) in its gravity compensation, as PX4 uses its hover-thrust estimate, and leaves the rest to the
integrators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aerial_tapearm.control.mixer import MixerResult, QuadMixer
from aerial_tapearm.control.rotation import (
    cross3,
    matrix_to_quat,
    quat_canonical,
    quat_conjugate,
    quat_from_two_vectors,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
)

E_Z = np.array([0.0, 0.0, 1.0])


def _vec3(x: ArrayLike) -> NDArray[np.float64]:
    """A float copy of a 3-vector (never a view: MuJoCo's sensor arrays change under it)."""
    return np.array(x, dtype=float).reshape(3)


@dataclass(frozen=True)
class VehicleState:
    """What the controller knows of the vehicle (from the estimator, or ground truth in simulation).

    Attributes:
        position_world_m: Position of the vehicle's centre of mass, world frame, m, shape (3,).
        velocity_world_m_s: Its velocity, world frame, m/s, shape (3,).
        quat_wxyz: Orientation, body to world, (w, x, y, z).
        rates_body_rad_s: Angular velocity, body frame (FLU), rad/s, shape (3,).
    """

    position_world_m: NDArray[np.float64]
    velocity_world_m_s: NDArray[np.float64]
    quat_wxyz: NDArray[np.float64]
    rates_body_rad_s: NDArray[np.float64]

    @classmethod
    def of(cls, position_world_m: ArrayLike, velocity_world_m_s: ArrayLike, quat_wxyz: ArrayLike, rates_body_rad_s: ArrayLike) -> "VehicleState":
        """Build one from array-likes (copies them as float arrays)."""
        return cls(_vec3(position_world_m), _vec3(velocity_world_m_s), quat_normalize(quat_wxyz), _vec3(rates_body_rad_s))


@dataclass(frozen=True)
class Setpoint:
    """Position setpoint with optional feedforwards.

    Attributes:
        position_world_m: Target position of the COM, world, m, shape (3,).
        yaw_rad: Target heading (body x about world +z), rad.
        velocity_world_m_s: Velocity feedforward, world, m/s.
        accel_world_m_s2: Acceleration feedforward, world, m/s^2.
    """

    position_world_m: NDArray[np.float64]
    yaw_rad: float = 0.0
    velocity_world_m_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_world_m_s2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def hold(cls, position_world_m: ArrayLike, yaw_rad: float = 0.0) -> "Setpoint":
        """Hold a position and heading."""
        return cls(_vec3(position_world_m), float(yaw_rad))


@dataclass(frozen=True)
class MountWrench:
    """The wrench the arm puts ON the vehicle at the mount point, body frame.

    Attributes:
        force_body_n: Force on the vehicle, body frame, N, shape (3,).
        torque_body_nm: Torque on the vehicle about the mount point, body frame, N m, shape (3,).
    """

    force_body_n: NDArray[np.float64]
    torque_body_nm: NDArray[np.float64]

    @classmethod
    def zero(cls) -> "MountWrench":
        """No wrench (no arm, or nothing measured)."""
        return cls(np.zeros(3), np.zeros(3))

    @classmethod
    def from_arm_sensors(cls, force_site_n: ArrayLike, torque_site_nm: ArrayLike, r_body_site: ArrayLike | None = None) -> "MountWrench":
        """From MuJoCo's ``force``/``torque`` sensors at the arm's ``mount`` site.

        Those give the wrench the parent (the vehicle) applies to the child (the arm base), in the site
        frame, torque about the site; the wrench on the vehicle is its negative.

        Args:
            force_site_n: Force sensor reading, site frame, N.
            torque_site_nm: Torque sensor reading, site frame, N m.
            r_body_site: Rotation body-from-site, shape (3, 3) (identity when the arm base is aligned
                with the body, as the quadrotor model mounts it).
        """
        r = np.eye(3) if r_body_site is None else np.asarray(r_body_site, dtype=float)
        return cls(-(r @ _vec3(force_site_n)), -(r @ _vec3(torque_site_nm)))

    def torque_about_com_body_nm(self, mount_position_body_m: ArrayLike) -> NDArray[np.float64]:
        """Torque of this wrench about the vehicle's centre of mass, body frame, N m: ``tau + r x F``."""
        return self.torque_body_nm + cross3(_vec3(mount_position_body_m), self.force_body_n)


@dataclass(frozen=True)
class ControlOutput:
    """The controller's output and its internals, for logging.

    Attributes:
        thrust_per_rotor_n: Thrust command of each rotor, N, shape (4,) (the rotor actuators' ``ctrl``).
        collective_thrust_n: Collective thrust asked of the mixer, N.
        torque_body_nm: Torque asked of the mixer, body frame, N m.
        accel_setpoint_world_m_s2: Output of the velocity loop, world, m/s^2.
        velocity_setpoint_world_m_s: Output of the position loop, world, m/s.
        attitude_setpoint_wxyz: Desired orientation (w, x, y, z).
        rates_setpoint_body_rad_s: Output of the attitude loop, body, rad/s.
        feedforward_torque_body_nm: Torque about the COM cancelled by feedforward, body, N m.
        mixer: The last allocation (saturation flags).
    """

    thrust_per_rotor_n: NDArray[np.float64]
    collective_thrust_n: float
    torque_body_nm: NDArray[np.float64]
    accel_setpoint_world_m_s2: NDArray[np.float64]
    velocity_setpoint_world_m_s: NDArray[np.float64]
    attitude_setpoint_wxyz: NDArray[np.float64]
    rates_setpoint_body_rad_s: NDArray[np.float64]
    feedforward_torque_body_nm: NDArray[np.float64]
    mixer: MixerResult


class FlightController:
    """Cascaded position/attitude/rate controller for a :class:`~aerial_tapearm.vehicle.quadrotor.QuadrotorSpec`.

    Call :meth:`update` every physics step (or at any whole multiple of the rate-loop period) with the
    simulation time; each loop runs when its period has elapsed and holds its output in between.

    Args:
        spec: The quadrotor spec (mass, inertia, rotors, mount, ``[control]`` gains and rates).
        feedforward: Use the mount wrench passed to :meth:`update` as feedforward.
        nominal_carried_mass_kg: Static mass hanging from the vehicle (arm, payload), kg, added to the
            gravity compensation when ``feedforward`` is False (with feedforward its weight is measured).
        inertia_kg_m2: Inertia the rate loop uses, diagonal (3,) or (3, 3), kg m^2 (default: the spec's).
    """

    def __init__(self, spec: object, *, feedforward: bool = True, nominal_carried_mass_kg: float = 0.0, inertia_kg_m2: ArrayLike | None = None) -> None:
        self.spec = spec
        self.feedforward = bool(feedforward)
        c = spec.control  # type: ignore[attr-defined]
        self._c = c
        self.gravity_m_s2 = float(spec.physics.gravity_m_s2)  # type: ignore[attr-defined]
        self.mass_kg = float(spec.body.mass_kg) + (0.0 if self.feedforward else float(nominal_carried_mass_kg))  # type: ignore[attr-defined]
        j = spec.body.inertia_diag_kg_m2 if inertia_kg_m2 is None else np.asarray(inertia_kg_m2, dtype=float)  # type: ignore[attr-defined]
        self.inertia_kg_m2 = np.diag(j) if np.ndim(j) == 1 else np.asarray(j, dtype=float)
        self.mount_position_body_m = spec.mount.position_body_m()  # type: ignore[attr-defined]
        self.mixer = QuadMixer.from_rotor_spec(spec.rotor)  # type: ignore[attr-defined]
        self.period_s = {"position": 1.0 / c.position_rate_hz, "attitude": 1.0 / c.attitude_rate_hz, "rate": 1.0 / c.rate_rate_hz}
        self._tol_s = 1e-9 + 1e-6 * min(self.period_s.values())
        self._kp_pos = np.array([c.position_p_xy_1_s, c.position_p_xy_1_s, c.position_p_z_1_s])
        self._kp_vel = np.array([c.velocity_p_xy_1_s, c.velocity_p_xy_1_s, c.velocity_p_z_1_s])
        self._ki_vel = np.array([c.velocity_i_xy_1_s2, c.velocity_i_xy_1_s2, c.velocity_i_z_1_s2])
        self._kd_vel = np.array([c.velocity_d_xy_unitless, c.velocity_d_xy_unitless, c.velocity_d_z_unitless])
        self._kp_att = np.array([c.attitude_p_rp_1_s, c.attitude_p_rp_1_s, c.attitude_p_yaw_1_s])
        self._yaw_weight = min(1.0, max(0.0, c.attitude_p_yaw_1_s / c.attitude_p_rp_1_s)) if c.attitude_p_rp_1_s > 0 else 1.0
        self._rate_max = np.radians([c.rate_max_rp_deg_s, c.rate_max_rp_deg_s, c.rate_max_yaw_deg_s])
        self._kp_rate = np.array([c.rate_p_rp_1_s, c.rate_p_rp_1_s, c.rate_p_yaw_1_s])
        self._ki_rate = np.array([c.rate_i_rp_1_s2, c.rate_i_rp_1_s2, c.rate_i_yaw_1_s2])
        self._kd_rate = np.array([c.rate_d_rp_unitless, c.rate_d_rp_unitless, 0.0])
        self._tan_tilt_max = math.tan(math.radians(c.tilt_max_deg))
        self.reset()

    def reset(self) -> None:
        """Clear integrators, filters and the loop schedule (the next :meth:`update` runs every loop)."""
        self._next = {k: -math.inf for k in self.period_s}
        self._vel_int = np.zeros(3)
        self._rate_int = np.zeros(3)
        self._prev_vel: NDArray[np.float64] | None = None
        self._prev_rates: NDArray[np.float64] | None = None
        self._accel_est = np.zeros(3)
        self._rate_dot_est = np.zeros(3)
        self._ff_force = np.zeros(3)
        self._ff_torque = np.zeros(3)
        self._ff_init = False
        self._vel_sp = np.zeros(3)
        self._acc_sp = np.zeros(3)
        self._att_sp = np.array([1.0, 0.0, 0.0, 0.0])
        self._collective = 0.0
        self._rates_sp = np.zeros(3)
        self._torque = np.zeros(3)
        self._ff_tau_com = np.zeros(3)
        self._mix = self.mixer.mix(0.0, np.zeros(3))

    # ---- the three loops -------------------------------------------------------------------------

    def _position_loop(self, s: VehicleState, sp: Setpoint, dt: float) -> None:
        c = self._c
        vel_sp = self._kp_pos * (sp.position_world_m - s.position_world_m) + sp.velocity_world_m_s
        h = math.hypot(vel_sp[0], vel_sp[1])
        if h > c.velocity_max_xy_m_s:
            vel_sp[:2] *= c.velocity_max_xy_m_s / h
        vel_sp[2] = min(max(vel_sp[2], -c.velocity_max_z_m_s), c.velocity_max_z_m_s)
        err = vel_sp - s.velocity_world_m_s
        # Derivative on the measurement (no kick on setpoint steps), low-passed at 5x the loop period.
        if self._prev_vel is not None:
            raw = (s.velocity_world_m_s - self._prev_vel) / dt
            self._accel_est += (1.0 - math.exp(-1.0 / 5.0)) * (raw - self._accel_est)
        self._prev_vel = s.velocity_world_m_s.copy()
        acc = self._kp_vel * err + self._vel_int - self._kd_vel * self._accel_est + sp.accel_world_m_s2
        h = math.hypot(acc[0], acc[1])
        sat_xy = h > c.accel_max_xy_m_s2
        if sat_xy:
            acc[:2] *= c.accel_max_xy_m_s2 / h
        # Integrate unless the output saturates (conditional integration, anti-windup).
        grow = self._ki_vel * err * dt
        if sat_xy:
            grow[:2] = 0.0
        if self._mix.collective_shift_n != 0.0 and np.sign(grow[2]) == np.sign(self._mix.collective_shift_n) * -1.0:
            grow[2] = 0.0
        self._vel_int += grow
        self._vel_int[:2] = np.clip(self._vel_int[:2], -c.accel_max_xy_m_s2, c.accel_max_xy_m_s2)
        self._vel_int[2] = min(max(self._vel_int[2], -self.gravity_m_s2), self.gravity_m_s2)
        self._vel_sp = vel_sp
        self._acc_sp = acc

    def _attitude_loop(self, s: VehicleState, sp: Setpoint) -> None:
        g = self.gravity_m_s2
        # Thrust vector the rotors must make, world frame.
        thrust_w = self.mass_kg * (self._acc_sp + g * E_Z)
        r = quat_to_matrix(s.quat_wxyz)
        if self.feedforward:
            thrust_w = thrust_w - r @ self._ff_force
        thrust_w[2] = max(thrust_w[2], 0.1 * self.mass_kg * g)
        h = math.hypot(thrust_w[0], thrust_w[1])
        if h > thrust_w[2] * self._tan_tilt_max:
            thrust_w[:2] *= thrust_w[2] * self._tan_tilt_max / h
        z_d = thrust_w / np.linalg.norm(thrust_w)
        x_c = np.array([math.cos(sp.yaw_rad), math.sin(sp.yaw_rad), 0.0])
        y_d = cross3(z_d, x_c)
        y_d /= np.linalg.norm(y_d)
        x_d = cross3(y_d, z_d)
        q_d = matrix_to_quat(np.column_stack([x_d, y_d, z_d]))
        self._att_sp = q_d
        # Collective: the thrust vector's component along the current body z axis.
        self._collective = max(0.0, float(thrust_w @ r[:, 2]))
        self._rates_sp = self._attitude_error_rates(s.quat_wxyz, q_d)

    def _attitude_error_rates(self, q: NDArray[np.float64], q_d: NDArray[np.float64]) -> NDArray[np.float64]:
        """PX4's attitude law: align the thrust axis first, then yaw with weight Kp_yaw / Kp_rp."""
        e_z = quat_to_matrix(q)[:, 2]
        e_z_d = quat_to_matrix(q_d)[:, 2]
        q_red = quat_from_two_vectors(e_z, e_z_d)
        if abs(q_red[1]) > 1.0 - 1e-5 or abs(q_red[2]) > 1.0 - 1e-5:
            q_red = q_d  # a half turn: take the full setpoint
        else:
            q_red = quat_multiply(q_red, q)
        q_mix = quat_canonical(quat_multiply(quat_conjugate(q_red), q_d))
        w = min(1.0, max(-1.0, q_mix[0]))
        z = min(1.0, max(-1.0, q_mix[3]))
        yw = self._yaw_weight
        q_d_mixed = quat_multiply(q_red, np.array([math.cos(yw * math.acos(w)), 0.0, 0.0, math.sin(yw * math.asin(z))]))
        q_e = quat_canonical(quat_multiply(quat_conjugate(q), q_d_mixed))
        rates = 2.0 * q_e[1:] * self._kp_att
        return np.clip(rates, -self._rate_max, self._rate_max)

    def _rate_loop(self, s: VehicleState, dt: float) -> None:
        c = self._c
        w = s.rates_body_rad_s
        err = self._rates_sp - w
        if self._prev_rates is not None:
            raw = (w - self._prev_rates) / dt
            self._rate_dot_est += (1.0 - math.exp(-1.0 / 3.0)) * (raw - self._rate_dot_est)
        self._prev_rates = w.copy()
        alpha = self._kp_rate * err + self._rate_int - self._kd_rate * self._rate_dot_est
        j = self.inertia_kg_m2
        torque = j @ alpha + cross3(w, j @ w)
        ff = np.zeros(3)
        if self.feedforward:
            ff = self._ff_torque + cross3(self.mount_position_body_m, self._ff_force)
            torque = torque - ff
        mix = self.mixer.mix(self._collective, torque)
        grow = self._ki_rate * err * dt
        if mix.roll_pitch_scale < 1.0:
            grow[:2] = 0.0
        if mix.yaw_scale < 1.0:
            grow[2] = 0.0
        self._rate_int = np.clip(self._rate_int + grow, -c.rate_integral_max_rad_s2, c.rate_integral_max_rad_s2)
        self._torque = torque
        self._ff_tau_com = ff
        self._mix = mix

    def _filter_feedforward(self, wrench: MountWrench, dt: float) -> None:
        if not self._ff_init:
            self._ff_force = wrench.force_body_n.astype(float).copy()
            self._ff_torque = wrench.torque_body_nm.astype(float).copy()
            self._ff_init = True
            return
        a = 1.0 - math.exp(-2.0 * math.pi * self._c.feedforward_cutoff_hz * dt)
        self._ff_force += a * (wrench.force_body_n - self._ff_force)
        self._ff_torque += a * (wrench.torque_body_nm - self._ff_torque)

    # ---- the public step -------------------------------------------------------------------------

    def _due(self, loop: str, t: float) -> bool:
        if t + self._tol_s >= self._next[loop]:
            period = self.period_s[loop]
            self._next[loop] = (math.floor((t + self._tol_s) / period) + 1) * period
            return True
        return False

    def update(self, state: VehicleState, setpoint: Setpoint, mount_wrench: MountWrench | None, t_s: float) -> ControlOutput:
        """Run the loops that are due at time ``t_s`` and return the rotor thrust commands.

        Args:
            state: The vehicle's state now.
            setpoint: Where it should be.
            mount_wrench: The measured wrench the arm puts on the vehicle (body frame), or ``None``
                (taken as zero). Ignored when ``feedforward`` is False.
            t_s: Simulation time, s (non-decreasing).

        Returns:
            The commands (``thrust_per_rotor_n``) and the loops' internals.
        """
        run_pos, run_att, run_rate = self._due("position", t_s), self._due("attitude", t_s), self._due("rate", t_s)
        if run_rate:
            self._filter_feedforward(mount_wrench if mount_wrench is not None else MountWrench.zero(), self.period_s["rate"])
        if run_pos:
            self._position_loop(state, setpoint, self.period_s["position"])
        if run_att:
            self._attitude_loop(state, setpoint)
        if run_rate:
            self._rate_loop(state, self.period_s["rate"])
        m = self._mix
        return ControlOutput(
            thrust_per_rotor_n=m.thrust_per_rotor_n.copy(),
            collective_thrust_n=self._collective,
            torque_body_nm=self._torque.copy(),
            accel_setpoint_world_m_s2=self._acc_sp.copy(),
            velocity_setpoint_world_m_s=self._vel_sp.copy(),
            attitude_setpoint_wxyz=self._att_sp.copy(),
            rates_setpoint_body_rad_s=self._rates_sp.copy(),
            feedforward_torque_body_nm=self._ff_tau_com.copy(),
            mixer=m,
        )

    def hover_thrust_per_rotor_n(self, carried_mass_kg: float = 0.0) -> float:
        """Thrust per rotor that holds the vehicle plus a carried mass in hover, N."""
        return (float(self.spec.body.mass_kg) + carried_mass_kg) * self.gravity_m_s2 / len(self.mixer.allocation[0])  # type: ignore[attr-defined]
