"""The protocol pieces both ends share (mavproto): one definition, read the same way by the
simulated vehicle and by the companion computer."""

from __future__ import annotations

import socket

import pytest
from hypothesis import given
from hypothesis import strategies as st

import autopilot_bridge.connection
import autopilot_bridge.offboard
import autopilot_bridge.telemetry
import sitl.fleet
import sitl.mavlink.commands
import sitl.mavlink.endpoint
import sitl.mavlink.link
from mavproto import px4_modes, signing
from mavproto.px4_modes import (
    Px4Mode,
    mode_from_heartbeat,
    mode_from_request,
    mode_from_set_mode,
    split_custom_mode,
)
from mavproto.udp import bind_udp

CUSTOM_MODES = st.one_of(
    st.integers(min_value=0, max_value=2**32 - 1),
    st.builds(lambda m, s: (m << 16) | (s << 24), st.integers(0, 9), st.integers(0, 9)),
)


def test_both_ends_use_the_one_definition() -> None:
    assert autopilot_bridge.telemetry.Px4Mode is px4_modes.Px4Mode
    assert autopilot_bridge.offboard.Px4Mode is px4_modes.Px4Mode
    assert sitl.mavlink.commands.Px4Mode is px4_modes.Px4Mode
    assert sitl.mavlink.link.SignatureVerifier is signing.SignatureVerifier
    assert autopilot_bridge.connection.SignatureVerifier is signing.SignatureVerifier
    assert sitl.fleet.check_key is signing.check_key


@given(CUSTOM_MODES)
def test_a_reported_mode_is_read_exactly(custom_mode: int) -> None:
    """What a vehicle reports decodes to the mode whose encoding it is, or to nothing: AUTO
    without a sub mode is no mode (the SITL once read it as AUTO_MISSION, the bridge as
    nothing)."""
    mode = mode_from_heartbeat(custom_mode)
    main, sub = split_custom_mode(custom_mode)
    if mode is not None:
        assert mode.main == main and (mode.sub == sub or main != 4)
    if main == 4 and sub == 0:
        assert mode is None


@given(CUSTOM_MODES)
def test_a_requested_mode_follows_commander(custom_mode: int) -> None:
    main, sub = split_custom_mode(custom_mode)
    asked = mode_from_set_mode(custom_mode)
    assert asked is mode_from_request(main, sub)
    reported = mode_from_heartbeat(custom_mode)
    if reported is not None:
        assert asked is reported  # whatever a vehicle can report, a client can ask for
    if main == 4 and sub == 0:
        assert asked is Px4Mode.AUTO_MISSION


def test_every_mode_round_trips_through_its_encoding() -> None:
    for m in Px4Mode:
        assert mode_from_heartbeat(m.custom_mode) is m
        assert mode_from_set_mode(m.custom_mode) is m


def test_bind_names_what_could_not_be_bound() -> None:
    first = bind_udp(("127.0.0.1", 0), "probe")
    try:
        port = first.getsockname()[1]
        with pytest.raises(OSError, match=rf"cannot bind the thing to 127\.0\.0\.1:{port}"):
            bind_udp(("127.0.0.1", port), "the thing")
    finally:
        first.close()
    with pytest.raises(ValueError, match=r"cannot bind radio 3 to 127\.0\.0\.1:70000"):
        bind_udp(("127.0.0.1", 70000), "radio 3", ValueError)
    s = bind_udp(("127.0.0.1", 0), "probe", receive_buffer_bytes=1 << 16)
    try:
        assert s.type == socket.SOCK_DGRAM and not s.getblocking()
    finally:
        s.close()
