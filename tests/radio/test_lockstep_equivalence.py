"""The radio adds nothing and loses nothing: companions over real loopback UDP, driven by a
heuristic, give exactly the per-frame costs and Observations of in-process play."""

from __future__ import annotations

import time

import numpy as np
import pytest

from policies.runtime.loader import load_policy
from sitl.clock import LockstepClock
from sitl.model.interface import Action
from tests.harness.radio import (
    FakeFleet,
    Recorded,
    Run,
    assert_same,
    clients,
    knowledge_of,
    reference_run,
    scenario,
    serving,
    wait_until,
)


def radio_run(
    name: str, policy: str, seed: int, frames: int, sensors: int | None = None
) -> tuple[Run, dict]:
    """I companions over loopback UDP, one policy instance each, against a radio endpoint
    whose clock the test (as the SITL) moves on once every UAV has its frame's result."""
    sc = scenario(name, frames, sensors)
    fleet = FakeFleet(sc)
    clock = LockstepClock()
    run = Run()
    scan_s, resolve_s = [], []
    with serving(sc, fleet, clock, seed=seed) as ep:
        cs = clients(ep)
        try:
            kn = knowledge_of(cs)
            pols = [load_policy(policy, sc) for _ in cs]
            for p in pols:
                p.reset(seed)
            for k in range(sc.frames):
                pos, vel = fleet.state(k)
                obs, acts, beacons = [], [], []
                for i, c in enumerate(cs):
                    t0 = time.perf_counter()
                    scan = c.scan(k)
                    scan_s.append(time.perf_counter() - t0)
                    assert scan is not None and scan.frame == k
                    o = kn[i].observation(scan, pos[i], vel[i], *_waypoint(ep, i))
                    obs.append(o)
                    acts.append(pols[i].act(o))
                t0 = time.perf_counter()
                for c, a in zip(cs, acts, strict=True):
                    v = np.asarray(a.velocity_ne_m_s, dtype=float).reshape(2)
                    sensor, phi, speed = int(a.sensor), int(a.modulation), float(a.speed_m_s)
                    beacons.append(c.beacon(k, sensor, phi, speed, (v[0], v[1])))
                for i, (c, b) in enumerate(zip(cs, beacons, strict=True)):
                    reply = c.await_reply(k, b)
                    assert reply is not None, f"no reply for frame {k}, UAV {i}"
                    if reply.data is not None:
                        kn[i].on_data(reply.data)
                        c.ack(reply.data)
                resolve_s.append(time.perf_counter() - t0)
                run.observations.append(obs)
                run.actions.append(Action.stack(acts))
                fleet.k = k + 1
                clock.advance(sc.time.dt_frame_s)
            wait_until(lambda: ep.stats.acked == ep.stats.deliveries)  # the last ACKs
            run.results = [r.result for r in ep.records]
            stats = ep.stats
            records = list(ep.records)
            retries = sum(c.stats.retries for c in cs)
        finally:
            for c in cs:
                c.close()
    return run, {
        "scan_s": scan_s,
        "resolve_s": resolve_s,
        "stats": stats,
        "records": records,
        "retries": retries,
    }


def _waypoint(ep, i: int) -> tuple[int, np.ndarray]:
    # the caller's trajectory state: the world keeps the waypoint the SITL reports (unchanged
    # here, as in the reference run, since the fake fleet reports none)
    w = ep.engine.world
    if w.waypoints is None:
        return -1, np.full(2, np.nan)
    return int(w.wp_index[0, i]), w.waypoints[i, w.wp_index[0, i]]


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("name", "policy", "frames", "sensors"),
    [
        ("demo", "chsa", 60, None),
        ("demo", "lqca", 40, None),
        ("mfhppo_paper", "max_aoi", 40, None),
        ("mfhppo_paper", "max_aoi", 6, 400),  # J = 400: many chunks per frame
    ],
)
def test_radio_equals_in_process(name: str, policy: str, frames: int, sensors: int | None) -> None:
    seed = 5
    got, info = radio_run(name, policy, seed, frames, sensors)
    sc = scenario(name, frames, sensors)
    ref = reference_run(sc, FakeFleet(sc), policy, seed)
    assert_same(ref, got)
    for k, (rec, act) in enumerate(zip(info["records"], ref.actions, strict=True)):
        np.testing.assert_array_equal(rec.action.sensor, act.sensor, err_msg=f"frame {k}")
        if sc.problem.value == "aoi":
            np.testing.assert_array_equal(rec.action.velocity_ne_m_s, act.velocity_ne_m_s)
        else:
            np.testing.assert_array_equal(rec.action.modulation, act.modulation)
    st = info["stats"]
    assert st.frames == frames and st.missed_beacons == 0 and st.invalid_beacons == 0
    assert st.deliveries > 0 and st.acked == st.deliveries and st.unacked == 0
    assert sum(int(r.delivered[0]) for r in got.results) > 0
    scan_ms = np.asarray(info["scan_s"]) * 1e3
    res_ms = np.asarray(info["resolve_s"]) * 1e3
    print(
        f"\n{name}/{policy} (I={sc.fleet.count}, J={sc.sensors.count}): scan round trip "
        f"median {np.median(scan_ms):.2f} ms p99 {np.percentile(scan_ms, 99):.2f} ms; "
        f"beacons -> all I results median {np.median(res_ms):.2f} ms "
        f"p99 {np.percentile(res_ms, 99):.2f} ms; client retries {info['retries']}"
    )


@pytest.mark.timeout(30)
def test_realtime_equals_in_process() -> None:
    """Real-time frames (lockstep=False) on a clock the test moves: with every beacon inside
    its window (the clock stays at the frame's start until every result is in) the frames
    resolve early, and the outcome is still exactly the in-process one."""
    sc = scenario("demo", 12)
    fleet = FakeFleet(sc)
    clock = LockstepClock()
    handed: list = []

    def provider() -> tuple[np.ndarray, np.ndarray]:
        state = fleet.state(round(clock.now() / sc.time.dt_frame_s))
        handed.append(state)
        return state

    run = Run()
    with serving(sc, provider, clock, lockstep=False, seed=2) as ep:  # type: ignore[arg-type]
        cs = clients(ep)
        try:
            kn = knowledge_of(cs)
            pols = [load_policy("chsa", sc) for _ in cs]
            for p in pols:
                p.reset(2)
            for k in range(sc.frames):
                scans = [c.scan(k) for c in cs]
                assert all(s is not None and s.frame == k for s in scans), k
                pos, vel = handed[k]
                obs = [
                    kn[i].observation(s, pos[i], vel[i], *_waypoint(ep, i))
                    for i, s in enumerate(scans)
                ]
                acts = [p.act(o) for p, o in zip(pols, obs, strict=True)]
                bs = [
                    c.beacon(k, int(a.sensor), int(a.modulation), float(a.speed_m_s))
                    for c, a in zip(cs, acts, strict=True)
                ]
                for i, (c, b) in enumerate(zip(cs, bs, strict=True)):
                    r = c.await_reply(k, b)
                    assert r is not None and r.status.beacon_received
                    if r.data is not None:
                        kn[i].on_data(r.data)
                        c.ack(r.data)
                run.observations.append(obs)
                assert [r.frame for r in ep.records] == list(range(k + 1))  # resolved early
                clock.advance(sc.time.dt_frame_s)
            run.results = [r.result for r in ep.records[: sc.frames]]
            assert ep.stats.missed_beacons == 0
        finally:
            for c in cs:
                c.close()
    ref = reference_run(sc, Recorded(handed), "chsa", 2)
    assert_same(ref, run)
