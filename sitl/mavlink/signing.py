"""MAVLink 2 message signing, vehicle side (mavlink.io/en/guide/message_signing.html).

Incoming: a frame is accepted only if it is signed with the key, its signature
is right and its 48-bit timestamp is newer than the last accepted one of its
stream (link id, system, component); a new stream may be at most 60 s behind
the vehicle's own timestamp. The stored timestamp is only updated from frames
that pass (pymavlink's own check updates it before checking the signature, so
it is not used here). Outgoing frames are signed by pymavlink.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

EPOCH_2015 = 1_420_070_400.0
UNITS_PER_S = 100_000  # 10 us
NEW_STREAM_MAX_BEHIND = 60 * UNITS_PER_S
SIGNED_FLAG = 0x01
ALWAYS_UNSIGNED_OK = frozenset({109})  # RADIO_STATUS, as the spec allows


def parse_key(hex_key: str) -> bytes:
    """A 32-byte key from 64 hex characters."""
    try:
        key = bytes.fromhex(hex_key)
    except ValueError as exc:
        raise ValueError("signing key must be 64 hexadecimal characters") from exc
    if len(key) != 32:
        raise ValueError(f"signing key must be 32 bytes (64 hex characters), got {len(key)}")
    return key


def timestamp_now(wall: Callable[[], float] = time.time) -> int:
    return int((wall() - EPOCH_2015) * UNITS_PER_S)


class SignatureVerifier:
    """Checks the signature block of whole MAVLink 2 frames, per stream, with a replay guard."""

    def __init__(self, key: bytes, wall: Callable[[], float] = time.time) -> None:
        self.key = key
        self._wall = wall
        self.streams: dict[tuple[int, int, int], int] = {}
        self.accepted = 0
        self.rejected = 0

    def check(self, frame: bytes, msgid: int) -> tuple[bool, str]:
        if len(frame) < 12 or frame[0] != 0xFD:
            return self._no("MAVLink 1 frame (cannot be signed)")
        if not frame[2] & SIGNED_FLAG:
            if msgid in ALWAYS_UNSIGNED_OK:
                return True, ""
            return self._no("unsigned")
        if len(frame) < 10 + 2 + 13:
            return self._no("truncated signature")
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return self._no("replayed or old timestamp")
        if last is None and ts + NEW_STREAM_MAX_BEHIND < timestamp_now(self._wall):
            return self._no("timestamp more than 60 s old")
        digest = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            return self._no("bad signature")
        self.streams[stream] = ts
        self.accepted += 1
        return True, ""

    def _no(self, why: str) -> tuple[bool, str]:
        self.rejected += 1
        return False, why
