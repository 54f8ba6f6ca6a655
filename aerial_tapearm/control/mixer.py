"""Control allocation of a quadrotor: collective thrust and body torques to per-rotor thrust, with saturation handling.

Order of priority when the rotors saturate (PX4's mixer without air mode, with the collective allowed to
move to keep attitude):

1. roll/pitch: the differential thrust that makes the commanded roll and pitch torques is kept; if it
   alone spans more than the rotors' range, it is scaled down (direction kept) to fit;
2. collective: shifted (equally on all rotors) as little as possible to bring every rotor into
   [0, max_thrust_n]; the thrust is what gives way first;
3. yaw: added last, scaled down to what still fits without moving the collective.

Pure Python (numpy for the set-up and the result, plain floats in the per-call allocation :meth:`QuadMixer.mix_floats`);
the rotor geometry comes from :class:`~aerial_tapearm.vehicle.quadrotor.RotorSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class MixerResult:
    """The outcome of one allocation.

    Attributes:
        thrust_per_rotor_n: Commanded thrust of each rotor, N, shape (4,), within [0, max].
        collective_thrust_n: Total thrust the rotors make, N.
        torque_body_nm: Torque they make about the COM, body frame, N m, shape (3,).
        roll_pitch_scale: Fraction of the commanded roll/pitch torque kept (1 when unsaturated).
        yaw_scale: Fraction of the commanded yaw torque kept.
        collective_shift_n: Change of total thrust made to keep roll/pitch, N (0 when unsaturated).
    """

    thrust_per_rotor_n: NDArray[np.float64]
    collective_thrust_n: float
    torque_body_nm: NDArray[np.float64]
    roll_pitch_scale: float
    yaw_scale: float
    collective_shift_n: float

    @property
    def saturated(self) -> bool:
        """Whether any part of the demand was not met."""
        return self.roll_pitch_scale < 1.0 or self.yaw_scale < 1.0 or self.collective_shift_n != 0.0


class QuadMixer:
    """Allocation for rotors with vertical thrust at known positions.

    Args:
        positions_body_m: Rotor centres in the body frame (FLU, origin at the COM), m, shape (n, 3).
        yaw_signs: Yaw reaction about body +z per unit thrust sign of each rotor, shape (n,).
        yaw_moment_coefficient_m: Yaw moment per unit thrust, m (Q = c_m * T).
        max_thrust_n: Thrust limit of each rotor, N.
    """

    def __init__(self, positions_body_m: ArrayLike, yaw_signs: ArrayLike, yaw_moment_coefficient_m: float, max_thrust_n: float) -> None:
        p = np.asarray(positions_body_m, dtype=float)
        s = np.asarray(yaw_signs, dtype=float)
        # Rows: total thrust, torque x, torque y, torque z, per unit rotor thrust.
        self.allocation = np.vstack([np.ones(len(p)), p[:, 1], -p[:, 0], s * yaw_moment_coefficient_m])
        self.mixing = np.linalg.pinv(self.allocation)
        self.max_thrust_n = float(max_thrust_n)
        # Direction that changes only the collective (equal thrust change that makes no torque).
        self._collective_dir = self.mixing[:, 0] / np.max(np.abs(self.mixing[:, 0]))
        # The same numbers as plain floats, for :meth:`mix_floats` (numpy's per-call overhead dominates
        # on 4-vectors): per rotor (mixing column 0, 1, 2, 3, collective direction).
        self._rows = tuple(zip(*(self.mixing[:, k].tolist() for k in range(4)), self._collective_dir.tolist()))
        self._dir_sum = float(np.sum(self._collective_dir))

    @classmethod
    def from_rotor_spec(cls, rotor: object) -> "QuadMixer":
        """A mixer for a :class:`~aerial_tapearm.vehicle.quadrotor.RotorSpec`."""
        return cls(rotor.positions_body_m(), rotor.yaw_signs(), rotor.yaw_moment_coefficient_m, rotor.max_thrust_n)  # type: ignore[attr-defined]

    def wrench(self, thrust_per_rotor_n: ArrayLike) -> NDArray[np.float64]:
        """(total thrust N, torque x, y, z N m) made by the given rotor thrusts, shape (4,)."""
        return self.allocation @ np.asarray(thrust_per_rotor_n, dtype=float)

    def mix(self, collective_thrust_n: float, torque_body_nm: ArrayLike) -> MixerResult:
        """Allocate a collective thrust and body torque to the rotors.

        Args:
            collective_thrust_n: Desired total thrust, N.
            torque_body_nm: Desired torque about the COM, body frame, N m, shape (3,).

        Returns:
            The rotor thrusts and what they achieve.
        """
        tx, ty, tz = np.asarray(torque_body_nm, dtype=float).reshape(3).tolist()
        return self.result(*self.mix_floats(float(collective_thrust_n), tx, ty, tz))

    def result(self, thrust_per_rotor_n: tuple[float, ...], roll_pitch_scale: float, yaw_scale: float, collective_shift_n: float) -> MixerResult:
        """The :class:`MixerResult` of an allocation made by :meth:`mix_floats` (the wrench achieved included)."""
        f = np.array(thrust_per_rotor_n)
        w = self.wrench(f)
        return MixerResult(
            thrust_per_rotor_n=f,
            collective_thrust_n=float(w[0]),
            torque_body_nm=w[1:].copy(),
            roll_pitch_scale=roll_pitch_scale,
            yaw_scale=yaw_scale,
            collective_shift_n=collective_shift_n,
        )

    def mix_floats(self, collective_thrust_n: float, tx: float, ty: float, tz: float) -> tuple[tuple[float, ...], float, float, float]:
        """:meth:`mix` on plain floats, without building the result (the controller's hot path).

        Args:
            collective_thrust_n: Desired total thrust, N.
            tx, ty, tz: Desired torque about the COM, body frame, N m.

        Returns:
            (thrust per rotor N, roll/pitch scale, yaw scale, collective shift N), as in :class:`MixerResult`.
        """
        fmax = self.max_thrust_n
        rows = self._rows
        # f_rp = mixing[:, 1] tau_x + mixing[:, 2] tau_y, and its spread along the collective direction d.
        f_rp = [m1 * tx + m2 * ty for _, m1, m2, _, _ in rows]
        # 1. Roll/pitch alone must fit in the range of the rotors.
        rp_scale = 1.0
        r = [fi / row[4] for fi, row in zip(f_rp, rows)]
        spread = max(r) - min(r)
        if spread > fmax:
            rp_scale = fmax / spread
            f_rp = [fi * rp_scale for fi in f_rp]
        # 2. Shift the collective (along d) the least that brings every rotor into [0, fmax].
        f = [fi + row[0] * collective_thrust_n for fi, row in zip(f_rp, rows)]
        lo = max([-fi / row[4] for fi, row in zip(f, rows)])  # smallest shift keeping f >= 0
        hi = min([(fmax - fi) / row[4] for fi, row in zip(f, rows)])  # largest shift keeping f <= fmax
        shift = min(max(0.0, lo), hi) if lo <= hi else lo
        # 3. Yaw: the largest fraction in [0, 1] that fits without moving the collective.
        yaw_scale = 1.0
        out = []
        for fi, row in zip(f, rows):
            fi = fi + shift * row[4]
            yi = row[3] * tz
            if yi > 0.0 and fi + yi > fmax:
                yaw_scale = min(yaw_scale, max(0.0, (fmax - fi) / yi))
            elif yi < 0.0 and fi + yi < 0.0:
                yaw_scale = min(yaw_scale, max(0.0, -fi / yi))
            out.append((fi, yi))
        thrust = tuple([min(max(fi + yaw_scale * yi, 0.0), fmax) for fi, yi in out])
        return thrust, rp_scale, yaw_scale, (shift * self._dir_sum if abs(shift) > 1e-12 else 0.0)
