"""MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html), for both ends.

Outgoing frames are signed by pymavlink (`sign_outgoing`). Incoming frames are checked here
rather than by pymavlink, because pymavlink stores a stream's timestamp before it checks the
signature (a forged frame with a future timestamp would then lock out the real sender). Here
a frame passes only when its signature is right and its 48-bit timestamp is newer than the
last *accepted* one of its stream (link id, system, component); a new stream may be at most
60 s behind our own clock.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from typing import Any

KEY_BYTES = 32
EPOCH_2015_UNIX_S = 1_420_070_400.0
TICKS_PER_S = 100_000  # the signing timestamp counts 10 us units
NEW_STREAM_MAX_BEHIND_TICKS = 60 * TICKS_PER_S
MAVLINK2_MAGIC = 0xFD
INCOMPAT_FLAG_SIGNED = 0x01
SIGNATURE_BYTES = 13
MSG_ID_RADIO_STATUS = 109  # the spec lets radios send this unsigned


class SigningKeyError(ValueError):
    """A signing key that is not 32 bytes (or 64 hex characters)."""


def check_key(key: bytes | bytearray | str) -> bytes:
    """A 32-byte key from bytes or 64 hex characters; raises SigningKeyError otherwise."""
    if isinstance(key, str):
        try:
            key = bytes.fromhex(key)
        except ValueError:
            raise SigningKeyError("signing key must be 32 bytes or 64 hex characters") from None
    key = bytes(key)
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key must be {KEY_BYTES} bytes, got {len(key)}")
    return key


def timestamp_now(wall: Callable[[], float] = time.time) -> int:
    """The signing timestamp for now: 10 us units since 2015-01-01 00:00 UTC."""
    return int((wall() - EPOCH_2015_UNIX_S) * TICKS_PER_S)


def sign_outgoing(mav: Any, key: bytes, wall: Callable[[], float] = time.time) -> None:
    """Make a pymavlink MAVLink object sign every frame it packs with `key` (link id 0)."""
    mav.signing.secret_key = check_key(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = timestamp_now(wall)


def keep_timestamp_current(mav: Any, wall: Callable[[], float] = time.time) -> None:
    """Before packing: a signing timestamp never behind the wall clock (pymavlink only counts
    up by one per frame, so a quiet link's timestamps would fall behind and be refused)."""
    if mav.signing.sign_outgoing:
        mav.signing.timestamp = max(mav.signing.timestamp, timestamp_now(wall))


class SignatureVerifier:
    """Checks whole incoming MAVLink 2 frames against the key, with a per-stream replay guard."""

    def __init__(self, key: bytes, wall: Callable[[], float] = time.time) -> None:
        self._key = check_key(key)
        self._wall = wall
        self.streams: dict[tuple[int, int, int], int] = {}
        """The last accepted timestamp of each stream (link id, system id, component id)."""
        self.accepted = 0
        self.rejected = 0

    def check(self, frame: bytes, msgid: int) -> tuple[bool, str]:
        """(accepted, why not) for one frame as received."""
        if len(frame) < 12 or frame[0] != MAVLINK2_MAGIC:
            return self._no("MAVLink 1 frame (cannot be signed)")
        if not frame[2] & INCOMPAT_FLAG_SIGNED:
            if msgid == MSG_ID_RADIO_STATUS:
                return True, ""
            return self._no("unsigned")
        if len(frame) < 12 + SIGNATURE_BYTES:
            return self._no("truncated signature")
        link_id = frame[-SIGNATURE_BYTES]
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return self._no("replayed or old timestamp")
        if last is None and ts + NEW_STREAM_MAX_BEHIND_TICKS < timestamp_now(self._wall):
            return self._no("timestamp more than 60 s old")
        if hashlib.sha256(self._key + frame[:-6]).digest()[:6] != frame[-6:]:
            return self._no("bad signature")
        self.streams[stream] = ts
        self.accepted += 1
        return True, ""

    def _no(self, why: str) -> tuple[bool, str]:
        self.rejected += 1
        return False, why
