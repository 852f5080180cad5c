"""Companions running concurrently, one thread each (as their own processes would), each doing
`exchange()` per frame; the test thread is the SITL, moving the lockstep clock on once every
companion has its frame. Still exactly the in-process outcome."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from autopilot_bridge.knowledge import Knowledge
from autopilot_bridge.radio import BeaconArgs, Exchange, RadioClient, ScanReport, exchange
from policies.runtime.loader import load_policy
from sitl.clock import LockstepClock
from tests.harness.radio import (
    FakeFleet,
    Run,
    assert_same,
    clients,
    reference_run,
    scenario,
    serving,
    wait_until,
)


@pytest.mark.timeout(40)
@pytest.mark.parametrize(
    ("name", "policy", "frames"), [("demo", "lqca", 30), ("mfhppo_paper", "max_aoi", 15)]
)
def test_threaded_companions(name: str, policy: str, frames: int) -> None:
    sc = scenario(name, frames)
    fleet = FakeFleet(sc)
    clock = LockstepClock()
    seed = 8
    n = sc.fleet.count
    barrier = threading.Barrier(n + 1, timeout=10.0)
    obs: list[list] = [[None] * n for _ in range(frames)]
    failures: list[BaseException] = []

    def companion(i: int, c: RadioClient) -> None:
        try:
            survey = c.survey()
            assert survey is not None and survey.uav_index == i
            know = Knowledge(survey)
            pol = load_policy(policy, sc)
            pol.reset(seed)
            for k in range(frames):
                pos, vel = fleet.state(k)  # own telemetry

                def decide(
                    scan: ScanReport, k: int = k, pos: np.ndarray = pos, vel: np.ndarray = vel
                ) -> BeaconArgs:
                    o = know.observation(scan, pos[i], vel[i], *_wp(sc, i))
                    obs[k][i] = o
                    return BeaconArgs.from_action(pol.act(o))

                ex: Exchange | None = exchange(c, k, decide, know.on_data)
                assert ex is not None and ex.scan.frame == k and ex.reply is not None
                barrier.wait()  # frame done: the SITL may move on
                barrier.wait()  # ... and has
        except BaseException as exc:
            failures.append(exc)
            barrier.abort()

    with serving(sc, fleet, clock, seed=seed) as ep:
        cs = clients(ep)
        threads = [
            threading.Thread(target=companion, args=(i, c), daemon=True) for i, c in enumerate(cs)
        ]
        for t in threads:
            t.start()
        try:
            for k in range(frames):
                barrier.wait()
                fleet.k = k + 1
                clock.advance(sc.time.dt_frame_s)
                barrier.wait()
        except threading.BrokenBarrierError:
            pass
        for t in threads:
            t.join(10.0)
        for c in cs:
            c.close()
        assert not failures, failures
        got = Run(results=[r.result for r in ep.records], observations=obs)
        assert wait_until(lambda: ep.stats.acked == ep.stats.deliveries)  # the last ACKs
        assert ep.stats.deliveries > 0
    assert_same(reference_run(sc, FakeFleet(sc), policy, seed), got)


def _wp(sc, i: int) -> tuple[int, np.ndarray]:
    # the fake fleet reports no waypoint progress: the world keeps its initial one
    from sitl.model.world import World

    w = World(sc)
    if w.waypoints is None:
        return -1, np.full(2, np.nan)
    idx = 1 % w.waypoints.shape[1]
    return idx, w.waypoints[i, idx]
