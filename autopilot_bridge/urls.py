"""Connection URLs: `udpin://HOST:PORT`, `udpout://HOST:PORT`, `serial:///dev/DEVICE[:BAUD]`.

- `udpin://0.0.0.0:14540` listens there and answers whoever sends (PX4's API link
  sends to 14540+k). Port 0 asks for any free port. `udp://` means udpin, as in MAVSDK.
- `udpout://127.0.0.1:14580` sends to the vehicle's own port first.
- `serial:///dev/ttyUSB0:57600` opens a serial device (baud rate default 57600).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Literal

from autopilot_bridge.errors import UrlError

Kind = Literal["udpin", "udpout", "serial"]
DEFAULT_BAUD = 57600
STANDARD_BAUDS = frozenset(
    {
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        921600,
        1000000,
        1500000,
        2000000,
        3000000,
    }
)
_EXAMPLES = "udpin://0.0.0.0:14540, udpout://127.0.0.1:14580 or serial:///dev/ttyUSB0:57600"


@dataclass(frozen=True)
class LinkAddress:
    """A parsed connection URL."""

    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD

    def pymavlink_device(self) -> str:
        """The device string pymavlink's mavlink_connection expects."""
        if self.kind == "serial":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{self.kind}://{self.host}:{self.port}"


def _host(host: str, url: str) -> str:
    if host == "":
        return "0.0.0.0"
    if host == "localhost":
        return "127.0.0.1"
    try:
        return str(ipaddress.IPv4Address(host))
    except ValueError:
        raise UrlError(
            f"{url!r}: host {host!r} is not an IPv4 address (use e.g. 127.0.0.1 or 0.0.0.0)"
        ) from None


def _port(text: str, url: str, allow_zero: bool) -> int:
    if not text.isdigit():
        raise UrlError(f"{url!r}: port {text!r} is not a number (expected 1-65535)")
    port = int(text)
    low = 0 if allow_zero else 1
    if not low <= port <= 65535:
        raise UrlError(f"{url!r}: port {port} is out of range ({low}-65535)")
    return port


def parse_url(url: str) -> LinkAddress:
    """Parse and check a connection URL; raises UrlError naming what is wrong."""
    if not isinstance(url, str) or not url.strip():
        raise UrlError(f"empty connection URL (expected {_EXAMPLES})")
    url = url.strip()
    scheme, sep, rest = url.partition("://")
    if not sep:
        raise UrlError(f"{url!r}: no scheme (expected {_EXAMPLES})")
    scheme = scheme.lower()
    if scheme == "udp":
        scheme = "udpin"
    if scheme in ("udpin", "udpout"):
        kind: Kind = "udpin" if scheme == "udpin" else "udpout"
        host, colon, port = rest.rpartition(":")
        if not colon:
            raise UrlError(f"{url!r}: missing :PORT (expected {_EXAMPLES})")
        if "/" in port or "/" in host:
            raise UrlError(f"{url!r}: unexpected path in a UDP URL")
        if kind == "udpout" and host in ("", "0.0.0.0"):
            raise UrlError(f"{url!r}: udpout needs the vehicle's address, e.g. 127.0.0.1")
        return LinkAddress(
            kind, host=_host(host, url), port=_port(port, url, allow_zero=kind == "udpin")
        )
    if scheme == "serial":
        if not rest.startswith("/"):
            raise UrlError(f"{url!r}: serial URLs name a device path, e.g. serial:///dev/ttyUSB0")
        device, baud = rest, DEFAULT_BAUD
        head, colon, tail = rest.rpartition(":")
        if colon and "/" not in tail:
            if not tail.isdigit():
                raise UrlError(f"{url!r}: baud rate {tail!r} is not a number")
            device, baud = head, int(tail)
            if baud not in STANDARD_BAUDS:
                raise UrlError(
                    f"{url!r}: baud rate {baud} is not a standard rate "
                    f"({', '.join(str(b) for b in sorted(STANDARD_BAUDS))})"
                )
        if device in ("", "/") or device.endswith("/"):
            raise UrlError(f"{url!r}: no serial device named")
        return LinkAddress("serial", device=device, baud=baud)
    raise UrlError(f"{url!r}: unsupported scheme {scheme!r} (expected {_EXAMPLES})")
