"""The radio hosted the way the SITL fleet will host it: the host's own loop (selector on
`sockets`, `poll()`, `tick()` every physics step), its simulated time through FunctionClock,
time held while `holding` (lockstep), and its vehicles' state through the provider."""

from __future__ import annotations

import selectors
import threading

import numpy as np
import pytest

from policies.runtime.loader import load_policy
from sitl.radio.endpoint import FunctionClock, RadioConfig, RadioEndpoint
from tests.harness.radio import (
    Recorded,
    Run,
    assert_same,
    clients,
    knowledge_of,
    reference_run,
    scenario,
)


class Host:
    """A stand-in for the fleet: constant-velocity vehicles integrated at 100 Hz."""

    def __init__(self, n: int, altitude: float) -> None:
        rng = np.random.default_rng(9)
        self.p0 = np.column_stack([rng.uniform(50, 550, (n, 2)), np.full(n, -altitude)])
        self.v = np.column_stack([rng.uniform(-4, 4, (n, 2)), np.zeros(n)])
        self.steps = 0
        self.dt = 0.01
        self.handed: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def t(self) -> float:
        return self.steps * self.dt

    def provider(self) -> tuple[np.ndarray, np.ndarray]:
        state = (self.p0 + self.v * self.t, self.v.copy())
        self.handed.append(state)
        return state


@pytest.mark.timeout(30)
def test_fleet_style_host_lockstep() -> None:
    sc = scenario("demo", 30)
    host = Host(sc.fleet.count, sc.fleet.altitude_m)
    ep = RadioEndpoint(
        sc, host.provider, FunctionClock(lambda: host.t), RadioConfig(base_port=0, lockstep=True)
    )
    host.steps = 250  # the episode starts once the vehicles are up (here: at t = 2.5 s)
    ep.start_episode(11)
    stop = threading.Event()

    def loop() -> None:
        sel = selectors.DefaultSelector()
        for s in ep.sockets:
            sel.register(s, selectors.EVENT_READ)
        while not stop.is_set() and not ep.done:
            if sel.select(timeout=0.001 if ep.holding else 0.0):
                ep.poll()
            if not ep.holding:  # lockstep: time passes only once every UAV has decided
                host.steps += 1
            ep.tick()
        sel.close()

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    cs = clients(ep)
    run = Run()
    try:
        kn = knowledge_of(cs)
        pols = [load_policy("chsa", sc) for _ in cs]
        for p in pols:
            p.reset(11)
        for k in range(sc.frames):
            scans = [c.scan(k) for c in cs]
            assert all(s is not None and s.frame == k for s in scans)
            pos, vel = host.handed[k]
            obs = [kn[i].observation(s, pos[i], vel[i], *_wp(ep, i)) for i, s in enumerate(scans)]
            acts = [p.act(o) for p, o in zip(pols, obs, strict=True)]
            bs = [
                c.beacon(k, int(a.sensor), int(a.modulation), float(a.speed_m_s))
                for c, a in zip(cs, acts, strict=True)
            ]
            for i, (c, b) in enumerate(zip(cs, bs, strict=True)):
                r = c.await_reply(k, b)
                assert r is not None
                if r.data is not None:
                    kn[i].on_data(r.data)
                    c.ack(r.data)
            run.observations.append(obs)
        th.join(5.0)
        assert ep.done
        run.results = [r.result for r in ep.records]
        assert len(host.handed) == sc.frames + 1  # one vehicle state per frame start
    finally:
        stop.set()
        th.join(5.0)
        for c in cs:
            c.close()
        ep.close()
    ref = reference_run(sc, Recorded(host.handed), "chsa", 11)
    assert_same(ref, run)
    moved = np.linalg.norm(host.handed[-1][0] - host.handed[0][0], axis=1)
    assert np.allclose(moved, np.linalg.norm(host.v, axis=1) * sc.frames, rtol=0.02)


def _wp(ep: RadioEndpoint, i: int) -> tuple[int, np.ndarray]:
    w = ep.engine.world
    return int(w.wp_index[0, i]), w.waypoints[i, w.wp_index[0, i]]
