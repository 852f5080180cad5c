"""Position and velocity from noisy measurements: a constant-velocity Kalman filter (filterpy).

State (local NED): [north, east, down, v_north, v_east, v_down]. Between
measurements the velocity is constant up to white-noise acceleration of
spectral density `accel_sigma`**2 (the discrete Q of that model, per axis:
q * [[dt^3/3, dt^2/2], [dt^2/2, dt]]). Position measurements (GPS converted to
the local frame, LOCAL_POSITION_NED) and velocity measurements update it with
their own noise. Time is whatever clock the caller uses (seconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from filterpy.kalman import KalmanFilter

from sitl.model.arrays import FloatArray

Vec3 = tuple[float, float, float]
_H_POS = np.hstack([np.eye(3), np.zeros((3, 3))])
_H_VEL = np.hstack([np.zeros((3, 3)), np.eye(3)])
MAX_PREDICT_STEP_S = 1.0


def _sigmas(sigma: float | Sequence[float]) -> FloatArray:
    s = np.broadcast_to(np.asarray(sigma, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"measurement sigma must be finite and > 0, got {sigma}")
    return s


class PositionVelocityFilter:
    """Constant-velocity Kalman filter over local NED position and velocity."""

    def __init__(self, accel_sigma: float = 1.0, initial_velocity_sigma_m_s: float = 5.0) -> None:
        if not (math.isfinite(accel_sigma) and accel_sigma > 0):
            raise ValueError(f"accel_sigma must be finite and > 0, got {accel_sigma}")
        self.accel_sigma = accel_sigma
        self.initial_velocity_sigma_m_s = initial_velocity_sigma_m_s
        self.kf = KalmanFilter(dim_x=6, dim_z=3)
        self.time_s: float | None = None
        self.updates = 0
        self.rejected = 0

    @property
    def initialised(self) -> bool:
        return self.time_s is not None

    def _transition(self, dt: float) -> tuple[FloatArray, FloatArray]:
        f = np.eye(6)
        f[0:3, 3:6] = np.eye(3) * dt
        q = self.accel_sigma**2
        qb = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        qm = np.zeros((6, 6))
        for a in range(3):
            idx = np.ix_([a, a + 3], [a, a + 3])
            qm[idx] = qb
        return f, qm

    def predict_to(self, time_s: float) -> None:
        """Advance the state to time_s (no-op before the first measurement or for the past)."""
        if self.time_s is None or not math.isfinite(time_s) or time_s <= self.time_s:
            return
        remaining = time_s - self.time_s
        while remaining > 1e-12:
            dt = min(remaining, MAX_PREDICT_STEP_S)
            f, q = self._transition(dt)
            self.kf.predict(F=f, Q=q)
            remaining -= dt
        self.time_s = time_s

    def _initialise(self, t: float, pos: FloatArray, sig: FloatArray) -> None:
        self.kf.x = np.concatenate([pos, np.zeros(3)]).reshape(6, 1)
        self.kf.P = np.diag(
            np.concatenate([sig**2, np.full(3, self.initial_velocity_sigma_m_s**2)])
        )
        self.time_s = t

    def update_position(
        self, time_s: float, position_ned_m: Vec3, sigma_m: float | Sequence[float]
    ) -> bool:
        """Fuse a position measurement (sigma per axis or one for all); False if it was not
        usable."""
        z = np.asarray(position_ned_m, dtype=float)
        if z.shape != (3,) or not np.all(np.isfinite(z)) or not math.isfinite(time_s):
            self.rejected += 1
            return False
        sig = _sigmas(sigma_m)
        if self.time_s is None:
            self._initialise(time_s, z, sig)
            self.updates += 1
            return True
        self.predict_to(time_s)
        self.kf.update(z.reshape(3, 1), R=np.diag(sig**2), H=_H_POS)
        self.updates += 1
        return True

    def update_velocity(
        self, time_s: float, velocity_ned_m_s: Vec3, sigma_m_s: float | Sequence[float]
    ) -> bool:
        """Fuse a velocity measurement; ignored until a position initialised the filter."""
        z = np.asarray(velocity_ned_m_s, dtype=float)
        if self.time_s is None or z.shape != (3,) or not np.all(np.isfinite(z)):
            self.rejected += 1
            return False
        self.predict_to(time_s)
        self.kf.update(z.reshape(3, 1), R=np.diag(_sigmas(sigma_m_s) ** 2), H=_H_VEL)
        self.updates += 1
        return True

    def update_horizontal_velocity(
        self, time_s: float, velocity_ne_m_s: tuple[float, float], sigma_m_s: float
    ) -> bool:
        """Fuse a north/east velocity, e.g. a GPS fix's ground speed and course."""
        z = np.asarray(velocity_ne_m_s, dtype=float)
        if self.time_s is None or z.shape != (2,) or not np.all(np.isfinite(z)):
            self.rejected += 1
            return False
        if not (math.isfinite(sigma_m_s) and sigma_m_s > 0):
            raise ValueError(f"measurement sigma must be finite and > 0, got {sigma_m_s}")
        self.predict_to(time_s)
        self.kf.update(z.reshape(2, 1), R=np.eye(2) * sigma_m_s**2, H=_H_VEL[:2])
        self.updates += 1
        return True

    @property
    def position(self) -> Vec3 | None:
        if self.time_s is None:
            return None
        x = self.kf.x.ravel()
        return (float(x[0]), float(x[1]), float(x[2]))

    @property
    def velocity(self) -> Vec3 | None:
        if self.time_s is None:
            return None
        x = self.kf.x.ravel()
        return (float(x[3]), float(x[4]), float(x[5]))

    @property
    def position_sigma(self) -> Vec3 | None:
        if self.time_s is None:
            return None
        d = np.sqrt(np.diag(self.kf.P)[:3])
        return (float(d[0]), float(d[1]), float(d[2]))

    def position_at(self, time_s: float) -> Vec3 | None:
        """The position extrapolated to time_s (the state is not changed)."""
        if self.time_s is None:
            return None
        x = self.kf.x.ravel()
        dt = max(0.0, time_s - self.time_s)
        return (float(x[0] + x[3] * dt), float(x[1] + x[4] * dt), float(x[2] + x[5] * dt))
