"""The frame-records file: every radio frame's `FrameRecord` (frame, time_s, action,
FrameResult, beaconed) as one JSON line, written atomically, so that a mission orchestrator
in another process can compute the metrics (`write_records` / `read_records`)."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.files import atomic_write
from sitl.model.interface import Action
from sitl.model.world import FrameResult
from sitl.radio.frames import FrameRecord


def record_to_dict(rec: FrameRecord) -> dict[str, Any]:
    """One frame record as JSON-able data, the batch dimension (1) dropped."""
    return {
        "frame": rec.frame,
        "time_s": rec.time_s,
        "beaconed": list(rec.beaconed),
        "action": {f.name: getattr(rec.action, f.name)[0].tolist() for f in fields(Action)},
        "result": {f.name: getattr(rec.result, f.name)[0].tolist() for f in fields(FrameResult)},
    }


def _array(value: Any) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind in "iub":
        return a.astype(np.int64)[None]
    return a.astype(np.float64)[None]


def record_from_dict(data: dict[str, Any]) -> FrameRecord:
    """The inverse of record_to_dict (arrays shaped (1, ...) again, int64 / float64)."""
    act, res = data["action"], data["result"]
    return FrameRecord(
        frame=int(data["frame"]),
        time_s=float(data["time_s"]),
        action=Action(**{f.name: _array(act[f.name]) for f in fields(Action)}),
        result=FrameResult(**{f.name: _array(res[f.name]) for f in fields(FrameResult)}),
        beaconed=tuple(bool(b) for b in data["beaconed"]),
    )


def write_records(path: str | Path, records: list[FrameRecord]) -> None:
    """JSON lines, one frame record per line, written to a temp file and renamed into place
    (a reader never sees a partial file). Non-finite floats as Python's json writes them."""

    def write(fh: Any) -> None:
        for rec in records:
            fh.write(json.dumps(record_to_dict(rec)) + "\n")

    atomic_write(path, write)


def read_records(path: str | Path) -> list[FrameRecord]:
    with Path(path).open(encoding="utf-8") as fh:
        return [record_from_dict(json.loads(line)) for line in fh if line.strip()]
