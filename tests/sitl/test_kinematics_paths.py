"""The SITL's two kinematics paths (vectorised for big fleets, plain floats for small ones)
are the same equations: `integrate_one` equals `integrate`, and a fleet flown on either path
follows the same track."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sitl.fleet as fleet_module
from sitl.fleet import Fleet, FleetConfig
from sitl.model.vehicle import VehicleLimits, integrate, integrate_one
from tests.harness.ports import free_udp_port
from tests.harness.sitl import make_scenario

finite = st.floats(-60.0, 60.0, allow_nan=False, allow_infinity=False)
vec = st.tuples(finite, finite, finite)


@pytest.mark.property
@settings(max_examples=300, deadline=None)
@given(
    pos=vec,
    vel=vec,
    cmd=vec,
    noise=vec,
    dt=st.floats(1e-3, 0.5),
    v_min=st.floats(0.0, 5.0),
    v_max=st.floats(5.0, 30.0),
    tau=st.floats(0.05, 2.0),
    a_max=st.floats(0.5, 20.0),
    sigma=st.sampled_from([0.0, 0.5]),
)
def test_integrate_one_equals_integrate(
    pos, vel, cmd, noise, dt, v_min, v_max, tau, a_max, sigma
) -> None:
    lim = VehicleLimits(v_min_m_s=v_min, v_max_m_s=v_max, tau_v_s=tau, a_max_m_s2=a_max)
    p1, v1 = integrate_one(pos, vel, cmd, dt, lim, sigma, noise)
    p2, v2 = integrate(np.array(pos), np.array(vel), np.array(cmd), dt, lim, sigma, np.array(noise))
    np.testing.assert_allclose(p1, p2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v1, v2, rtol=1e-12, atol=1e-12)


def fly(scalar_max: int, monkeypatch: pytest.MonkeyPatch) -> tuple[np.ndarray, np.ndarray]:
    monkeypatch.setattr(fleet_module, "SCALAR_FLEET_MAX", scalar_max)
    sc = make_scenario(count=3, wind=0.5)
    cfg = FleetConfig(api_base_port=free_udp_port(), api_local_base=0, gcs_link=False, seed=7)
    fleet = Fleet(sc, cfg)
    try:
        for k, ap in enumerate(fleet.autopilots):
            ap.arm(force=True)
            ap.takeoff(ap.area_home.alt_m + 8.0 + 2.0 * k, math.nan, math.nan)
        fleet.run_for(15.0)
        return fleet.position_ned_m.copy(), fleet.velocity_ned_m_s.copy()
    finally:
        fleet.close()


def test_small_and_large_fleet_paths_fly_the_same_track(monkeypatch: pytest.MonkeyPatch) -> None:
    p_scalar, v_scalar = fly(fleet_module.SCALAR_FLEET_MAX, monkeypatch)
    p_vector, v_vector = fly(0, monkeypatch)
    assert np.all(p_scalar[:, 2] < -7.0)  # they did take off
    np.testing.assert_allclose(p_scalar, p_vector, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v_scalar, v_vector, rtol=0, atol=1e-9)
