"""Wind: a constant mean wind plus Dryden turbulence (seeded, deterministic), and the body drag it causes.

Turbulence follows the Dryden spectra of MIL-F-8785C, in the wind-aligned frame (u along the mean wind's
horizontal direction, or world +x in calm air; v to its left; w up)::

    H_u(s) ~ 1 / (1 + T_u s)                        T = L / V   (L length scale m, V airspeed m/s)
    H_v(s), H_w(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2

each driven by unit white noise and scaled so that the stationary standard deviation of every component
is exactly its ``sigma``. The filters are discretized exactly (zero-order hold of the noise is not
assumed: the process and its noise covariance come from the matrix exponential, Van Loan), and the
initial state is drawn from the stationary distribution, so the statistics hold from the first sample.

Drag on the vehicle: ``F = -(c1 * v_rel + c2 * |v_rel| * v_rel)`` with ``v_rel = v_vehicle - v_air``,
coefficients from the spec's ``[drag]`` section. Pure numpy and scipy; no MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FT_M = 0.3048


def _first_order(t: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    return np.array([[-1.0 / t]]), np.array([[1.0 / t]]), np.array([[1.0]])


def _second_order(t: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    a = np.array([[0.0, 1.0], [-1.0 / t**2, -2.0 / t]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[1.0 / t**2, math.sqrt(3.0) / t]])
    return a, b, c


def _psd_sqrt(q: NDArray[np.float64]) -> NDArray[np.float64]:
    w, v = np.linalg.eigh((q + q.T) / 2.0)
    return v * np.sqrt(np.clip(w, 0.0, None))


class DrydenGust:
    """Dryden turbulence velocity, three components, sampled every ``dt_s``.

    Args:
        sigma_m_s: Standard deviation of (u, v, w), m/s (a scalar applies to all three).
        length_scale_m: Length scales (L_u, L_v, L_w), m (a scalar applies to all three).
        airspeed_m_s: Speed at which the turbulence is swept past the vehicle (frozen turbulence), m/s;
            for a hovering vehicle use the mean wind speed (at least about 1 m/s).
        dt_s: Sample period, s.
        seed: Seed of the numpy ``Generator``; the same seed gives the same sequence.
    """

    def __init__(self, sigma_m_s: ArrayLike, length_scale_m: ArrayLike, airspeed_m_s: float, dt_s: float, seed: int | None = 0) -> None:
        self.sigma_m_s = np.broadcast_to(np.asarray(sigma_m_s, dtype=float), (3,)).copy()
        self.length_scale_m = np.broadcast_to(np.asarray(length_scale_m, dtype=float), (3,)).copy()
        if np.any(self.sigma_m_s < 0.0):
            raise ValueError(f"sigma_m_s must be >= 0, got {self.sigma_m_s}")
        if np.any(self.length_scale_m <= 0.0) or not airspeed_m_s > 0.0 or not dt_s > 0.0:
            raise ValueError("length_scale_m, airspeed_m_s and dt_s must be > 0")
        self.airspeed_m_s = float(airspeed_m_s)
        self.dt_s = float(dt_s)
        blocks = [_first_order(self.length_scale_m[0] / airspeed_m_s)] + [_second_order(L / airspeed_m_s) for L in self.length_scale_m[1:]]
        n = sum(b[0].shape[0] for b in blocks)
        a = np.zeros((n, n))
        b = np.zeros((n, 3))
        c = np.zeros((3, n))
        k = 0
        for i, (ai, bi, ci) in enumerate(blocks):
            m = ai.shape[0]
            a[k : k + m, k : k + m] = ai
            b[k : k + m, i : i + 1] = bi
            c[i : i + 1, k : k + m] = ci
            k += m
        import scipy.linalg  # here, not at import: only a world with gusts needs it (built before the first tick)

        p_stat = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
        unit_std = np.sqrt(np.diag(c @ p_stat @ c.T))
        self._c = c * (self.sigma_m_s / unit_std)[:, None]
        # Exact discretization (Van Loan): x[k+1] = Phi x[k] + noise, noise ~ N(0, Qd).
        vl = np.zeros((2 * n, 2 * n))
        vl[:n, :n] = -a
        vl[:n, n:] = b @ b.T
        vl[n:, n:] = a.T
        e = scipy.linalg.expm(vl * self.dt_s)
        self._phi = e[n:, n:].T
        self._qd_sqrt = _psd_sqrt(self._phi @ e[:n, n:])
        self._rng = np.random.default_rng(seed)
        self._x = _psd_sqrt(p_stat) @ self._rng.standard_normal(n)

    def step(self) -> NDArray[np.float64]:
        """Advance one sample period; the gust velocity (u, v, w) in the wind frame, m/s, shape (3,)."""
        self._x = self._phi @ self._x + self._qd_sqrt @ self._rng.standard_normal(self._x.shape[0])
        return self._c @ self._x

    def sample(self, n: int) -> NDArray[np.float64]:
        """The next ``n`` samples, m/s, shape (n, 3)."""
        return np.array([self.step() for _ in range(n)])

    @classmethod
    def low_altitude(cls, height_m: float, wind_speed_6m_m_s: float, airspeed_m_s: float, dt_s: float, seed: int | None = 0) -> DrydenGust:
        """MIL-F-8785C low-altitude turbulence (below 1000 ft) from the mean wind speed at 20 ft (6.1 m).

        sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, L_w = h,
        L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (h in ft, clamped to [10, 1000] ft).

        Args:
            height_m: Height above ground, m.
            wind_speed_6m_m_s: Mean wind speed at 6.1 m (20 ft), m/s (light turbulence: 7.7 m/s).
            airspeed_m_s, dt_s, seed: As for the constructor.
        """
        h_ft = min(max(height_m / FT_M, 10.0), 1000.0)
        f = 0.177 + 0.000823 * h_ft
        sigma_w = 0.1 * wind_speed_6m_m_s
        sigma_uv = sigma_w / f**0.4
        l_w = h_ft * FT_M
        l_uv = h_ft / f**1.2 * FT_M
        return cls([sigma_uv, sigma_uv, sigma_w], [l_uv, l_uv, l_w], airspeed_m_s, dt_s, seed)


class Wind:
    """Air velocity in the world frame: a constant mean wind plus optional Dryden gusts.

    Args:
        mean_world_m_s: Mean wind velocity (the velocity of the air, not its origin), world, m/s.
        gust: Turbulence added on top, in the wind frame (u along the mean wind's horizontal direction).
    """

    def __init__(self, mean_world_m_s: ArrayLike = (0.0, 0.0, 0.0), gust: DrydenGust | None = None) -> None:
        self.mean_world_m_s = np.asarray(mean_world_m_s, dtype=float).reshape(3)
        self.gust = gust
        h = self.mean_world_m_s[:2]
        u = np.array([*h, 0.0]) / np.linalg.norm(h) if np.linalg.norm(h) > 1e-9 else np.array([1.0, 0.0, 0.0])
        self.r_world_wind = np.column_stack([u, np.cross([0.0, 0.0, 1.0], u), [0.0, 0.0, 1.0]])
        self._air = self.mean_world_m_s.copy()

    @property
    def dt_s(self) -> float | None:
        """The gust model's sample period, s (``None`` without gusts)."""
        return None if self.gust is None else self.gust.dt_s

    def step(self) -> NDArray[np.float64]:
        """Advance the gusts by one sample period; the air velocity, world, m/s, shape (3,)."""
        self._air = self.mean_world_m_s + (self.r_world_wind @ self.gust.step() if self.gust is not None else 0.0)
        return self._air.copy()

    @property
    def air_velocity_world_m_s(self) -> NDArray[np.float64]:
        """The current air velocity, world, m/s (the last :meth:`step`, or the mean before the first)."""
        return self._air.copy()


def drag_force_world_n(drag: object, velocity_world_m_s: ArrayLike, air_velocity_world_m_s: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """Body drag from the air-relative velocity, world frame, N.

    Args:
        drag: A :class:`~aerial_tapearm.vehicle.quadrotor.DragSpec` (``linear_n_s_m``, ``quadratic_n_s2_m2``).
        velocity_world_m_s: Vehicle velocity, world, m/s.
        air_velocity_world_m_s: Air velocity (wind plus gusts), world, m/s.

    Returns:
        The force on the vehicle, applied at its centre of mass, shape (3,).
    """
    # plain floats: this runs at the flight controller's rate loop in the co-simulation
    vx, vy, vz = (float(a) - float(b) for a, b in zip(velocity_world_m_s, air_velocity_world_m_s))  # type: ignore[call-overload]
    k = -(drag.linear_n_s_m + drag.quadratic_n_s2_m2 * math.sqrt(vx * vx + vy * vy + vz * vz))  # type: ignore[attr-defined]
    return np.array((k * vx, k * vy, k * vz))
