"""MAVLink telemetry logs (.tlog): each frame preceded by its time, big-endian uint64 microseconds.

This is the format MAVProxy and QGroundControl write and pymavlink's
mavlogdump.py reads. Time stamps are the wall-clock start of the run plus the
simulated time, so a log of a sped-up run shows simulated timing.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import BinaryIO

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str | Path, epoch_start_s: float) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._epoch = epoch_start_s
        self._f: BinaryIO | None = open(self.path, "wb")
        self.frames = 0

    def write(self, sim_t: float, frame: bytes) -> None:
        if self._f is None:
            return
        self._f.write(_TS.pack(int((self._epoch + sim_t) * 1e6)))
        self._f.write(frame)
        self.frames += 1

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            self._f = None
