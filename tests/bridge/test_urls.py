"""Connection URLs: what parses, and clear errors for what does not."""

from __future__ import annotations

import pytest

from autopilot_bridge.errors import UrlError
from autopilot_bridge.urls import parse_url

pytestmark = pytest.mark.timeout(10)


@pytest.mark.parametrize(
    ("url", "kind", "device"),
    [
        ("udpin://0.0.0.0:14540", "udpin", "udpin:0.0.0.0:14540"),
        ("udpin://:14541", "udpin", "udpin:0.0.0.0:14541"),
        ("udp://:14540", "udpin", "udpin:0.0.0.0:14540"),
        ("udpin://127.0.0.1:0", "udpin", "udpin:127.0.0.1:0"),
        ("udpout://127.0.0.1:14580", "udpout", "udpout:127.0.0.1:14580"),
        ("UDPOUT://localhost:14580", "udpout", "udpout:127.0.0.1:14580"),
        ("serial:///dev/ttyUSB0:57600", "serial", "/dev/ttyUSB0"),
        ("serial:///dev/ttyACM0", "serial", "/dev/ttyACM0"),
    ],
)
def test_valid_urls(url: str, kind: str, device: str) -> None:
    a = parse_url(url)
    assert a.kind == kind
    assert a.pymavlink_device() == device


def test_serial_baud() -> None:
    assert parse_url("serial:///dev/ttyUSB0:921600").baud == 921600
    assert parse_url("serial:///dev/ttyUSB0").baud == 57600


@pytest.mark.parametrize(
    ("url", "needle"),
    [
        ("", "empty"),
        ("127.0.0.1:14540", "no scheme"),
        ("tcp://127.0.0.1:5760", "unsupported scheme 'tcp'"),
        ("udpin://0.0.0.0", "missing :PORT"),
        ("udpin://0.0.0.0:abc", "port 'abc' is not a number"),
        ("udpin://0.0.0.0:70000", "port 70000 is out of range"),
        ("udpout://127.0.0.1:0", "port 0 is out of range"),
        ("udpout://:14540", "udpout needs the vehicle's address"),
        ("udpin://example.com:14540", "not an IPv4 address"),
        ("udpin://999.1.1.1:14540", "not an IPv4 address"),
        ("serial://ttyUSB0", "device path"),
        ("serial:///dev/ttyUSB0:fast", "baud rate 'fast'"),
        ("serial:///dev/ttyUSB0:12345", "not a standard rate"),
    ],
)
def test_invalid_urls_name_the_problem(url: str, needle: str) -> None:
    with pytest.raises(UrlError) as exc:
        parse_url(url)
    assert needle in str(exc.value)
