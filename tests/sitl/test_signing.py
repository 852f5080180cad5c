"""MAVLink 2 signing: signed accepted, unsigned / wrong key / replayed refused and counted."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]
KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def arm_msg() -> mav.MAVLink_message:
    return mav.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )


def acks(sim: Sim) -> list:
    sim.step(0.2)
    return [m for m in sim.drain() if m.get_type() == "COMMAND_ACK"]


def test_signed_link_accepts_signed_commands(make_sim) -> None:
    sim = make_sim(key=KEY, client_key=KEY)
    sim.clear()
    hb = sim.wait("HEARTBEAT")
    assert bytes(hb.get_msgbuf())[2] & 1  # the vehicle signs what it sends
    assert sim.conn.mav.signing.goodsig_count > 0 and sim.conn.mav.signing.badsig_count == 0
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED
    assert sim.ep.status.rejected_signing == 0


def test_unsigned_commands_refused_and_visible(make_sim) -> None:
    sim = make_sim(key=KEY)  # client does not sign
    sim.mav.send(arm_msg())
    assert acks(sim) == []
    assert not sim.ap.armed
    assert sim.ep.status.rejected_signing == 1
    assert any("unsigned" in t for t in sim.texts())
    sim.clear()
    st = sim.wait("SYS_STATUS")
    assert st.errors_count1 == 1 and st.errors_comm >= 1
    # setpoints are refused too
    sim.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3527, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0)
    sim.step(0.1)
    assert sim.ap.setpoint is None and sim.ep.status.rejected_signing == 2


def test_wrong_key_refused(make_sim) -> None:
    sim = make_sim(key=KEY, client_key=OTHER)
    sim.mav.send(arm_msg())
    assert acks(sim) == [] and not sim.ap.armed
    assert sim.ep.status.rejected_signing == 1


def test_replayed_frame_refused(make_sim) -> None:
    sim = make_sim(key=KEY, client_key=KEY)
    frame = arm_msg().pack(sim.mav)
    sim.conn.write(frame)
    first = acks(sim)
    assert len(first) == 1 and sim.ap.armed
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert not sim.ap.armed
    sim.conn.write(frame)  # the very same bytes again
    assert acks(sim) == [] and not sim.ap.armed
    assert sim.ep.status.rejected_signing == 1


def test_tampered_frame_refused_and_does_not_poison_the_stream(make_sim) -> None:
    sim = make_sim(key=KEY, client_key=KEY)
    frame = bytearray(arm_msg().pack(sim.mav))
    frame[-12:-6] = (0xFFFF_FFFF_FFFF).to_bytes(6, "little")  # a far-future timestamp, bad sig
    sim.conn.write(bytes(frame))
    assert acks(sim) == []
    # a correctly signed command with a normal timestamp still gets through
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED


def test_signing_required_off_loopback() -> None:
    from sitl.fleet import Fleet, FleetConfig, FleetError
    from tests.harness.sitl import make_scenario

    with pytest.raises(FleetError, match="signing"):
        Fleet(
            make_scenario(), FleetConfig(bind_address="0.0.0.0", api_local_base=0, gcs_local_base=0)
        )


def test_bad_key_in_scenario_is_a_clear_error() -> None:
    from scenarios import ScenarioError, scenario_from_dict

    with pytest.raises(ScenarioError, match="signing_key_hex: expected 64 hexadecimal"):
        scenario_from_dict({"name": "k", "problem": "aoi", "network": {"signing_key_hex": "abc"}})
