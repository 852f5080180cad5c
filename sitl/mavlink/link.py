"""One MAVLink 2 link of a vehicle over UDP: a bound socket, encoding, parsing, peers, signing.

The link sends to its default peer (PX4 convention: 127.0.0.1:14540+k for the
API link, 127.0.0.1:14550 for the GCS link) and to every peer that sent it a valid (with
signing on: authenticated) frame in the last PEER_TIMEOUT_S simulated seconds, so clients
connecting with udpin on the default port and clients connecting with udpout to the
vehicle's own port both work, and a sender of garbage earns nothing.

Each datagram is parsed on its own (mavproto.framing): a datagram that is not whole frames
is dropped and counted (`stats.bad_datagrams`), frames with a bad checksum too
(`stats.parse_errors`); neither delays anyone else's traffic.

Faults, for testing clients (`Link.fault`, `Fleet.set_link_fault`, `serve --link-loss`):
a blackout drops every datagram in both directions until a simulated time, and a loss
probability drops each datagram independently (a seeded generator, so a lockstep run
repeats). Dropped datagrams are counted (`stats.dropped_out`, `stats.dropped_in`); the
tlog still records what the vehicle sent and only what it received.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from mavproto.framing import split_frames
from mavproto.signing import SignatureVerifier, keep_timestamp_current, sign_outgoing
from mavproto.udp import bind_udp
from sitl.mavlink.tlog import TlogWriter

Addr = tuple[str, int]
MAX_PEERS = 8
PEER_TIMEOUT_S = 10.0
"""A peer silent for this long (simulated seconds) is no longer sent to."""
MAX_DATAGRAMS_PER_POLL = 512
RCVBUF_BYTES = 1 << 20


class LinkError(OSError):
    """The link cannot be opened (e.g. the port is in use)."""


@dataclass
class LinkStats:
    received: int = 0
    sent: int = 0
    parse_errors: int = 0
    """Frames that framed right but did not decode (bad checksum, bad payload)."""
    bad_datagrams: int = 0
    """Datagrams that are not a sequence of whole MAVLink frames (dropped whole)."""
    send_errors: int = 0
    dropped_out: int = 0
    """Datagrams the fault model dropped on the way out."""
    dropped_in: int = 0
    """... and on the way in."""


@dataclass
class LinkFault:
    """What the link does wrong on purpose (default: nothing)."""

    blackout_until_s: float = -math.inf
    """Simulated time until which nothing goes through, either way."""
    loss: float = 0.0
    """Probability that a datagram is lost, each way, independently."""


class Link:
    def __init__(
        self,
        name: str,
        bind: Addr,
        default_peer: Addr,
        sysid: int,
        compid: int,
        key: bytes | None = None,
        tlog: TlogWriter | None = None,
        wall: Callable[[], float] = time.time,
        tlog_outgoing: bool = True,
        verifier: SignatureVerifier | None = None,
    ) -> None:
        """`verifier`: the vehicle's one signature verifier, shared by its links so that a
        signed frame accepted on one link is a replay on the other (default: its own)."""
        self.name = name
        self.sock = bind_udp(bind, f"the {name} link", LinkError, RCVBUF_BYTES)
        self.local: Addr = self.sock.getsockname()
        self.default_peer = default_peer
        self.peers: dict[Addr, float] = {}
        self.tx = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._wall = wall
        self.verifier: SignatureVerifier | None = None
        if key is not None:
            sign_outgoing(self.tx, key, wall)
            self.verifier = verifier if verifier is not None else SignatureVerifier(key, wall)
        self.tlog = tlog
        self.tlog_outgoing = tlog_outgoing
        self.stats = LinkStats()
        self.time_s = 0.0
        self.faults = LinkFault()
        self._fault_rng = np.random.default_rng([sysid, compid, len(name)])

    def fault(self, blackout_until_s: float | None = None, loss: float | None = None,
              seed: int | list[int] | None = None) -> LinkFault:  # fmt: skip
        """Set a blackout (until that simulated time) and/or a loss probability in [0, 1];
        `seed` reseeds the loss draws. Returns the link's faults now."""
        if loss is not None:
            if not 0.0 <= loss <= 1.0:
                raise ValueError(f"link loss must be a probability in [0, 1], got {loss}")
            self.faults.loss = float(loss)
        if blackout_until_s is not None:
            self.faults.blackout_until_s = float(blackout_until_s)
        if seed is not None:
            self._fault_rng = np.random.default_rng(seed)
        return self.faults

    def _dropped(self) -> bool:
        f = self.faults
        if self.time_s < f.blackout_until_s:
            return True
        return f.loss > 0.0 and bool(self._fault_rng.random() < f.loss)

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, msg: mav.MAVLink_message) -> None:
        tx = self.tx
        keep_timestamp_current(tx, self._wall)
        buf = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256
        self.stats.sent += 1
        if self.tlog is not None and self.tlog_outgoing:
            self.tlog.write(self.time_s, buf)
        if self._dropped():
            self.stats.dropped_out += 1
            return
        self._sendto(buf, self.default_peer)
        self._forget_silent_peers()
        for peer in self.peers:
            self._sendto(buf, peer)

    def _sendto(self, buf: bytes, peer: Addr) -> None:
        try:
            self.sock.sendto(buf, peer)
        except OSError:
            # ICMP port unreachable from an earlier datagram, buffer full, ...: UDP is lossy.
            self.stats.send_errors += 1

    def receive(self, now: float) -> list[tuple[mav.MAVLink_message, Addr]]:
        """Every message waiting on the socket (bounded per call, so a flood cannot starve us)."""
        self.time_s = now
        out: list[tuple[mav.MAVLink_message, Addr]] = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue  # ConnectionRefused from an ICMP error: not ours to care about
            if self._dropped():
                self.stats.dropped_in += 1
                continue
            frames = split_frames(data)
            if frames is None:
                self.stats.bad_datagrams += 1
                continue
            for frame in frames:
                try:
                    m = self.rx.decode(frame)
                except Exception:  # pymavlink raises assorted errors on hostile input
                    self.stats.parse_errors += 1
                    continue
                if m.get_msgId() < 0 or m.get_type().startswith("UNKNOWN"):
                    continue  # a message of another dialect: not ours to read
                out.append((m, addr))
        self.stats.received += len(out)
        if self.tlog is not None:
            for m, _ in out:
                self.tlog.write(now, bytes(m.get_msgbuf()))
        return out

    def remember(self, addr: Addr) -> None:
        """`addr` sent a valid (and, with signing on, authenticated) frame: send to it too,
        until it has been silent for PEER_TIMEOUT_S."""
        if addr == self.default_peer:
            return
        self.peers[addr] = self.time_s
        if len(self.peers) > MAX_PEERS:
            oldest = min(self.peers, key=self.peers.__getitem__)
            del self.peers[oldest]

    def _forget_silent_peers(self) -> None:
        silent = [a for a, t in self.peers.items() if self.time_s - t > PEER_TIMEOUT_S]
        for a in silent:
            del self.peers[a]

    @property
    def bad_frames(self) -> int:
        """What arrived and could not be read: bad datagrams and undecodable frames."""
        return self.stats.bad_datagrams + self.stats.parse_errors

    def close(self) -> None:
        self.sock.close()
