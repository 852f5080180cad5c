"""Kinematic multirotor with velocity and acceleration limits (docs/model.md section 3).

All functions work on arrays with any leading shape (..., 3) in the local NED
frame (x north, y east, z down). The SITL calls `integrate` at physics_hz; the
learning envs call it `train_substeps` times per frame. Same code, two rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from scenarios.schema import Limits, Propulsion
from sitl.model.arrays import FloatArray


@dataclass(frozen=True)
class VehicleLimits:
    v_min_m_s: float = 0.0
    v_max_m_s: float = 25.0
    v_up_max_m_s: float = 3.0
    v_down_max_m_s: float = 1.5
    a_max_m_s2: float = 5.0
    tau_v_s: float = 0.3
    kp_pos_per_s: float = 1.0

    @classmethod
    def from_config(cls, lim: Limits) -> VehicleLimits:
        return cls(
            v_min_m_s=lim.v_min_m_s,
            v_max_m_s=lim.v_max_m_s,
            v_up_max_m_s=lim.v_up_max_m_s,
            v_down_max_m_s=lim.v_down_max_m_s,
            a_max_m_s2=lim.a_max_m_s2,
            tau_v_s=lim.tau_v_s,
            kp_pos_per_s=lim.kp_pos_per_s,
        )


def clip_velocity(v_cmd: ArrayLike, lim: VehicleLimits) -> FloatArray:
    """Clip horizontal speed to [v_min, v_max] (direction kept) and vertical to the climb limits.

    A zero horizontal command stays zero: v_min only applies to a vehicle that is moving.
    """
    v = np.array(v_cmd, dtype=np.float64, copy=True)
    h = np.hypot(v[..., 0], v[..., 1])
    target = np.minimum(np.maximum(h, lim.v_min_m_s), lim.v_max_m_s)  # np.clip: slower
    scale = np.where(h > 1e-12, target / np.maximum(h, 1e-12), 0.0)
    v[..., 0] *= scale
    v[..., 1] *= scale
    v[..., 2] = np.minimum(np.maximum(v[..., 2], -lim.v_up_max_m_s), lim.v_down_max_m_s)
    return v


def position_command(
    pos: ArrayLike, target: ArrayLike, lim: VehicleLimits, feed_forward: ArrayLike | None = None
) -> FloatArray:
    """Velocity command for a position setpoint: Kp (p_sp - p) (+ feed-forward velocity)."""
    v = lim.kp_pos_per_s * (np.asarray(target, float) - np.asarray(pos, float))
    if feed_forward is not None:
        v = v + np.asarray(feed_forward, float)
    return v


def integrate(
    pos: ArrayLike,
    vel: ArrayLike,
    v_cmd: ArrayLike,
    dt_s: float,
    lim: VehicleLimits,
    wind_sigma: float = 0.0,
    noise: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """One integration step of length dt_s.

    The velocity follows the clipped command as a first-order lag (time constant
    tau_v, exact discretisation), with the change limited to a_max dt; the
    position advances by the mean velocity over the step plus sigma sqrt(dt) N(0, I)
    (`noise` holds the standard normals, shape (..., 3)).
    """
    p = np.asarray(pos, dtype=np.float64)
    v = np.asarray(vel, dtype=np.float64)
    target = clip_velocity(v_cmd, lim)
    dv = (target - v) * (1.0 - np.exp(-dt_s / lim.tau_v_s))
    norm = np.sqrt(np.sum(dv * dv, axis=-1, keepdims=True))
    cap = lim.a_max_m_s2 * dt_s
    dv = dv * np.minimum(1.0, cap / np.maximum(norm, 1e-12))
    v_new = v + dv
    p_new = p + 0.5 * (v + v_new) * dt_s
    if wind_sigma > 0.0 and noise is not None:
        p_new = p_new + wind_sigma * np.sqrt(dt_s) * np.asarray(noise, dtype=np.float64)
    return p_new, v_new


Vec3 = tuple[float, float, float]


def integrate_one(
    pos: Vec3,
    vel: Vec3,
    v_cmd: Vec3,
    dt_s: float,
    lim: VehicleLimits,
    wind_sigma: float = 0.0,
    noise: Vec3 | None = None,
) -> tuple[Vec3, Vec3]:
    """`integrate` for one vehicle in plain floats: the same equations without numpy's
    per-call overhead, for the SITL's small fleets at high speed-ups (tested equal to
    `integrate`)."""
    cn, ce, cd = v_cmd
    h = math.hypot(cn, ce)
    if h > 1e-12:
        f = min(max(h, lim.v_min_m_s), lim.v_max_m_s) / h
        tn, te = cn * f, ce * f
    else:
        tn = te = 0.0
    td = min(max(cd, -lim.v_up_max_m_s), lim.v_down_max_m_s)
    lag = 1.0 - math.exp(-dt_s / lim.tau_v_s)
    vn, ve, vd = vel
    dn, de, dd = (tn - vn) * lag, (te - ve) * lag, (td - vd) * lag
    norm = math.sqrt(dn * dn + de * de + dd * dd)
    k = min(1.0, lim.a_max_m_s2 * dt_s / max(norm, 1e-12))
    wn, we, wd = vn + dn * k, ve + de * k, vd + dd * k
    pn = pos[0] + 0.5 * (vn + wn) * dt_s
    pe = pos[1] + 0.5 * (ve + we) * dt_s
    pd = pos[2] + 0.5 * (vd + wd) * dt_s
    if wind_sigma > 0.0 and noise is not None:
        s = wind_sigma * math.sqrt(dt_s)
        pn, pe, pd = pn + s * noise[0], pe + s * noise[1], pd + s * noise[2]
    return (pn, pe, pd), (wn, we, wd)


def propulsion_power_w(speed_m_s: ArrayLike, prop: Propulsion) -> FloatArray:
    """Rotary-wing propulsion power P(V) in watts (Zeng, Xu & Zhang 2019, eq. 12)."""
    v = np.asarray(speed_m_s, dtype=np.float64)
    blade = prop.p0_w * (1.0 + 3.0 * v**2 / prop.u_tip_m_s**2)
    induced = prop.pi_w * np.sqrt(
        np.sqrt(1.0 + v**4 / (4.0 * prop.v0_m_s**4)) - v**2 / (2.0 * prop.v0_m_s**2)
    )
    parasite = 0.5 * prop.d0 * prop.rho_kg_m3 * prop.solidity * prop.rotor_area_m2 * v**3
    return blade + induced + parasite
