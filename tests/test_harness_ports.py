"""The test harness hands out ports a process may bind, offsets included (a flaky suite is a
blocker: a mission once bound its radio on the port its own vehicle's API link took)."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from scenarios.schema import PX4_API_LOCAL_OFFSET, PX4_GCS_LOCAL_OFFSET
from tests.harness.mission import mission_command
from tests.harness.ports import (
    LOWEST,
    ephemeral_low,
    free_api_block,
    free_gcs_port,
    free_udp_block,
    worker_window,
)


def test_offset_blocks_reserve_every_port_a_fleet_binds() -> None:
    for _ in range(200):
        taken: set[int] = set()
        api, gcs = free_api_block(3, taken), free_gcs_port(3, taken)
        radio, control = free_udp_block(3, taken), free_udp_block(1, taken)
        bound = [api + k for k in range(3)] + [api + PX4_API_LOCAL_OFFSET + k for k in range(3)]
        bound += [gcs] + [gcs + PX4_GCS_LOCAL_OFFSET + k for k in range(3)]
        bound += [radio + k for k in range(3)] + [control]
        assert len(set(bound)) == len(bound), (api, gcs, radio, control)
        assert set(bound) <= taken


def test_a_mission_command_never_binds_one_port_twice() -> None:
    for _ in range(3000):
        cmd = mission_command(Path("s.yaml"), Path("o"))
        names = ("--api-base-port", "--gcs-port", "--radio-base-port", "--control-port")
        arg = {name: int(cmd[cmd.index(name) + 1]) for name in names}
        api, gcs = arg["--api-base-port"], arg["--gcs-port"]
        bound = [api + k for k in range(3)] + [api + PX4_API_LOCAL_OFFSET + k for k in range(3)]
        bound += [gcs] + [gcs + PX4_GCS_LOCAL_OFFSET + k for k in range(3)]
        bound += [arg["--radio-base-port"] + k for k in range(3)] + [arg["--control-port"]]
        assert len(set(bound)) == len(bound), cmd


def test_a_block_is_bindable() -> None:
    taken: set[int] = set()
    base = free_api_block(2, taken)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in taken]
    try:
        for s, port in zip(socks, sorted(taken), strict=True):
            s.bind(("127.0.0.1", port))
    finally:
        for s in socks:
            s.close()
    assert base in taken and base + PX4_API_LOCAL_OFFSET + 1 in taken


def test_xdist_workers_draw_from_disjoint_windows() -> None:
    windows = [
        worker_window(
            20_000, 32_768, {"PYTEST_XDIST_WORKER": f"gw{i}", "PYTEST_XDIST_WORKER_COUNT": "2"}
        )
        for i in range(2)
    ]
    assert windows == [(20_000, 26_384), (26_384, 32_768)]
    assert worker_window(20_000, 32_768, {}) == (20_000, 32_768)
    with pytest.raises(RuntimeError, match="fewer workers"):
        worker_window(
            20_000, 32_768, {"PYTEST_XDIST_WORKER": "gw0", "PYTEST_XDIST_WORKER_COUNT": "16"}
        )


@pytest.mark.parametrize("worker", ["gw0", "gw1"])
def test_a_workers_blocks_and_their_offsets_stay_in_its_window(
    worker: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", "2")
    low, high = worker_window(LOWEST, ephemeral_low())
    for _ in range(100):
        taken: set[int] = set()
        free_api_block(3, taken), free_gcs_port(3, taken), free_udp_block(3, taken)
        assert low <= min(taken) and max(taken) < high, (worker, low, high)
