"""Splitting one UDP datagram into whole MAVLink frames, by their headers alone.

A UDP datagram carries whole frames (MAVLink over UDP never splits one across datagrams),
so each datagram is parsed on its own: a partial or garbage datagram from anyone can never
swallow the bytes of the next one, as one byte-stream parser shared by every datagram and
every sender would. A datagram that is not an exact sequence of frames (a wrong magic
byte, a declared length that does not match) is dropped whole, looking at a few header
bytes per frame.
"""

from __future__ import annotations

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_V1 = 6
HEADER_V2 = 10
CRC_BYTES = 2
SIGNATURE_BYTES = 13
INCOMPAT_FLAG_SIGNED = 0x01
MAX_FRAMES_PER_DATAGRAM = 64


def frame_length(data: bytes | bytearray | memoryview, start: int) -> int | None:
    """The length of the frame starting at data[start], from its header, or None if no
    MAVLink frame starts there."""
    if start >= len(data):
        return None
    magic = data[start]
    if magic == MAGIC_V2:
        if start + HEADER_V2 > len(data):
            return None
        signed = data[start + 2] & INCOMPAT_FLAG_SIGNED
        return HEADER_V2 + data[start + 1] + CRC_BYTES + (SIGNATURE_BYTES if signed else 0)
    if magic == MAGIC_V1:
        if start + HEADER_V1 > len(data):
            return None
        return HEADER_V1 + data[start + 1] + CRC_BYTES
    return None


def split_frames(datagram: bytes) -> list[bytearray] | None:
    """The datagram's frames, or None when it is not exactly a sequence of whole frames
    (then the whole datagram is dropped: one bad byte does not shift the rest)."""
    frames: list[bytearray] = []
    start = 0
    while start < len(datagram):
        n = frame_length(datagram, start)
        if n is None or start + n > len(datagram) or len(frames) >= MAX_FRAMES_PER_DATAGRAM:
            return None
        frames.append(bytearray(datagram[start : start + n]))
        start += n
    return frames or None
