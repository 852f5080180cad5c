"""What a mission upload through a lossy link can achieve at best, from MAVSDK's client rules
(issue 9): a Monte Carlo model of MAVSDK 4.x's upload client against a vehicle that asks for
the items in order, as PX4 does, next to the closed-form bound.

MAVSDK's upload client (core/mavlink_mission_transfer_client.cpp, UploadWorkItem), as modelled:

- `retries` = 5 and a timeout of 0.5 s (the system's default timeout) per step;
- MISSION_COUNT goes out again on every timeout, until 5 have gone out;
- a MISSION_REQUEST_INT for the next item (seq == next) resets the retry counter; the item's
  send counts 1. A request for an item already sent (a re-request) is answered while the
  counter is below 5 and counts 1 more; at 5 the upload fails ("retries exceeded"). A
  request beyond the next item is ignored;
- every request refreshes the timeout; a timeout while items are asked for counts 1 (no
  send); at 5 the upload fails. So one item goes out at most 5 times, whatever the vehicle
  does;
- the final MISSION_ACK is waited for the same way (nothing is sent again).

So an upload of n MAVLink items (a MAVSDK MissionItem with a speed is 2: a waypoint and a
DO_CHANGE_SPEED) fails whenever one of them is lost 5 times in a row, and the best any vehicle
that asks for the items in order can get is about (1 - p^5)^(n + 1) (the count as well). The
vehicle can only avoid losing more: re-ask soon enough that the client's 0.5 s timeout does not
count against an item (each timeout burns a retry without a send), but not before the answer
could be back (a duplicate burns one too), and repeat the final MISSION_ACK for longer than the
client waits.

    python benchmarks/mission_upload_model.py [--loss 0.3] [--items 4,20,50] [--trials 4000]
"""

from __future__ import annotations

import argparse
import heapq
import json
import random
from dataclasses import dataclass

RETRIES = 5
TIMEOUT_S = 0.5


@dataclass(frozen=True)
class Vehicle:
    """The vehicle side: re-request the missing item every `retry_s` (quantised to `tick_s`),
    send the final ACK `ack_repeats` more times every `ack_gap_s`."""

    retry_s: float = 0.25
    tick_s: float = 0.01
    ack_repeats: int = 2
    ack_gap_s: float = 0.1


def upload_once(n: int, loss: float, veh: Vehicle, rng: random.Random, latency_s: float) -> bool:
    """One upload of n MAVLink items; True if MAVSDK's client reports success."""
    events: list[tuple[float, int, str, int]] = []
    order = 0

    def push(t: float, kind: str, arg: int = 0) -> None:
        nonlocal order
        order += 1
        heapq.heappush(events, (t, order, kind, arg))

    def send(t: float, kind: str, arg: int = 0) -> None:
        if rng.random() >= loss:
            push(t + latency_s, kind, arg)

    # client state
    step_items = False
    next_seq = 0
    retries_done = 0
    deadline = 0.0
    # vehicle state
    expecting = -1  # no upload yet
    finished = False
    last_req_s = 0.0

    send(0.0, "v_count")
    retries_done = 1
    deadline = TIMEOUT_S
    push(deadline, "c_timer", 0)
    timer_gen = 0
    while events:
        t, _, kind, arg = heapq.heappop(events)
        if t > 30.0:
            return False
        if kind == "c_timer":
            if arg != timer_gen:
                continue  # refreshed since
            if retries_done >= RETRIES:
                return False
            if not step_items:
                send(t, "v_count")
            retries_done += 1
            timer_gen += 1
            deadline = t + TIMEOUT_S
            push(deadline, "c_timer", timer_gen)
        elif kind == "c_request":
            step_items = True
            if arg > next_seq:
                continue
            if arg < next_seq:
                if retries_done >= RETRIES:
                    return False
            else:
                retries_done = 0
            timer_gen += 1
            push(t + TIMEOUT_S, "c_timer", timer_gen)
            next_seq = arg
            send(t, "v_item", next_seq)
            next_seq += 1
            retries_done += 1
        elif kind == "c_ack":
            return next_seq == n
        elif kind == "v_count":
            if expecting <= 0 and not finished:
                if expecting < 0:
                    push(t + veh.tick_s, "v_tick")
                expecting = 0
                last_req_s = t
                send(t, "c_request", 0)
        elif kind == "v_item":
            if finished:
                if arg == n - 1:
                    send(t, "c_ack")
                continue
            if arg != expecting:
                continue
            expecting += 1
            if expecting == n:
                finished = True
                send(t, "c_ack")
                for k in range(veh.ack_repeats):
                    # the repeats go out at the vehicle's ticks
                    push(t + (k + 1) * veh.ack_gap_s, "v_ack_repeat")
            else:
                last_req_s = t
                send(t, "c_request", expecting)
        elif kind == "v_ack_repeat":
            send(t, "c_ack")
        elif kind == "v_tick":
            if finished:
                continue
            if t - last_req_s > veh.retry_s - 1e-9:
                last_req_s = t
                send(t, "c_request", expecting)
            push(t + veh.tick_s, "v_tick")
    return False


def simulate(
    n: int, loss: float, veh: Vehicle, trials: int, seed: int = 1, latency_s: float = 0.001
) -> float:
    rng = random.Random(seed)
    ok = sum(upload_once(n, loss, veh, rng, latency_s) for _ in range(trials))
    return ok / trials


def bound(n: int, loss: float) -> float:
    """At most 5 sends of each of n items and of the count, each lost with probability `loss`
    (the request and ACK directions ignored: a vehicle can repeat those)."""
    return float((1.0 - loss**RETRIES) ** (n + 1))


def at_least(k: int, tries: int, prob: float) -> float:
    """P(at least k of `tries` independent uploads succeed)."""
    from math import comb

    return sum(comb(tries, j) * prob**j * (1 - prob) ** (tries - j) for j in range(k, tries + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loss", type=float, default=0.3)
    ap.add_argument("--items", default="4,20,50", help="MAVSDK mission items (2 MAVLink each)")
    ap.add_argument("--trials", type=int, default=4000)
    args = ap.parse_args()
    policies = {
        "retry 0.25 s, 2 ACK repeats (PX4 timing)": Vehicle(),
        "retry 0.1 s, 2 ACK repeats": Vehicle(retry_s=0.1),
        "retry 0.05 s, ACK repeated for 1 s": Vehicle(retry_s=0.05, ack_repeats=10),
        "retry 0.02 s, ACK repeated for 1 s": Vehicle(retry_s=0.02, ack_repeats=10),
    }
    rows = []
    for items in (int(x) for x in args.items.split(",")):
        n = 2 * items
        row: dict[str, object] = {"items": items, "mavlink_items": n, "loss": args.loss}
        row["bound"] = round(bound(n, args.loss), 4)
        for name, veh in policies.items():
            row[name] = round(simulate(n, args.loss, veh, args.trials), 4)
        row["P(>=9 of 10) at the bound"] = round(at_least(9, 10, bound(n, args.loss)), 3)
        rows.append(row)
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
