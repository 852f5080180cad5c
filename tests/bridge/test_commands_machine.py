"""The command protocol state machine without sockets: retransmission, IN_PROGRESS, matching."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.commands import (
    CommandOutcome,
    CommandRequest,
    CommandStatus,
    CommandTransaction,
    raise_for_outcome,
)
from autopilot_bridge.errors import CommandError, CommandTimeout

pytestmark = pytest.mark.timeout(30)
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
US = (1, 191)


def ack(
    result: int, command: int = ARM, src: int = 1, target: tuple[int, int] = US, progress: int = 0
) -> mavlink.MAVLink_message:
    m = mavlink.MAVLink_command_ack_message(command, result, progress, 0, *target)
    m._header = mavlink.MAVLink_header(m.id, srcSystem=src, srcComponent=1)
    return m


def tx(**kw: float) -> CommandTransaction:
    return CommandTransaction(CommandRequest.long(ARM, 1, target_system=1), *US, **kw)


def test_first_tick_sends_confirmation_zero() -> None:
    t = tx()
    out = t.tick(0.0)
    assert len(out) == 1 and out[0].get_type() == "COMMAND_LONG"
    assert out[0].confirmation == 0 and out[0].command == ARM and out[0].param1 == 1
    assert t.status is CommandStatus.WAITING
    assert t.tick(0.1) == []


def test_retransmits_with_increasing_confirmation_then_times_out() -> None:
    t = tx(timeout_s=0.5, retries=3)
    sent = t.tick(0.0)
    now = 0.0
    while not t.done:
        now += 0.1
        sent += t.tick(now)
    assert [m.confirmation for m in sent] == [0, 1, 2, 3]
    assert t.status is CommandStatus.TIMED_OUT
    assert 2.0 <= now <= 2.2  # four waits of 0.5 s, checked every 0.1 s
    with pytest.raises(CommandTimeout, match="no answer from the vehicle after 4 attempts"):
        raise_for_outcome(t.outcome())


def test_accepted_ends_it() -> None:
    t = tx()
    t.tick(0.0)
    t.on_message(ack(mavlink.MAV_RESULT_ACCEPTED), 0.02)
    assert t.done and t.outcome().accepted
    assert t.outcome().elapsed_s == pytest.approx(0.02)
    assert t.tick(5.0) == []


@pytest.mark.parametrize(
    "bad",
    [
        ack(mavlink.MAV_RESULT_ACCEPTED, command=mavlink.MAV_CMD_NAV_LAND),
        ack(mavlink.MAV_RESULT_ACCEPTED, src=2),
        ack(mavlink.MAV_RESULT_ACCEPTED, target=(255, 190)),
    ],
    ids=["other command", "other system", "for someone else"],
)
def test_foreign_acks_are_ignored(bad: mavlink.MAVLink_message) -> None:
    t = tx()
    t.tick(0.0)
    t.on_message(bad, 0.01)
    assert not t.done


def test_in_progress_stops_retransmission_and_extends_wait() -> None:
    t = tx(timeout_s=0.5, retries=3, in_progress_timeout_s=3.0)
    t.tick(0.0)
    t.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS, progress=10), 0.1)
    assert t.status is CommandStatus.IN_PROGRESS and t.progress == 10
    assert t.tick(2.0) == []  # no retransmit while in progress
    t.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS, progress=50), 2.5)
    assert t.tick(5.0) == [] and not t.done  # extended from the second report
    t.on_message(ack(mavlink.MAV_RESULT_ACCEPTED), 5.2)
    assert t.outcome().accepted


def test_in_progress_then_silence_times_out() -> None:
    t = tx(in_progress_timeout_s=3.0)
    t.tick(0.0)
    t.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS), 0.1)
    t.tick(3.2)
    assert t.status is CommandStatus.TIMED_OUT


@pytest.mark.parametrize(
    ("result", "needle"),
    [
        (mavlink.MAV_RESULT_DENIED, "MAV_RESULT_DENIED: the vehicle refused it"),
        (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "TEMPORARILY_REJECTED"),
        (mavlink.MAV_RESULT_UNSUPPORTED, "does not know this command"),
        (mavlink.MAV_RESULT_FAILED, "tried and failed"),
    ],
)
def test_result_mapping(result: int, needle: str) -> None:
    t = tx()
    t.tick(0.0)
    t.on_message(ack(result), 0.01)
    with pytest.raises(CommandError) as exc:
        raise_for_outcome(t.outcome())
    assert needle in str(exc.value) and "COMPONENT_ARM_DISARM (400)" in str(exc.value)
    assert exc.value.result == result


def test_command_int_message() -> None:
    req = CommandRequest.int_(
        mavlink.MAV_CMD_DO_REPOSITION,
        mavlink.MAV_FRAME_GLOBAL_INT,
        -1,
        x=473_977_420,
        y=85_455_940,
        z=500.0,
        target_system=1,
    )
    (m,) = CommandTransaction(req, *US).tick(0.0)
    assert (
        m.get_type() == "COMMAND_INT"
        and m.x == 473_977_420
        and m.frame == mavlink.MAV_FRAME_GLOBAL_INT
    )


events = st.lists(
    st.tuples(
        st.floats(0.0, 1.0),
        st.sampled_from([None, *range(0, 10)]),  # None: no message this step
        st.booleans(),  # the ACK matches our command
    ),
    max_size=200,
)


@pytest.mark.property
@settings(max_examples=200, deadline=None)
@given(events=events, retries=st.integers(0, 5), timeout=st.floats(0.05, 2.0))
def test_property_always_terminates_and_bounds_retransmissions(
    events: list[tuple[float, int | None, bool]], retries: int, timeout: float
) -> None:
    t = tx(timeout_s=timeout, retries=retries, in_progress_timeout_s=3.0)
    now = 0.0
    sends = len(t.tick(now))
    for dt, result, match in events:
        now += dt
        if result is not None:
            cmd = ARM if match else mavlink.MAV_CMD_NAV_LAND
            t.on_message(ack(result, command=cmd), now)
        sends += len(t.tick(now))
        assert sends <= retries + 1
    # with no more answers, it ends within the longest wait
    for _ in range(1000):
        if t.done:
            break
        now += 0.05
        sends += len(t.tick(now))
    assert t.done
    o: CommandOutcome = t.outcome()
    assert o.status in (CommandStatus.DONE, CommandStatus.TIMED_OUT)
    assert o.attempts == sends <= retries + 1
